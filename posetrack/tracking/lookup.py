"""Database lookup without labels (paper §3.3, eqs. 1–3).

Strategy
--------
The five first geodesic extrema carry no labels.  Every permutation σ of them that puts
each extremum within τ = 0.5 m of the matching end effector of the previous pose is a
candidate labelling (eq. 1).  When the extrema *jump* (no permutation passes, or an
extremum lies farther than ``jump_m`` from every extremum of the previous frame) the
permutations that give the two lowest extrema to the feet (both orders) and the other
three to the hands and the head (all orders) are added; in the first frame they are the
only ones.  For every σ the K nearest database poses are found, and the best
candidate minimises ``λ·δ + (1 − λ)·d_P(candidate, previous)`` (eq. 3, λ = 0.5), where
δ is the mean end-effector distance of eq. 2 (the 15-D distance divided by 5).

Nearest neighbours
------------------
The K nearest database poses of every permutation's query and eq. 3 over them are one
compiled pass (:func:`_best_rows`): every query is compared with every database pose
over the transposed features (the loop runs along the poses, four dimensions at a
time), a partial sort gives each query's K-th smallest distance, and every pose within
it is scored.  In 15 dimensions with K = 256 of a few thousand poses a kd-tree visits
most of its leaves anyway.  The distances are ``scipy.spatial.cKDTree``'s to the bit
(the squared distance summed as cKDTree sums it: four running sums over the dimensions
in blocks of four, added, then the remaining dimensions), so the neighbours and the
scores are those of a kd-tree query followed by eq. 3; only exact ties could be broken
otherwise (here the lower database row).  For the 12 permutations of a frame whose
extrema jumped the search alone is 5× faster than ``cKDTree.query``.

Normalised frame
----------------
Database features are stored relative to the pelvis with the heading removed
(:mod:`posetrack.database`).  The depth image does not show the pelvis, so both sides
are expressed relative to a point they can both compute: the query relative to the
centroid of the point cloud, each database pose relative to the centroid of its
camera-facing surface (the mesh vertices whose normals face +Z, the camera side of a
normalised pose, each vertex weighted by the image area it covers), both turned by the
estimated viewing heading.  A chosen pose is
placed back in the tracker frame with that heading and with its surface centroid on
the cloud's centroid.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numba
import numpy as np
from numpy.typing import NDArray

from posetrack.body.mesh import BodyMesh, build_mesh
from posetrack.body.rotations import roty
from posetrack.body.skeleton import (
    N_DOF,
    Skeleton,
    group_slice,
)
from posetrack.database.normalize import normalize_theta
from posetrack.database.sampling import mean_joint_distances
from posetrack.database.store import PoseDatabase
from posetrack.errors import ConfigError
from posetrack.tracking.kinematics import KinematicTables, SkinModel, pose_kernel
from posetrack.tracking.sums import pairwise_sum

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = [
    "LookupIndex",
    "LookupParams",
    "LookupResult",
    "feet_lowest_permutations",
    "lookup",
    "lookup_candidates",
    "neutral_pose",
    "pose_in_world",
    "select_features",
    "tau_permutations",
]

_PERMS: IntArray = np.array(list(itertools.permutations(range(5))), dtype=np.int64)
_POSE_DISTANCE_CACHE = 4  # references whose d_P to every database pose is kept
# end-effector order of the features: left_hand, right_hand, left_foot, right_foot, head
_FEET = (2, 3)
_UPPER = (0, 1, 4)


@dataclass(frozen=True)
class LookupParams:
    """Parameters of the database lookup (§3.3).

    Attributes
    ----------
    tau_m : float
        Eq. 1: every permuted extremum within this of its previous end effector (0.5 m).
    k_nearest : int
        **[choice]** K nearest database poses per permutation (SPEC: e.g. 16–32), among
        which eq. 3 chooses.  Default 256: the nearest poses in feature space are mostly
        near-duplicates of one moment of one motion (the greedy selection keeps poses
        18 mm apart), so a small K gives eq. 3 almost nothing to choose from; a wider
        pool lets the pose term pick the one that continues the track.  Measured on the
        standard suite (hybrid, seeds 0 and 1, eq. 7 pooled): K = 16 66.6 mm, 64 62.9,
        128 62.5, 256 59.7, 512 59.9 mm; frames over 100 mm 21.3 → 15.1 % at 256.
        Fast straight runs lose by it (run_sr4000 98 → 137 mm, seed 0), where the
        continuity term holds back the pose that the features ask for; λ = 0.7 with
        K = 256 was worse overall (62.0 mm), and so was a denser database instead
        (threshold 10 mm at K = 16: 69.5 mm).  The cost is small: the τ-gated
        permutations are few, and the neighbour search and eq. 3 are one compiled pass.
    lam : float
        Eq. 3 weight λ of the feature distance against the pose distance (0.5).
    jump_m : float
        An extremum farther than this from all extrema of the previous frame is a jump;
        the feet-lowest permutations are then added.
    first_frame_prior : bool
        **[choice]** In the first frame there is no previous pose; eq. 2 alone then
        often labels a non-limb extremum as a hand (hanging hands are rarely extrema).
        With this on, eq. 3 is used with a neutral standing pose (arms hanging) in the
        place of θ*_{t−1}, which prefers plausible poses among equally good matches.
    """

    tau_m: float = 0.5
    k_nearest: int = 256
    lam: float = 0.5
    jump_m: float = 0.35
    first_frame_prior: bool = True

    def __post_init__(self) -> None:
        if not self.tau_m > 0:
            raise ConfigError(f"lookup.tau_m must be > 0, got {self.tau_m}")
        if self.k_nearest < 1:
            raise ConfigError(f"lookup.k_nearest must be >= 1, got {self.k_nearest}")
        if not 0.0 <= self.lam <= 1.0:
            raise ConfigError(f"lookup.lam must be within [0, 1], got {self.lam}")
        if not self.jump_m > 0:
            raise ConfigError(f"lookup.jump_m must be > 0, got {self.jump_m}")


def neutral_pose() -> FloatArray:
    """A neutral standing pose: upright, arms hanging at the sides, elbows slightly bent."""
    th = np.zeros(N_DOF)
    for side, sign in (("left", 1.0), ("right", -1.0)):
        th[group_slice(f"{side}_shoulder")] = [0.0, 0.0, -sign * np.deg2rad(75.0)]
        th[group_slice(f"{side}_elbow")] = np.deg2rad(15.0)
    return th


def tau_permutations(
    extrema_w: NDArray[np.floating], prev_effectors_w: NDArray[np.floating], tau_m: float
) -> IntArray:
    """Eq. 1: the permutations σ with ``‖e_I^{σ(n)} − e_prev^n‖ < τ`` for all n.

    Parameters
    ----------
    extrema_w : (5, 3) float
        The first five geodesic extrema.
    prev_effectors_w : (5, 3) float
        End effectors of the previous pose (feature order).
    tau_m : float

    Returns
    -------
    (P, 5) int64
        Row ``σ``: end effector ``n`` is extremum ``σ[n]``.
    """
    e = np.asarray(extrema_w, dtype=np.float64)
    p = np.asarray(prev_effectors_w, dtype=np.float64)
    d = np.linalg.norm(p[:, None, :] - e[None, :, :], axis=-1)  # (effector, extremum)
    ok = d[np.arange(5)[None, :], _PERMS] < tau_m  # (120, 5)
    out: IntArray = _PERMS[ok.all(axis=1)]
    return out


def feet_lowest_permutations(extrema_w: NDArray[np.floating]) -> IntArray:
    """The 12 permutations that give the two lowest extrema (smallest y) to the feet.

    Returns
    -------
    (12, 5) int64
    """
    e = np.asarray(extrema_w, dtype=np.float64)
    order = np.argsort(e[:, 1], kind="stable")
    out: IntArray = order[_FEET_LOWEST_RANKS]
    return out


def _feet_lowest_ranks() -> IntArray:
    """The rows of :func:`feet_lowest_permutations` in height ranks (0, 1: the two
    lowest extrema): the feet take ranks (0, 1) then (1, 0), the hands and the head
    ranks 2-4 in every order."""
    rows = []
    for feet in ((0, 1), (1, 0)):
        for upper in itertools.permutations((2, 3, 4)):
            row = np.empty(5, dtype=np.int64)
            row[list(_FEET)] = feet
            row[list(_UPPER)] = upper
            rows.append(row)
    return np.array(rows, dtype=np.int64)


_FEET_LOWEST_RANKS = _feet_lowest_ranks()


@dataclass(frozen=True, eq=False)
class LookupIndex:
    """The database prepared for lookups on one body model.

    Attributes
    ----------
    db : PoseDatabase
    centroid_m : (S, 3) float64
        Centroid of each pose's camera-facing surface, normalised frame.
    features_rel_m : (S, 15) float64
        Features relative to that centroid.
    features_t : (15, S) float64
        ``features_rel_m`` transposed (C-contiguous), as :func:`_best_rows` takes them.
    """

    db: PoseDatabase
    centroid_m: FloatArray
    features_rel_m: FloatArray
    features_t: FloatArray
    _pose_distances: dict[tuple[bytes, bytes], FloatArray] = field(
        default_factory=dict, init=False, repr=False
    )
    _kinematics: dict[bytes, SkinModel] = field(default_factory=dict, init=False, repr=False)

    @property
    def _joints(self) -> FloatArray:
        j: FloatArray = np.ascontiguousarray(self.db.joints_m, dtype=np.float64)
        return j

    def pose_distances(self, ref_theta: FloatArray, model: Skeleton) -> FloatArray:
        """Eq. 3's pose distance ``d_P`` (metres) of every database pose to the
        normalised ``ref_theta`` posed on ``model``, (S,).

        A frame looks up under the same reference more than once (the database
        hypothesis, a re-initialisation, the neutral pose of every restart), so the last
        few are kept.  ``d_P`` of all S rows by a compiled loop costs less than the
        numpy one of the P × K candidates it is indexed by (0.4 against 8 ms here, S =
        3,228, K = 256), and the reference is posed by the compiled forward kinematics
        of :class:`~posetrack.tracking.kinematics.SkinModel` (0.014 against 1.6 ms for
        :func:`~posetrack.body.skeleton.forward_kinematics`); both agree with the numpy
        versions to rounding (1e-16 m).
        """
        bones = np.ascontiguousarray(model.offsets_m, dtype=np.float64).tobytes()
        key = (np.ascontiguousarray(ref_theta, dtype=np.float64).tobytes(), bones)
        got = self._pose_distances.get(key)
        if got is None:
            fk = self._kinematics.get(bones)
            if fk is None:  # compiled forward kinematics (no vertices needed: one)
                fk = SkinModel.build(model, build_mesh(model), np.arange(1))
                self._kinematics[bones] = fk
            ref_joints, _ = fk.kinematics(normalize_theta(ref_theta))
            got = mean_joint_distances(self._joints, ref_joints)
            if len(self._pose_distances) >= _POSE_DISTANCE_CACHE:
                self._pose_distances.pop(next(iter(self._pose_distances)))
            self._pose_distances[key] = got
        return got

    @classmethod
    def build(cls, db: PoseDatabase, mesh: BodyMesh) -> LookupIndex:
        """Compute the surface centroids (skinning every pose once, compiled:
        :func:`_surface_centroids`) and the features relative to them."""
        model = SkinModel.build(db.skeleton, mesh, np.arange(mesh.n_vertices))
        cents = _surface_centroids(
            np.ascontiguousarray(db.theta, dtype=np.float64), model.tables, _vertex_areas(mesh)
        )
        rel = db.features_m - np.tile(cents, 5)
        return cls(db, cents, rel, np.ascontiguousarray(rel.T))


@numba.njit(cache=True)
def _surface_centroids(thetas: FloatArray, tables: KinematicTables, area: FloatArray) -> FloatArray:
    """Centroid of the camera-facing surface of every normalised pose (F, 42): the
    mesh's vertices (``tables`` of a model of every vertex) weighted by the image area
    they cover, their share of the surface ``area`` (V,) times the cosine of their
    posed normal (:func:`~posetrack.tracking.kinematics.pose_kernel`) towards the
    camera (+Z); (F, 3).
    """
    n = tables[8].shape[0]
    out = np.empty((thetas.shape[0], 3))
    w = np.empty(n)
    wx = np.empty(n)
    wy = np.empty(n)
    wz = np.empty(n)
    for f in range(thetas.shape[0]):
        verts, normals, _ = pose_kernel(thetas[f], tables)
        for i in range(n):
            w[i] = area[i] * max(normals[i, 2], 0.0)
            wx[i] = verts[i, 0] * w[i]
            wy[i] = verts[i, 1] * w[i]
            wz[i] = verts[i, 2] * w[i]
        tot = max(pairwise_sum(w, 0, n), 1e-12)
        out[f, 0] = pairwise_sum(wx, 0, n) / tot
        out[f, 1] = pairwise_sum(wy, 0, n) / tot
        out[f, 2] = pairwise_sum(wz, 0, n) / tot
    return out


def _vertex_areas(mesh: BodyMesh) -> FloatArray:
    """A third of the area of every face a vertex belongs to, (V,) m²."""
    v = mesh.rest_vertices_m
    f = mesh.faces
    fa = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    a = np.zeros(v.shape[0])
    for k in range(3):
        np.add.at(a, f[:, k], fa / 3.0)
    return a


@dataclass(frozen=True)
class LookupResult:
    """The chosen database pose and how it was found.

    Attributes
    ----------
    theta_w : (N_DOF,) float64
        The pose placed in the tracker frame (before local optimisation).
    index : int
        Database row.
    permutation : (5,) int64
        The labelling: end effector n is extremum ``permutation[n]``.
    score : float
        Eq. 3 value (eq. 2 alone in the first frame).
    delta_m : float
        Eq. 2 δ of the chosen pose.
    n_permutations : int
        |S| after augmentation.
    augmented : bool
        Whether the feet-lowest permutations were added.
    """

    theta_w: FloatArray
    index: int
    permutation: IntArray
    score: float
    delta_m: float
    n_permutations: int
    augmented: bool


def pose_in_world(
    theta_norm: NDArray[np.floating],
    heading_rad: float,
    centroid_db_m: FloatArray,
    centroid_w: FloatArray,
) -> FloatArray:
    """Place a normalised database pose: heading set, surface centroid on the cloud's."""
    th = np.array(theta_norm, dtype=np.float64)
    r = roty(np.array(heading_rad))
    th[3] = heading_rad
    th[0:3] = np.asarray(centroid_w) - r @ np.asarray(centroid_db_m)
    return th


