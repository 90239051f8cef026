"""``posetrack evaluate`` refuses what it cannot score right, and says what is missing.

Issue 9, points 1-4 and 12-13 (report side).  The results are made by hand from the
ground truth of small rendered sequences (every tracked marker and joint a known
distance off), so that each figure of the report is known exactly; one is tracked for
real, from a folder of its own, for the path checks.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
from click.testing import CliRunner, Result
from posetrack_cli.main import cli

from posetrack.body.skeleton import N_DOF
from posetrack.camera import camera_profile
from posetrack.database.build import DatabaseParams, build_database
from posetrack.database.store import write_database
from posetrack.io.result import STAGES, TrackResult, read_result, write_result
from posetrack.io.sequence import Sequence, read_sequence, write_sequence
from posetrack.mocap.procedural import ProceduralParams, write_procedural_set
from posetrack.provenance import make_provenance
from posetrack.synth.scene import SceneParams
from posetrack.synth.sensor import SensorParams
from posetrack.synth.suites import procedural_as_motion
from posetrack.synth.synthesize import SynthParams, synthesize

SECONDS = 0.3  # 9 frames at the SR4000's 30 fps


def _render(name: str, motion: str, seed: int = 0) -> Sequence:
    prm = SynthParams(actor_height_scale=1.0, actor_girth_scale=1.0, max_seconds=SECONDS, seed=seed)
    return synthesize(
        procedural_as_motion(motion), camera_profile("sr4000"), prm, SensorParams(),
        SceneParams(), name=name,
    )  # fmt: skip


def fake_result(
    seq_path: Path,
    *,
    mode: str = "hybrid",
    offset_m: float = 0.01,
    tracked: np.ndarray | None = None,
    n_points: np.ndarray | None = None,
    untracked_offset_m: float = 1.0,
) -> TrackResult:
    """A result whose tracked markers and joints are all ``offset_m`` off along x.

    Untracked frames are ``untracked_offset_m`` off (what averaging them would add).
    """
    seq = read_sequence(seq_path, load_depth=False)
    f = seq.n_frames
    trk = np.ones(f, dtype=bool) if tracked is None else tracked
    off = np.where(trk, offset_m, untracked_offset_m)[:, None, None] * np.array([1.0, 0.0, 0.0])
    assert seq.markers_cam is not None and seq.joints_cam is not None
    pts = 1000 * trk.astype(np.int64) if n_points is None else n_points
    return TrackResult(
        sequence_name=seq.name,
        sequence_file=str(seq_path),
        mode=mode,
        resolution="full",
        theta=np.zeros((f, N_DOF)),
        joints_cam=seq.joints_cam + off,
        markers_cam=np.nan_to_num(seq.markers_cam) + off,
        winner=np.where(trk, 1, -1).astype(np.int8),
        vote_m=np.zeros((f, 2)),
        extrema_cam=np.full((f, 20, 3), np.nan),
        tracked=trk,
        timing_ms=np.ones((f, len(STAGES))),
        extra={"n_points": np.asarray(pts, dtype=np.int64)},
        config={"tracker": {"mode": mode, "min_points": 150}},
        provenance=make_provenance(command="test", config={}, inputs=[seq_path]),
    )


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Sequences kick and wave (seed 0) and a database, in a folder of their own."""
    root = tmp_path_factory.mktemp("checks")
    seqs = root / "seqs"
    seqs.mkdir()
    write_sequence(_render("kick", "kick"), seqs / "kick.h5")
    write_sequence(_render("wave", "wave"), seqs / "wave.h5")
    motions = root / "motions"
    write_procedural_set(motions, ProceduralParams(seconds=1.0))
    db, _ = build_database([motions], params=DatabaseParams(threshold_m=0.08))
    write_database(db, root / "db.h5")
    return {"root": root, "kick": seqs / "kick.h5", "wave": seqs / "wave.h5", "db": root / "db.h5"}


