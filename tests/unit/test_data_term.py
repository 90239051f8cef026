"""The local optimisation's data-to-model term (``localopt.data_weight``)."""

from __future__ import annotations

import numpy as np
import pytest
import test_localopt
from scipy.spatial import cKDTree
from test_localopt import Scene, _front_cloud, _perturbed

from posetrack.body.skeleton import JOINT_INDEX, forward_kinematics, group_slice
from posetrack.errors import ConfigError
from posetrack.tracking import localopt
from posetrack.tracking.localopt import LocalOptParams, refine
from posetrack.tracking.voting import nearest_vertices

scene = test_localopt.scene  # the body facing the camera, on its front surface


def test_nearest_vertices_match_a_kdtree() -> None:
    rng = np.random.default_rng(3)
    verts = rng.uniform(-0.5, 0.5, size=(60, 3))
    vis = rng.random(60) < 0.6
    points = rng.uniform(-0.7, 0.7, size=(80, 3))
    cutoff = 0.25
    dist, vert = nearest_vertices(points, verts, vis, cutoff)
    sel = np.flatnonzero(vis)
    d_ref, j_ref = cKDTree(verts[sel]).query(points, distance_upper_bound=cutoff)
    found = np.isfinite(d_ref)
    assert 10 < found.sum() < 75  # some points beyond the cut-off, most within
    np.testing.assert_allclose(dist[found], d_ref[found], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(vert[found], sel[j_ref[found]])
    assert np.all(np.isinf(dist[~found])) and np.all(vert[~found] == -1)
    # a vertex outside the mask is never paired, however near
    assert not np.isin(vert[found], np.flatnonzero(~vis)).any()


def test_data_pairs_equal_the_dense_formula(scene: Scene) -> None:
    m = scene.model
    th = _perturbed(scene.theta_true)
    v, n, jac = m.skin_jacobian(th)
    vis = np.arange(v.shape[0]) % 2 == 0
    points = scene.cloud[::97]
    cutoff, huber, alpha, weight = 0.08, 0.02, 0.3, 0.7
    dist, vert = nearest_vertices(points, v, vis, cutoff)
    assert 5 < int((vert >= 0).sum()) < points.shape[0]
    h = np.zeros((th.size, th.size))
    g = np.zeros(th.size)
    cols = np.maximum(m.vertex_dofs, 0)[:, None, :]
    compact = np.ascontiguousarray(np.take_along_axis(jac, cols, axis=2))
    localopt._add_data_pairs(
        h, g, compact, v, n, points, vert, dist, cutoff, huber, alpha, weight,
        m.vertex_dofs, m.vertex_n_dofs,
    )  # fmt: skip
    ok = vert >= 0
    i = vert[ok]
    d = dist[ok]
    w = weight * np.where(d <= huber, 1.0, huber / d)
    r = v[i] - points[ok]
    wm = alpha * np.eye(3) + (1 - alpha) * n[i][:, :, None] * n[i][:, None, :]
    h_ref = np.einsum("p,pak,pab,pbl->kl", w, jac[i], wm, jac[i])
    g_ref = np.einsum("p,pak,pab,pb->k", w, jac[i], wm, r)
    np.testing.assert_allclose(h, h_ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(g, g_ref, rtol=1e-12, atol=1e-12)


def _foot_error_m(scene: Scene, theta: np.ndarray, truth: np.ndarray) -> float:
    foot = JOINT_INDEX["right_foot"]
    a = forward_kinematics(theta, scene.skeleton)[0][foot]
    return float(np.linalg.norm(a - forward_kinematics(truth, scene.skeleton)[0][foot]))


@pytest.mark.parametrize("swing_rad", [-0.32, -0.35])
def test_data_term_pulls_a_lost_leg_to_its_points(scene: Scene, swing_rad: float) -> None:
    # the cloud shows the right leg swung out by ~20 degrees; the start pose has it where
    # it was, 27-30 cm from its points at the foot: the nearest points of the model's leg
    # alone do not bring it back (10-32 cm off), the points it leaves unexplained do
    truth = scene.theta_true.copy()
    truth[group_slice("right_hip")] += (0.0, 0.0, swing_rad)
    cloud = _front_cloud(scene.full, scene.mesh, truth)
    tree = cKDTree(cloud)
    start = scene.theta_true
    assert _foot_error_m(scene, start, truth) > 0.25
    alone = refine(start, tree, cloud, scene.model, LocalOptParams(data_weight=0.0))
    both = refine(start, tree, cloud, scene.model, LocalOptParams())
    assert _foot_error_m(scene, alone.theta, truth) > 0.09
    assert _foot_error_m(scene, both.theta, truth) < 0.065


def test_data_term_keeps_a_correct_fit(scene: Scene) -> None:
    res = refine(scene.theta_true, scene.tree, scene.cloud, scene.model, LocalOptParams())
    joints = forward_kinematics(res.theta, scene.skeleton)[0]
    truth = forward_kinematics(scene.theta_true, scene.skeleton)[0]
    assert float(np.linalg.norm(joints - truth, axis=1).mean()) < 0.002


def test_data_term_off_is_the_model_to_data_fit(scene: Scene) -> None:
    start = _perturbed(scene.theta_true)
    off = refine(start, scene.tree, scene.cloud, scene.model, LocalOptParams(data_weight=0.0))
    none = refine(start, scene.tree, scene.cloud, scene.model, LocalOptParams(data_iterations=0))
    on = refine(start, scene.tree, scene.cloud, scene.model, LocalOptParams())
    np.testing.assert_array_equal(off.theta, none.theta)
    assert np.abs(on.theta - off.theta).max() > 1e-4  # the term changes the steps


@pytest.mark.parametrize(
    "kwargs",
    [
        {"data_weight": -0.1},
        {"data_samples": 0},
        {"data_samples": 2.5},
        {"data_cutoff_m": 0.0},
        {"data_iterations": -1},
    ],
)
def test_data_params_are_validated(kwargs: dict[str, object]) -> None:
    with pytest.raises(ConfigError, match=r"localopt\.data_"):
        LocalOptParams(**kwargs)  # type: ignore[arg-type]