def lookup(
    index: LookupIndex,
    extrema_w: NDArray[np.floating],
    centroid_w: NDArray[np.floating],
    heading_rad: float,
    params: LookupParams,
    *,
    prev_theta_w: NDArray[np.floating] | None,
    prev_effectors_w: NDArray[np.floating] | None,
    prev_extrema_w: NDArray[np.floating] | None,
    model: Skeleton,
) -> LookupResult | None:
    """Find the database pose for a frame (module docstring): the best of
    :func:`lookup_candidates` (same parameters), or None with fewer than five extrema."""
    found = lookup_candidates(
        index,
        extrema_w,
        centroid_w,
        heading_rad,
        params,
        prev_theta_w=prev_theta_w,
        prev_effectors_w=prev_effectors_w,
        prev_extrema_w=prev_extrema_w,
        model=model,
        n_candidates=1,
    )
    return found[0] if found else None


def select_features(
    extrema_w: NDArray[np.floating],
    predicted_w: NDArray[np.floating],
    gate_m: float,
) -> IntArray:
    """Choose the lookup's five features among a frame's extrema by predicted end effectors.

    The paper's features are the first five geodesic extrema.  A hand held against the
    body is geodesically close to the centre, so the shoulders or the knees come before
    it, though it is among the first 20.  Here each predicted end effector takes the
    extremum nearest to it when that is within ``gate_m`` (one to one, least total
    distance: :func:`_assigned_rows`, the rows
    :func:`scipy.optimize.linear_sum_assignment` gives); the end effectors without one
    take the earliest extrema not taken, so a gate of 0 gives the first five.

    Parameters
    ----------
    extrema_w : (K, 3) float, K >= 5
        The frame's extrema in order of extraction, metres (finite).
    predicted_w : (5, 3) float
        Where the end effectors are expected (e.g. the previous pose's), same frame.
    gate_m : float
        Largest distance at which an extremum is taken for an end effector, metres.

    Returns
    -------
    (5,) int64
        Indices into ``extrema_w``, increasing (order of extraction).

    Examples
    --------
    >>> import numpy as np
    >>> e = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [4, 0, 0], [9, 0, 0.]])
    >>> p = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [9.1, 0, 0]])
    >>> select_features(e, p, 0.2).tolist(), select_features(e, p, 0.0).tolist()
    ([0, 1, 2, 3, 5], [0, 1, 2, 3, 4])
    """
    e = np.asarray(extrema_w, dtype=np.float64)
    p = np.asarray(predicted_w, dtype=np.float64)
    if e.ndim != 2 or e.shape[0] < 5 or e.shape[1] != 3 or p.shape != (5, 3):
        raise ValueError(
            f"need (K >= 5, 3) extrema and (5, 3) predictions, got {e.shape}, {p.shape}"
        )
    d = np.linalg.norm(e[:, None, :] - p[None, :, :], axis=-1)  # (K, 5)
    # inside the gate the distance counts; outside, a cost above the sum of five gated
    # pairs (so the most effectors are matched) that grows with the extraction rank,
    # so that the unmatched ones take the earliest extrema left
    far = 5.0 * gate_m + 1.0 + 1e-3 * np.arange(e.shape[0], dtype=np.float64)[:, None]
    cost = np.where(d <= gate_m, d, far)
    return _assigned_rows(np.ascontiguousarray(cost))