@pytest.fixture(scope="module")
def tracked_here(data: dict[str, Path]) -> Path:
    """kick tracked for real by `posetrack track seqs/kick.h5 ... --out res`, run in root."""
    old = Path.cwd()
    os.chdir(data["root"])
    try:
        r = CliRunner().invoke(
            cli, ["track", "seqs/kick.h5", "--db", "db.h5", "--out", "res", "-q"]
        )
    finally:
        os.chdir(old)
    assert r.exit_code == 0, r.output
    return data["root"] / "res" / "kick.hybrid.h5"


def _evaluate(runner: CliRunner, *args: str | Path) -> Result:
    return runner.invoke(cli, ["evaluate", *map(str, args)])


def _one_error_line(r: Result) -> str:
    assert r.exit_code == 2, r.output
    assert r.exception is None or isinstance(r.exception, SystemExit), r.exception
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.output
    return lines[0]


@pytest.fixture()
def chdir_tmp(tmp_path: Path) -> Iterator[Path]:
    old = Path.cwd()
    os.chdir(tmp_path)
    try:
        yield tmp_path
    finally:
        os.chdir(old)


# --- point 1: the sequence a result was tracked on ----------------------------------------


def test_a_re_rendered_sequence_is_refused_unless_allowed(
    data: dict[str, Path], tmp_path: Path, runner: CliRunner
) -> None:
    seq = tmp_path / "kick.h5"
    shutil.copy(data["kick"], seq)
    res = tmp_path / "kick.hybrid.h5"
    write_result(fake_result(seq), res)  # tracked on seed 0
    write_sequence(_render("kick", "kick", seed=1), seq)  # synth ... --seed 1, same name
    assert read_sequence(seq, load_depth=False).n_frames == read_result(res).n_frames

    line = _one_error_line(_evaluate(runner, res, "--out", tmp_path / "rep"))
    assert str(res) in line and str(seq) in line and "SHA-256" in line
    assert "--allow-changed-sequence" in line
    assert not (tmp_path / "rep").exists()

    r = _evaluate(runner, res, "--out", tmp_path / "rep", "--allow-changed-sequence")
    assert r.exit_code == 0, r.output
    rep = json.loads((tmp_path / "rep" / "report.json").read_text())
    assert len(rep["warnings"]) == 1 and "changed since it was tracked" in rep["warnings"][0]
    assert "changed since it was tracked" in r.stderr
    assert rep["inputs"][0]["sequence_verified"] is False
    assert "## Warnings" in (tmp_path / "rep" / "report.md").read_text()


# --- point 2: relative paths, and moved sequences -----------------------------------------


def test_a_result_resolves_its_sequence_from_another_folder(
    tracked_here: Path, data: dict[str, Path], chdir_tmp: Path, runner: CliRunner
) -> None:
    r = _evaluate(runner, tracked_here, "--out", "rep")  # from chdir_tmp, not root
    assert r.exit_code == 0, r.output
    res = read_result(tracked_here)
    assert res.sequence_file == "seqs/kick.h5"  # as given, relative to where track ran
    assert res.sequence_file_rel == os.path.join("..", "seqs", "kick.h5")
    assert res.recorded_sequence_sha256 is not None
    rep = json.loads((chdir_tmp / "rep" / "report.json").read_text())
    assert Path(rep["inputs"][0]["sequence_file"]).resolve() == data["kick"].resolve()
    assert rep["inputs"][0]["sequence_verified"] is True
    assert rep["warnings"] == []


