"""Error floors (posetrack.evaluation.floors): hidden end effectors on hand-made frames,
and the floors of a rendered procedural sequence whose poses the database holds."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial import cKDTree

from posetrack.body.skeleton import JOINT_NAMES
from posetrack.camera import camera_profile
from posetrack.database.store import PoseDatabase
from posetrack.evaluation.floors import FLOORS, effectors_hidden, effectors_lost, sequence_floors
from posetrack.io.sequence import Sequence

LH, RH, LF, RF, HD = (
    JOINT_NAMES.index(n) for n in ("left_hand", "right_hand", "left_foot", "right_foot", "head")
)


def _joints(points: dict[int, tuple[float, float, float]]) -> np.ndarray:
    j = np.tile(np.array([0.0, 0.0, 1.5]), (1, 20, 1))
    for i, p in points.items():
        j[0, i] = p
    return j


def test_hidden_effectors_on_a_wall_z_depth() -> None:
    cam = camera_profile("kinect1")
    assert cam.depth_kind == "z"
    depth = np.full((1, *cam.shape), 2.0)
    j = _joints(
        {
            LH: (0.0, 0.0, 3.0),  # 1 m behind the wall at its pixel: hidden
            RH: (10.0, 0.0, 2.0),  # outside the image: hidden
            LF: (0.2, 0.1, 2.5),  # behind, but the pixel has no return: not hidden
            RF: (0.0, 0.3, 2.1),  # 10 cm behind the wall: within the margin
            HD: (0.0, -0.3, 1.9),  # in front of the wall
        }
    )
    u = cam.fx * 0.2 / 2.5 + cam.cx
    v = cam.fy * 0.1 / 2.5 + cam.cy
    depth[0, round(v), round(u)] = 0.0
    got = effectors_hidden(j, depth, cam, margin_m=0.15)
    assert got.tolist() == [[True, True, False, False, False]]
    # a smaller margin: the foot 10 cm behind the wall is hidden too
    assert effectors_hidden(j, depth, cam, margin_m=0.05).tolist() == [
        [True, True, False, True, False]
    ]


def test_lost_effectors_are_the_visible_ones_without_a_cloud_point_near() -> None:
    eff = np.array(
        [[0.0, 0.0, -2.0], [0.5, 0.0, -2.0], [0.0, -0.9, -2.0], [0.2, -0.9, -2.0], [0, 0.7, -2]]
    )
    cloud = np.array([[0.0, 0.0, -1.95], [0.5, 0.0, -2.11], [0.0, -0.9, -2.0]])
    tree = cKDTree(cloud)
    visible = np.array([True, True, True, True, False])
    # LH 5 cm from a point, RH 11 cm, LF on one, RF 20 cm, head hidden (no point either)
    assert effectors_lost(eff, tree, visible).tolist() == [False, True, False, True, False]
    assert effectors_lost(eff, tree, visible, radius_m=0.15).tolist() == [
        False, False, False, True, False,
    ]  # fmt: skip
    # an empty cloud loses every visible effector
    assert effectors_lost(eff, cKDTree(np.zeros((0, 3))), visible).tolist() == [
        True, True, True, True, False,
    ]  # fmt: skip


def test_hidden_effectors_radial_depth_off_axis() -> None:
    cam = camera_profile("sr4000")
    assert cam.depth_kind == "radial"
    # a sphere of radius 2 m about the camera: the radial depth is 2 everywhere
    depth = np.full((1, *cam.shape), 2.0)
    d = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])  # off-axis ray
    j = _joints(
        {
            LH: tuple(2.5 * d),
            RH: tuple(2.1 * d),
            LF: tuple(1.5 * d),
            RF: tuple(1.5 * d),
            HD: tuple(1.5 * d),
        }
    )
    # z of the point at 2.1 m along the ray is 1.87 m: an error that compared z with the
    # radial depth would call it visible, and the one at 2.5 m (z 2.23) nearly so
    assert effectors_hidden(j, depth, cam, margin_m=0.15).tolist() == [
        [True, False, False, False, False]
    ]


@pytest.mark.slow  # renders and refines a sequence: about 8 s here
def test_floors_of_a_sequence_the_database_holds(clean_walk: tuple[PoseDatabase, Sequence]) -> None:
    db, seq = clean_walk
    fl = sequence_floors(seq, db)
    f = seq.frame_times_s.shape[0]
    assert set(fl.errors_m) == set(FLOORS)
    assert all(v.shape == (f,) for v in fl.errors_m.values())
    assert fl.effector_hidden.shape == (f, 5)
    e = {k: v[np.isfinite(v)] for k, v in fl.errors_m.items()}
    assert all(v.size >= f - 1 for v in e.values())  # every frame has a person
    # the actor has the model's own bones: the fit is exact to IK precision
    assert e["fit"].max() < 0.005
    # every pose of the motion lies within the greedy threshold of a database pose
    assert e["database_nearest"].max() <= db.threshold_m + 0.005
    # refinement from the truth stays near it; from the previous frame it costs more
    # measured: fit 0.0, refine_truth 1.8, refine_previous 8.5, database_nearest 7.9,
    # refine_database 6.4 mm
    assert e["refine_truth"].mean() < 0.01  # a clean frame of the model's own shape
    assert e["refine_previous"].mean() > e["refine_truth"].mean()
    # the nearest database pose, placed at the truth and refined, is as good as the truth
    assert abs(e["refine_database"].mean() - e["refine_truth"].mean()) < 0.01
    s = fl.summary()
    assert s["n_frames"] == f
    assert s["refine_truth_mm"] == pytest.approx(e["refine_truth"].mean() * 1e3)
    # a walk seen from the front: hands and head are visible in nearly every frame
    assert fl.effector_hidden[:, [0, 1, 4]].mean() < 0.1
    # and a clean sensor keeps them in the cloud
    assert fl.effector_lost.shape == (f, 5)
    assert not (fl.effector_lost & fl.effector_hidden).any()
    assert s["visible_hand_lost_share"] < 0.05


@pytest.mark.slow
def test_floors_need_ground_truth(clean_walk: tuple[PoseDatabase, Sequence]) -> None:
    db, seq = clean_walk
    gt = ("markers_cam", "marker_visible", "marker_vertex", "marker_names", "joints_cam", "theta")
    bare = dataclasses.replace(
        seq,
        origin="imported",
        camera_rotation=None,
        camera_translation_m=None,
        **dict.fromkeys(gt),
    )
    with pytest.raises(ValueError, match="ground-truth joints"):
        sequence_floors(bare, db)