@numba.njit(cache=True)
def _assigned_rows(cost: FloatArray) -> IntArray:
    """The rows (increasing) of a least-cost assignment of every column of ``cost``
    (K, C), K >= C, C <= 10, to a row of its own: dynamic programming over the rows,
    the state being the set of columns assigned so far (2**C states).  The assignment
    problem of :func:`select_features` is 20 × 5 at most; this replaces
    ``scipy.optimize.linear_sum_assignment``, whose import costs a fresh process half a
    second, and gives its rows wherever the least cost is unique."""
    k, c = cost.shape
    full = (1 << c) - 1
    dp = np.full((k + 1, full + 1), np.inf)
    dp[0, 0] = 0.0
    for i in range(k):
        for mask in range(full + 1):
            base = dp[i, mask]
            if base == np.inf:
                continue
            if base < dp[i + 1, mask]:  # row i left out
                dp[i + 1, mask] = base
            for j in range(c):
                if mask & (1 << j) == 0:
                    nxt = mask | (1 << j)
                    v = base + cost[i, j]
                    if v < dp[i + 1, nxt]:
                        dp[i + 1, nxt] = v
    rows = np.empty(c, dtype=np.int64)
    n = c
    mask = full
    for i in range(k - 1, -1, -1):  # back from the full set: which rows took a column
        if dp[i, mask] == dp[i + 1, mask]:
            continue  # row i left out reaches the same cost
        for j in range(c):
            if mask & (1 << j) and dp[i, mask ^ (1 << j)] + cost[i, j] == dp[i + 1, mask]:
                n -= 1
                rows[n] = i
                mask ^= 1 << j
                break
    return rows


