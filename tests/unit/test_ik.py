"""The θ fit recovers poses from their joint positions; its Jacobian is the true derivative."""

from __future__ import annotations

import numpy as np

from posetrack.body.ik import apply_update, fit_theta, joint_jacobian, measure_skeleton
from posetrack.body.skeleton import (
    JOINT_INDEX,
    N_DOF,
    BodyShape,
    default_skeleton,
    forward_kinematics,
    group_slice,
    theta_limits,
)


def _plausible_theta(rng: np.random.Generator, n: int) -> np.ndarray:
    """Poses within half of every joint range, arms and legs well away from singularities."""
    lo, hi = theta_limits()
    lo = np.where(np.isfinite(lo), lo, -np.pi)
    hi = np.where(np.isfinite(hi), hi, np.pi)
    mid = (lo + hi) / 2
    th = rng.uniform(mid - (mid - lo) * 0.4, mid + (hi - mid) * 0.4, size=(n, N_DOF))
    th[:, 0:3] = rng.normal(size=(n, 3))
    th[:, 3] = rng.uniform(-np.pi, np.pi, n)
    th[:, 4:6] = rng.uniform(-0.3, 0.3, (n, 2))
    for side in ("left", "right"):
        th[:, group_slice(f"{side}_elbow")] = rng.uniform(0.5, 2.0, (n, 1))
        th[:, group_slice(f"{side}_knee")] = rng.uniform(0.3, 1.8, (n, 1))
    return th


def test_measure_skeleton_recovers_lengths() -> None:
    s = default_skeleton(BodyShape(height_scale=1.07, arm_length=0.95))
    th = _plausible_theta(np.random.default_rng(0), 50)
    p, _ = forward_kinematics(th, s)
    np.testing.assert_allclose(measure_skeleton(p).bone_lengths_m, s.bone_lengths_m, atol=1e-12)


def test_fit_recovers_joint_positions() -> None:
    s = default_skeleton()
    th = _plausible_theta(np.random.default_rng(1), 300)
    q, _ = forward_kinematics(th, s)
    fit, err = fit_theta(q, s)
    p, _ = forward_kinematics(fit, s)
    np.testing.assert_allclose(np.linalg.norm(p - q, axis=-1).max(axis=-1), err, atol=1e-12)
    assert np.median(err) < 1e-4
    assert np.percentile(err, 95) < 5e-3
    # the elbow and knee angles are determined by the positions: recovered
    for g in ("left_elbow", "right_knee"):
        np.testing.assert_allclose(fit[:, group_slice(g)], th[:, group_slice(g)], atol=2e-2)
    # root position and the hip axis (the root's X axis) too; the rotation about the
    # hip axis trades off against spine and hip angles, so it is not asserted
    np.testing.assert_allclose(fit[:, 0:3], th[:, 0:3], atol=1e-3)
    _, g_fit = forward_kinematics(fit, s)
    _, g_true = forward_kinematics(th, s)
    cos = np.sum(g_fit[:, 0, :, 0] * g_true[:, 0, :, 0], axis=-1)
    assert np.percentile(cos, 5) > np.cos(np.deg2rad(2.0))


def test_fit_respects_limits() -> None:
    s = default_skeleton()
    th = _plausible_theta(np.random.default_rng(2), 50)
    q, _ = forward_kinematics(th, s)
    # stretch the forearms backwards beyond the elbow limit: the fit must stay in range
    w, e = JOINT_INDEX["left_wrist"], JOINT_INDEX["left_elbow"]
    q[:, w] = q[:, e] + (q[:, e] - q[:, JOINT_INDEX["left_shoulder"]]) * 0.9
    fit, _ = fit_theta(q, s)
    lo, hi = theta_limits()
    assert np.all(fit >= lo - 1e-12) and np.all(fit <= hi + 1e-12)


def test_jacobian_matches_finite_differences() -> None:
    s = default_skeleton()
    th = _plausible_theta(np.random.default_rng(3), 4)
    _, jac = joint_jacobian(th, s)
    h = 1e-6
    for k in range(N_DOF):
        d = np.zeros((4, N_DOF))
        d[:, k] = h
        # central difference through the same update rule the solver uses
        pp, _ = forward_kinematics(apply_update(th, d), s)
        pm, _ = forward_kinematics(apply_update(th, -d), s)
        lo, hi = theta_limits()
        inside = np.all((th + 2 * h < hi) & (th - 2 * h > lo), axis=1)
        num = (pp - pm) / (2 * h)
        np.testing.assert_allclose(jac[inside, :, :, k], num[inside], atol=1e-5)
