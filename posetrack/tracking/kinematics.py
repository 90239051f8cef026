"""Fast single-pose kinematics for the tracker's hot path (numba kernels).

The tracker refines two poses per frame (§3.1), each with a few Gauss–Newton steps on
about 150 skinned vertices.  The reference implementations of
:mod:`posetrack.body.skeleton`, :mod:`posetrack.body.skinning` and
:mod:`posetrack.body.ik` are vectorised over frames and cost tens to hundreds of
microseconds for one pose, mostly in NumPy call overhead.  :class:`SkinModel` holds the
same computations for a single pose as compiled loops:

* :meth:`SkinModel.kinematics` -- forward kinematics of one θ: global segment rotations
  ``G_j`` and joint positions ``p_j`` (equal to
  :func:`~posetrack.body.skeleton.forward_kinematics` to rounding);
* :meth:`SkinModel.skin` -- linear blend skinning of the model's vertex subset (equal
  to :func:`~posetrack.body.skinning.skin` with ``vertex_ids``);
* :meth:`SkinModel.skin_jacobian` -- the skinned vertices, their approximate posed
  normals and the Jacobian of the vertices with respect to θ's update parameters;
* :meth:`SkinModel.apply_update` -- the step ``θ ⊕ δ`` of
  :func:`posetrack.body.ik.apply_update` for one pose, and :meth:`SkinModel.difference`,
  its inverse ``θ ⊖ θ_ref``.

Update parameters
-----------------
The Jacobian is taken with respect to the step ``δ`` of ``apply_update``: root
translation and root yaw / pitch / roll are additive, the values of ``axes`` groups are
additive, and each ``rotvec`` group (shoulders, hips) composes multiplicatively in its
segment's local frame, ``R ← R · exp(δ)``.  Each rotational DOF ``k`` turns the subtree of
its segment about a world axis ``a_k`` through a pivot ``c_k``
(:func:`posetrack.body.ik.dof_axes`): the parent joint of its segment, or the pelvis for
the root.  A skinned vertex ``v = Σ_b w_b (R_b v_rest + t_b)`` therefore moves with

    dv / dδ_k = Σ_b w_b [b below k's segment] · a_k × (R_b v_rest + t_b − c_k),

and with the unit vector ``e_k`` for the three root translations (weights sum to 1).

All positions are in the frame of θ's root translation (the tracker's world frame ``W``
of :mod:`posetrack.tracking.frames`), metres; angles are radians.

Precomputation
--------------
A :class:`SkinModel` holds everything that does not depend on θ: the skeleton's rest
offsets, the DOF tables (kind, group, segment, local axes), the rest vertices of the
subset with their bones, weights and rest normals and, per bone and per vertex, the list
of DOFs that move it.  It is built once per body model and vertex subset with
:meth:`SkinModel.build`; per call only θ is new (a call costs a few microseconds of
dispatch plus the loops).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from posetrack.body.ik import descendant_mask
from posetrack.body.mesh import BodyMesh
from posetrack.body.skeleton import (
    DOF_GROUPS,
    N_DOF,
    N_JOINTS,
    PARENTS,
    Skeleton,
    group_slice,
    theta_limits,
)
from posetrack.body.vertex_sets import correspondence_vertices

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: :attr:`SkinModel.tables`, the model as the compiled kernels take it.
KinematicTables = tuple[
    FloatArray, IntArray, IntArray, IntArray, IntArray, IntArray, FloatArray, FloatArray,
    FloatArray, FloatArray, IntArray, FloatArray, IntArray, IntArray, IntArray, FloatArray,
    FloatArray, IntArray, IntArray,
]  # fmt: skip
#: The segment frames of one pose (:func:`pose_kernel`): rotations, translations, DOF
#: axes and DOF pivots.
SegmentFrames = tuple[FloatArray, FloatArray, FloatArray, FloatArray]

__all__ = [
    "DOF_AXES",
    "DOF_ROOT_ROTATION",
    "DOF_ROTVEC",
    "DOF_TRANSLATION",
    "KinematicTables",
    "SegmentFrames",
    "SkinModel",
    "apply_update_kernel",
    "compact_jacobian_kernel",
    "difference_kernel",
    "pose_kernel",
    "rest_vertex_normals",
    "skin_jacobian_kernel",
    "skin_kernel",
]

#: Codes of :attr:`SkinModel.dof_kind`.
DOF_TRANSLATION = 0
DOF_ROOT_ROTATION = 1
DOF_AXES = 2
DOF_ROTVEC = 3

_GROUP_AXES = 0
_GROUP_ROTVEC = 1


def _readonly(a: NDArray[np.generic]) -> None:
    a.setflags(write=False)


def _theta1(theta: NDArray[np.floating], name: str = "theta") -> FloatArray:
    t = np.ascontiguousarray(theta, dtype=np.float64)
    if t.shape != (N_DOF,):
        raise ValueError(f"{name} must have shape ({N_DOF},), got {t.shape}")
    return t


@dataclass(frozen=True, eq=False)
class SkinModel:
    """Precomputed tables of one body model and one vertex subset, and its kernels.

    Build it with :meth:`build`.  All arrays are read-only and C-contiguous.

    Attributes
    ----------
    skeleton : Skeleton
        The bone lengths (normally ``mesh.skeleton``).
    vertex_ids : (n,) int64
        Mesh indices of the subset's vertices, in the order of every per-vertex output.
    offsets_m : (20, 3) float64
        Rest offset ``o_j`` of each segment in its own frame, metres.
    rest_pivots_m : (20, 3) float64
        Rest position of each segment's pivot (parent joint; pelvis for the root), metres.
    parents : (20,) int64
        Parent joint (``-1`` for the root).
    joint_group : (20,) int64
        Index into the group tables of the DOF group of each segment (``-1``: none).
    group_kind : (G,) int64
        0 for ``axes`` groups, 1 for ``rotvec`` groups.
    group_start, group_size : (G,) int64
        Slice of θ of each group.
    group_axes : (G, 3, 3) float64
        Local axes of ``axes`` groups, one per row in application order (rows beyond
        ``group_size`` and ``rotvec`` groups: zero).
    dof_kind : (42,) int64
        :data:`DOF_TRANSLATION`, :data:`DOF_ROOT_ROTATION`, :data:`DOF_AXES` or
        :data:`DOF_ROTVEC`.
    dof_segment : (42,) int64
        Segment whose subtree each DOF moves (0 for the root's six values).
    descendant : (20, 20) bool
        ``descendant[j, i]``: segment ``i`` is ``j`` or below it.
    bone_dofs : (20, L) int64
        Per bone, the rotational DOFs that move it (padded with ``-1``).
    bone_n_dofs : (20,) int64
        Number of valid entries of each row of ``bone_dofs``.
    rest_vertices_m : (n, 3) float64
        Rest positions of the subset, metres (skeleton rest frame).
    rest_normals : (n, 3) float64
        Unit outward normals of the rest mesh at the subset's vertices.
    bone_ids : (n, K) int64
        Bones of each vertex (from the mesh).
    bone_weights : (n, K) float64
        Their skinning weights.
    dominant_bone : (n,) int64
        Bone with the largest weight; its rotation turns the rest normal.
    vertex_dofs : (n, M) int64
        Per vertex, the sorted DOFs (translations included) whose Jacobian column can be
        non-zero (padded with ``-1``).
    vertex_n_dofs : (n,) int64
        Number of valid entries of each row of ``vertex_dofs``.
    vertex_bone_slots : (n, K, L) int64
        Where bone ``bone_ids[i, k]``'s DOF ``bone_dofs[b, m]`` sits in row ``i`` of
        ``vertex_dofs`` (``-1`` beyond ``bone_n_dofs[b]``): the column of the compact
        Jacobian (:func:`compact_jacobian_kernel`).
    lower, upper : (42,) float64
        Box limits of θ (:func:`~posetrack.body.skeleton.theta_limits`).
    """

    skeleton: Skeleton
    vertex_ids: IntArray
    offsets_m: FloatArray
    rest_pivots_m: FloatArray
    parents: IntArray
    joint_group: IntArray
    group_kind: IntArray
    group_start: IntArray
    group_size: IntArray
    group_axes: FloatArray
    dof_kind: IntArray
    dof_segment: IntArray
    descendant: NDArray[np.bool_]
    bone_dofs: IntArray
    bone_n_dofs: IntArray
    rest_vertices_m: FloatArray
    rest_normals: FloatArray
    bone_ids: IntArray
    bone_weights: FloatArray
    dominant_bone: IntArray
    vertex_dofs: IntArray
    vertex_n_dofs: IntArray
    vertex_bone_slots: IntArray
    lower: FloatArray
    upper: FloatArray

    @classmethod
    def build(
        cls,
        skeleton: Skeleton,
        mesh: BodyMesh,
        vertex_ids: NDArray[np.integer] | None = None,
    ) -> SkinModel:
        """Precompute the tables (once per body model and vertex subset).

        Parameters
        ----------
        skeleton : Skeleton
            Bone lengths; normally ``mesh.skeleton``, since the rest mesh was built on it.
        mesh : BodyMesh
            Rest mesh and skinning weights.
        vertex_ids : (n,) int, optional
            The vertex subset; default the correspondence set C_χ
            (:func:`~posetrack.body.vertex_sets.correspondence_vertices`).

        Returns
        -------
        SkinModel

        Examples
        --------
        >>> import numpy as np
        >>> from posetrack.body.mesh import build_mesh
        >>> from posetrack.body.skeleton import N_DOF, default_skeleton
        >>> sk = default_skeleton()
        >>> mesh = build_mesh(sk)
        >>> model = SkinModel.build(sk, mesh)
        >>> v = model.skin(np.zeros(N_DOF))
        >>> bool(np.allclose(v, mesh.rest_vertices_m[model.vertex_ids]))
        True
        """
        return _build(skeleton, mesh, vertex_ids)

    @property
    def n_vertices(self) -> int:
        """Number of vertices ``n`` of the subset."""
        return int(self.vertex_ids.shape[0])

    @functools.cached_property
    def tables(self) -> KinematicTables:
        """The tables the compiled kernels take, as one tuple: ``(offsets_m, parents,
        joint_group, group_kind, group_start, group_size, group_axes, rest_pivots_m,
        rest_vertices_m, rest_normals, bone_ids, bone_weights, dominant_bone, bone_dofs,
        bone_n_dofs, lower, upper, vertex_bone_slots, vertex_dofs)``
        (:func:`skin_jacobian_kernel`, :func:`pose_kernel`, :func:`compact_jacobian_kernel`,
        :func:`apply_update_kernel`, :func:`difference_kernel`)."""
        return (
            self.offsets_m,
            self.parents,
            self.joint_group,
            self.group_kind,
            self.group_start,
            self.group_size,
            self.group_axes,
            self.rest_pivots_m,
            self.rest_vertices_m,
            self.rest_normals,
            self.bone_ids,
            self.bone_weights,
            self.dominant_bone,
            self.bone_dofs,
            self.bone_n_dofs,
            self.lower,
            self.upper,
            self.vertex_bone_slots,
            self.vertex_dofs,
        )

    def kinematics(self, theta: NDArray[np.floating]) -> tuple[FloatArray, FloatArray]:
        """Forward kinematics of one pose.

        Parameters
        ----------
        theta : (42,) float
            The pose (:mod:`posetrack.body.skeleton`).

        Returns
        -------
        joints_m : (20, 3) float64
            Joint positions, metres, in the frame of the root translation.
        rotations : (20, 3, 3) float64
            Global rotation ``G_j`` of every segment.
        """
        j, r, _, _ = self._fk(_theta1(theta))
        return j, r

    def skin(self, theta: NDArray[np.floating]) -> FloatArray:
        """Skinned positions of the vertex subset for one pose.

        Parameters
        ----------
        theta : (42,) float

        Returns
        -------
        (n, 3) float64
            Vertex positions, metres, in the frame of the root translation, in the order
            of ``vertex_ids``.
        """
        out: FloatArray = skin_kernel(_theta1(theta), self.tables)
        return out

    def skin_jacobian(
        self, theta: NDArray[np.floating]
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Skinned vertices, their posed normals and their Jacobian for one pose.

        Parameters
        ----------
        theta : (42,) float

        Returns
        -------
        vertices_m : (n, 3) float64
            As :meth:`skin`.
        normals : (n, 3) float64
            Approximate unit normals of the posed surface: each rest normal turned by the
            rotation of the vertex's dominant bone.
        jac : (n, 3, 42) float64
            ``d vertices / d δ`` for the update ``θ ⊕ δ`` of :meth:`apply_update` (module
            docstring); metres per metre for the root translation, metres per radian
            otherwise.
        """
        out: tuple[FloatArray, FloatArray, FloatArray] = skin_jacobian_kernel(
            _theta1(theta), self.tables
        )
        return out

    def apply_update(self, theta: NDArray[np.floating], delta: NDArray[np.floating]) -> FloatArray:
        """The pose after a step (the result of :func:`posetrack.body.ik.apply_update`).

        Parameters
        ----------
        theta : (42,) float
            Current pose.
        delta : (42,) float
            Step in the update parameters (module docstring): additive except for the
            ``rotvec`` groups, which compose as ``R ← R · exp(δ)``.

        Returns
        -------
        (42,) float64
            The new pose, clipped to ``lower`` / ``upper``.
        """
        out: FloatArray = apply_update_kernel(_theta1(theta), _theta1(delta, "delta"), self.tables)
        return out

    def difference(
        self, theta: NDArray[np.floating], theta_ref: NDArray[np.floating]
    ) -> FloatArray:
        """``θ ⊖ θ_ref``: the step in update parameters from ``theta_ref`` to ``theta``.

        The inverse of :meth:`apply_update` without the clipping: ``θ − θ_ref`` for the
        additive values and the local rotation vector ``log(R_refᵀ R)`` (angle in
        [0, π]) of each ``rotvec`` group.

        Parameters
        ----------
        theta, theta_ref : (42,) float

        Returns
        -------
        (42,) float64
            Metres for the root translation, radians otherwise.
        """
        out: FloatArray = difference_kernel(
            _theta1(theta), _theta1(theta_ref, "theta_ref"), self.tables
        )
        return out

    def _fk(self, theta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        out: tuple[FloatArray, FloatArray, FloatArray, FloatArray] = _kinematics_kernel(
            theta, *self.tables[:7]
        )
        return out


def rest_vertex_normals(mesh: BodyMesh) -> FloatArray:
    """Unit outward vertex normals of the rest mesh, (V, 3) float64.

    Area-weighted sum of the normals of the faces around each vertex (faces are
    counter-clockwise seen from outside).
    """
    v = mesh.rest_vertices_m
    f = mesh.faces.astype(np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # 2 × area × normal
    acc = np.zeros_like(v)
    for c in range(3):
        np.add.at(acc, f[:, c], fn)
    norm = np.linalg.norm(acc, axis=1, keepdims=True)
    out: FloatArray = acc / np.where(norm > 0.0, norm, 1.0)
    return out


def _dof_tables() -> dict[str, NDArray[np.generic]]:
    """The θ layout as arrays: per joint its DOF group, per group its kind, first DOF,
    size and axes, per DOF its kind and the segment it moves (:data:`DOF_GROUPS`)."""
    n_groups = len(DOF_GROUPS)
    joint_group = np.full(N_JOINTS, -1, dtype=np.int64)
    group_kind = np.zeros(n_groups, dtype=np.int64)
    group_start = np.zeros(n_groups, dtype=np.int64)
    group_size = np.zeros(n_groups, dtype=np.int64)
    group_axes = np.zeros((n_groups, 3, 3))
    dof_kind = np.zeros(N_DOF, dtype=np.int64)
    dof_segment = np.zeros(N_DOF, dtype=np.int64)
    dof_kind[0:3] = DOF_TRANSLATION
    dof_kind[3:6] = DOF_ROOT_ROTATION
    for gi, g in enumerate(DOF_GROUPS):
        sl = group_slice(g)
        joint_group[g.joint] = gi
        group_start[gi] = sl.start
        group_size[gi] = g.size
        if g.kind == "rotvec":
            group_kind[gi] = _GROUP_ROTVEC
            dof_kind[sl] = DOF_ROTVEC
        else:
            group_kind[gi] = _GROUP_AXES
            dof_kind[sl] = DOF_AXES
            group_axes[gi, : len(g.axes)] = np.array(g.axes, dtype=np.float64)
        dof_segment[sl] = g.joint
    return {
        "joint_group": joint_group,
        "group_kind": group_kind,
        "group_start": group_start,
        "group_size": group_size,
        "group_axes": group_axes,
        "dof_kind": dof_kind,
        "dof_segment": dof_segment,
    }


def _vertex_dofs(
    bone_lists: list[list[int]], bone_ids: IntArray, bone_weights: FloatArray
) -> tuple[IntArray, IntArray]:
    """Per vertex, the DOFs that move it (the root translation and the rotational DOFs of
    every bone it is skinned to), padded with -1: (n, width) and the counts (n,)."""
    vlists: list[list[int]] = []
    for i in range(bone_ids.shape[0]):
        s = {0, 1, 2}
        for b, w in zip(bone_ids[i], bone_weights[i], strict=True):
            if w != 0.0:
                s.update(bone_lists[int(b)])
        vlists.append(sorted(s))
    vwidth = max((len(x) for x in vlists), default=0)
    vertex_dofs = np.full((bone_ids.shape[0], vwidth), -1, dtype=np.int64)
    vertex_n_dofs = np.array([len(x) for x in vlists], dtype=np.int64)
    for i, x in enumerate(vlists):
        vertex_dofs[i, : len(x)] = x
    return vertex_dofs, vertex_n_dofs


def _bone_slots(vertex_dofs: IntArray, bone_ids: IntArray, bone_dofs: IntArray) -> IntArray:
    """:attr:`SkinModel.vertex_bone_slots`: per vertex, bone and bone DOF, its position in
    the vertex's row of ``vertex_dofs`` (-1 where the bone has no such DOF)."""
    n = bone_ids.shape[0]
    pos = np.full((n, N_DOF + 1), -1, dtype=np.int64)  # column N_DOF: the padding's -1
    rows, cols = np.nonzero(vertex_dofs >= 0)
    pos[rows, vertex_dofs[rows, cols]] = cols
    dofs = bone_dofs[bone_ids]  # (n, K, L), -1 padded
    dofs = np.where(dofs >= 0, dofs, N_DOF)
    slots: IntArray = np.take_along_axis(pos, dofs.reshape(n, -1), axis=1).reshape(dofs.shape)
    return slots


def _build(sk: Skeleton, mesh: BodyMesh, vertex_ids: NDArray[np.integer] | None) -> SkinModel:
    """The tables of :meth:`SkinModel.build`."""
    ids = correspondence_vertices(mesh) if vertex_ids is None else np.asarray(vertex_ids)
    ids = np.ascontiguousarray(ids, dtype=np.int64)
    if ids.ndim != 1:
        raise ValueError(f"vertex_ids must be one-dimensional, got shape {ids.shape}")
    if ids.size and (ids.min() < 0 or ids.max() >= mesh.n_vertices):
        raise ValueError(f"vertex_ids outside [0, {mesh.n_vertices})")

    parents = np.array(PARENTS, dtype=np.int64)
    pivot_idx = np.array([0, *PARENTS[1:]], dtype=np.int64)
    rest_pivots = np.ascontiguousarray(sk.rest_joints()[pivot_idx])

    dof = _dof_tables()
    dof_segment = dof["dof_segment"]
    desc = descendant_mask()
    # rotational DOFs moving each bone (the root's three move every bone)
    lists = [[k for k in range(3, N_DOF) if desc[dof_segment[k], b]] for b in range(N_JOINTS)]
    width = max(len(x) for x in lists)
    bone_dofs = np.full((N_JOINTS, width), -1, dtype=np.int64)
    bone_n_dofs = np.array([len(x) for x in lists], dtype=np.int64)
    for b, x in enumerate(lists):
        bone_dofs[b, : len(x)] = x

    bone_ids = np.ascontiguousarray(mesh.bone_ids[ids], dtype=np.int64)
    bone_weights = np.ascontiguousarray(mesh.bone_weights[ids], dtype=np.float64)
    dominant = np.ascontiguousarray(
        bone_ids[np.arange(ids.size), np.argmax(bone_weights, axis=1)]
        if ids.size
        else np.zeros(0, dtype=np.int64),
        dtype=np.int64,
    )
    vertex_dofs, vertex_n_dofs = _vertex_dofs(lists, bone_ids, bone_weights)

    lo, hi = theta_limits()
    arrays: dict[str, NDArray[np.generic]] = {
        "vertex_ids": ids,
        "offsets_m": np.ascontiguousarray(sk.offsets_m, dtype=np.float64),
        "rest_pivots_m": rest_pivots,
        "parents": parents,
        **dof,
        "descendant": desc,
        "bone_dofs": bone_dofs,
        "bone_n_dofs": bone_n_dofs,
        "rest_vertices_m": np.ascontiguousarray(mesh.rest_vertices_m[ids], dtype=np.float64),
        "rest_normals": np.ascontiguousarray(rest_vertex_normals(mesh)[ids]),
        "bone_ids": bone_ids,
        "bone_weights": bone_weights,
        "dominant_bone": dominant,
        "vertex_dofs": vertex_dofs,
        "vertex_n_dofs": vertex_n_dofs,
        "vertex_bone_slots": _bone_slots(vertex_dofs, bone_ids, bone_dofs),
        "lower": np.ascontiguousarray(lo),
        "upper": np.ascontiguousarray(hi),
    }
    for a in arrays.values():
        _readonly(a)
    return SkinModel(skeleton=sk, **arrays)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- kernels


@numba.njit(cache=True)
def _axis_angle(ax: float, ay: float, az: float, ang: float, out: FloatArray) -> None:
    """``out`` (3, 3) = rotation by ``ang`` about the unit axis (ax, ay, az)."""
    c = math.cos(ang)
    s = math.sin(ang)
    t = 1.0 - c
    out[0, 0] = c + t * ax * ax
    out[0, 1] = -s * az + t * ax * ay
    out[0, 2] = s * ay + t * ax * az
    out[1, 0] = s * az + t * ay * ax
    out[1, 1] = c + t * ay * ay
    out[1, 2] = -s * ax + t * ay * az
    out[2, 0] = -s * ay + t * az * ax
    out[2, 1] = s * ax + t * az * ay
    out[2, 2] = c + t * az * az


@numba.njit(cache=True)
def _rodrigues(x: float, y: float, z: float, out: FloatArray) -> None:
    """``out`` (3, 3) = exp of the rotation vector (x, y, z) (as ``rotvec_to_matrix``)."""
    th = math.sqrt(x * x + y * y + z * z)
    if th < 1e-8:
        a = 1.0 - th * th / 6.0
        b = 0.5 - th * th / 24.0
    else:
        a = math.sin(th) / th
        b = (1.0 - math.cos(th)) / (th * th)
    # K = [[0, -z, y], [z, 0, -x], [-y, x, 0]]; K @ K = v v^T - |v|^2 I
    out[0, 0] = 1.0 + b * (-(y * y) - z * z)
    out[0, 1] = -a * z + b * (x * y)
    out[0, 2] = a * y + b * (x * z)
    out[1, 0] = a * z + b * (x * y)
    out[1, 1] = 1.0 + b * (-(x * x) - z * z)
    out[1, 2] = -a * x + b * (y * z)
    out[2, 0] = -a * y + b * (x * z)
    out[2, 1] = a * x + b * (y * z)
    out[2, 2] = 1.0 + b * (-(x * x) - y * y)


@numba.njit(cache=True)
def _log_rotation(m: FloatArray, out: FloatArray) -> None:
    """``out`` (3,) = rotation vector of ``m`` (3, 3), angle in [0, π] (as ``matrix_to_rotvec``)."""
    tr = (m[0, 0] + m[1, 1] + m[2, 2] - 1.0) / 2.0
    tr = min(1.0, max(-1.0, tr))
    angle = math.acos(tr)
    wx = m[2, 1] - m[1, 2]
    wy = m[0, 2] - m[2, 0]
    wz = m[1, 0] - m[0, 1]
    if angle > math.pi - 1e-4:
        # axis from the symmetric part: R + I = 2 a a^T at angle π
        best = 0
        for c in range(1, 3):
            if (m[c, c] + 1.0) / 2.0 > (m[best, best] + 1.0) / 2.0:
                best = c
        ax = (m[0, best] + (1.0 if best == 0 else 0.0)) / 2.0
        ay = (m[1, best] + (1.0 if best == 1 else 0.0)) / 2.0
        az = (m[2, best] + (1.0 if best == 2 else 0.0)) / 2.0
        nrm = math.sqrt(ax * ax + ay * ay + az * az)
        ax /= nrm
        ay /= nrm
        az /= nrm
        sign = -1.0 if ax * wx + ay * wy + az * wz < 0.0 else 1.0
        out[0] = ax * sign * angle
        out[1] = ay * sign * angle
        out[2] = az * sign * angle
        return
    if angle < 1e-6:
        scale = 0.5 + angle * angle / 12.0
    else:
        scale = angle / (2.0 * math.sin(angle) + 1e-300)
    out[0] = wx * scale
    out[1] = wy * scale
    out[2] = wz * scale


@numba.njit(cache=True)
def _matmul3(a: FloatArray, b: FloatArray, out: FloatArray) -> None:
    for r in range(3):
        for c in range(3):
            out[r, c] = a[r, 0] * b[0, c] + a[r, 1] * b[1, c] + a[r, 2] * b[2, c]


@numba.njit(cache=True)
def _kinematics_kernel(
    theta: FloatArray,
    offsets: FloatArray,
    parents: IntArray,
    joint_group: IntArray,
    group_kind: IntArray,
    group_start: IntArray,
    group_size: IntArray,
    group_axes: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Joints (20, 3), rotations (20, 3, 3), DOF world axes (42, 3), DOF pivots (42, 3)."""
    nj = offsets.shape[0]
    nd = theta.shape[0]
    joints = np.empty((nj, 3))
    rot = np.empty((nj, 3, 3))
    axes = np.zeros((nd, 3))
    piv = np.zeros((nd, 3))
    ry = np.empty((3, 3))
    rx = np.empty((3, 3))
    rz = np.empty((3, 3))
    tmp = np.empty((3, 3))
    loc = np.empty((3, 3))
    acc = np.empty((3, 3))
    # root: G_0 = Ry(yaw) Rx(pitch) Rz(roll)
    _axis_angle(0.0, 1.0, 0.0, theta[3], ry)
    _axis_angle(1.0, 0.0, 0.0, theta[4], rx)
    _axis_angle(0.0, 0.0, 1.0, theta[5], rz)
    _matmul3(ry, rx, tmp)
    _matmul3(tmp, rz, rot[0])
    for c in range(3):
        joints[0, c] = theta[c]
        axes[c, c] = 1.0
        axes[3, c] = 0.0
        axes[4, c] = ry[c, 0]
        axes[5, c] = tmp[c, 2]
        for k in range(3, 6):
            piv[k, c] = theta[c]
    axes[3, 1] = 1.0
    for j in range(1, nj):
        par = parents[j]
        gi = joint_group[j]
        if gi < 0:
            for r in range(3):
                for c in range(3):
                    rot[j, r, c] = rot[par, r, c]
        elif group_kind[gi] == 1:
            s0 = group_start[gi]
            _rodrigues(theta[s0], theta[s0 + 1], theta[s0 + 2], loc)
            _matmul3(rot[par], loc, rot[j])
            for k in range(3):
                for c in range(3):
                    axes[s0 + k, c] = rot[j, c, k]
                    piv[s0 + k, c] = joints[par, c]
        else:
            s0 = group_start[gi]
            # local rotation R = R(a_1, q_1) R(a_2, q_2) ...; world axis k = G_par R_1..R_{k-1} a_k
            for r in range(3):
                for c in range(3):
                    acc[r, c] = rot[par, r, c]
                    loc[r, c] = 1.0 if r == c else 0.0
            for k in range(group_size[gi]):
                a0 = group_axes[gi, k, 0]
                a1 = group_axes[gi, k, 1]
                a2 = group_axes[gi, k, 2]
                for c in range(3):
                    axes[s0 + k, c] = acc[c, 0] * a0 + acc[c, 1] * a1 + acc[c, 2] * a2
                    piv[s0 + k, c] = joints[par, c]
                _axis_angle(a0, a1, a2, theta[s0 + k], rz)
                _matmul3(acc, rz, tmp)
                acc[:, :] = tmp
                _matmul3(loc, rz, tmp)
                loc[:, :] = tmp
            _matmul3(rot[par], loc, rot[j])
        for c in range(3):
            joints[j, c] = (
                joints[par, c]
                + rot[j, c, 0] * offsets[j, 0]
                + rot[j, c, 1] * offsets[j, 1]
                + rot[j, c, 2] * offsets[j, 2]
            )
    return joints, rot, axes, piv


@numba.njit(cache=True)
def _bone_transforms(
    joints: FloatArray, rot: FloatArray, parents: IntArray, rest_pivots: FloatArray
) -> FloatArray:
    """Translations ``t_j = p_pivot(j) − G_j c_rest(j)`` (20, 3) of the segment transforms."""
    nj = joints.shape[0]
    trans = np.empty((nj, 3))
    for j in range(nj):
        pv = 0 if j == 0 else parents[j]
        for c in range(3):
            trans[j, c] = joints[pv, c] - (
                rot[j, c, 0] * rest_pivots[j, 0]
                + rot[j, c, 1] * rest_pivots[j, 1]
                + rot[j, c, 2] * rest_pivots[j, 2]
            )
    return trans


@numba.njit(cache=True)
def _skin_kernel(
    rot: FloatArray,
    trans: FloatArray,
    rest: FloatArray,
    bone_ids: IntArray,
    bone_weights: FloatArray,
) -> FloatArray:
    """Skinned positions (n, 3): ``(Σ_k w_k R_k) v + Σ_k w_k t_k``."""
    n, nk = bone_ids.shape
    out = np.empty((n, 3))
    m = np.empty((3, 3))
    t = np.empty(3)
    for i in range(n):
        m[:, :] = 0.0
        t[:] = 0.0
        for k in range(nk):
            b = bone_ids[i, k]
            w = bone_weights[i, k]
            for r in range(3):
                t[r] += w * trans[b, r]
                for c in range(3):
                    m[r, c] += w * rot[b, r, c]
        for r in range(3):
            out[i, r] = m[r, 0] * rest[i, 0] + m[r, 1] * rest[i, 1] + m[r, 2] * rest[i, 2] + t[r]
    return out


@numba.njit(cache=True)
def _apply_update_kernel(
    theta: FloatArray,
    delta: FloatArray,
    group_kind: IntArray,
    group_start: IntArray,
    lower: FloatArray,
    upper: FloatArray,
) -> FloatArray:
    """``θ ⊕ δ`` (as :func:`posetrack.body.ik.apply_update`), clipped to the limits."""
    nd = theta.shape[0]
    out = theta + delta
    ra = np.empty((3, 3))
    rb = np.empty((3, 3))
    rc = np.empty((3, 3))
    v = np.empty(3)
    for gi in range(group_kind.shape[0]):
        if group_kind[gi] != 1:
            continue
        s = group_start[gi]
        _rodrigues(theta[s], theta[s + 1], theta[s + 2], ra)
        _rodrigues(delta[s], delta[s + 1], delta[s + 2], rb)
        _matmul3(ra, rb, rc)
        _log_rotation(rc, v)
        out[s] = v[0]
        out[s + 1] = v[1]
        out[s + 2] = v[2]
    for k in range(nd):
        out[k] = min(max(out[k], lower[k]), upper[k])
    return out


@numba.njit(cache=True)
def _difference_kernel(
    theta: FloatArray, theta_ref: FloatArray, group_kind: IntArray, group_start: IntArray
) -> FloatArray:
    """``θ ⊖ θ_ref`` (D,): differences, and ``log(R_refᵀ R)`` for rotation-vector groups."""
    e = theta - theta_ref
    r0 = np.empty((3, 3))
    r1 = np.empty((3, 3))
    m = np.empty((3, 3))
    v = np.empty(3)
    for gi in range(group_kind.shape[0]):
        if group_kind[gi] != 1:
            continue
        s = group_start[gi]
        _rodrigues(theta_ref[s], theta_ref[s + 1], theta_ref[s + 2], r0)
        _rodrigues(theta[s], theta[s + 1], theta[s + 2], r1)
        for r in range(3):
            for c in range(3):
                m[r, c] = r0[0, r] * r1[0, c] + r0[1, r] * r1[1, c] + r0[2, r] * r1[2, c]
        _log_rotation(m, v)
        e[s] = v[0]
        e[s + 1] = v[1]
        e[s + 2] = v[2]
    return e


@numba.njit(cache=True)
def skin_jacobian_kernel(
    theta: FloatArray, tables: KinematicTables
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:meth:`SkinModel.skin_jacobian` as a kernel on :attr:`SkinModel.tables`:
    vertices (n, 3), posed normals (n, 3) and the Jacobian (n, 3, D), the dense form of
    :func:`compact_jacobian_kernel` (zero where a DOF does not move a vertex)."""
    verts, normals, frames = pose_kernel(theta, tables)
    compact = compact_jacobian_kernel(frames, tables)
    vertex_dofs = tables[18]
    n = verts.shape[0]
    jac = np.zeros((n, 3, theta.shape[0]))
    for i in range(n):
        for a in range(vertex_dofs.shape[1]):
            d = vertex_dofs[i, a]
            if d >= 0:
                for c in range(3):
                    jac[i, c, d] = compact[i, c, a]
    return verts, normals, jac


@numba.njit(cache=True)
def apply_update_kernel(
    theta: FloatArray, delta: FloatArray, tables: KinematicTables
) -> FloatArray:
    """:meth:`SkinModel.apply_update` as a kernel on :attr:`SkinModel.tables`."""
    group_kind, group_start, lower, upper = tables[3], tables[4], tables[15], tables[16]
    return _apply_update_kernel(theta, delta, group_kind, group_start, lower, upper)


@numba.njit(cache=True)
def difference_kernel(
    theta: FloatArray, theta_ref: FloatArray, tables: KinematicTables
) -> FloatArray:
    """:meth:`SkinModel.difference` as a kernel on :attr:`SkinModel.tables`."""
    return _difference_kernel(theta, theta_ref, tables[3], tables[4])


@numba.njit(cache=True)
def skin_kernel(theta: FloatArray, tables: KinematicTables) -> FloatArray:
    """:meth:`SkinModel.skin` as a kernel on :attr:`SkinModel.tables`: vertices (n, 3)."""
    (offsets, parents, joint_group, group_kind, group_start, group_size, group_axes,
     rest_pivots, rest, _, bone_ids, bone_weights) = tables[:12]  # fmt: skip
    j, r, _, _ = _kinematics_kernel(
        theta, offsets, parents, joint_group, group_kind, group_start, group_size, group_axes
    )
    t = _bone_transforms(j, r, parents, rest_pivots)
    return _skin_kernel(r, t, rest, bone_ids, bone_weights)


@numba.njit(cache=True)
def pose_kernel(
    theta: FloatArray, tables: KinematicTables
) -> tuple[FloatArray, FloatArray, SegmentFrames]:
    """Skinned vertices (n, 3) and posed normals (n, 3) of one pose (each rest normal
    turned by its vertex's dominant bone), and the segment frames ``(rot, trans, axes,
    pivots)`` :func:`compact_jacobian_kernel` needs for the Jacobian."""
    (offsets, parents, joint_group, group_kind, group_start, group_size, group_axes,
     rest_pivots, rest, rest_normals, bone_ids, bone_weights, dominant) = tables[:13]  # fmt: skip
    j, r, ax, pv = _kinematics_kernel(
        theta, offsets, parents, joint_group, group_kind, group_start, group_size, group_axes
    )
    t = _bone_transforms(j, r, parents, rest_pivots)
    verts = _skin_kernel(r, t, rest, bone_ids, bone_weights)
    n = rest.shape[0]
    normals = np.empty((n, 3))
    for i in range(n):
        b = dominant[i]
        for c in range(3):
            normals[i, c] = (
                r[b, c, 0] * rest_normals[i, 0]
                + r[b, c, 1] * rest_normals[i, 1]
                + r[b, c, 2] * rest_normals[i, 2]
            )
    return verts, normals, (r, t, ax, pv)


@numba.njit(cache=True)
def compact_jacobian_kernel(
    frames: SegmentFrames,
    tables: KinematicTables,
) -> FloatArray:
    """The Jacobian ``d vertices / d δ`` of one pose in compact columns, (n, 3, M):
    column ``a`` of vertex ``i`` is DOF ``vertex_dofs[i, a]`` (the other DOFs do not
    move the vertex); the first three columns are the root translation.  ``frames`` as
    :func:`pose_kernel` returns them.  Each rotational column is the skinning-weighted
    sum over the vertex's bones of ``axis × (bone's image of the vertex − pivot)``."""
    rot, trans, axes, piv = frames
    rest, bone_ids, bone_weights = tables[8], tables[10], tables[11]
    bone_n_dofs, slots, vertex_dofs = tables[14], tables[17], tables[18]
    n, nk = bone_ids.shape
    jac = np.zeros((n, 3, vertex_dofs.shape[1]))
    for i in range(n):
        for c in range(3):
            jac[i, c, c] = 1.0  # the root translation: the first three of every row
        for k in range(nk):
            w = bone_weights[i, k]
            if w == 0.0:
                continue
            b = bone_ids[i, k]
            x0 = rot[b, 0, 0] * rest[i, 0] + rot[b, 0, 1] * rest[i, 1] + rot[b, 0, 2] * rest[i, 2]
            x1 = rot[b, 1, 0] * rest[i, 0] + rot[b, 1, 1] * rest[i, 1] + rot[b, 1, 2] * rest[i, 2]
            x2 = rot[b, 2, 0] * rest[i, 0] + rot[b, 2, 1] * rest[i, 1] + rot[b, 2, 2] * rest[i, 2]
            x0 += trans[b, 0]
            x1 += trans[b, 1]
            x2 += trans[b, 2]
            for m in range(bone_n_dofs[b]):
                d = tables[13][b, m]
                a = slots[i, k, m]
                d0 = x0 - piv[d, 0]
                d1 = x1 - piv[d, 1]
                d2 = x2 - piv[d, 2]
                a0 = axes[d, 0]
                a1 = axes[d, 1]
                a2 = axes[d, 2]
                jac[i, 0, a] += w * (a1 * d2 - a2 * d1)
                jac[i, 1, a] += w * (a2 * d0 - a0 * d2)
                jac[i, 2, a] += w * (a0 * d1 - a1 * d0)
    return jac