def _permutations(
    e: FloatArray,
    prev_effectors_w: NDArray[np.floating] | None,
    prev_extrema_w: NDArray[np.floating] | None,
    params: LookupParams,
) -> tuple[IntArray, bool]:
    """The label permutations of eq. 1 for extrema ``e`` (5, 3), and whether the
    feet-lowest ones were added (a first frame, no permutation within τ, or a jump)."""
    if prev_effectors_w is None:
        return feet_lowest_permutations(e), True
    perms = tau_permutations(e, np.asarray(prev_effectors_w), params.tau_m)
    jump = False
    if prev_extrema_w is not None:
        pe = np.asarray(prev_extrema_w, dtype=np.float64)
        d = np.linalg.norm(e[:, None] - pe[None], axis=-1).min(axis=1)
        jump = bool(np.any(d > params.jump_m))
    augmented = perms.shape[0] == 0 or jump
    if augmented:
        # the union, rows in lexicographic order (as np.unique(..., axis=0) gives them)
        rows = {tuple(r) for r in perms.tolist()} | {
            tuple(r) for r in feet_lowest_permutations(e).tolist()
        }
        perms = np.array(sorted(rows), dtype=np.int64).reshape(-1, 5)
    return perms, augmented


def lookup_candidates(
    index: LookupIndex,
    extrema_w: NDArray[np.floating],
    centroid_w: NDArray[np.floating],
    heading_rad: float,
    params: LookupParams,
    *,
    prev_theta_w: NDArray[np.floating] | None,
    prev_effectors_w: NDArray[np.floating] | None,
    prev_extrema_w: NDArray[np.floating] | None,
    model: Skeleton,
    n_candidates: int = 1,
) -> list[LookupResult]:
    """The ``n_candidates`` best database poses for a frame, best first.

    As :func:`lookup`, but keeps the best-scoring distinct database rows (each with the
    permutation of its best score), so that a caller can refine several and let the
    vote choose (first frame, re-initialisation).

    Parameters
    ----------
    index : LookupIndex
    extrema_w : (5, 3) float
        The first five geodesic extrema of the frame, tracker frame W.
    centroid_w : (3,) float
        Centroid of the frame's point cloud, W.
    heading_rad : float
        Estimated viewing heading (0 = facing the camera).
    params : LookupParams
    prev_theta_w : (N_DOF,) float or None
        The previous final pose; ``None`` in the first frame (eq. 2 alone then).
    prev_effectors_w : (5, 3) float or None
        Its end-effector vertices, W.
    prev_extrema_w : (5, 3) float or None
        The previous frame's five extrema (for the jump test).
    model : Skeleton
        The tracker's body model (for the pose distance of eq. 3).

    n_candidates : int
        How many distinct database rows to return (>= 1).

    Returns
    -------
    list of LookupResult
        Best first; empty when there are fewer than five extrema.
    """
    e = np.asarray(extrema_w, dtype=np.float64)
    if e.shape != (5, 3) or not np.all(np.isfinite(e)):
        return []
    first = prev_theta_w is None or prev_effectors_w is None
    perms, augmented = _permutations(e, None if first else prev_effectors_w, prev_extrema_w, params)
    c = np.asarray(centroid_w, dtype=np.float64)
    r_inv = roty(np.array(-heading_rad))
    rel = (e - c) @ r_inv.T  # (5, 3): relative to the centroid, heading removed
    queries = rel[perms].reshape(perms.shape[0], 15)
    k = min(params.k_nearest, index.db.size)
    with_prior = not first or params.first_frame_prior
    if with_prior:
        ref = neutral_pose() if first else np.asarray(prev_theta_w, dtype=np.float64)
        dp = index.pose_distances(ref, model)
    else:
        dp = np.zeros(0)
    rows, perm_of, score, delta = _best_rows(
        np.ascontiguousarray(queries), index.features_t, k, dp, float(params.lam), with_prior,
        n_candidates,
    )  # fmt: skip
    out: list[LookupResult] = []
    for j in range(rows.shape[0]):
        row = int(rows[j])
        theta = pose_in_world(index.db.theta[row], heading_rad, index.centroid_m[row], c)
        out.append(
            LookupResult(
                theta_w=theta,
                index=row,
                permutation=perms[perm_of[j]].copy(),
                score=float(score[j]),
                delta_m=float(delta[j]),
                n_permutations=int(perms.shape[0]),
                augmented=augmented,
            )
        )
    return out


