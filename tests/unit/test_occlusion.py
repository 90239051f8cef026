"""What the observed surface hides: eq. 4 and the local optimisation leave it alone."""

from __future__ import annotations

import math

import numpy as np
import pytest
import test_localopt
from scipy.spatial import cKDTree
from test_localopt import Scene

from posetrack.body.skeleton import JOINT_NAMES, forward_kinematics
from posetrack.errors import ConfigError
from posetrack.tracking.cloudgrid import CloudGrid
from posetrack.tracking.localopt import refine
from posetrack.tracking.tracker import TrackerLoopParams
from posetrack.tracking.voting import (
    OcclusionMap,
    cloud_to_mesh,
    data_samples,
    data_to_mesh,
    hypothesis_score,
    hypothesis_terms,
    mesh_to_cloud,
)

scene = test_localopt.scene  # the fixture: a body and the cloud of its front surface


def _map(
    depth_z: np.ndarray, *, scale: float = 1.0, centroid: object = (0.0, 0.0, -3.0)
) -> OcclusionMap:
    h, w = depth_z.shape
    return OcclusionMap(
        depth_z, 2.0, 2.0, (w - 1) / 2.0, (h - 1) / 2.0, np.array(centroid), scale, 0.05
    )


def _w(x: float, y: float, z_cam: float) -> list[float]:
    """A camera-frame point (x right, y down, z forward) in the tracker frame W."""
    return [x, -y, -z_cam]


def test_hidden_by_hand() -> None:
    # 5 × 7 image, f = 2 px, centre (3, 2): the three left columns see a surface at 2 m
    depth = np.full((5, 7), np.inf)
    depth[:, :3] = 2.0
    occ = _map(depth)
    pts = np.array(
        [
            _w(-1.0, 0.0, 3.0),  # u = rint(2·(−1)/3 + 3) = 2: 1 m behind the surface
            _w(-1.0, 0.0, 2.03),  # u = 2, but only 3 cm behind (margin 5 cm)
            _w(-1.0, 0.0, 1.5),  # u = 2 (rint 1.67), in front of the surface
            _w(1.0, 0.0, 3.0),  # u = 4: no foreground at its pixel
            _w(-100.0, 0.0, 3.0),  # outside the image
            _w(-1.0, 0.0, -3.0),  # behind the camera
            _w(-1.0, 10.0, 3.0),  # v = rint(2·10/3 + 2) = 9: below the image
        ]
    )
    np.testing.assert_array_equal(occ.hidden(pts), [True, False, False, False, False, False, False])


def test_hidden_undoes_the_cloud_scaling() -> None:
    depth = np.full((5, 7), np.inf)
    depth[:, :3] = 2.0
    c = np.array([0.2, 0.1, -2.5])
    pts = np.array([_w(-1.0, 0.0, 3.0), _w(-0.9, 0.0, 2.1), _w(0.6, 0.3, 2.6)])
    scaled = c + 1.2 * (pts - c)  # as the prepared cloud is scaled about its centroid
    plain = _map(depth, centroid=c).hidden(pts)
    np.testing.assert_array_equal(plain, [True, True, False])
    np.testing.assert_array_equal(_map(depth, scale=1.2, centroid=c).hidden(scaled), plain)
    # without undoing it, the second point (10 cm behind the surface) would be 2 cm behind
    assert not np.array_equal(_map(depth, centroid=c).hidden(scaled), plain)


def test_eq4_counts_hidden_vertices_as_explained() -> None:
    depth = np.full((5, 7), np.inf)
    depth[:, :3] = 2.0
    occ = _map(depth)
    cloud = np.array([_w(-1.0, 0.0, 2.0)])
    tree = cKDTree(cloud)
    hidden = _w(-1.0, 0.0, 3.0)  # 1 m behind the cloud point
    seen = _w(1.0, 0.0, 3.0)  # sqrt(2² + 1²) from it, over background
    corr = np.array([hidden, seen])
    assert mesh_to_cloud(corr, tree) == pytest.approx((1.0 + np.sqrt(5.0)) / 2)
    assert mesh_to_cloud(corr, tree, occ) == pytest.approx(np.sqrt(5.0) / 2)  # mean over both
    # eq. 5 is unchanged: the extremum's distance to the nearest vertex (1 m)
    assert hypothesis_score(corr, corr, cloud, tree, occ) == pytest.approx(np.sqrt(5.0) / 2 + 1.0)


def _seen_by(cloud: np.ndarray, f: float = 60.0, shape: tuple[int, int] = (60, 40)) -> OcclusionMap:
    """The occlusion map of a cloud seen by a pinhole camera (nearest depth per pixel)."""
    h, w = shape
    z = -cloud[:, 2]
    u = np.rint(f * cloud[:, 0] / z + (w - 1) / 2.0).astype(int)
    v = np.rint(-f * cloud[:, 1] / z + (h - 1) / 2.0).astype(int)
    ok = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    depth = np.full(shape, np.inf)
    np.minimum.at(depth, (v[ok], u[ok]), z[ok])
    return OcclusionMap(depth, f, f, (w - 1) / 2.0, (h - 1) / 2.0, cloud.mean(axis=0), 1.0, 0.05)


