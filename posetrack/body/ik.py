"""Fitting the pose vector θ to joint positions (inverse kinematics), and pose Jacobians.

Strategy
--------
Motion capture gives, per frame, the 20 joint positions of a performer (read through a
joint map from a source skeleton that has more bones and other rest directions).  Their
θ on posetrack's chain is found in two steps, vectorised over frames:

1. *Analytic start.*  The root frame comes from the hips (the X axis, left minus right
   hip) and the spine (the Y axis, orthogonalised).  Going down the chain, every
   shoulder/hip (rotation-vector group) gets the shortest-arc swing onto its bone plus the
   twist about the bone that puts the next segment (forearm, shin) into the plane of its
   hinge; every hinge (elbow, knee) gets its signed angle.  The small Euler groups (spine,
   neck, clavicles, wrists, ankles) start at zero.
2. *Damped Gauss–Newton* (Levenberg–Marquardt with per-frame step acceptance) on the sum
   of squared joint-position residuals.  Derivatives are analytic: a rotation about a
   world axis ``w`` through pivot ``c`` moves a point ``p`` attached below it by
   ``w × (p − c)``.  Rotation-vector groups are updated multiplicatively
   (``R ← R · exp(δ)``), so their Jacobian columns are the segment's own axes.  After
   every step θ is clipped to :func:`theta_limits`.

Values that the joints do not determine (for instance the split of a twist between the
two spine groups) stay near the start, because the damping penalises moving them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from posetrack.body.rotations import (
    axis_angle_matrix,
    matrix_to_rotvec,
    rotvec_to_matrix,
    rotx,
    roty,
    shortest_arc,
)
from posetrack.body.skeleton import (
    DOF_GROUPS,
    JOINT_INDEX,
    N_DOF,
    N_JOINTS,
    PARENTS,
    REST_DIRECTIONS,
    Skeleton,
    forward_kinematics,
    group_of_joint,
    group_rotation,
    group_slice,
    root_angles,
    root_rotation,
    theta_limits,
)

FloatArray = NDArray[np.float64]

__all__ = [
    "IKParams",
    "descendant_mask",
    "dof_axes",
    "fit_theta",
    "initial_theta",
    "joint_jacobian",
    "measure_skeleton",
]


@dataclass(frozen=True)
class IKParams:
    """Parameters of :func:`fit_theta`.

    Attributes
    ----------
    iterations : int
        Gauss–Newton iterations.
    damping : float
        Initial Levenberg–Marquardt damping (m², added to the normal equations' diagonal
        relative to its scale).
    tolerance_m : float
        A frame stops iterating once the root of its summed squared joint error is below
        this (metres), or once a step improves its cost by less than 0.01 %.
    chunk_frames : int
        Frames solved together (bounds memory: about ``chunk × 60 × 42 × 8`` bytes).
    """

    iterations: int = 15
    damping: float = 1e-3
    tolerance_m: float = 1e-4
    chunk_frames: int = 2048


def descendant_mask() -> NDArray[np.bool_]:
    """``mask[j, i]`` is True when joint ``i`` is ``j`` or lies below ``j`` in the chain."""
    m = np.eye(N_JOINTS, dtype=bool)
    for i in range(N_JOINTS):
        a = PARENTS[i]
        while a >= 0:
            m[a, i] = True
            a = PARENTS[a]
    return m


_DESC = descendant_mask()


def measure_skeleton(joints_m: FloatArray) -> Skeleton:
    """Bone lengths of a performer: the median over frames of each segment's length.

    Parameters
    ----------
    joints_m : (F, 20, 3) float
        Joint positions, metres.

    Returns
    -------
    Skeleton
    """
    j = np.asarray(joints_m, dtype=np.float64)
    par = np.array(PARENTS[1:])
    seg = np.linalg.norm(j[:, 1:] - j[:, par], axis=-1)
    lengths = np.concatenate([[0.0], np.median(seg, axis=0)])
    return Skeleton(lengths)


def _root_frame(q: FloatArray) -> FloatArray:
    """Root rotation (F, 3, 3) from the hips (X) and the spine (Y)."""
    x = q[:, JOINT_INDEX["left_hip"]] - q[:, JOINT_INDEX["right_hip"]]
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    up = q[:, JOINT_INDEX["spine"]] - q[:, JOINT_INDEX["pelvis"]]
    y = up - np.sum(up * x, axis=-1, keepdims=True) * x
    y /= np.linalg.norm(y, axis=-1, keepdims=True)
    z = np.cross(x, y)
    out: FloatArray = np.stack([x, y, z], axis=-1)
    return out


def _hinge_child(joint: int) -> tuple[int, NDArray[np.float64]] | None:
    """For a rotation-vector segment: the hinge segment below it and the hinge axis."""
    for g in DOF_GROUPS:
        if g.kind == "axes" and len(g.axes) == 1 and PARENTS[g.joint] == joint:
            return g.joint, np.array(g.axes[0])
    return None


def initial_theta(joints_m: FloatArray, skeleton: Skeleton) -> FloatArray:
    """Analytic starting pose for :func:`fit_theta` (step 1 of the module's strategy).

    Parameters
    ----------
    joints_m : (F, 20, 3) float
        Target joint positions, metres.
    skeleton : Skeleton
        Bone lengths (only directions matter here).

    Returns
    -------
    (F, N_DOF) float64
    """
    del skeleton  # directions only
    q = np.asarray(joints_m, dtype=np.float64)
    f = q.shape[0]
    theta = np.zeros((f, N_DOF))
    theta[:, 0:3] = q[:, 0]
    g0 = _root_frame(q)
    theta[:, 3:6] = root_angles(g0)
    lo, hi = theta_limits()
    # global rotations of segments, filled top-down as their values are set
    glob = np.empty((f, N_JOINTS, 3, 3))
    glob[:, 0] = root_rotation(theta)
    for j in range(1, N_JOINTS):
        par = PARENTS[j]
        gp = glob[:, par]
        grp = group_of_joint(j)
        if grp is not None and grp.kind == "rotvec":
            r = REST_DIRECTIONS[j]
            d = np.einsum("fba,fb->fa", gp, q[:, j] - q[:, par])
            swing = rotvec_to_matrix(shortest_arc(np.broadcast_to(r, d.shape), d))
            hinge = _hinge_child(j)
            local = swing
            if hinge is not None:
                child, axis = hinge
                b = np.cross(axis, REST_DIRECTIONS[child])  # where the child goes on flexion
                fc = np.einsum("fba,fb->fa", gp @ swing, q[:, child] - q[:, j])
                perp = fc - np.sum(fc * r, axis=-1, keepdims=True) * r
                bent = np.linalg.norm(perp, axis=-1) > 0.17 * np.linalg.norm(fc, axis=-1)
                psi = np.arctan2(np.sum(np.cross(b, perp) * r, axis=-1), perp @ b)
                psi = np.where(bent, psi, 0.0)
                twist = rotvec_to_matrix(r[None, :] * psi[:, None])
                local = swing @ twist
            sl = group_slice(grp)
            theta[:, sl] = matrix_to_rotvec(local)
        elif grp is not None and len(grp.axes) == 1:
            r = REST_DIRECTIONS[j]
            a = np.array(grp.axes[0])
            d = np.einsum("fba,fb->fa", gp, q[:, j] - q[:, par])
            ang = np.arctan2(np.cross(r, d) @ a, d @ r)
            sl = group_slice(grp)
            theta[:, sl.start] = np.clip(ang, lo[sl.start], hi[sl.start])
        glob[:, j] = gp if grp is None else gp @ group_rotation(theta, grp)
    theta = np.clip(theta, lo, hi)
    return theta


def dof_axes(
    theta: FloatArray, joints_m: FloatArray, rotations: FloatArray
) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
    """World rotation axis, pivot and segment of every rotational DOF.

    For translation DOFs (0–2) the "axis" is the translation direction and the pivot is
    unused.  For a rotation-vector group the three axes are the columns of its segment's
    global rotation (the multiplicative update ``R ← R · exp(δ)``).

    Parameters
    ----------
    theta : (F, N_DOF) float
    joints_m : (F, 20, 3) float
        From :func:`forward_kinematics`.
    rotations : (F, 20, 3, 3) float
        From :func:`forward_kinematics`.

    Returns
    -------
    axes : (F, N_DOF, 3) float64
    pivots_m : (F, N_DOF, 3) float64
    segment : (N_DOF,) int64
        The segment whose subtree each DOF moves (0 for the root's six).
    """
    f = theta.shape[0]
    axes = np.zeros((f, N_DOF, 3))
    piv = np.zeros((f, N_DOF, 3))
    seg = np.zeros(N_DOF, dtype=np.int64)
    axes[:, 0:3] = np.eye(3)
    yaw_r = roty(theta[:, 3])
    axes[:, 3] = [0.0, 1.0, 0.0]
    axes[:, 4] = yaw_r[:, :, 0]
    axes[:, 5] = (yaw_r @ rotx(theta[:, 4]))[:, :, 2]
    piv[:, 3:6] = joints_m[:, 0:1]
    for g in DOF_GROUPS:
        sl = group_slice(g)
        j = g.joint
        par = PARENTS[j]
        seg[sl] = j
        piv[:, sl] = joints_m[:, par : par + 1]
        if g.kind == "rotvec":
            axes[:, sl] = np.swapaxes(rotations[:, j], -1, -2)
        else:
            acc = rotations[:, par].copy()
            for k, ax in enumerate(g.axes):
                a = np.asarray(ax)
                axes[:, sl.start + k] = acc @ a
                acc = acc @ axis_angle_matrix(a, theta[:, sl.start + k])
    return axes, piv, seg


def joint_jacobian(theta: FloatArray, skeleton: Skeleton) -> tuple[FloatArray, FloatArray]:
    """Joint positions and their Jacobian with respect to θ's update parameters.

    Parameters
    ----------
    theta : (F, N_DOF) float
    skeleton : Skeleton

    Returns
    -------
    joints_m : (F, 20, 3) float64
    jac : (F, 20, 3, N_DOF) float64
        ``d joints / d update``; for rotation-vector groups the update is the local
        rotation vector ``δ`` of ``R ← R · exp(δ)``, elsewhere the value itself.
    """
    p, rot = forward_kinematics(theta, skeleton)
    axes, piv, seg = dof_axes(theta, p, rot)
    f = theta.shape[0]
    jac = np.zeros((f, N_JOINTS, 3, N_DOF))
    jac[:, :, :, 0:3] = np.eye(3)
    for k in range(3, N_DOF):
        mask = _DESC[seg[k]]
        col = jac[..., k]  # a view: (F, 20, 3)
        col[:, mask] = np.cross(axes[:, k, None, :], p[:, mask] - piv[:, k, None, :])
    return p, jac


def apply_update(theta: FloatArray, delta: FloatArray) -> FloatArray:
    """θ after a Gauss–Newton step ``delta`` (rotation-vector groups compose), clipped."""
    out = theta + delta
    for g in DOF_GROUPS:
        if g.kind == "rotvec":
            sl = group_slice(g)
            r = rotvec_to_matrix(theta[:, sl]) @ rotvec_to_matrix(delta[:, sl])
            out[:, sl] = matrix_to_rotvec(r)
    lo, hi = theta_limits()
    clipped: FloatArray = np.clip(out, lo, hi)
    return clipped


def fit_theta(
    joints_m: FloatArray, skeleton: Skeleton, params: IKParams | None = None
) -> tuple[FloatArray, FloatArray]:
    """Fit θ to joint positions (see the module docstring for the strategy).

    Parameters
    ----------
    joints_m : (F, 20, 3) float
        Target joint positions, metres.
    skeleton : Skeleton
        The performer's bone lengths (e.g. from :func:`measure_skeleton`).
    params : IKParams, optional

    Returns
    -------
    theta : (F, N_DOF) float64
    max_error_m : (F,) float64
        Per frame, the largest joint distance between ``forward_kinematics(theta)`` and
        ``joints_m``.
    """
    prm = params if params is not None else IKParams()
    q = np.asarray(joints_m, dtype=np.float64)
    if q.ndim != 3 or q.shape[1:] != (N_JOINTS, 3):
        raise ValueError(f"joints_m must have shape (F, {N_JOINTS}, 3), got {q.shape}")
    f = q.shape[0]
    theta = np.empty((f, N_DOF))
    err = np.empty(f)
    for s in range(0, f, prm.chunk_frames):
        e = min(f, s + prm.chunk_frames)
        theta[s:e], err[s:e] = _fit_chunk(q[s:e], skeleton, prm)
    return theta, err


def _fit_chunk(q: FloatArray, skeleton: Skeleton, prm: IKParams) -> tuple[FloatArray, FloatArray]:
    theta = initial_theta(q, skeleton)
    f = q.shape[0]
    lam = np.full(f, prm.damping)
    p, _ = forward_kinematics(theta, skeleton)
    cost = np.sum((p - q) ** 2, axis=(1, 2))
    eye = np.eye(N_DOF)
    active = np.arange(f)
    for _ in range(prm.iterations):
        if active.size == 0:
            break
        th_a, q_a, lam_a = theta[active], q[active], lam[active]
        n = active.size
        p_a, jac = joint_jacobian(th_a, skeleton)
        res = (p_a - q_a).reshape(n, -1)
        jm = jac.reshape(n, N_JOINTS * 3, N_DOF)
        jt = np.swapaxes(jm, 1, 2)
        jtj = jt @ jm
        jtr = (jt @ res[..., None])[..., 0]
        scale = np.maximum(np.einsum("fii->fi", jtj), 1e-9)
        a = jtj + lam_a[:, None, None] * (eye * scale[:, None, :] + 1e-6 * eye)
        delta = -np.linalg.solve(a, jtr[..., None])[..., 0]
        cand = apply_update(th_a, delta)
        p_c, _ = forward_kinematics(cand, skeleton)
        cost_c = np.sum((p_c - q_a) ** 2, axis=(1, 2))
        old = cost[active]
        better = cost_c < old
        theta[active[better]] = cand[better]
        cost[active] = np.where(better, cost_c, old)
        lam[active] = np.clip(np.where(better, lam_a * 0.3, lam_a * 10.0), 1e-7, 1e4)
        # a frame is done when it fits to within the tolerance or stops improving
        gain = np.where(better, old - cost_c, 0.0)
        done = (cost[active] < prm.tolerance_m**2) | (better & (gain < 1e-4 * old))
        active = active[~done]
    p, _ = forward_kinematics(theta, skeleton)
    err = np.linalg.norm(p - q, axis=-1).max(axis=-1)
    return theta, err