@numba.njit(cache=True)
def _squared_distances(q: FloatArray, xt: FloatArray) -> FloatArray:
    """Squared Euclidean distances (P, S) of queries (P, D) to points given transposed
    (D, S), summed as ``scipy.spatial.cKDTree`` sums them: four running sums over the
    dimensions in blocks of four, added, then the remaining dimensions one by one."""
    n_q = q.shape[0]
    dim, n = xt.shape
    out = np.empty((n_q, n))
    a0 = np.empty(n)
    a1 = np.empty(n)
    a2 = np.empty(n)
    a3 = np.empty(n)
    for p in range(n_q):
        a0[:] = 0.0
        a1[:] = 0.0
        a2[:] = 0.0
        a3[:] = 0.0
        i = 0
        while i + 4 <= dim:
            q0, q1, q2, q3 = q[p, i], q[p, i + 1], q[p, i + 2], q[p, i + 3]
            x0, x1, x2, x3 = xt[i], xt[i + 1], xt[i + 2], xt[i + 3]
            for s in range(n):
                e0 = q0 - x0[s]
                e1 = q1 - x1[s]
                e2 = q2 - x2[s]
                e3 = q3 - x3[s]
                a0[s] += e0 * e0
                a1[s] += e1 * e1
                a2[s] += e2 * e2
                a3[s] += e3 * e3
            i += 4
        row = out[p]
        for s in range(n):
            row[s] = a0[s] + a1[s] + a2[s] + a3[s]
        while i < dim:
            qi = q[p, i]
            xi = xt[i]
            for s in range(n):
                e = qi - xi[s]
                row[s] += e * e
            i += 1
    return out


