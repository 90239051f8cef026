"""Local pose optimisation (paper §3.1): fit the body model to the depth point cloud.

Strategy
--------
From a start pose θ₀ (the previous frame's final pose, or a database pose), the vertices
of the correspondence set C_χ are skinned, each is paired with its nearest cloud point,
and θ is moved to bring them together: a robust, damped Gauss–Newton (Levenberg–Marquardt)
iteration on

    E(θ) = Σ_{i ∈ V} ρ_τ(‖v_i(θ) − y_i(θ)‖) + ½ (θ ⊖ θ₀)ᵀ Λ (θ ⊖ θ₀),

where ``y_i(θ)`` is the cloud point nearest the skinned vertex ``v_i(θ)`` (re-found at
every pose), ``V`` the vertices that face the camera and Λ a small prior.  Each iteration

1. linearises with the analytic Jacobian ``J_i`` of the skinned vertices
   (:meth:`posetrack.tracking.kinematics.SkinModel.skin_jacobian`), the correspondences
   and the robust (IRLS) weights ``w_i`` of the current pose;
2. solves the damped normal equations (42 × 42, Cholesky)
   ``(H + Λ + μ·diag(H) + ε I) δ = −(g + Λ e)`` with ``H = Σ w_i J_iᵀ W_i J_i``,
   ``g = Σ w_i J_iᵀ W_i r_i``, ``r_i = v_i − y_i`` and ``e = θ ⊖ θ₀`` (Marquardt's
   scaling of the damping μ; ``ε`` keeps the matrix definite);
3. applies the step with the joint limits (:meth:`SkinModel.apply_update`: the update
   and clipping of :func:`posetrack.body.ik.apply_update`);
4. skins the candidate, re-finds its correspondences (one nearest-point query) and accepts the
   step only if E decreases; then ``μ ← μ · damping_decrease``, else the pose stays and
   ``μ ← μ · damping_increase``.  The correspondences of an accepted candidate are
   those of the next iteration, so an iteration costs one skinning, one 42 × 42 solve
   and one nearest-point query, and one Jacobian when its start pose is new.

The loop runs as one compiled kernel (:func:`_lm_kernel`); the Jacobian is kept in
compact columns, only the DOFs that move each vertex
(:func:`~posetrack.tracking.kinematics.compact_jacobian_kernel`).

Step metric **[choice]**
    ``W_i = α I + (1 − α) n_i n_iᵀ`` with the posed vertex normal ``n_i`` and
    ``α = tangential_weight`` (0.05): mostly point-to-plane.  A nearest-point residual
    of a surface that slides along itself is mostly tangential and carries no
    information; weighting the normal component converges in a few iterations where the
    point-to-point step (``α = 1``) needs many.  The accepted cost stays the true
    point-to-point distance.
Robust cost **[choice]**
    ``ρ_τ`` is the Huber function (quadratic up to ``huber_m`` = 2 cm, linear beyond)
    truncated at the cut-off ``τ``: a correspondence farther than ``τ`` costs the
    constant ``ρ(τ)`` and has no gradient (it is dropped from the normal equations), so
    moving a vertex away from the cloud never lowers the cost.  ``τ`` shrinks linearly
    over the iterations from ``max_corr_start_m`` (15 cm, so that a limb that is off by
    10 cm still finds its points) to ``max_corr_end_m`` (5 cm); within one iteration
    both poses compared use the same ``τ``.  The Huber part lets the pairs beyond 2 cm
    pull with a bounded force, so that a few wrong pairings (an arm in front of the
    torso) do not dominate.
Visibility **[choice]**
    The camera sees only the front of the body; a vertex on the back has no true
    correspondence, and its nearest cloud point lies on the front surface, which would
    pull the model into the cloud.  Only vertices whose posed normal faces the camera are
    used: ``n̂ · (c − v) > facing_min_cos · ‖c − v‖`` with the camera centre ``c`` at the
    origin of ``W`` (:mod:`posetrack.tracking.frames`) and ``facing_min_cos = 0``.  The
    posed normal is the rest normal turned by the dominant bone's rotation.  The mask is
    taken at the pose being linearised and used on both sides of the acceptance test, so
    that the costs stay comparable; only the vertices of the two masks are queried.
    Vertices occluded by another body part are not detected; the robust cut-off bounds
    their influence.
Prior **[choice]**
    ``θ ⊖ θ₀`` is the difference in update parameters (:meth:`SkinModel.difference`):
    ``θ − θ₀`` for additive values and the local rotation vector ``log(R₀ᵀ R)`` for the
    ``rotvec`` groups.  Λ (:func:`prior_weights`) is block diagonal with weights in m²
    per rad² (a weight λ makes an error of 1 rad cost ½λ m², as much as a vertex off by
    ``sqrt(λ)`` metres): ``prior_joint_m2`` (3e-3) on every joint DOF,
    ``prior_twist_m2`` (1e-2) on the rotations of shoulders and hips about the bone and
    on the spine twists (poorly observed by nearest points on round limbs),
    ``prior_distal_m2`` (1e-2) on neck, clavicles, wrists and ankles (few C_χ vertices);
    none on the root.  The data term of a well observed DOF is about 0.1–10 m² per rad²,
    so the prior biases it by a few per cent at most, but it keeps a limb whose
    correspondences are lost or wrong from wandering off.
Both directions **[choice]**
    Beyond the paper, in its first ``data_iterations`` iterations (3) E has a second
    data term, from the data to the model:
    ``data_weight · Σ_p ρ_τd(‖v_{i(p)}(θ) − y_p‖)`` over ``data_samples`` (64) cloud
    points ``y_p`` spread over the cloud, each paired with its nearest used vertex
    ``i(p)`` (re-found at every pose, the same mask on both sides of the acceptance
    test; ``τd = data_cutoff_m``, 20 cm; the metric and robust weights of the
    model-to-data pairs; ``data_weight`` 0.5).  The model-to-data term alone only pulls
    the model towards points near it: a foot that has slid onto the other leg's points,
    or a limb left on the body while the real one moved away, explains its own
    neighbourhood and stays, since nothing charges the data it leaves unexplained.
    The data-to-model pairs of those points pull the nearest limb towards them.  Each
    point pairs with a vertex of the sparse C_χ rather than with the surface, which
    biases a fit that is already right by a few millimetres, so the last iterations
    fit the model-to-data term alone.  On the standard suite (hybrid, eq. 7; ``make
    bench-accuracy``, seeds 0 / 1 / 2): 47.8 / 47.7 / 47.0 → 45.2 / 43.9 / 46.1 mm,
    frames over 100 mm 7.0 → 5.4 %, kick_sr4000 87.5 → 69.4 mm, heldout 141_04
    (seed 3) 78.3 → 69.6 mm.  Measured and not kept (seeds 0-1, against 44.5 mm): the
    term in every iteration 43.8 / 44.2 (two runs; seeds 2-3 45.0), at twice the cost
    and, from a perturbed start on a clean cloud, 20 mm off where three iterations end
    6 mm off and the model-to-data term alone 3 mm; with
    128 samples as well 44.0 / 45.6 (seeds 2-3 44.4); point-to-point pairs 48.9; pairs
    that pull only beyond a slack of 5 / 8 cm (against the bias) 46.0 / 47.3.
Joint limits
    Every step is clipped to :func:`posetrack.body.skeleton.theta_limits`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import numba
import numpy as np
from numpy.typing import NDArray

from posetrack.body.skeleton import DOF_GROUPS, N_DOF, REST_DIRECTIONS, group_slice
from posetrack.errors import ConfigError
from posetrack.tracking.cloudgrid import CloudGrid, GridArgs, nearest_of
from posetrack.tracking.kinematics import (
    KinematicTables,
    SkinModel,
    apply_update_kernel,
    compact_jacobian_kernel,
    difference_kernel,
    pose_kernel,
)
from posetrack.tracking.voting import (
    OcclusionArgs,
    OcclusionMap,
    hidden_behind,
    nearest_vertices,
    occlusion_args,
)

if TYPE_CHECKING:  # scipy.spatial costs 0.3 s to import; the tracker needs no kd-tree
    from scipy.spatial import cKDTree

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["LocalOptParams", "LocalOptResult", "prior_weights", "refine", "refine_pose"]

_TWIST_GROUPS = ("left_shoulder", "right_shoulder", "left_hip", "right_hip")
_SPINE_TWISTS = ("lower_spine_twist", "upper_spine_twist")
_DISTAL_GROUPS = (
    "neck",
    "left_clavicle",
    "right_clavicle",
    "left_wrist",
    "right_wrist",
    "left_ankle",
    "right_ankle",
)


@dataclass(frozen=True)
class LocalOptParams:
    """Parameters of the local optimisation (paper §3.1; module docstring for the method).

    Attributes
    ----------
    iterations : int
        Levenberg–Marquardt iterations (each: one Jacobian, one solve, one nearest-point query
        of the facing C_χ vertices; a rejected step counts).  Default 6.
    damping : float
        Initial damping μ, dimensionless (relative to the diagonal of the Gauss–Newton
        matrix).  Default 1e-3.
    damping_decrease : float
        Factor on μ after an accepted step, in (0, 1].  Default 0.3.
    damping_increase : float
        Factor on μ after a rejected step, > 1.  Default 10.
    max_corr_start_m : float
        Correspondence cut-off τ at the first iteration, metres.  Default 0.15.
    max_corr_end_m : float
        Cut-off at the last iteration, metres (``<= max_corr_start_m``; τ goes linearly
        from start to end over the iterations).  Default 0.05.
    huber_m : float
        Huber threshold of the robust cost, metres: quadratic below, linear above.
        Default 0.02.
    tangential_weight : float
        Weight α in [0, 1] of the residual's components tangent to the model surface in
        the Gauss–Newton step (1: point-to-point, 0: point-to-plane along the posed
        vertex normal).  Default 0.05.
    use_visibility : bool
        Use only C_χ vertices whose posed normal faces the camera.  Default True.
    facing_min_cos : float
        A vertex faces the camera when the cosine between its normal and the direction
        to the camera exceeds this, in [-1, 1).  Default 0.0.
    prior_root_translation : float
        Prior weight on the root translation, m² per m² (dimensionless).  Default 0.
    prior_root_rotation_m2 : float
        Prior weight on root yaw, pitch and roll, m² per rad².  Default 0.
    prior_joint_m2 : float
        Prior weight on every joint DOF, m² per rad².  Default 3e-3.
    prior_twist_m2 : float
        Prior weight on the twist (rotation about the bone) of shoulders and hips and on
        the two spine twists, m² per rad² (replaces ``prior_joint_m2`` there).
        Default 1e-2.
    prior_distal_m2 : float
        Prior weight on neck, clavicles, wrists and ankles, m² per rad² (replaces
        ``prior_joint_m2``).  Default 1e-2.
    step_tolerance : float
        Stop after an accepted step whose largest component is below this (metres or
        radians).  Default 1e-4.
    data_weight : float
        **[choice]** Weight of the data-to-model term (module docstring, "Both
        directions"), per sampled cloud point relative to one vertex correspondence.
        Default 0.5 (1.0 measured 46.5 mm against 45.4 on seeds 0-1, with the term in
        every iteration, 128 samples and a 0.3 m cut-off).  0: the model-to-data term
        alone (the paper).
    data_samples : int
        Cloud points sampled for that term: every ``N // data_samples``-th point of the
        cloud, which is in image order, so the sample is spread over the body.
        Default 64.
    data_cutoff_m : float
        Cut-off of the data-to-model pairs, metres: a cloud point farther than this
        from every used vertex costs a constant and pulls nothing.  Default 0.2 (0.15 /
        0.3 measured 45.5 / 45.4 mm against 44.0 on seeds 0-1, with the term in every
        iteration and 128 samples).
    data_iterations : int
        The term is used in this many first iterations of a refinement only (default
        3): it moves a limb into the basin of its data; the last iterations fit the
        model-to-data term alone, without the bias of pairing each point with a
        sparse vertex rather than the surface.
    """

    iterations: int = 6
    damping: float = 1e-3
    damping_decrease: float = 0.3
    damping_increase: float = 10.0
    max_corr_start_m: float = 0.15
    max_corr_end_m: float = 0.05
    huber_m: float = 0.02
    tangential_weight: float = 0.05
    use_visibility: bool = True
    facing_min_cos: float = 0.0
    prior_root_translation: float = 0.0
    prior_root_rotation_m2: float = 0.0
    prior_joint_m2: float = 3e-3
    prior_twist_m2: float = 1e-2
    prior_distal_m2: float = 1e-2
    step_tolerance: float = 1e-4
    data_weight: float = 0.5
    data_samples: int = 64
    data_cutoff_m: float = 0.2
    data_iterations: int = 3

    def _check_types(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "use_visibility":
                if not isinstance(v, bool):
                    raise ConfigError(f"localopt.use_visibility must be a bool, got {v!r}")
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"localopt.{f.name} must be a finite number, got {v!r}")

    def __post_init__(self) -> None:
        self._check_types()
        if not isinstance(self.iterations, int) or self.iterations < 1:
            raise ConfigError(f"localopt.iterations must be an integer >= 1, got {self.iterations}")
        if not self.damping > 0:
            raise ConfigError(f"localopt.damping must be > 0, got {self.damping}")
        if not 0 < self.damping_decrease <= 1:
            raise ConfigError(
                f"localopt.damping_decrease must be in (0, 1], got {self.damping_decrease}"
            )
        if not self.damping_increase > 1:
            raise ConfigError(f"localopt.damping_increase must be > 1, got {self.damping_increase}")
        if not 0 < self.max_corr_end_m <= self.max_corr_start_m:
            raise ConfigError(
                "localopt: need 0 < max_corr_end_m <= max_corr_start_m, got "
                f"{self.max_corr_end_m} and {self.max_corr_start_m}"
            )
        if not self.huber_m > 0:
            raise ConfigError(f"localopt.huber_m must be > 0, got {self.huber_m}")
        if not 0 <= self.tangential_weight <= 1:
            raise ConfigError(
                f"localopt.tangential_weight must be in [0, 1], got {self.tangential_weight}"
            )
        if not -1 <= self.facing_min_cos < 1:
            raise ConfigError(
                f"localopt.facing_min_cos must be in [-1, 1), got {self.facing_min_cos}"
            )
        for name in (
            "prior_root_translation",
            "prior_root_rotation_m2",
            "prior_joint_m2",
            "prior_twist_m2",
            "prior_distal_m2",
        ):
            if getattr(self, name) < 0:
                raise ConfigError(f"localopt.{name} must be >= 0, got {getattr(self, name)}")
        if not self.step_tolerance >= 0:
            raise ConfigError(f"localopt.step_tolerance must be >= 0, got {self.step_tolerance}")
        if not self.data_weight >= 0:
            raise ConfigError(f"localopt.data_weight must be >= 0, got {self.data_weight}")
        if not isinstance(self.data_iterations, int) or self.data_iterations < 0:
            raise ConfigError(
                f"localopt.data_iterations must be an integer >= 0, got {self.data_iterations}"
            )
        if not isinstance(self.data_samples, int) or self.data_samples < 1:
            raise ConfigError(
                f"localopt.data_samples must be an integer >= 1, got {self.data_samples}"
            )
        if not self.data_cutoff_m > 0:
            raise ConfigError(f"localopt.data_cutoff_m must be > 0, got {self.data_cutoff_m}")

    def cutoff_m(self, iteration: int) -> float:
        """Correspondence cut-off τ of an iteration (0-based), metres."""
        if self.iterations == 1:
            return float(self.max_corr_start_m)
        f = min(max(iteration, 0), self.iterations - 1) / (self.iterations - 1)
        return float(self.max_corr_start_m + f * (self.max_corr_end_m - self.max_corr_start_m))


@dataclass(frozen=True, eq=False)
class LocalOptResult:
    """Outcome of :func:`refine`.

    Attributes
    ----------
    theta : (42,) float64
        The refined pose, within the joint limits (the start pose, clipped to the limits,
        when no step was accepted; unchanged for an empty cloud).
    mean_distance_m : float
        Mean distance between the used C_χ vertices and their nearest cloud points at
        the returned pose, metres (``nan`` when none was used).
    n_iterations : int
        Iterations run (accepted and rejected steps; 0 when no vertex had a cloud point
        within the cut-off).
    n_accepted : int
        Accepted steps.
    n_correspondences : int
        Correspondences used at the returned pose: facing vertices (with visibility on)
        within the final cut-off.
    distances_m : (n,) float64
        Per vertex of the model's subset (``model.vertex_ids`` order), the distance to its
        nearest cloud point at the returned pose, metres, for the used vertices; ``inf``
        for the others (back-facing vertices are not queried).
    used : (n,) bool
        Which vertices were used (facing the camera and within the final cut-off).
    cost : float
        Final robust cost E (m²), including the prior.
    empty_cloud : bool
        The cloud had no points: ``theta`` is the start pose.
    """

    theta: FloatArray
    mean_distance_m: float
    n_iterations: int
    n_accepted: int
    n_correspondences: int
    distances_m: FloatArray
    used: NDArray[np.bool_]
    cost: float
    empty_cloud: bool = False


def _prior_layout() -> tuple[tuple[int, ...], tuple[tuple[int, tuple[float, float, float]], ...]]:
    """Prior class of every DOF and the (start, unit bone direction) of the twist groups.

    Classes: 0 root translation, 1 root rotation, 2 joint, 3 twist, 4 distal.
    """
    cls = [0, 0, 0, 1, 1, 1]
    twist: list[tuple[int, tuple[float, float, float]]] = []
    for g in DOF_GROUPS:
        base = 4 if g.name in _DISTAL_GROUPS else 2
        cls.extend(3 if name in _SPINE_TWISTS else base for name in g.value_names)
        if g.kind == "rotvec" and g.name in _TWIST_GROUPS:
            d = REST_DIRECTIONS[g.joint] / np.linalg.norm(REST_DIRECTIONS[g.joint])
            twist.append((group_slice(g).start, (float(d[0]), float(d[1]), float(d[2]))))
    return tuple(cls), tuple(twist)


_PRIOR_CLASS, _TWIST_BLOCKS = _prior_layout()


def prior_weights(params: LocalOptParams) -> FloatArray:
    """The prior matrix Λ (42, 42) of the module docstring (block diagonal, symmetric).

    Units: dimensionless for the root translation, m² per rad² for rotations.  In the
    ``rotvec`` blocks of shoulders and hips, the twist weight acts along the bone's rest
    direction (the twist axis of the local update) and the joint weight across it.
    """
    w = np.array(
        [
            params.prior_root_translation,
            params.prior_root_rotation_m2,
            params.prior_joint_m2,
            params.prior_twist_m2,
            params.prior_distal_m2,
        ]
    )
    lam = np.diag(w[np.array(_PRIOR_CLASS)])
    for start, direction in _TWIST_BLOCKS:
        d = np.array(direction)
        twist = np.outer(d, d)
        block = params.prior_joint_m2 * (np.eye(3) - twist) + params.prior_twist_m2 * twist
        lam[start : start + 3, start : start + 3] = block
    return lam


@functools.lru_cache(maxsize=16)
def _prior_matrix(params: LocalOptParams) -> FloatArray:
    """:func:`prior_weights`, built once per parameter set: a frame refines about ten
    times with two or three parameter sets, and building Λ costs 40 µs.  Shared, so
    never written; left writable, since with a read-only Λ the tracker measured 1.12×
    slower (walk + jumps SR4000, interleaved)."""
    return prior_weights(params)


# --------------------------------------------------------------------------- kernels


@numba.njit(cache=True)
def _facing(
    verts: FloatArray, normals: FloatArray, min_cos: float, enabled: bool
) -> NDArray[np.bool_]:
    """Vertices whose normal faces the camera at the origin: ``n · (−v) > min_cos ‖v‖``."""
    n = verts.shape[0]
    out = np.empty(n, dtype=np.bool_)
    for i in range(n):
        if not enabled:
            out[i] = True
            continue
        dot = -(
            normals[i, 0] * verts[i, 0] + normals[i, 1] * verts[i, 1] + normals[i, 2] * verts[i, 2]
        )
        nv = math.sqrt(verts[i, 0] ** 2 + verts[i, 1] ** 2 + verts[i, 2] ** 2)
        out[i] = dot > min_cos * nv
    return out


@numba.njit(cache=True)
def _robust_cost(dist: FloatArray, mask: NDArray[np.bool_], tau: float, huber: float) -> float:
    """Σ over ``mask`` of the truncated Huber cost ρ_τ(d), m²."""
    h = min(huber, tau)
    cap = h * (tau - 0.5 * h)
    s = 0.0
    for i in range(dist.shape[0]):
        if not mask[i]:
            continue
        d = dist[i]
        if d <= h:
            s += 0.5 * d * d
        elif d <= tau:
            s += h * (d - 0.5 * h)
        else:
            s += cap
    return s


@numba.njit(cache=True)
def _normal_equations(
    jac: FloatArray,
    verts: FloatArray,
    normals: FloatArray,
    cloud: FloatArray,
    idx: IntArray,
    dist: FloatArray,
    mask: NDArray[np.bool_],
    tau: float,
    huber: float,
    tangential: float,
    vertex_dofs: IntArray,
    vertex_n_dofs: IntArray,
    n_dof: int,
) -> tuple[FloatArray, FloatArray, int]:
    """``H = Σ w_i J_iᵀ W_i J_i`` (D, D), ``g = Σ w_i J_iᵀ W_i r_i`` (D,), the count used.

    ``w_i`` is the IRLS weight of the truncated Huber cost (1 up to ``huber``, then
    ``huber / d``, 0 beyond ``tau`` or outside ``mask``);
    ``W_i = α I + (1 − α) n_i n_iᵀ`` with ``α = tangential`` and ``n_i`` the vertex
    normal.  ``jac`` (n, 3, M) is the compact Jacobian
    (:func:`~posetrack.tracking.kinematics.compact_jacobian_kernel`: column ``a`` of
    vertex ``i`` is DOF ``vertex_dofs[i, a]``; the other DOFs do not move it), ``n_dof``
    the number of DOFs D.  Vertex ``i`` is paired with cloud point ``idx[i]``.
    """
    hmat = np.zeros((n_dof, n_dof))
    g = np.zeros(n_dof)
    proj = np.empty(n_dof)
    used = 0
    for i in range(verts.shape[0]):
        if mask[i] and dist[i] <= tau:
            used += 1
            _accumulate(
                hmat, g, jac, verts, normals, cloud, i, idx[i], dist[i], tau, huber,
                tangential, 1.0, vertex_dofs, vertex_n_dofs, proj,
            )  # fmt: skip
    _symmetrise(hmat)
    return hmat, g, used


@numba.njit(cache=True)
def _add_data_pairs(
    hmat: FloatArray,
    g: FloatArray,
    jac: FloatArray,
    verts: FloatArray,
    normals: FloatArray,
    points: FloatArray,
    vert: IntArray,
    dist: FloatArray,
    cutoff: float,
    huber: float,
    tangential: float,
    weight: float,
    vertex_dofs: IntArray,
    vertex_n_dofs: IntArray,
) -> None:
    """Add ``weight`` times the terms of the data-to-model pairs (point ``p`` with vertex
    ``vert[p]``, none when ``-1``) to ``H`` and ``g`` in place (:func:`_normal_equations`
    for the weights and the metric)."""
    proj = np.empty(hmat.shape[0])
    for p in range(points.shape[0]):
        if vert[p] >= 0 and dist[p] <= cutoff:
            _accumulate(
                hmat, g, jac, verts, normals, points, vert[p], p, dist[p], cutoff, huber,
                tangential, weight, vertex_dofs, vertex_n_dofs, proj,
            )  # fmt: skip
    _symmetrise(hmat)


@numba.njit(cache=True)
def _symmetrise(hmat: FloatArray) -> None:
    """Copy the upper triangle of ``hmat`` onto the lower one (in place)."""
    n = hmat.shape[0]
    for a in range(n):
        for b in range(a + 1, n):
            hmat[b, a] = hmat[a, b]


@numba.njit(cache=True)
def _accumulate(
    hmat: FloatArray,
    g: FloatArray,
    jac: FloatArray,
    verts: FloatArray,
    normals: FloatArray,
    points: FloatArray,
    i: int,
    p: int,
    d: float,
    tau: float,
    huber: float,
    tangential: float,
    weight: float,
    vertex_dofs: IntArray,
    vertex_n_dofs: IntArray,
    proj: FloatArray,
) -> None:
    """Add one pair (vertex ``i``, point ``p`` at distance ``d``) to the upper triangle
    of ``H`` and to ``g``, in place (``jac`` compact as in :func:`_normal_equations`;
    ``proj``: scratch of at least the vertex's DOF count)."""
    h = min(huber, tau)
    w = weight if d <= h else weight * h / d
    al = tangential
    be = 1.0 - tangential
    r0 = verts[i, 0] - points[p, 0]
    r1 = verts[i, 1] - points[p, 1]
    r2 = verts[i, 2] - points[p, 2]
    n0 = normals[i, 0]
    n1 = normals[i, 1]
    n2 = normals[i, 2]
    rn = n0 * r0 + n1 * r1 + n2 * r2
    m = vertex_n_dofs[i]
    for a in range(m):
        proj[a] = n0 * jac[i, 0, a] + n1 * jac[i, 1, a] + n2 * jac[i, 2, a]
    for a in range(m):
        da = vertex_dofs[i, a]
        j0 = jac[i, 0, a]
        j1 = jac[i, 1, a]
        j2 = jac[i, 2, a]
        pa = proj[a]
        g[da] += w * (al * (j0 * r0 + j1 * r1 + j2 * r2) + be * pa * rn)
        for b in range(a, m):
            db = vertex_dofs[i, b]
            hmat[da, db] += w * (
                al * (j0 * jac[i, 0, b] + j1 * jac[i, 1, b] + j2 * jac[i, 2, b]) + be * pa * proj[b]
            )


@numba.njit(cache=True)
def _damped_step(
    hmat: FloatArray, g: FloatArray, lam: FloatArray, e: FloatArray, mu: float
) -> FloatArray:
    """Solve ``(H + Λ + μ diag(H) + ε I) δ = −(g + Λ e)`` by Cholesky, (D,).

    The matrix is symmetric positive definite (``H`` and Λ are positive semi-definite,
    ``ε`` is 1e-9 of the largest diagonal entry of ``H``).
    """
    n = hmat.shape[0]
    a = hmat + lam
    scale = 0.0
    for k in range(n):
        scale = max(scale, hmat[k, k])
    eps = 1e-9 * max(scale, 1e-12)
    for k in range(n):
        a[k, k] += mu * hmat[k, k] + eps
    rhs = -(g + lam @ e)
    # in-place Cholesky a = L L^T (lower triangle); the entries below the diagonal of
    # a column are independent sums, computed four at a time (each still sums its
    # terms in the order k = 0, 1, ...: the textbook loop's result to the bit)
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s -= a[j, k] * a[j, k]
        d = math.sqrt(max(s, 1e-300))
        a[j, j] = d
        i = j + 1
        while i + 3 < n:
            t0 = a[i, j]
            t1 = a[i + 1, j]
            t2 = a[i + 2, j]
            t3 = a[i + 3, j]
            for k in range(j):
                ajk = a[j, k]
                t0 -= a[i, k] * ajk
                t1 -= a[i + 1, k] * ajk
                t2 -= a[i + 2, k] * ajk
                t3 -= a[i + 3, k] * ajk
            a[i, j] = t0 / d
            a[i + 1, j] = t1 / d
            a[i + 2, j] = t2 / d
            a[i + 3, j] = t3 / d
            i += 4
        while i < n:
            t = a[i, j]
            for k in range(j):
                t -= a[i, k] * a[j, k]
            a[i, j] = t / d
            i += 1
    x = rhs.copy()
    for i in range(n):  # L y = rhs
        t = x[i]
        for k in range(i):
            t -= a[i, k] * x[k]
        x[i] = t / a[i, i]
    for i in range(n - 1, -1, -1):  # L^T x = y
        t = x[i]
        for k in range(i + 1, n):
            t -= a[k, i] * x[k]
        x[i] = t / a[i, i]
    return x


@numba.njit(cache=True)
def _total_cost(
    dist: FloatArray,
    mask: NDArray[np.bool_],
    tau: float,
    huber: float,
    e: FloatArray,
    lam: FloatArray,
) -> float:
    """E = Σ ρ_τ(d_i) over ``mask`` + ½ eᵀ Λ e, m²."""
    return float(_robust_cost(dist, mask, tau, huber) + 0.5 * (e @ (lam @ e)))


# --------------------------------------------------------------------------- driver

#: With an occlusion map, hidden vertices are left out only while they are at most this
#: share of the facing ones: a pose that has slipped behind the data as a whole (its
#: front behind the observed surface) is pulled back as without the map.
MAX_HIDDEN_SHARE = 0.5


@numba.njit(cache=True)
def _used_vertices(
    verts: FloatArray,
    normals: FloatArray,
    min_cos: float,
    vis_on: bool,
    occ: OcclusionArgs,
) -> NDArray[np.bool_]:
    """The facing vertices (:func:`_facing`) less those the observed surface hides,
    unless those are more than :data:`MAX_HIDDEN_SHARE` of the facing ones; ``occ`` is
    ``(enabled, depth_z, fx, fy, cx, cy, centroid_w, scale, margin_m)`` of an
    :class:`~posetrack.tracking.voting.OcclusionMap`
    (:func:`~posetrack.tracking.voting.occlusion_args`)."""
    facing = _facing(verts, normals, min_cos, vis_on)
    enabled, depth_z, fx, fy, cx, cy, centroid, scale, margin = occ
    if not enabled:
        return facing
    hidden = hidden_behind(verts, depth_z, fx, fy, cx, cy, centroid, scale, margin)
    n_facing = 0
    n_hidden = 0
    for i in range(facing.shape[0]):
        if facing[i]:
            n_facing += 1
            if hidden[i]:
                n_hidden += 1
    if n_hidden > MAX_HIDDEN_SHARE * n_facing:
        return facing
    out = facing.copy()
    for i in range(out.shape[0]):
        if hidden[i]:
            out[i] = False
    return out


@numba.njit(cache=True)
def _data_to_model(
    samples: FloatArray, verts: FloatArray, vis: NDArray[np.bool_], cutoff: float,
    huber: float, weight: float,
) -> tuple[FloatArray, IntArray, float]:  # fmt: skip
    """The data-to-model pairs of the samples (:func:`nearest_vertices` among the
    vertices of ``vis``): distances, vertices and the weighted cost, m²."""
    dist, vert = nearest_vertices(samples, verts, vis, cutoff)
    every = np.ones(dist.shape[0], dtype=np.bool_)
    return dist, vert, weight * _robust_cost(dist, every, cutoff, huber)


@numba.njit(cache=True)
def _lm_kernel(
    th0: FloatArray,
    tables: KinematicTables,
    vertex_dofs: IntArray,
    vertex_n_dofs: IntArray,
    cloud: FloatArray,
    grid: GridArgs,
    occ: OcclusionArgs,
    samples: FloatArray,
    lam: FloatArray,
    taus: FloatArray,
    settings: FloatArray,
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_], FloatArray, int, int]:
    """The iterations of :func:`refine` (module docstring) in one compiled loop, on
    the cloud (N, 3) whose nearest points ``grid`` finds.

    ``settings`` holds ``(huber_m, tangential_weight, use_visibility, facing_min_cos,
    damping, damping_decrease, damping_increase, step_tolerance, data_iterations,
    data_weight, data_cutoff_m)``; ``samples`` (m, 3) are the data-to-model term's
    points (none: the term is off).  Returns the pose, the distances (n,) and mask
    (n,) of its correspondences, ``θ ⊖ θ₀``, the iterations run and those accepted.
    """
    huber, tangential = settings[0], settings[1]
    vis_on, min_cos = settings[2] != 0.0, settings[3]
    mu, mu_down, mu_up, step_tol = settings[4], settings[5], settings[6], settings[7]
    data_its, d_weight, d_cutoff = int(settings[8]), settings[9], settings[10]
    # start inside the limits; the prior pulls towards this clipped start
    th0 = apply_update_kernel(th0, np.zeros(th0.shape[0]), tables)
    theta = th0.copy()
    verts, normals, frames = pose_kernel(theta, tables)
    jac = np.empty((0, 3, 0))
    stale = True  # the Jacobian is computed when an iteration needs it
    n_dof = th0.shape[0]
    vis = _used_vertices(verts, normals, min_cos, vis_on, occ)
    dist, idx = nearest_of(verts, vis, grid, taus[0])
    e = np.zeros(n_dof)
    n_it = 0
    n_acc = 0
    for it in range(taus.shape[0]):
        tau = taus[it]
        d2m = it < data_its and samples.shape[0] > 0
        if stale:
            jac = compact_jacobian_kernel(frames, tables)
            stale = False
        hmat, g, used = _normal_equations(
            jac, verts, normals, cloud, idx, dist, vis, tau, huber, tangential, vertex_dofs,
            vertex_n_dofs, n_dof,
        )  # fmt: skip
        cost = _total_cost(dist, vis, tau, huber, e, lam)
        if d2m:
            d_dist, d_vert, d_cost = _data_to_model(samples, verts, vis, d_cutoff, huber, d_weight)
            _add_data_pairs(
                hmat, g, jac, verts, normals, samples, d_vert, d_dist, d_cutoff, huber,
                tangential, d_weight, vertex_dofs, vertex_n_dofs,
            )  # fmt: skip
            cost += d_cost
            for p in range(d_vert.shape[0]):
                if d_vert[p] >= 0:
                    used += 1
        if used == 0:
            break
        delta = _damped_step(hmat, g, lam, e, mu)
        n_it += 1
        cand = apply_update_kernel(theta, delta, tables)
        c_verts, c_normals, c_frames = pose_kernel(cand, tables)
        c_vis = _used_vertices(c_verts, c_normals, min_cos, vis_on, occ)
        # the candidate's cost uses the current mask; its own mask is needed if accepted
        c_dist, c_idx = nearest_of(c_verts, vis | c_vis, grid, tau)
        c_e = difference_kernel(cand, th0, tables)
        c_cost = _total_cost(c_dist, vis, tau, huber, c_e, lam)
        if d2m:
            c_cost += _data_to_model(samples, c_verts, vis, d_cutoff, huber, d_weight)[2]
        if c_cost < cost:
            n_acc += 1
            theta, verts, normals, frames, vis = cand, c_verts, c_normals, c_frames, c_vis
            stale = True
            dist, idx, e = c_dist, c_idx, c_e
            mu = max(mu * mu_down, 1e-12)
            if np.abs(delta).max() < step_tol:
                break
        else:
            mu = min(mu * mu_up, 1e12)
    return theta, dist, vis, e, n_it, n_acc


def _data_samples(cloud: FloatArray, prm: LocalOptParams) -> FloatArray:
    """The data-to-model term's cloud points (m, 3); none when ``data_weight`` or
    ``data_iterations`` is 0.

    The samples are every ``N // data_samples``-th point, the first ``data_samples``
    of them, which leaves out up to ``data_samples`` points at the end of the cloud
    (its bottom rows).  Spread evenly over the whole cloud instead
    (:func:`~posetrack.tracking.voting.data_samples`, as the vote's term is), the
    tracker measured worse: seeds 0-1 / 2-3 43.7 / 44.6 against 43.0 / 42.8 mm.
    """
    if prm.data_weight <= 0.0 or prm.data_iterations == 0:
        return np.zeros((0, 3))
    step = max(1, cloud.shape[0] // prm.data_samples)
    return np.ascontiguousarray(cloud[::step][: prm.data_samples])


def refine(
    theta0: NDArray[np.floating],
    cloud_tree: cKDTree | CloudGrid,
    cloud_w: NDArray[np.floating],
    model: SkinModel,
    params: LocalOptParams | None = None,
    occlusion: OcclusionMap | None = None,
) -> LocalOptResult:
    """Refine a pose against a point cloud (paper §3.1; strategy in the module docstring).

    Parameters
    ----------
    theta0 : (42,) float
        Start pose, in the tracker's world frame ``W`` (root translation in metres).
    cloud_tree : CloudGrid or scipy.spatial.cKDTree
        Nearest-point index over ``cloud_w`` (built once per frame and shared by every
        refinement; the tracker's is a :class:`~posetrack.tracking.cloudgrid.CloudGrid`).
        For a kd-tree a grid over ``cloud_w`` is built (0.1-0.2 ms): the compiled loop
        searches a grid; both give the same distances.
    cloud_w : (N, 3) float
        The cloud points, metres, frame ``W`` (camera at the origin looking along −Z).
    model : SkinModel
        Kinematic tables of the body model; its vertex subset is the correspondence set
        C_χ (:meth:`posetrack.tracking.kinematics.SkinModel.build`).
    params : LocalOptParams, optional
    occlusion : OcclusionMap, optional
        Vertices hidden behind the observed surface
        (:meth:`~posetrack.tracking.voting.OcclusionMap.hidden`) take no correspondence,
        as back-facing ones do: the surface in front of them is another body part's;
        unless more than :data:`MAX_HIDDEN_SHARE` of the facing vertices are hidden.

    Returns
    -------
    LocalOptResult
        With ``empty_cloud`` set (and the start pose) when the cloud has no points.

    Notes
    -----
    Cost, after compilation, on one core (Xeon, 151 C_χ vertices of which about 70
    face the camera, 1,000-2,000 cloud points, the tracker's refinements of
    walk_sr4000): 0.93 ms a refinement on average (2-14 iterations), 1.9× faster than
    the same iterations driven from Python (1.75 ms), with the same results to the
    bit.  Per iteration about 24 µs go to the normal equations, 18 µs to the
    nearest-point query, 14 µs to skinning and 14 µs to the Jacobian (after an
    accepted step only), 12 µs to the 42 × 42 solve; the data-to-model term adds
    10 µs, in each of its iterations, for each of two brute-force searches of the
    nearest vertex of its 64 samples (current pose and candidate), and their normal
    equations.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial import cKDTree
    >>> from posetrack.body.mesh import build_mesh
    >>> from posetrack.body.skeleton import N_DOF, default_skeleton
    >>> from posetrack.tracking.kinematics import SkinModel
    >>> sk = default_skeleton()
    >>> model = SkinModel.build(sk, build_mesh(sk))
    >>> cloud = np.zeros((0, 3))
    >>> res = refine(np.zeros(N_DOF), cKDTree(cloud), cloud, model)
    >>> res.empty_cloud, res.n_iterations
    (True, 0)
    """
    prm = params if params is not None else LocalOptParams()
    th0 = np.ascontiguousarray(theta0, dtype=np.float64)
    if th0.shape != (N_DOF,):
        raise ValueError(f"theta0 must have shape ({N_DOF},), got {th0.shape}")
    cloud = np.ascontiguousarray(cloud_w, dtype=np.float64)
    if cloud.ndim != 2 or cloud.shape[1] != 3:
        raise ValueError(f"cloud_w must have shape (N, 3), got {cloud.shape}")
    if cloud_tree.n != cloud.shape[0]:
        raise ValueError(f"cloud_tree holds {cloud_tree.n} points but cloud_w has {cloud.shape[0]}")
    n = model.n_vertices
    if cloud.shape[0] == 0 or n == 0:
        return LocalOptResult(
            theta=th0.copy(),
            mean_distance_m=float("nan"),
            n_iterations=0,
            n_accepted=0,
            n_correspondences=0,
            distances_m=np.full(n, np.inf),
            used=np.zeros(n, dtype=bool),
            cost=float("nan"),
            empty_cloud=cloud.shape[0] == 0,
        )
    return _levenberg_marquardt(th0, cloud_tree, cloud, model, prm, occlusion)


@functools.lru_cache(maxsize=16)
def _loop_inputs(params: LocalOptParams) -> tuple[FloatArray, FloatArray]:
    """The cut-offs τ of the iterations and the ``settings`` of :func:`_lm_kernel`,
    built once per parameter set (shared, never written)."""
    prm = params
    taus = np.array([prm.cutoff_m(it) for it in range(prm.iterations)])
    settings = np.array(
        [
            prm.huber_m, prm.tangential_weight, float(prm.use_visibility), prm.facing_min_cos,
            prm.damping, prm.damping_decrease, prm.damping_increase, prm.step_tolerance,
            prm.data_iterations, prm.data_weight, prm.data_cutoff_m,
        ],
        dtype=np.float64,
    )  # fmt: skip
    return taus, settings


def _run_loop(
    th0: FloatArray,
    grid: CloudGrid,
    cloud: FloatArray,
    model: SkinModel,
    prm: LocalOptParams,
    occlusion: OcclusionMap | None,
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_], FloatArray, int, int]:
    """:func:`_lm_kernel` with the inputs of a parameter set."""
    taus, settings = _loop_inputs(prm)
    out: tuple[FloatArray, FloatArray, NDArray[np.bool_], FloatArray, int, int] = _lm_kernel(
        th0, model.tables, model.vertex_dofs, model.vertex_n_dofs, cloud, grid.kernel_grid,
        occlusion_args(occlusion), _data_samples(cloud, prm), _prior_matrix(prm), taus,
        settings,
    )  # fmt: skip
    return out


def refine_pose(
    theta0: FloatArray,
    grid: CloudGrid,
    model: SkinModel,
    params: LocalOptParams,
    occlusion: OcclusionMap | None = None,
) -> FloatArray:
    """:func:`refine`'s pose alone, for a caller that refines many times a frame (the
    tracker): the inputs are trusted (``theta0`` (42,) float64, ``grid`` over a
    non-empty cloud, whose points are the cloud) and no statistics are gathered, which
    saves about 60 µs of a refinement's 0.8 ms.

    Returns
    -------
    (42,) float64
        The refined pose, equal to ``refine(theta0, grid, grid.points, model, params,
        occlusion).theta``.
    """
    th0 = np.ascontiguousarray(theta0, dtype=np.float64)
    theta: FloatArray = _run_loop(th0, grid, grid.points, model, params, occlusion)[0]
    return theta


def _levenberg_marquardt(
    th0: FloatArray,
    cloud_tree: cKDTree | CloudGrid,
    cloud: FloatArray,
    model: SkinModel,
    prm: LocalOptParams,
    occlusion: OcclusionMap | None,
) -> LocalOptResult:
    """The iterations of :func:`refine` on a non-empty cloud (inputs already checked)."""
    grid = cloud_tree if isinstance(cloud_tree, CloudGrid) else CloudGrid(cloud)
    theta, dist, vis, e, n_it, n_acc = _run_loop(th0, grid, cloud, model, prm, occlusion)
    tau_end = prm.cutoff_m(prm.iterations - 1)
    used_mask = vis & (dist <= tau_end)
    k = int(np.count_nonzero(used_mask))
    return LocalOptResult(
        theta=theta,
        mean_distance_m=float(np.mean(dist[used_mask])) if k else float("nan"),
        n_iterations=int(n_it),
        n_accepted=int(n_acc),
        n_correspondences=k,
        distances_m=np.where(used_mask, dist, np.inf),
        used=used_mask,
        cost=float(_total_cost(dist, vis, tau_end, prm.huber_m, e, _prior_matrix(prm))),
        empty_cloud=False,
    )
