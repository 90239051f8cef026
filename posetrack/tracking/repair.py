"""Limb repair: limbs swung towards the data that the pose leaves unexplained.

Beyond the paper.  The local optimisation pulls the model only towards cloud points near
it (its cut-off τ), and the database lookup can only offer poses the database holds.  A
limb that the track has lost (an arm left lying on the body while the real one swung out
behind it, a kick the database has never seen) therefore stays lost: no hypothesis puts
it where the data is.  The repair makes such hypotheses from the final pose of a frame:

1. **Unexplained data** (:func:`unexplained_targets`).  The geodesic extrema farther than
   ``extremum_m`` from every vertex of the posed mesh, farthest first; and the clusters
   of cloud points farther than ``cloud_m`` from it (points within
   :data:`CLUSTER_LINK_M` of each other are one cluster; clusters of fewer than
   :data:`CLUSTER_MIN_POINTS` points are noise), largest first, each represented by its
   point farthest from the mesh's centre (the tip of a limb).  At most ``max_targets`` of
   each kind.
2. **Swing** (:func:`swing_limb`, :func:`swings`).  For every target and every limb
   whose root (shoulder or hip) is within 1.1 times the limb's length of it, the limb is
   turned rigidly about its root joint by the smallest rotation that points the root →
   end-effector direction at the target (the rotation vector group of the shoulder or
   hip; the elbow or knee keeps its bend).  Of these, the few whose end effector then
   lands nearest its target are kept.
3. The caller refines each swung pose by the local optimisation and keeps it when it
   scores better by eq. 4 + eq. 5 than the pose it came from
   (:class:`~posetrack.tracking.tracker.Tracker`, ``repair_limbs``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from posetrack.body.mirror import mirror_theta
from posetrack.body.rotations import shortest_arc
from posetrack.body.skeleton import DOF_GROUPS, JOINT_INDEX, N_DOF, group_slice
from posetrack.tracking.cloudgrid import bounding_box, grid_bins
from posetrack.tracking.kinematics import SkinModel
from posetrack.tracking.voting import nearest_vertex_distances

FloatArray = NDArray[np.float64]

__all__ = [
    "CLUSTER_LINK_M",
    "CLUSTER_MIN_POINTS",
    "Limb",
    "leg_exchanges",
    "limb_table",
    "linked_components",
    "swing_limb",
    "swings",
    "unexplained_targets",
]

#: Two unexplained cloud points closer than this (metres) belong to one cluster.
CLUSTER_LINK_M = 0.06
#: Clusters of fewer unexplained points are left alone (sensor noise).
CLUSTER_MIN_POINTS = 3
#: A limb is swung to a target no farther from its root than this share of its length.
REACH_SLACK = 1.1

# (root joint, rotation-vector group, end effector) of the four limbs
_LIMBS = (
    ("left_shoulder", "left_shoulder", "left_hand"),
    ("right_shoulder", "right_shoulder", "right_hand"),
    ("left_hip", "left_hip", "left_foot"),
    ("right_hip", "right_hip", "right_foot"),
)


@dataclass(frozen=True)
class Limb:
    """One limb of the body model.

    Attributes
    ----------
    root : int
        Joint the limb turns about (shoulder, hip).
    segment : int
        Joint index of the segment whose local rotation turns the limb (the group's
        ``joint``: elbow or knee); its global rotation maps the group's local frame.
    effector : int
        The end effector (hand, foot).
    dof_start : int
        Index in θ of the group's three rotation-vector values.
    reach_m : float
        Length of the chain from root to effector in the rest pose, metres.
    """

    root: int
    segment: int
    effector: int
    dof_start: int
    reach_m: float


def limb_table(model: SkinModel) -> tuple[Limb, ...]:
    """The four limbs (left arm, right arm, left leg, right leg) of a body model."""
    joints, _ = model.kinematics(np.zeros(N_DOF))
    out = []
    for root_name, group_name, eff_name in _LIMBS:
        group = next(g for g in DOF_GROUPS if g.name == group_name)
        root, eff = JOINT_INDEX[root_name], JOINT_INDEX[eff_name]
        reach = 0.0
        k = eff
        while k != root:
            parent = int(model.parents[k])
            reach += float(np.linalg.norm(joints[k] - joints[parent]))
            k = parent
        out.append(Limb(root, int(group.joint), eff, int(group_slice(group).start), reach))
    return tuple(out)


def unexplained_targets(
    vertices_w: NDArray[np.floating],
    extrema_w: NDArray[np.floating],
    cloud_w: NDArray[np.floating],
    *,
    extremum_m: float,
    cloud_m: float,
    max_targets: int,
) -> FloatArray:
    """The data a posed mesh leaves unexplained (module docstring, step 1).

    Parameters
    ----------
    vertices_w : (V, 3) float
        The posed mesh's vertices, metres.
    extrema_w : (k, 3) float
        The frame's geodesic extrema.
    cloud_w : (N, 3) float
        The frame's cloud.
    extremum_m, cloud_m : float
        Distances to the mesh beyond which an extremum, a cloud point, is unexplained.
    max_targets : int
        At most this many extrema and this many clusters.

    Returns
    -------
    (t, 3) float64
        The targets: unexplained extrema (farthest from the mesh first), then the tips of
        the unexplained clusters (largest first); ``t`` may be 0.
    """
    verts = np.ascontiguousarray(vertices_w, dtype=np.float64)
    out: list[FloatArray] = []
    ext = np.asarray(extrema_w, dtype=np.float64)
    if ext.shape[0]:
        d = nearest_vertex_distances(ext, verts)
        far = np.flatnonzero(d > extremum_m)
        out.extend(ext[i] for i in far[np.argsort(-d[far], kind="stable")][:max_targets])
    cloud = np.ascontiguousarray(cloud_w, dtype=np.float64)
    if cloud.shape[0] and verts.shape[0]:
        pts = cloud[_far_from(cloud, verts, float(cloud_m))]
        n = pts.shape[0]
        if n >= CLUSTER_MIN_POINTS:
            labels = linked_components(pts, CLUSTER_LINK_M)
            sizes = np.bincount(labels)
            centre = verts.mean(axis=0)
            for c in np.argsort(-sizes, kind="stable")[:max_targets]:
                if sizes[c] < CLUSTER_MIN_POINTS:
                    break
                members = pts[labels == c]
                out.append(members[np.argmax(np.linalg.norm(members - centre, axis=1))])
    return np.array(out, dtype=np.float64).reshape(-1, 3)


def swings(
    model: SkinModel,
    theta: NDArray[np.floating],
    targets_w: NDArray[np.floating],
    limbs: tuple[Limb, ...],
    max_swings: int,
    extrema_w: NDArray[np.floating] | None = None,
) -> list[FloatArray]:
    """The swung poses to refine (step 2): every limb within reach of every target, at
    most ``max_swings`` of them, the limbs that look lost first.

    A limb looks lost when its end effector is far from every extremum (a tracked hand
    or foot sits on one): limbs are ranked by that distance, largest first (by their
    order in ``limbs`` without ``extrema_w``).
    """
    joints, rotations = model.kinematics(theta)
    lost = np.zeros(len(limbs))
    ext = None if extrema_w is None else np.asarray(extrema_w, dtype=np.float64)
    if ext is not None and ext.shape[0]:
        for i, limb in enumerate(limbs):
            lost[i] = float(np.linalg.norm(ext - joints[limb.effector], axis=1).min())
    found: list[tuple[float, int, FloatArray]] = []
    for target in np.asarray(targets_w, dtype=np.float64):
        for i, limb in enumerate(limbs):
            start = swing_limb(model, theta, joints, rotations, limb, target)
            if start is not None:
                found.append((-lost[i], len(found), start))
    found.sort(key=lambda f: (f[0], f[1]))
    return [f[2] for f in found[:max_swings]]


@numba.njit(cache=True)
def linked_components(points: FloatArray, link_m: float) -> NDArray[np.int64]:
    """Connected components of points (n, 3) linked when at most ``link_m`` apart:
    (n,) labels, numbered in the order of each component's first point (as
    ``scipy.sparse.csgraph.connected_components`` numbers them).  A breadth-first
    search over a grid of cells ``link_m`` wide (every neighbour of a point lies in the
    27 cells around its own)."""
    n = points.shape[0]
    labels = np.full(n, -1, dtype=np.int64)
    if n == 0:
        return labels
    lo, hi = bounding_box(points)
    h = link_m
    for c in range(3):  # at most 64 cells along an axis
        h = max(h, (hi[c] - lo[c]) / 63.0)
    dims = np.empty(3, dtype=np.int64)
    for c in range(3):
        dims[c] = int((hi[c] - lo[c]) / h) + 1
    start, order = grid_bins(points, lo, h, dims)
    r2 = link_m * link_m
    queue = np.empty(n, dtype=np.int64)
    label = 0
    for seed in range(n):
        if labels[seed] >= 0:
            continue
        labels[seed] = label
        queue[0] = seed
        head, tail = 0, 1
        while head < tail:
            i = queue[head]
            head += 1
            x, y, z = points[i, 0], points[i, 1], points[i, 2]
            cx = min(int((x - lo[0]) / h), dims[0] - 1)
            cy = min(int((y - lo[1]) / h), dims[1] - 1)
            cz = min(int((z - lo[2]) / h), dims[2] - 1)
            for ax in range(max(cx - 1, 0), min(cx + 2, dims[0])):
                for ay in range(max(cy - 1, 0), min(cy + 2, dims[1])):
                    for az in range(max(cz - 1, 0), min(cz + 2, dims[2])):
                        c = (ax * dims[1] + ay) * dims[2] + az
                        for k in range(start[c], start[c + 1]):
                            j = order[k]
                            if labels[j] >= 0:
                                continue
                            dx = points[j, 0] - x
                            dy = points[j, 1] - y
                            dz = points[j, 2] - z
                            if dx * dx + dy * dy + dz * dz <= r2:
                                labels[j] = label
                                queue[tail] = j
                                tail += 1
        label += 1
    return labels


@numba.njit(cache=True)
def _far_from(points: FloatArray, verts: FloatArray, radius: float) -> NDArray[np.bool_]:
    """Which points have no vertex within ``radius``: a uniform grid of cell ``radius``
    over the vertices, each point tested against the 27 cells around its own."""
    lo, hi = bounding_box(verts)
    dims = np.empty(3, dtype=np.int64)
    for c in range(3):
        dims[c] = int((hi[c] - lo[c]) / radius) + 1
    n_cells = dims[0] * dims[1] * dims[2]
    cell = np.empty(verts.shape[0], dtype=np.int64)
    for i in range(verts.shape[0]):
        a = min(int((verts[i, 0] - lo[0]) / radius), dims[0] - 1)
        b = min(int((verts[i, 1] - lo[1]) / radius), dims[1] - 1)
        e = min(int((verts[i, 2] - lo[2]) / radius), dims[2] - 1)
        cell[i] = (a * dims[1] + b) * dims[2] + e
    order = np.argsort(cell)
    start = np.zeros(n_cells + 1, dtype=np.int64)
    for i in range(verts.shape[0]):
        start[cell[i] + 1] += 1
    for k in range(n_cells):
        start[k + 1] += start[k]
    r2 = radius * radius
    out = np.ones(points.shape[0], dtype=np.bool_)
    for p in range(points.shape[0]):
        x, y, z = points[p, 0], points[p, 1], points[p, 2]
        fa = (x - lo[0]) / radius
        fb = (y - lo[1]) / radius
        fe = (z - lo[2]) / radius
        if fa < -1.0 or fb < -1.0 or fe < -1.0 or fa >= dims[0] + 1 or fb >= dims[1] + 1:
            continue
        if fe >= dims[2] + 1:
            continue
        ca, cb, ce = int(np.floor(fa)), int(np.floor(fb)), int(np.floor(fe))
        found = False
        for a in range(max(ca - 1, 0), min(ca + 2, dims[0])):
            for b in range(max(cb - 1, 0), min(cb + 2, dims[1])):
                for e in range(max(ce - 1, 0), min(ce + 2, dims[2])):
                    k = (a * dims[1] + b) * dims[2] + e
                    for j in range(start[k], start[k + 1]):
                        v = order[j]
                        dx = verts[v, 0] - x
                        dy = verts[v, 1] - y
                        dz = verts[v, 2] - z
                        if dx * dx + dy * dy + dz * dz <= r2:
                            found = True
                            break
                    if found:
                        break
                if found:
                    break
            if found:
                break
        out[p] = not found
    return out


def swing_limb(
    model: SkinModel,
    theta: NDArray[np.floating],
    joints_w: NDArray[np.floating],
    rotations: NDArray[np.floating],
    limb: Limb,
    target_w: NDArray[np.floating],
) -> FloatArray | None:
    """The pose with ``limb`` turned about its root to point at ``target_w`` (step 2).

    Parameters
    ----------
    model : SkinModel
    theta : (42,) float
        The pose.
    joints_w, rotations : (20, 3) and (20, 3, 3) float
        Its :meth:`SkinModel.kinematics`.
    limb : Limb
    target_w : (3,) float
        Metres, the frame of ``joints_w``.

    Returns
    -------
    (42,) float64 or None
        Within the joint limits; None when the target is out of the limb's reach
        (:data:`REACH_SLACK`) or lies on its root.
    """
    root = np.asarray(joints_w[limb.root], dtype=np.float64)
    to_target = np.asarray(target_w, dtype=np.float64) - root
    dist = float(np.linalg.norm(to_target))
    if dist > REACH_SLACK * limb.reach_m or dist < 1e-6:
        return None
    to_effector = np.asarray(joints_w[limb.effector], dtype=np.float64) - root
    if float(np.linalg.norm(to_effector)) < 1e-6:
        return None
    # a global rotation R_d about the root: G' = R_d G, i.e. the local update
    # exp(δ) = Gᵀ R_d G, δ = Gᵀ rotvec(R_d) (the update R ← R · exp(δ) of the group)
    delta = np.zeros(N_DOF)
    g = np.asarray(rotations[limb.segment], dtype=np.float64)
    delta[limb.dof_start : limb.dof_start + 3] = g.T @ shortest_arc(to_effector, to_target)
    out: FloatArray = model.apply_update(np.asarray(theta, dtype=np.float64), delta)
    return out


#: The dof groups of the legs, left then right (hip, knee, ankle).
_LEG_GROUPS = (
    ("left_hip", "right_hip"),
    ("left_knee", "right_knee"),
    ("left_ankle", "right_ankle"),
)
#: Their θ indices; the knees' and ankles', and the same with left and right exchanged.
_LEG_DOFS = np.concatenate([np.r_[group_slice(g)] for pair in _LEG_GROUPS for g in pair])
_KNEE_ANKLE_DOFS = np.concatenate([np.r_[group_slice(g)] for pair in _LEG_GROUPS[1:] for g in pair])
_KNEE_ANKLE_SWAPPED = np.concatenate(
    [np.r_[group_slice(g)] for left, right in _LEG_GROUPS[1:] for g in (right, left)]
)


def leg_exchanges(
    model: SkinModel,
    theta: NDArray[np.floating],
    limbs: tuple[Limb, ...],
    lower: NDArray[np.floating],
    upper: NDArray[np.floating],
) -> list[FloatArray]:
    """Poses with the legs exchanged, for a track that has taken one leg for the other.

    Seen from the side, or in a jump, the two legs look alike in a depth image; a track
    that has put the left leg where the right one is keeps it there, since the local
    optimisation cannot pass one leg through the other.  Two exchanges are offered:

    1. **Mirrored legs**: each leg takes the other's joint angles mirrored through the
       body's sagittal plane (:func:`~posetrack.body.mirror.mirror_theta`), so that a
       stride (one foot forward) becomes the other foot forward.
    2. **Exchanged feet**: the knees and ankles exchange their angles, then each hip is
       turned (:func:`swing_limb`) so that its foot points at where the other foot was.

    Parameters
    ----------
    model : SkinModel
        The tracker's model (for the kinematics).
    theta : (42,) float
        The pose.
    limbs : tuple of Limb
        :func:`limb_table` of the model (left arm, right arm, left leg, right leg).
    lower, upper : (42,) float
        Joint limits; the poses are clipped to them.

    Returns
    -------
    list of (42,) float64
        The mirrored-legs pose, then the exchanged-feet pose.
    """
    t = np.asarray(theta, dtype=np.float64)
    mirrored = mirror_theta(t)
    one = t.copy()
    one[_LEG_DOFS] = mirrored[_LEG_DOFS]
    two = t.copy()
    two[_KNEE_ANKLE_DOFS] = t[_KNEE_ANKLE_SWAPPED]
    two = np.clip(two, lower, upper)
    joints, _ = model.kinematics(t)
    left_leg, right_leg = limbs[2], limbs[3]
    for limb, target in (
        (left_leg, joints[right_leg.effector]),
        (right_leg, joints[left_leg.effector]),
    ):
        j, rot = model.kinematics(two)
        turned = swing_limb(model, two, j, rot, limb, target)
        if turned is not None:
            two = turned
    return [np.clip(one, lower, upper), two]