def _best_rows(
    queries: FloatArray,
    features_t: FloatArray,
    k: int,
    dp: FloatArray,
    lam: float,
    with_prior: bool,
    n_best: int,
) -> tuple[IntArray, IntArray, FloatArray, FloatArray]:
    """Eq. 3 over the ``k`` nearest database poses of every permutation's query
    (P, 15), and the ``n_best`` distinct rows of lowest score (module docstring,
    "Nearest neighbours").

    The score of a row under a permutation is ``lam δ + (1 − lam) dp[row]``
    (``with_prior``; else δ alone), with δ the 15-D distance / 5; a row counts under
    the permutations for which it is among the ``k`` nearest (rows as far as the k-th
    all count).  Returns the rows, best first (ties: the lower row), the permutation of
    each row's best score (ties: the first), that score and its δ.
    """
    d2 = _squared_distances(queries, features_t)
    n = d2.shape[1]
    # each query's k-th smallest squared distance (numpy's selection: numba's is slower)
    kth = np.partition(d2, k - 1, axis=1)[:, k - 1] if k < n else np.full(d2.shape[0], np.inf)
    out: tuple[IntArray, IntArray, FloatArray, FloatArray] = _score_rows(
        d2, np.ascontiguousarray(kth), dp, lam, with_prior, n_best
    )
    return out


