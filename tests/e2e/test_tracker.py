"""The tracker end to end on sequences the simulator renders from procedural motions."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from posetrack_cli.main import cli

from posetrack.camera import camera_profile
from posetrack.database.build import DatabaseParams, build_database
from posetrack.database.store import PoseDatabase
from posetrack.io.result import STAGES, read_result
from posetrack.io.sequence import Sequence, write_sequence
from posetrack.mocap.procedural import ProceduralParams, write_procedural_set
from posetrack.synth.scene import SceneParams
from posetrack.synth.sensor import SensorParams
from posetrack.synth.suites import procedural_as_motion
from posetrack.synth.synthesize import SynthParams, synthesize
from posetrack.tracking.tracker import TrackerParams, track_sequence

# over 5 s each on this machine (module fixtures that render and track)
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def proc_db(tmp_path_factory: pytest.TempPathFactory) -> tuple[PoseDatabase, Path]:
    folder = tmp_path_factory.mktemp("motions")
    write_procedural_set(folder, ProceduralParams(seconds=8.0))
    db, _ = build_database([folder], params=DatabaseParams(threshold_m=0.02))
    from posetrack.database.store import write_database

    path = folder / "db.h5"
    write_database(db, path)
    return db, path


def _own_shape_clean(name: str, motion: str, seconds: float) -> Sequence:
    prm = SynthParams(actor_height_scale=1.0, actor_girth_scale=1.0, max_seconds=seconds)
    cam = camera_profile("sr4000")
    return synthesize(
        procedural_as_motion(motion), cam, prm, SensorParams().clean(), SceneParams(), name=name
    )


def _marker_error_m(res: object, seq: Sequence) -> np.ndarray:
    e = np.linalg.norm(res.markers_cam - seq.markers_cam, axis=-1)  # type: ignore[attr-defined]
    vis = seq.marker_visible
    assert vis is not None
    return np.array([e[k][vis[k]].mean() for k in range(e.shape[0])])


def test_hybrid_tracks_a_clean_sequence(proc_db: tuple[PoseDatabase, Path], tmp_path: Path) -> None:
    db, _ = proc_db
    seq = _own_shape_clean("wave", "wave", 3.0)
    path = tmp_path / "wave.h5"
    write_sequence(seq, path)
    res = track_sequence(path, db, TrackerParams())
    err = _marker_error_m(res, seq)
    assert res.tracked.all()
    # measured 22 mm; local optimisation alone drifts to about 48 mm on this sequence
    assert np.mean(err) < 0.035
    assert res.timing_ms.shape == (seq.frame_times_s.size, len(STAGES))
    assert set(np.unique(res.winner)) <= {0, 1}
    assert np.isfinite(res.vote_m[1:]).all()


def test_empty_frames_are_skipped_and_tracking_resumes(
    proc_db: tuple[PoseDatabase, Path], tmp_path: Path
) -> None:
    db, _ = proc_db
    seq = _own_shape_clean("jacks", "jacks", 3.0)
    depth = seq.depth_m.copy()  # type: ignore[union-attr]
    gap = slice(40, 50)
    depth[gap] = seq.background_m  # nobody in front of the camera for 10 frames
    depth[45, 10:20, 10:20] = np.nan  # and a frame with bad values
    depth[45] = np.nan_to_num(depth[45], nan=0.0)
    seq2 = dataclasses.replace(seq, depth_m=depth)
    path = tmp_path / "gap.h5"
    write_sequence(seq2, path)
    res = track_sequence(path, db, TrackerParams())
    assert not res.tracked[gap].any()
    assert res.tracked[: gap.start].all() and res.tracked[gap.stop :].all()
    # the previous pose is kept during the gap
    np.testing.assert_array_equal(res.theta[gap], np.repeat(res.theta[gap.start - 1][None], 10, 0))
    err = _marker_error_m(res, seq)
    bound = 0.05  # measured about 35 mm before the gap
    assert np.mean(err[: gap.start]) < bound
    # back under the bound within 10 frames after the person returns
    assert np.mean(err[gap.stop + 10 :]) < bound


def test_modes_and_cli(
    proc_db: tuple[PoseDatabase, Path], tmp_path: Path, runner: CliRunner
) -> None:
    _, db_path = proc_db
    seq = _own_shape_clean("kick", "kick", 1.0)
    path = tmp_path / "kick.h5"
    write_sequence(seq, path)
    out = tmp_path / "res"
    for mode in ("hybrid", "local", "db"):
        r = runner.invoke(
            cli, ["track", str(path), "--db", str(db_path), "--out", str(out), "--mode", mode, "-q"]
        )
        assert r.exit_code == 0, r.output
    r = runner.invoke(
        cli,
        ["track", str(path), "--db", str(db_path), "--out", str(out), "--resolution", "half", "-q"],
    )
    assert r.exit_code == 0, r.output
    names = sorted(p.name for p in out.glob("*.h5"))
    assert names == ["kick.db.h5", "kick.hybrid.h5", "kick.hybrid.half.h5", "kick.local.h5"]
    db_only = read_result(out / "kick.db.h5")
    assert (db_only.winner == 1).all()
    local = read_result(out / "kick.local.h5")
    assert (local.winner[1:] == 0).all()  # the database initialises the first frame only
    hyb = read_result(out / "kick.hybrid.h5")
    assert hyb.provenance["command"].startswith("posetrack track ")
    assert hyb.config["tracker"]["mode"] == "hybrid"
    assert hyb.markers_cam.shape == seq.markers_cam.shape  # type: ignore[union-attr]
    r = runner.invoke(cli, ["track", str(db_path), "--db", str(db_path), "--out", str(out)])
    assert r.exit_code == 2 and "db.h5" in r.output


@pytest.mark.parametrize("height", [1.0, 1.1])
def test_cloud_scale_estimate_matches_the_actors_height(
    proc_db: tuple[PoseDatabase, Path], tmp_path: Path, height: float
) -> None:
    from posetrack.io.sequence import SequenceReader
    from posetrack.tracking.tracker import estimate_cloud_scale

    db, _ = proc_db
    prm = SynthParams(actor_height_scale=height, actor_girth_scale=1.0, max_seconds=2.0)
    seq = synthesize(
        procedural_as_motion("wave"), camera_profile("sr4000"), prm, SensorParams().clean(),
        SceneParams(), name="w",
    )  # fmt: skip
    path = tmp_path / "w.h5"
    write_sequence(seq, path)
    with SequenceReader(path) as reader:
        s = estimate_cloud_scale(reader, db, TrackerParams.of(auto_scale=True))
    assert s == pytest.approx(1.0 / height, rel=0.03)