def test_moved_sequences_are_found_by_hash_with_sequences_dir(
    tracked_here: Path, data: dict[str, Path], chdir_tmp: Path, runner: CliRunner
) -> None:
    res_dir = chdir_tmp / "moved_results"
    res_dir.mkdir()
    moved = res_dir / tracked_here.name
    shutil.copy(tracked_here, moved)  # its relative path now points nowhere
    elsewhere = chdir_tmp / "elsewhere"
    elsewhere.mkdir()
    write_sequence(_render("kick", "kick", seed=1), elsewhere / "kick.h5")  # a decoy
    shutil.copy(data["kick"], elsewhere / "renamed.h5")  # the tracked bytes

    line = _one_error_line(_evaluate(runner, moved, "--out", "rep0"))
    assert "does not exist" in line and "seqs/kick.h5" in line

    r = _evaluate(runner, moved, "--out", "rep", "--sequences", elsewhere)
    assert r.exit_code == 0, r.output
    rep = json.loads((chdir_tmp / "rep" / "report.json").read_text())
    assert rep["inputs"][0]["sequence_file"] == str(elsewhere / "renamed.h5")
    assert rep["inputs"][0]["sequence_verified"] is True


# --- point 3: incomplete inputs -------------------------------------------------------------


def test_combined_row_only_over_sequences_every_mode_has(
    data: dict[str, Path], tmp_path: Path, runner: CliRunner
) -> None:
    res = tmp_path / "res"
    write_result(fake_result(data["kick"], offset_m=0.010), res / "kick.hybrid.h5")
    write_result(fake_result(data["wave"], offset_m=0.030), res / "wave.hybrid.h5")
    write_result(fake_result(data["kick"], mode="local", offset_m=0.020), res / "kick.local.h5")
    out = tmp_path / "rep"
    r = _evaluate(runner, res, "--out", out)
    assert r.exit_code == 0, r.output
    rep = json.loads((out / "report.json").read_text())
    ab = rep["ablation"]
    # local over kick only: hybrid's COMBINED must be over kick only too (not kick + wave)
    assert ab["combined"]["local"] == pytest.approx(20.0)
    assert ab["combined"]["hybrid"] == pytest.approx(10.0)
    assert ab["combined_sequences"] == ["kick"] and ab["excluded_sequences"] == ["wave"]
    # the hybrid mode's own figure stays over both of its sequences
    assert 10.0 < rep["modes"]["hybrid"]["overall"]["mean_error_mm"] < 30.0
    assert rep["complete"] is False
    assert rep["missing"] == [
        {
            "sequence": "wave",
            "mode": "local",
            "resolution": "full",
            "reason": "no local/full result",
        }
    ]
    assert "incomplete inputs: wave: no local/full result" in r.stderr
    assert "## Incomplete inputs" in (out / "report.md").read_text()

    r = _evaluate(runner, res, "--out", tmp_path / "rep2", "--strict")
    assert r.exit_code == 3, r.output
    assert (tmp_path / "rep2" / "report.json").is_file()  # written all the same
    assert len([ln for ln in r.stderr.splitlines() if ln.strip()]) == 2


def test_a_sequence_of_suite_json_without_file_is_reported(
    data: dict[str, Path], tmp_path: Path, runner: CliRunner
) -> None:
    suite = tmp_path / "suite"
    suite.mkdir()
    shutil.copy(data["kick"], suite / "kick.h5")  # wave.h5 never got written
    manifest = {
        "kind": "posetrack-synth-manifest",
        "suite": "test",
        "sequences": [{"name": "kick", "file": "kick.h5"}, {"name": "wave", "file": "wave.h5"}],
    }
    (suite / "suite.json").write_text(json.dumps(manifest))
    res = tmp_path / "kick.hybrid.h5"
    write_result(fake_result(suite / "kick.h5"), res)
    r = _evaluate(runner, res, "--out", tmp_path / "rep")
    assert r.exit_code == 0, r.output
    rep = json.loads((tmp_path / "rep" / "report.json").read_text())
    assert [m["sequence"] for m in rep["missing"]] == ["wave"]
    assert "suite.json" in rep["missing"][0]["reason"] and "wave.h5" in rep["missing"][0]["reason"]
    assert "wave" in r.stderr
    r = _evaluate(runner, res, "--out", tmp_path / "rep2", "--strict")
    assert r.exit_code == 3, r.output


