"""Coverage of motions by a database: exact nearest distances and their summary."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from posetrack.body.skeleton import N_DOF, BodyShape, default_skeleton
from posetrack.database.coverage import coverage_of_joints, motion_coverage
from posetrack.database.store import PoseDatabase
from posetrack.errors import MocapFormatError


def _db(joints: np.ndarray, mirrored: np.ndarray | None = None) -> PoseDatabase:
    s = joints.shape[0]
    return PoseDatabase(
        joints_m=joints,
        features_m=np.zeros((s, 15)),
        theta=np.zeros((s, N_DOF)),
        source_file=np.array(["a.bvh"] * s),
        source_frame=np.arange(s, dtype=np.int64) + 1,
        select_dist_m=np.full(s, np.inf),
        threshold_m=0.018,
        model_bone_lengths_m=default_skeleton().bone_lengths_m,
        body_shape=BodyShape(),
        end_effector_vertices=np.arange(5, dtype=np.int64),
        n_input_poses=s,
        coverage_m=0.0,
        mirror=mirrored is not None,
        mirrored=mirrored if mirrored is not None else np.zeros(s, dtype=bool),
    )


def test_hand_made_distances_and_summary() -> None:
    # two database poses 1 m apart along x; query poses shifted rigidly from pose 0 by
    # 0, 10, 20, 30 mm along y: each joint moves by that much, so d_P is exactly that
    base = default_skeleton().rest_joints()
    x = np.array([1.0, 0.0, 0.0])
    db = _db(np.stack([base, base + x]), mirrored=np.array([False, True]))
    shift = np.array([0.0, 0.01, 0.02, 0.03])
    q = base[None] + shift[:, None, None] * np.array([0.0, 1.0, 0.0])
    q = np.concatenate([q, (base + 0.99 * x)[None]])  # nearest: the mirrored one
    c = coverage_of_joints(db, q, "q.bvh")
    np.testing.assert_allclose(c.distance_m, [0.0, 0.01, 0.02, 0.03, 0.01], atol=1e-15)
    assert c.nearest.tolist() == [0, 0, 0, 0, 1]
    s = c.summary()
    assert s["file"] == "q.bvh" and s["frames"] == 5
    # mm: [0, 10, 20, 30, 10]; sorted [0, 10, 10, 20, 30]
    assert s["mean_mm"] == pytest.approx(14.0)
    assert s["median_mm"] == pytest.approx(10.0)
    assert s["p90_mm"] == pytest.approx(26.0)  # rank 3.6: 20 + 0.6 * 10
    assert s["p95_mm"] == pytest.approx(28.0)  # rank 3.8
    assert s["max_mm"] == pytest.approx(30.0)
    assert s["threshold_mm"] == pytest.approx(18.0)
    assert s["within_threshold"] == pytest.approx(3 / 5)  # 0, 10, 10 are below 18
    assert s["nearest_mirrored"] == pytest.approx(1 / 5)


def test_bad_inputs(tmp_path: Path) -> None:
    db = _db(default_skeleton().rest_joints()[None])
    with pytest.raises(ValueError, match="F >= 1"):
        coverage_of_joints(db, np.zeros((0, 20, 3)), "x")
    with pytest.raises(MocapFormatError, match="no such file"):
        motion_coverage(db, [tmp_path / "missing.amc"])
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT\n")
    with pytest.raises(MocapFormatError, match=r"bad\.bvh"):
        motion_coverage(db, [bad])