@numba.njit(cache=True)
def _score_rows(
    d2: FloatArray, kth: FloatArray, dp: FloatArray, lam: float, with_prior: bool, n_best: int
) -> tuple[IntArray, IntArray, FloatArray, FloatArray]:
    """The kernel of :func:`_best_rows` on the squared distances (P, S) and each
    query's k-th smallest of them (P,)."""
    n_q, n = d2.shape
    best = np.full(n, np.inf)
    best_perm = np.full(n, -1, dtype=np.int64)
    best_delta = np.zeros(n)
    for p in range(n_q):
        row = d2[p]
        for s in range(n):
            if row[s] <= kth[p]:
                delta = math.sqrt(row[s]) / 5.0
                sc = lam * delta + (1.0 - lam) * dp[s] if with_prior else delta
                if sc < best[s]:
                    best[s] = sc
                    best_perm[s] = p
                    best_delta[s] = delta
    m = min(n_best, n)
    rows = np.empty(m, dtype=np.int64)
    scores = np.empty(m)
    taken = 0
    for _ in range(m):
        r = np.argmin(best)  # the first of equal scores: the lower row
        if not best[r] < np.inf:
            break
        rows[taken] = r
        scores[taken] = best[r]
        taken += 1
        best[r] = np.inf
    rows = rows[:taken]
    return rows, best_perm[rows], scores[:taken], best_delta[rows]
