"""``posetrack track`` never overwrites a result silently, and says when nobody was there.

Issue 9, point 6 (one name per input, exclusive create, ``--overwrite``) and point 13
(the warning line for frames without a person; an all-zero depth sequence end to end).
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from posetrack_cli.main import cli

from posetrack.camera import camera_profile
from posetrack.database.build import DatabaseParams, build_database
from posetrack.database.store import write_database
from posetrack.io.result import ResultError, read_result, write_result
from posetrack.io.sequence import Sequence, write_sequence
from posetrack.mocap.procedural import ProceduralParams, write_procedural_set
from posetrack.synth.scene import SceneParams
from posetrack.synth.sensor import SensorParams
from posetrack.synth.suites import procedural_as_motion
from posetrack.synth.synthesize import SynthParams, synthesize


@pytest.fixture(scope="module")
def kick(tmp_path_factory: pytest.TempPathFactory) -> tuple[Sequence, Path, Path]:
    """(the sequence, its file, a database file)."""
    root = tmp_path_factory.mktemp("track_outputs")
    prm = SynthParams(actor_height_scale=1.0, actor_girth_scale=1.0, max_seconds=0.3)
    seq = synthesize(
        procedural_as_motion("kick"), camera_profile("sr4000"), prm, SensorParams().clean(),
        SceneParams(), name="kick",
    )  # fmt: skip
    seq_path = root / "kick.h5"
    write_sequence(seq, seq_path)
    motions = root / "motions"
    write_procedural_set(motions, ProceduralParams(seconds=1.0))
    db, _ = build_database([motions], params=DatabaseParams(threshold_m=0.08))
    db_path = root / "db.h5"
    write_database(db, db_path)
    return seq, seq_path, db_path


def _track(runner: CliRunner, *args: str | Path) -> tuple[int, str, str]:
    r = runner.invoke(cli, ["track", *map(str, args), "-q"])
    assert r.exception is None or isinstance(r.exception, SystemExit), r.exception
    return r.exit_code, r.stdout, r.stderr


def _lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.strip()]


def test_two_inputs_with_one_name_are_refused(
    kick: tuple[Sequence, Path, Path], tmp_path: Path, runner: CliRunner
) -> None:
    _, seq_path, db_path = kick
    other = tmp_path / "other"
    other.mkdir()
    shutil.copy(seq_path, other / "kick.h5")
    out = tmp_path / "res"
    code, _, err = _track(runner, seq_path, other / "kick.h5", "--db", db_path, "--out", out)
    assert code == 2
    (line,) = _lines(err)
    assert str(other / "kick.h5") in line and str(seq_path) in line
    assert "sequence name 'kick' is taken already" in line
    assert not out.exists()  # refused before anything was tracked


def test_a_second_run_into_one_out_is_refused_without_overwrite(
    kick: tuple[Sequence, Path, Path], tmp_path: Path, runner: CliRunner
) -> None:
    _, seq_path, db_path = kick
    out = tmp_path / "res"
    code, _, _ = _track(runner, seq_path, "--db", db_path, "--out", out)
    assert code == 0
    res = out / "kick.hybrid.h5"
    before = res.read_bytes()
    code, _, err = _track(runner, seq_path, "--db", db_path, "--out", out)
    assert code == 2
    (line,) = _lines(err)
    assert str(res) in line and "exists already" in line and "--overwrite" in line
    assert res.read_bytes() == before
    code, _, _ = _track(runner, seq_path, "--db", db_path, "--out", out, "--overwrite")
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == ["kick.hybrid.h5"]


def test_exclusive_create_fails_when_the_file_appears_meanwhile(
    kick: tuple[Sequence, Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _, seq_path, db_path = kick
    out = tmp_path / "res"
    code, _, _ = _track(CliRunner(), seq_path, "--db", db_path, "--out", out)
    assert code == 0
    res = read_result(out / "kick.hybrid.h5")
    target = tmp_path / "new" / "kick.hybrid.h5"
    real_link = os.link

    def link_after_another_writer(src: str | Path, dst: str | Path) -> None:
        Path(dst).write_bytes(b"another run")  # appears between the check and the link
        real_link(src, dst)

    monkeypatch.setattr(os, "link", link_after_another_writer)
    with pytest.raises(ResultError, match=r"kick\.hybrid\.h5: the result file exists already"):
        write_result(res, target, overwrite=False)
    assert target.read_bytes() == b"another run"
    assert [p.name for p in target.parent.iterdir()] == ["kick.hybrid.h5"]  # no temporary
    monkeypatch.undo()
    with pytest.raises(ResultError, match="exists already"):
        write_result(res, target, overwrite=False)
    write_result(res, target)  # the library default replaces
    assert read_result(target).n_frames == res.n_frames


def test_frames_without_a_person_are_warned_about(
    kick: tuple[Sequence, Path, Path], tmp_path: Path, runner: CliRunner
) -> None:
    seq, _, db_path = kick
    assert seq.depth_m is not None
    depth = seq.depth_m.copy()
    depth[:6] = 0.0  # six frames without any return
    path = tmp_path / "kick.h5"
    write_sequence(dataclasses.replace(seq, depth_m=depth), path)
    code, out, err = _track(runner, path, "--db", db_path, "--out", tmp_path / "res")
    assert code == 0
    assert "9 frames, 3 tracked" in out
    (line,) = _lines(err)
    assert (
        line == f"warning: {tmp_path / 'res' / 'kick.hybrid.h5'}: no person found in 6 of 9 frames"
    )


# the tracker itself warns (numpy "Mean of empty slice") when no frame has a person; that is
# the tracker's business (posetrack/tracking/tracker.py), not what this test is about
@pytest.mark.filterwarnings("ignore:Mean of empty slice:RuntimeWarning")
def test_all_zero_depth_tracks_nothing_and_reports_no_error_figure(
    kick: tuple[Sequence, Path, Path], tmp_path: Path, runner: CliRunner
) -> None:
    seq, _, db_path = kick
    assert seq.depth_m is not None
    path = tmp_path / "zero.h5"
    write_sequence(dataclasses.replace(seq, depth_m=np.zeros_like(seq.depth_m)), path)
    code, _, err = _track(runner, path, "--db", db_path, "--out", tmp_path / "res")
    assert code == 0
    assert "no person found in 9 of 9 frames" in err
    r = runner.invoke(cli, ["evaluate", str(tmp_path / "res"), "--out", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.output
    assert "n/a (no frame tracked)" in r.stdout  # it printed 3423 mm before
    ov = json.loads((tmp_path / "rep" / "report.json").read_text())["overall"]
    assert ov["mean_error_mm"] is None and ov["tracked_share"] == 0.0
    assert (ov["n_frames"], ov["n_untracked"], ov["n_no_person"]) == (9, 9, 9)