def test_complete_inputs_are_complete(
    data: dict[str, Path], tmp_path: Path, runner: CliRunner
) -> None:
    res = tmp_path / "res"
    for mode in ("hybrid", "local"):
        write_result(fake_result(data["kick"], mode=mode), res / f"kick.{mode}.h5")
    r = _evaluate(runner, res, "--out", tmp_path / "rep", "--strict")
    assert r.exit_code == 0, r.output
    rep = json.loads((tmp_path / "rep" / "report.json").read_text())
    assert rep["complete"] is True and rep["missing"] == []
    assert (
        rep["ablation"]["combined"]["hybrid"] == rep["modes"]["hybrid"]["overall"]["mean_error_mm"]
    )
    assert rep["schema_version"] == 2 and rep["kind"] == "posetrack-evaluation"


# --- point 4 and 13: degenerate results -----------------------------------------------------


def test_an_unknown_mode_is_refused(
    data: dict[str, Path], tmp_path: Path, runner: CliRunner
) -> None:
    res = tmp_path / "kick.hybird.h5"
    write_result(fake_result(data["kick"], mode="hybird"), res)
    line = _one_error_line(_evaluate(runner, res, "--out", tmp_path / "rep"))
    assert str(res) in line and "attribute 'mode' is 'hybird'" in line
    assert not (tmp_path / "rep").exists()


@pytest.mark.parametrize(
    ("dataset", "frame", "needle"),
    [("joints", 3, "dataset 'joints' holds NaN in a tracked frame"),
     ("markers", 2, "dataset 'markers' holds NaN for marker 5 in a tracked frame")],
)  # fmt: skip
def test_nan_in_a_tracked_frame_is_refused(
    data: dict[str, Path], tmp_path: Path, runner: CliRunner, dataset: str, frame: int, needle: str
) -> None:
    r0 = fake_result(data["kick"])
    arr = (r0.joints_cam if dataset == "joints" else r0.markers_cam).copy()
    arr[frame, 5] = np.nan
    key = "joints_cam" if dataset == "joints" else "markers_cam"
    res = tmp_path / "kick.hybrid.h5"
    write_result(dataclasses.replace(r0, **{key: arr}), res)
    line = _one_error_line(_evaluate(runner, res, "--out", tmp_path / "rep"))
    assert f"{res} (frame {frame}): {needle}" in line


def test_a_marker_nan_in_every_frame_is_refused_where_the_sequence_has_its_vertex(
    data: dict[str, Path], tmp_path: Path, runner: CliRunner
) -> None:
    r0 = fake_result(data["kick"])
    markers = r0.markers_cam.copy()
    markers[:, 0] = np.nan  # dropped from the mean before
    res = tmp_path / "kick.hybrid.h5"
    write_result(dataclasses.replace(r0, markers_cam=markers), res)
    seq = read_sequence(data["kick"], load_depth=False)
    assert seq.marker_vertex is not None and seq.marker_vertex[0] >= 0
    assert seq.marker_names is not None
    line = _one_error_line(_evaluate(runner, res, "--out", tmp_path / "rep"))
    assert f"(frame 0): marker '{seq.marker_names[0]}' is NaN in a tracked frame" in line


