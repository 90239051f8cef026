"""The pose database built from the real CMU train/ files keeps its guarantees."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from posetrack.database.build import InputPoses
from posetrack.database.normalize import pose_distance
from posetrack.database.sampling import min_pairwise_distance, nearest_distances
from posetrack.database.store import PoseDatabase, read_database, write_database

pytestmark = [pytest.mark.realdata, pytest.mark.slow]


@pytest.fixture(scope="module")
def train_build(
    train_poses: InputPoses, train_db: PoseDatabase, tmp_path_factory: pytest.TempPathFactory
) -> tuple[PoseDatabase, InputPoses, Path]:
    """The database of train/ (read once per run, tests/realdata/conftest.py), its input
    poses and the database written to a file."""
    out = tmp_path_factory.mktemp("db") / "train.h5"
    write_database(train_db, out)
    return train_db, train_poses, out


def test_every_input_pose_is_covered(train_build: tuple[PoseDatabase, InputPoses, Path]) -> None:
    db, poses, _ = train_build
    # the MANIFEST frame total, and as many mirrored poses
    assert db.n_input_poses == poses.joints_m.shape[0] == 2 * 14_532
    assert db.mirror and db.n_input_mirrored == poses.n_mirrored == 14_532
    near = nearest_distances(poses.joints_m, db.joints_m)
    assert near.max() < db.threshold_m == 0.018
    assert near.max() == pytest.approx(db.coverage_m, abs=1e-12)


def test_selected_poses_are_apart(train_build: tuple[PoseDatabase, InputPoses, Path]) -> None:
    db, _, _ = train_build
    dmin, a, b = min_pairwise_distance(db.joints_m)
    assert dmin >= db.threshold_m
    assert pose_distance(db.joints_m[a], db.joints_m[b]) == pytest.approx(dmin)
    # a real reduction, and far more than a handful of poses; mirrors are about half
    assert 500 < db.size < db.n_input_poses / 4
    assert 0.4 < db.n_mirrored / db.size < 0.6


def test_normalised_frame(train_build: tuple[PoseDatabase, InputPoses, Path]) -> None:
    db, _, _ = train_build
    np.testing.assert_allclose(db.joints_m[:, 0], 0.0, atol=1e-12)  # pelvis at origin
    assert np.all(db.theta[:, 0:4] == 0.0)  # no root translation, no heading
    # facing +Z: the left hip is on +X for (nearly) every pose
    from posetrack.body.skeleton import JOINT_INDEX

    lh = db.joints_m[:, JOINT_INDEX["left_hip"]]
    assert np.mean(lh[:, 0] > 0) > 0.99
    # features are tip vertices of the posed mesh: hands farther out than the wrists
    feat = db.features_m.reshape(-1, 5, 3)
    wrist = db.joints_m[:, JOINT_INDEX["left_wrist"]]
    elbow = db.joints_m[:, JOINT_INDEX["left_elbow"]]
    assert np.median(np.linalg.norm(feat[:, 0] - elbow, axis=1)) > np.median(
        np.linalg.norm(wrist - elbow, axis=1)
    )


def test_kdtree_equals_brute_force_on_real_features(
    train_build: tuple[PoseDatabase, InputPoses, Path],
) -> None:
    _, _, path = train_build
    db = read_database(path)  # the kd-tree is built on load
    rng = np.random.default_rng(0)
    q = db.features_m[rng.choice(db.size, 50)] + rng.normal(scale=0.05, size=(50, 15))
    d, i = db.query(q, k=16)
    brute = np.linalg.norm(db.features_m[None] - q[:, None], axis=-1)
    np.testing.assert_allclose(d, np.sort(brute, axis=1)[:, :16], rtol=1e-12)
    np.testing.assert_allclose(np.take_along_axis(brute, i, axis=1), d, rtol=1e-12)


def test_provenance_hashes_every_input(train_build: tuple[PoseDatabase, InputPoses, Path]) -> None:
    db, _, _ = train_build
    inputs = db.provenance["inputs"]
    names = sorted(Path(x["path"]).name for x in inputs)
    assert len([n for n in names if n.endswith(".amc")]) == 13
    assert len([n for n in names if n.endswith(".asf")]) == 8
    assert all(len(x["sha256"]) == 64 for x in inputs)
    assert db.provenance["config"]["database"]["threshold_m"] == 0.018