def test_refine_leaves_a_hand_behind_a_board_where_it_is(scene: Scene) -> None:
    # The body's front surface, but the left forearm is hidden behind a board held
    # 12 cm in front of it (the forearm's surface moved towards the camera): the board is
    # in the cloud, the forearm is not.  Started at the truth, the paper's local
    # optimisation pulls the forearm's facing vertices onto the board; leaving out what
    # the board hides, the hand stays.
    sk, model, th, front = scene.skeleton, scene.model, scene.theta_true, scene.cloud
    joints, _ = forward_kinematics(th, sk)
    h = JOINT_NAMES.index("left_hand")
    hand, wrist = joints[h], joints[JOINT_NAMES.index("left_wrist")]
    near = np.minimum(np.linalg.norm(front - hand, axis=1), np.linalg.norm(front - wrist, axis=1))
    cloud = np.concatenate([front[near >= 0.15], front[near < 0.15] + [0, 0, 0.12]])
    tree = cKDTree(cloud)
    occ = _seen_by(cloud)

    def hand_moved(theta: np.ndarray) -> float:
        return float(np.linalg.norm(forward_kinematics(theta, sk)[0][h] - hand))

    plain = refine(th, tree, cloud, model)
    aware = refine(th, tree, cloud, model, occlusion=occ)
    assert hand_moved(plain.theta) > 0.03  # measured: 8.5 cm
    assert hand_moved(aware.theta) < 0.01
    # the hidden vertices take no correspondence; the visible ones do as before
    assert aware.n_correspondences < plain.n_correspondences
    hidden = occ.hidden(model.skin(aware.theta))
    assert hidden.any() and not (aware.used & hidden).any()


def test_occlusion_parameters_are_validated() -> None:
    for name in ("vote_occlusion", "refine_occlusion"):
        with pytest.raises(ConfigError, match=name):
            TrackerLoopParams(**{name: 1})  # type: ignore[arg-type]
    for bad in (-0.01, math.nan, math.inf, True):
        with pytest.raises(ConfigError, match="occlusion_margin_m"):
            TrackerLoopParams(occlusion_margin_m=bad)
    assert TrackerLoopParams(occlusion_margin_m=0.0).occlusion_margin_m == 0.0


def test_refine_pulls_back_a_pose_that_slipped_behind_the_data(scene: Scene) -> None:
    # The whole body 10 cm behind its own surface: every facing vertex is hidden, which
    # says that the pose is wrong, not that another part hides it; the map is ignored
    # (MAX_HIDDEN_SHARE) and the pose comes forward as without it.
    model, th, cloud = scene.model, scene.theta_true, scene.cloud
    occ = _seen_by(cloud)
    start = th.copy()
    start[2] -= 0.1  # away from the camera (W looks along -Z)
    assert occ.hidden(model.skin(start)).mean() > 0.4
    res = refine(start, cKDTree(cloud), cloud, model, occlusion=occ)
    assert abs(res.theta[2] - th[2]) < 0.01
    assert res.n_correspondences > 0.3 * model.n_vertices


def test_the_compiled_terms_equal_eqs_4_and_5_and_the_data_term_to_the_bit(scene: Scene) -> None:
    """hypothesis_terms (one compiled pass, the tracker's) against the numpy-level
    functions, with and without the occlusion map, on a kd-tree and on a grid: the same
    floats, since the means are summed as numpy sums them."""
    rng = np.random.default_rng(3)
    cloud = scene.cloud
    occ = _seen_by(cloud)
    samples = data_samples(cloud, 256)
    extrema = cloud[rng.choice(cloud.shape[0], 20, replace=False)]
    for k in range(4):
        th = scene.theta_true + rng.normal(scale=0.05 * k, size=scene.theta_true.shape)
        verts = scene.full.skin(th)
        corr = verts[scene.model.vertex_ids]
        for tree in (cKDTree(cloud), CloudGrid(cloud)):
            for o in (None, occ):
                eq4 = mesh_to_cloud(corr, tree, o)
                fit, data = hypothesis_terms(
                    corr, verts, extrema, tree, o, samples_w=samples, data_cutoff_m=0.1
                )
                assert fit == eq4 + cloud_to_mesh(extrema, verts)
                assert data == data_to_mesh(samples, verts, 0.1)
                assert (
                    hypothesis_score(
                        corr, verts, extrema, tree, o, samples_w=samples, data_weight=3.0
                    )
                    == fit + 3.0 * data
                )
                no_data = hypothesis_terms(corr, verts, extrema, tree, o)
                assert no_data[0] == fit and math.isnan(no_data[1])
        # the map matters here: some vertices are hidden, so eq. 4 differs
        assert mesh_to_cloud(corr, cKDTree(cloud), occ) < mesh_to_cloud(corr, cKDTree(cloud))
