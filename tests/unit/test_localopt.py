"""Local optimisation (§3.1) pulls a perturbed pose back onto a synthetic depth cloud."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from scipy.spatial import cKDTree

from posetrack.body.mesh import BodyMesh, build_mesh
from posetrack.body.skeleton import (
    N_DOF,
    Skeleton,
    default_skeleton,
    forward_kinematics,
    group_slice,
    theta_limits,
)
from posetrack.errors import ConfigError
from posetrack.tracking import localopt
from posetrack.tracking.cloudgrid import CloudGrid
from posetrack.tracking.kinematics import SkinModel
from posetrack.tracking.localopt import LocalOptParams, prior_weights, refine, refine_pose


@dataclass(frozen=True)
class Scene:
    skeleton: Skeleton
    mesh: BodyMesh
    model: SkinModel  # the correspondence set C_chi
    full: SkinModel  # every vertex, for the error measure
    theta_true: np.ndarray
    cloud: np.ndarray
    tree: cKDTree


def _true_pose() -> np.ndarray:
    """3 m in front of the camera, facing it, heading 15°, arms and a knee bent."""
    th = np.zeros(N_DOF)
    th[0:3] = (0.0, 0.9, -3.0)
    th[3] = np.deg2rad(15.0)
    th[group_slice("lower_spine")] = (0.15, 0.05, 0.1)
    th[group_slice("left_shoulder")] = (0.3, 0.2, -0.9)
    th[group_slice("right_shoulder")] = (-0.2, -0.4, 0.8)
    th[group_slice("left_elbow")] = 1.0
    th[group_slice("right_elbow")] = 0.7
    th[group_slice("left_hip")] = (-0.4, 0.0, 0.05)
    th[group_slice("right_hip")] = (0.1, 0.0, -0.05)
    th[group_slice("left_knee")] = 0.8
    return th


def _front_cloud(full: SkinModel, mesh: BodyMesh, theta: np.ndarray, sub: int = 3) -> np.ndarray:
    """Points of the triangles that face the camera at the origin, on a barycentric grid."""
    v = full.skin(theta)
    f = mesh.faces.astype(np.int64)
    normal = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    centre = v[f].mean(axis=1)
    front = f[np.sum(normal * -centre, axis=1) > 0]
    pts = [
        (i * v[front[:, 0]] + j * v[front[:, 1]] + (sub - i - j) * v[front[:, 2]]) / sub
        for i in range(sub + 1)
        for j in range(sub + 1 - i)
    ]
    out: np.ndarray = np.unique(np.round(np.concatenate(pts), 9), axis=0)
    return out


@pytest.fixture(scope="module")
def scene() -> Scene:
    sk = default_skeleton()
    mesh = build_mesh(sk)
    full = SkinModel.build(sk, mesh, np.arange(mesh.n_vertices))
    th = _true_pose()
    cloud = _front_cloud(full, mesh, th)
    return Scene(sk, mesh, SkinModel.build(sk, mesh), full, th, cloud, cKDTree(cloud))


def _perturbed(th: np.ndarray) -> np.ndarray:
    """Root off by 5 cm, an elbow by 20°, a shoulder by 16°, a knee by 15°."""
    p = th.copy()
    p[0:3] += (0.03, -0.02, 0.035)  # 5.0 cm
    p[group_slice("left_elbow")] += np.deg2rad(20.0)
    p[group_slice("right_shoulder")] += (0.0, 0.2, 0.2)
    p[group_slice("left_knee")] -= np.deg2rad(15.0)
    return p


def _vertex_error(s: Scene, theta: np.ndarray) -> float:
    return float(np.linalg.norm(s.full.skin(theta) - s.full.skin(s.theta_true), axis=1).mean())


def _joint_error(s: Scene, theta: np.ndarray) -> float:
    a, _ = forward_kinematics(theta, s.skeleton)
    b, _ = forward_kinematics(s.theta_true, s.skeleton)
    return float(np.linalg.norm(a - b, axis=1).mean())


def test_cloud_is_realistic(scene: Scene) -> None:
    assert 3000 <= scene.cloud.shape[0] <= 6000
    assert np.all(scene.cloud[:, 2] < -2.5)  # in front of the camera, along -Z


def test_refine_recovers_perturbed_pose(scene: Scene) -> None:
    start = _perturbed(scene.theta_true)
    e0 = _vertex_error(scene, start)
    res = refine(start, scene.tree, scene.cloud, scene.model)
    e1 = _vertex_error(scene, res.theta)
    assert e0 > 0.05
    assert e1 < e0 / 3
    assert e1 < 0.02
    assert _joint_error(scene, res.theta) < 0.02
    assert res.n_accepted >= 1 and res.n_iterations <= LocalOptParams().iterations
    assert not res.empty_cloud
    # about half of C_chi faces the camera; the fitted vertices lie on the cloud
    assert 0.3 * scene.model.n_vertices < res.n_correspondences < 0.7 * scene.model.n_vertices
    assert res.mean_distance_m < 0.01
    np.testing.assert_array_equal(np.isfinite(res.distances_m), res.used)


def test_refine_at_the_truth_stays(scene: Scene) -> None:
    res = refine(scene.theta_true, scene.tree, scene.cloud, scene.model)
    assert _joint_error(scene, res.theta) < 0.005
    assert res.mean_distance_m < 0.005


def test_visibility_keeps_back_vertices_out(scene: Scene) -> None:
    # Without the facing test the back vertices pull the model into the cloud even from
    # the true pose; with it the pose stays.
    on = refine(scene.theta_true, scene.tree, scene.cloud, scene.model)
    off = refine(
        scene.theta_true,
        scene.tree,
        scene.cloud,
        scene.model,
        LocalOptParams(use_visibility=False),
    )
    assert off.n_correspondences > 0.8 * scene.model.n_vertices
    assert _vertex_error(scene, off.theta) > 0.003
    assert _vertex_error(scene, on.theta) < 0.001


def test_refine_with_noisy_cloud(scene: Scene) -> None:
    rng = np.random.default_rng(0)
    noisy = scene.cloud + rng.normal(scale=0.01, size=scene.cloud.shape)
    tree = cKDTree(noisy)
    start = _perturbed(scene.theta_true)
    res = refine(start, tree, noisy, scene.model)
    assert _vertex_error(scene, res.theta) < 0.03
    assert _joint_error(scene, res.theta) < 0.03
    assert _vertex_error(scene, res.theta) < _vertex_error(scene, start) / 2


def test_limits_are_respected(scene: Scene) -> None:
    # the cloud shows the left elbow hyperextended beyond its limit (-5°) and the right
    # knee bent beyond 160°
    bad = scene.theta_true.copy()
    bad[group_slice("left_elbow")] = np.deg2rad(-30.0)
    bad[group_slice("right_knee")] = np.deg2rad(175.0)
    cloud = _front_cloud(scene.full, scene.mesh, bad)
    start = scene.theta_true.copy()
    start[group_slice("left_elbow")] = 0.0
    start[group_slice("right_knee")] = np.deg2rad(150.0)
    res = refine(start, cKDTree(cloud), cloud, scene.model)
    lo, hi = theta_limits()
    assert np.all(res.theta >= lo) and np.all(res.theta <= hi)
    # the fit went towards the cloud and stopped at the limits
    assert res.theta[group_slice("left_elbow")][0] == pytest.approx(np.deg2rad(-5.0), abs=1e-12)
    assert res.theta[group_slice("right_knee")][0] == pytest.approx(np.deg2rad(160.0), abs=1e-12)


def test_empty_cloud_returns_start(scene: Scene) -> None:
    start = _perturbed(scene.theta_true)
    empty = np.zeros((0, 3))
    res = refine(start, cKDTree(empty), empty, scene.model)
    assert res.empty_cloud
    np.testing.assert_array_equal(res.theta, start)
    assert res.n_iterations == 0 and res.n_correspondences == 0
    assert np.isnan(res.mean_distance_m)
    assert res.theta is not start


def test_far_cloud_leaves_pose_alone(scene: Scene) -> None:
    far = scene.cloud + np.array([0.0, 0.0, -5.0])  # no point within any cut-off
    start = scene.theta_true.copy()
    res = refine(start, cKDTree(far), far, scene.model)
    assert not res.empty_cloud
    assert res.n_iterations == 0 and res.n_correspondences == 0
    np.testing.assert_allclose(res.theta, start, rtol=0, atol=1e-12)


def test_start_outside_limits_is_clipped(scene: Scene) -> None:
    start = scene.theta_true.copy()
    start[group_slice("left_knee")] = np.deg2rad(175.0)
    res = refine(start, scene.tree, scene.cloud, scene.model)
    lo, hi = theta_limits()
    assert np.all(res.theta >= lo) and np.all(res.theta <= hi)


def test_refine_rejects_inconsistent_inputs(scene: Scene) -> None:
    with pytest.raises(ValueError, match="theta0"):
        refine(np.zeros(5), scene.tree, scene.cloud, scene.model)
    with pytest.raises(ValueError, match="cloud_tree"):
        refine(scene.theta_true, scene.tree, scene.cloud[:10], scene.model)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"iterations": 0},
        {"damping": 0.0},
        {"damping_decrease": 1.5},
        {"damping_increase": 1.0},
        {"max_corr_start_m": 0.05, "max_corr_end_m": 0.1},
        {"max_corr_end_m": 0.0},
        {"huber_m": -0.01},
        {"tangential_weight": 1.5},
        {"facing_min_cos": 1.0},
        {"prior_joint_m2": -1.0},
        {"step_tolerance": float("nan")},
        {"use_visibility": 1},
        {"iterations": True},
    ],
)
def test_params_are_validated(kwargs: dict[str, object]) -> None:
    with pytest.raises(ConfigError, match="localopt"):
        LocalOptParams(**kwargs)  # type: ignore[arg-type]


def test_cutoff_schedule() -> None:
    p = LocalOptParams(iterations=5, max_corr_start_m=0.1, max_corr_end_m=0.05)
    np.testing.assert_allclose(
        [p.cutoff_m(i) for i in range(5)], [0.1, 0.0875, 0.075, 0.0625, 0.05], atol=1e-15
    )
    assert LocalOptParams(iterations=1).cutoff_m(0) == LocalOptParams().max_corr_start_m


def test_prior_weights_by_hand() -> None:
    p = LocalOptParams(
        prior_root_translation=0.5,
        prior_root_rotation_m2=0.25,
        prior_joint_m2=1.0,
        prior_twist_m2=3.0,
        prior_distal_m2=2.0,
    )
    lam = prior_weights(p)
    np.testing.assert_array_equal(lam, lam.T)
    np.testing.assert_array_equal(np.diag(lam)[0:6], [0.5, 0.5, 0.5, 0.25, 0.25, 0.25])
    # left shoulder: the upper arm lies along +X, so X is its twist axis
    sl = group_slice("left_shoulder")
    np.testing.assert_allclose(lam[sl, sl], np.diag([3.0, 1.0, 1.0]), atol=1e-15)
    # left hip: the thigh lies along -Y
    sl = group_slice("left_hip")
    np.testing.assert_allclose(lam[sl, sl], np.diag([1.0, 3.0, 1.0]), atol=1e-15)
    np.testing.assert_array_equal(np.diag(lam)[group_slice("lower_spine")], [1.0, 1.0, 3.0])
    np.testing.assert_array_equal(np.diag(lam)[group_slice("left_wrist")], [2.0, 2.0])
    np.testing.assert_array_equal(np.diag(lam)[group_slice("right_knee")], [1.0])
    off_block = lam.copy()
    for g in ("left_shoulder", "right_shoulder", "left_hip", "right_hip"):
        s = group_slice(g)
        off_block[s, s] = 0.0
    np.testing.assert_array_equal(off_block, np.diag(np.diag(off_block)))


def test_robust_cost_by_hand() -> None:
    d = np.array([0.01, 0.03, 0.2, np.inf])
    mask = np.array([True, True, True, False])
    # ½·0.01² + 0.02·(0.03 − 0.01) + 0.02·(0.1 − 0.01) (truncated at τ = 0.1)
    expected = 0.5e-4 + 0.02 * 0.02 + 0.02 * 0.09
    assert localopt._robust_cost(d, mask, 0.1, 0.02) == pytest.approx(expected, rel=1e-12)


def _compact(jac: np.ndarray, m: SkinModel) -> np.ndarray:
    """The dense Jacobian (n, 3, D) in the compact columns of ``m.vertex_dofs``."""
    cols = np.maximum(m.vertex_dofs, 0)[:, None, :]
    return np.ascontiguousarray(np.take_along_axis(jac, cols, axis=2))


def test_normal_equations_equal_dense_formula(scene: Scene) -> None:
    m = scene.model
    th = _perturbed(scene.theta_true)
    v, n, jac = m.skin_jacobian(th)
    dist, idx = scene.tree.query(v, workers=1)
    mask = np.arange(v.shape[0]) % 3 != 0
    tau, huber, alpha = 0.1, 0.02, 0.3
    h, g, used = localopt._normal_equations(
        _compact(jac, m),
        v,
        n,
        scene.cloud,
        idx.astype(np.int64),
        dist,
        mask,
        tau,
        huber,
        alpha,
        m.vertex_dofs,
        m.vertex_n_dofs,
        N_DOF,
    )
    keep = mask & (dist <= tau)
    w = np.where(dist <= huber, 1.0, huber / dist) * keep
    r = v - scene.cloud[np.minimum(idx, scene.cloud.shape[0] - 1)]
    wm = alpha * np.eye(3) + (1 - alpha) * n[:, :, None] * n[:, None, :]  # (n, 3, 3)
    h_ref = np.einsum("i,iak,iab,ibl->kl", w, jac, wm, jac)
    g_ref = np.einsum("i,iak,iab,ib->k", w, jac, wm, r)
    assert used == int(keep.sum())
    np.testing.assert_allclose(h, h_ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(g, g_ref, rtol=1e-12, atol=1e-12)
    # the damped solve equals a dense solve
    lam = prior_weights(LocalOptParams())
    e = np.linspace(-0.1, 0.1, N_DOF)
    delta = localopt._damped_step(h, g, lam, e, 1e-2)
    a = h + lam + 1e-2 * np.diag(np.diag(h)) + 1e-9 * np.diag(h).max() * np.eye(N_DOF)
    np.testing.assert_allclose(delta, np.linalg.solve(a, -(g + lam @ e)), rtol=1e-8, atol=1e-10)


def test_the_prior_matrix_is_built_once_and_left_unchanged(scene: Scene) -> None:
    """Λ is cached per parameter set; refinements share it, so none may write to it."""
    prm = LocalOptParams(iterations=4, prior_joint_m2=4e-3)
    lam = localopt._prior_matrix(prm)
    assert localopt._prior_matrix(prm) is lam
    assert localopt._prior_matrix(LocalOptParams(iterations=4)) is not lam
    for _ in range(2):
        refine(_perturbed(scene.theta_true), scene.tree, scene.cloud, scene.model, prm)
    np.testing.assert_array_equal(lam, prior_weights(prm))
    assert localopt._prior_matrix(prm) is lam


def test_refine_pose_is_refine_without_the_statistics(scene: Scene) -> None:
    """The tracker's lean entry point gives refine()'s pose to the bit, on a grid or a
    kd-tree over the same cloud, for several parameter sets."""
    grid = CloudGrid(scene.cloud)
    params = (LocalOptParams(), LocalOptParams(iterations=14), LocalOptParams(data_weight=0.0))
    for prm in params:
        start = _perturbed(scene.theta_true)
        want = refine(start, scene.tree, scene.cloud, scene.model, prm)
        got = refine_pose(start, grid, scene.model, prm)
        np.testing.assert_array_equal(got, want.theta)
        np.testing.assert_array_equal(got, refine(start, grid, scene.cloud, scene.model, prm).theta)
        assert want.n_accepted > 0 and not np.array_equal(got, start)
