"""The database with mirrored poses: inputs, selection, features, the stored record."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from posetrack.body.mesh import build_mesh
from posetrack.body.mirror import MIRROR_JOINTS, mirror_joints, mirror_theta
from posetrack.body.skeleton import END_EFFECTORS, JOINT_INDEX, default_skeleton
from posetrack.body.skinning import skin
from posetrack.database.build import DatabaseParams, build_database, poses_from_motions
from posetrack.database.normalize import normalize_theta
from posetrack.database.sampling import min_pairwise_distance, nearest_distances
from posetrack.database.store import read_database, write_database
from posetrack.errors import ConfigError
from posetrack.mocap.procedural import ProceduralParams, write_procedural_set

THRESHOLD_M = 0.03


@pytest.fixture(scope="module")
def motions(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("motions")
    write_procedural_set(folder, ProceduralParams(fps=60.0, seconds=1.5), names=("wave", "kick"))
    return folder


def _cfg(mirror: bool) -> DatabaseParams:
    return DatabaseParams(threshold_m=THRESHOLD_M, mirror=mirror)


def test_mirror_is_on_by_default_and_validated() -> None:
    assert DatabaseParams().mirror is True
    with pytest.raises(ConfigError, match="mirror"):
        DatabaseParams(mirror=1)  # type: ignore[arg-type]


def test_input_set_holds_the_mirrored_poses(motions: Path) -> None:
    plain = poses_from_motions([motions], params=_cfg(False))
    both = poses_from_motions([motions], params=_cfg(True))
    n = plain.theta.shape[0]
    assert n == 180  # 2 motions x 90 frames
    assert both.theta.shape[0] == 2 * n and both.n_mirrored == n
    assert not both.mirrored[:n].any() and both.mirrored[n:].all()
    np.testing.assert_array_equal(both.theta[:n], plain.theta)
    np.testing.assert_array_equal(both.source_file[n:], plain.source_file)
    np.testing.assert_array_equal(both.source_frame[n:], plain.source_frame)
    # mirror then normalise = normalise then mirror (up to the sign of zero)
    np.testing.assert_array_equal(both.theta[n:], normalize_theta(mirror_theta(plain.theta)))
    assert np.all(both.theta[:, 0:4] == 0.0) and not np.signbit(both.theta[:, 0:4]).any()
    # the mirrored poses' joints are the reflected, left/right-swapped joints
    np.testing.assert_allclose(both.joints_m[n:], mirror_joints(plain.joints_m), atol=1e-12)


def test_database_covers_poses_and_mirrors(motions: Path) -> None:
    poses = poses_from_motions([motions], params=_cfg(False))
    db, stats = build_database([motions], params=_cfg(True), command="test")
    plain, _ = build_database([motions], params=_cfg(False), command="test")
    n = poses.theta.shape[0]
    assert db.mirror and db.n_input_poses == 2 * n and db.n_input_mirrored == n
    assert stats.n_input_mirrored == n and stats.n_selected_mirrored == db.n_mirrored
    assert 0 < db.n_mirrored < db.size
    assert plain.size < db.size and not plain.mirror and plain.n_mirrored == 0
    # every pose and every mirrored pose is within the threshold; selected ones are apart
    assert nearest_distances(poses.joints_m, db.joints_m).max() < THRESHOLD_M
    assert nearest_distances(mirror_joints(poses.joints_m), db.joints_m).max() < THRESHOLD_M
    assert min_pairwise_distance(db.joints_m)[0] >= THRESHOLD_M
    # a mirrored database pose is the mirror of the pose of its file and frame
    pairs = zip(poses.source_file, poses.source_frame, strict=True)
    key = {(f, int(k)): i for i, (f, k) in enumerate(pairs)}
    rows = np.flatnonzero(db.mirrored)
    orig = np.array([key[(db.source_file[r], int(db.source_frame[r]))] for r in rows])
    np.testing.assert_array_equal(db.theta[rows], normalize_theta(mirror_theta(poses.theta[orig])))
    np.testing.assert_allclose(db.joints_m[rows], mirror_joints(poses.joints_m[orig]), atol=1e-12)


def test_features_are_those_of_the_mirrored_theta(motions: Path) -> None:
    db, _ = build_database([motions], params=_cfg(True))
    skel = default_skeleton()
    mesh = build_mesh(skel)
    rows = np.flatnonzero(db.mirrored)
    tips = np.asarray(skin(db.theta[rows], skel, mesh, vertex_ids=db.end_effector_vertices))
    np.testing.assert_allclose(db.features_m[rows], tips.reshape(rows.size, 15), atol=1e-12)
    # and (the mesh being symmetric) the reflected, swapped features of the original pose
    orig = np.asarray(
        skin(mirror_theta(db.theta[rows]), skel, mesh, vertex_ids=db.end_effector_vertices)
    )
    ee = [JOINT_INDEX[e] for e in END_EFFECTORS]
    swap = [ee.index(MIRROR_JOINTS[k]) for k in ee]
    np.testing.assert_allclose(
        db.features_m[rows].reshape(-1, 5, 3), orig[:, swap] * [-1.0, 1.0, 1.0], atol=1e-9
    )


def test_mirror_record_round_trips(motions: Path, tmp_path: Path) -> None:
    db, _ = build_database([motions], params=_cfg(True), command="test")
    assert db.provenance["config"]["database"]["mirror"] is True
    path = tmp_path / "db.h5"
    write_database(db, path)
    with h5py.File(path) as h5:
        assert bool(h5.attrs["mirror"]) is True
        assert int(h5.attrs["n_input_mirrored"]) == db.n_input_mirrored
        assert int(h5.attrs["n_mirrored"]) == db.n_mirrored
        assert h5["mirrored"].shape == (db.size,)
    back = read_database(path)
    assert back.mirror and back.n_input_mirrored == db.n_input_mirrored
    np.testing.assert_array_equal(back.mirrored, db.mirrored)