def test_untracked_frames_are_counted_not_averaged(
    data: dict[str, Path], tmp_path: Path, runner: CliRunner
) -> None:
    tracked = np.array([False, False, False, True, True, True, True, True, True])
    n_points = np.array([0, 40, 900, 1000, 1000, 1000, 1000, 1000, 1000])  # frame 2: a person
    res = tmp_path / "kick.hybrid.h5"
    write_result(fake_result(data["kick"], tracked=tracked, n_points=n_points), res)
    r = _evaluate(runner, res, "--out", tmp_path / "rep")
    assert r.exit_code == 0, r.output
    rep = json.loads((tmp_path / "rep" / "report.json").read_text())
    ov = rep["overall"]
    # eq. 7 over the six tracked frames only: every one of their markers is 10 mm off
    # (the untracked frames are 1 m off and would have pulled it to several hundred mm)
    assert ov["mean_error_mm"] == pytest.approx(10.0)
    assert ov["joint_mean_error_mm"] == pytest.approx(10.0)
    assert ov["worst_frame"]["error_mm"] == pytest.approx(10.0)
    assert (ov["n_frames"], ov["n_tracked"], ov["n_untracked"], ov["n_no_person"]) == (9, 6, 3, 2)
    assert ov["tracked_share"] == pytest.approx(6 / 9)
    frame_err = rep["sequences"]["kick"]["metrics"]["marker_error"]["frame_error_mm"]
    assert frame_err[:3] == [None, None, None]
    assert "over the tracked frames: 6 of 9" in r.stdout
    with open(tmp_path / "rep" / "per_sequence.csv", encoding="utf-8") as fh:
        header = next(ln for ln in fh if not ln.startswith("#")).strip().split(",")
    assert header[:4] == ["mode", "resolution", "sequence", "mean_error_mm"]
    assert header[4] == "tracked_share" and {"n_untracked", "n_no_person"} <= set(header)
    # 9 frames: too short to judge alone (issue 8.6), said in report.json and report.md
    assert rep["sequences"]["kick"]["short"] is True
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "Short sequences (fewer than 30 frames" in md and "kick (9 frames)" in md


def test_nothing_tracked_gives_no_error_figure(
    data: dict[str, Path], tmp_path: Path, runner: CliRunner
) -> None:
    f = read_sequence(data["kick"], load_depth=False).n_frames
    res = tmp_path / "kick.hybrid.h5"
    tracked = np.zeros(f, dtype=bool)
    write_result(fake_result(data["kick"], tracked=tracked, n_points=np.zeros(f, int)), res)
    r = _evaluate(runner, res, "--out", tmp_path / "rep")
    assert r.exit_code == 0, r.output
    rep = json.loads((tmp_path / "rep" / "report.json").read_text())
    ov = rep["overall"]
    assert ov["mean_error_mm"] is None and rep["mean_error_mm"] is None
    assert ov["joint_mean_error_mm"] is None
    assert (ov["n_tracked"], ov["n_untracked"], ov["n_no_person"]) == (0, f, f)
    assert ov["tracked_share"] == 0.0
    assert "n/a (no frame tracked)" in r.stdout


# --- point 12: missing attributes, config that is not JSON -------------------------------


def _mutate_attr(path: Path, name: str, value: Any) -> None:
    with h5py.File(path, "a") as h5:
        if value is None:
            del h5.attrs[name]
        else:
            h5.attrs[name] = value


@pytest.mark.parametrize(
    ("attr", "value", "needle"),
    [
        ("sequence_name", None, "missing attribute 'sequence_name'"),
        ("provenance", None, "missing attribute 'provenance'"),
        ("config", "{not json", "attribute 'config' is not valid JSON"),
        ("config", "[1, 2]", "attribute 'config' is not a JSON object"),
        ("config", '{"a": NaN}', "attribute 'config' is not valid JSON"),
        ("mode", None, "missing attribute 'mode'"),
        ("schema_version", "one", "attribute 'schema_version' is"),
    ],
)
def test_bad_attributes_are_one_line(
    data: dict[str, Path], tmp_path: Path, runner: CliRunner, attr: str, value: Any, needle: str
) -> None:
    res = tmp_path / "kick.hybrid.h5"
    write_result(fake_result(data["kick"]), res)
    _mutate_attr(res, attr, value)
    line = _one_error_line(_evaluate(runner, res, "--out", tmp_path / "rep"))
    assert f"{res}: {needle}" in line
    assert not (tmp_path / "rep").exists()
