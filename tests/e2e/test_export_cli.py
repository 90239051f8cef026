"""``posetrack export`` end to end: a sequence tracked by ``posetrack track``, exported as
BVH (both units) and CSV through the main command group, and read back.

The tracked person is 1.15 times the body model's height and ``auto_scale`` is on, so
the tracker scales the cloud (``cloud_scale`` about 0.87) and its joints are not the
database skeleton's forward kinematics; three frames show nobody (untracked).
"""

from __future__ import annotations

import dataclasses
import inspect
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import click
import h5py
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from posetrack_cli import export as export_cli
from posetrack_cli.main import cli

from posetrack.body.skeleton import JOINT_NAMES, N_JOINTS
from posetrack.camera import camera_profile
from posetrack.database.build import DatabaseParams, build_database
from posetrack.database.store import write_database
from posetrack.export import EXPORT_FORMATS, UNITS_M
from posetrack.io.result import TrackResult, read_result
from posetrack.io.sequence import write_sequence
from posetrack.mocap import read_source
from posetrack.mocap.procedural import ProceduralParams, write_procedural_set
from posetrack.synth.scene import SceneParams
from posetrack.synth.sensor import SensorParams
from posetrack.synth.suites import procedural_as_motion
from posetrack.synth.synthesize import SynthParams, synthesize
from posetrack.tracking.frames import cam_to_world

with warnings.catch_warnings():
    # bvhio imports PyGLM as ``glm``, a name PyGLM 2.8 says it will deprecate
    warnings.filterwarnings("ignore", "Importing PyGLM", PendingDeprecationWarning)
    import bvhio

EMPTY_FRAMES = (0, 5, 6)


@dataclasses.dataclass(frozen=True)
class Tracked:
    result_path: Path
    result: TrackResult
    sequence_path: Path
    fps: float


@pytest.fixture(scope="module")
def tracked(tmp_path_factory: pytest.TempPathFactory) -> Tracked:
    root = tmp_path_factory.mktemp("export")
    prm = SynthParams(actor_height_scale=1.15, actor_girth_scale=1.0, max_seconds=0.4)
    seq = synthesize(
        procedural_as_motion("kick"), camera_profile("sr4000"), prm, SensorParams().clean(),
        SceneParams(), name="kick",
    )  # fmt: skip
    depth = seq.depth_m.copy()  # type: ignore[union-attr]
    depth[list(EMPTY_FRAMES)] = seq.background_m  # nobody in front of the camera
    seq_path = root / "seqs" / "kick.h5"
    seq_path.parent.mkdir()
    write_sequence(dataclasses.replace(seq, depth_m=depth), seq_path)
    motions = root / "motions"
    write_procedural_set(motions, ProceduralParams(seconds=1.0))
    db, _ = build_database([motions], params=DatabaseParams(threshold_m=0.08))
    write_database(db, root / "db.h5")
    (root / "scale.toml").write_text("[tracker]\nauto_scale = true\n")
    args = [
        seq_path,
        "--db",
        root / "db.h5",
        "--out",
        root / "res",
        "--config",
        root / "scale.toml",
    ]
    r = CliRunner().invoke(cli, ["track", *map(str, args), "-q"])
    assert r.exit_code == 0, r.output
    path = root / "res" / "kick.hybrid.h5"
    return Tracked(path, read_result(path), seq_path, seq.fps)


def _export(runner: CliRunner, *args: str | Path) -> tuple[int, str, list[str]]:
    r = runner.invoke(cli, ["export", *map(str, args)])
    assert r.exception is None or isinstance(r.exception, SystemExit), r.exception
    return r.exit_code, r.stdout, [ln for ln in r.stderr.splitlines() if ln.strip()]


@pytest.mark.slow
def test_the_tracked_result_is_scaled_and_has_untracked_frames(tracked: Tracked) -> None:
    res = tracked.result
    assert res.n_frames == 12 and tracked.fps == 30.0
    assert np.flatnonzero(~res.tracked).tolist() == list(EMPTY_FRAMES)
    assert abs(float(res.extra["cloud_scale"][0]) - 1.0) > 0.05


@pytest.mark.slow
@pytest.mark.parametrize("units", ["cm", "m", None])
def test_bvh_reads_back_onto_the_results_joints(
    tracked: Tracked, tmp_path: Path, runner: CliRunner, units: str | None
) -> None:
    """posetrack's reader (all 20 joints) and bvhio (the 15 that are BVH joints, not End
    Sites) put every joint within 1 mm of the result's, in the Y-up frame (x, -y, -z)."""
    out = tmp_path / "kick.bvh"
    code, stdout, err = _export(runner, tracked.result_path, "--out", out,
                                *(["--units", units] if units else []))  # fmt: skip
    assert code == 0 and not err, err
    unit = units or "cm"
    name = {"cm": "centimetres", "m": "metres"}[unit]
    assert stdout == f"{out}: BVH, 12 frames (9 tracked) at 30 fps, {name}\n"
    want = cam_to_world(tracked.result.joints_cam)
    mine = read_source(out, units_m=UNITS_M[unit])
    assert mine.flavour == "bvh-posetrack" and mine.fps == pytest.approx(30.0)
    assert np.abs(mine.joints_m - want).max() < 1e-3
    container = bvhio.readAsBvh(str(out))
    assert container.FrameCount == 12 and container.FrameTime == pytest.approx(1 / 30, abs=1e-8)
    root = bvhio.readAsHierarchy(str(out))
    by_name = {j.Name: j for j, _, _ in root.layout()}
    named = [i for i, n in enumerate(JOINT_NAMES) if n in by_name]
    assert len(named) == 15
    for f in range(12):
        root.loadPose(f)
        theirs = np.array([np.array(by_name[JOINT_NAMES[i]].PositionWorld) for i in named])
        assert np.abs(theirs * UNITS_M[unit] - want[f, named]).max() < 1e-3, f


@pytest.mark.slow
def test_csv_reads_back_as_the_results_joints(
    tracked: Tracked, tmp_path: Path, runner: CliRunner
) -> None:
    out = tmp_path / "kick.table"
    code, stdout, err = _export(runner, tracked.result_path, "--out", out, "--format", "csv")
    assert code == 0 and not err, err
    assert stdout == f"{out}: CSV, 12 frames (9 tracked) at 30 fps, metres\n"
    df = pd.read_csv(out, comment="#")
    res = tracked.result
    xyz = df[["x", "y", "z"]].to_numpy().reshape(res.n_frames, N_JOINTS, 3)
    np.testing.assert_array_equal(xyz, res.joints_cam)
    np.testing.assert_array_equal(df["tracked"], np.repeat(res.tracked, N_JOINTS))
    assert (df["time_s"].to_numpy() == df["frame"].to_numpy() / 30.0).all()
    text = out.read_text()
    assert (
        f"# regenerate: posetrack export {tracked.result_path} --out {out} --format csv\n" in text
    )


@pytest.mark.slow
def test_a_moved_sequence_needs_fps_or_sequences(
    tracked: Tracked, tmp_path: Path, runner: CliRunner
) -> None:
    """The frame rate is the sequence's: without it, one line saying to give --fps."""
    res_path = tmp_path / "kick.hybrid.h5"
    shutil.copy(tracked.result_path, res_path)
    with h5py.File(res_path, "r+") as h5:  # the sequence as if it had been moved away
        h5.attrs["sequence_file"] = h5.attrs["sequence_file_rel"] = "gone/kick.h5"
    out = tmp_path / "kick.bvh"
    code, _, err = _export(runner, res_path, "--out", out)
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith(f"posetrack: error: {res_path}: its sequence file ")
    assert "(--fps)" in err[0] and not out.exists()
    code, stdout, _ = _export(runner, res_path, "--out", out, "--fps", "12.5")
    assert code == 0 and "at 12.5 fps" in stdout
    assert read_source(out).fps == pytest.approx(12.5)
    code, stdout, _ = _export(runner, res_path, "--out", out, "--sequences",
                              tracked.sequence_path.parent)  # fmt: skip
    assert code == 0 and "at 30 fps" in stdout


# --------------------------------------------------------------------------- errors, help


def test_a_missing_result_is_one_line(tmp_path: Path, runner: CliRunner) -> None:
    code, stdout, err = _export(runner, tmp_path / "nope.h5", "--out", tmp_path / "w.bvh")
    assert code == 2 and stdout == ""
    assert err == [f"posetrack: error: {tmp_path / 'nope.h5'}: no such result file"]
    assert not (tmp_path / "w.bvh").exists()


def test_a_file_that_is_not_a_result_is_one_line(tmp_path: Path, runner: CliRunner) -> None:
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"not hdf5 at all")
    code, _, err = _export(runner, bad, "--out", tmp_path / "w.csv")
    assert code == 2 and len(err) == 1 and err[0].startswith(f"posetrack: error: {bad}: ")


@pytest.mark.parametrize("name", ["walk.txt", "walk"])
def test_an_unknown_extension_is_one_line(tmp_path: Path, runner: CliRunner, name: str) -> None:
    """Refused before the result is read (it does not even exist here)."""
    out = tmp_path / name
    code, _, err = _export(runner, tmp_path / "r.h5", "--out", out)
    assert code == 2 and len(err) == 1
    assert err[0].startswith(f"posetrack: error: {out}: cannot write: unknown export format")
    assert "--format" in err[0] and not out.exists()


def test_units_cm_for_a_csv_is_refused(tmp_path: Path, runner: CliRunner) -> None:
    code, _, err = _export(runner, tmp_path / "r.h5", "--out", tmp_path / "w.csv", "--units", "cm")
    assert code == 2 and err == ["posetrack: error: units 'cm' do not apply: the CSV is always "
                                 "in metres"]  # fmt: skip


def test_an_unknown_format_is_a_usage_error(tmp_path: Path, runner: CliRunner) -> None:
    code, _, err = _export(
        runner, tmp_path / "r.h5", "--out", tmp_path / "w.fbx", "--format", "fbx"
    )
    assert code == 2 and "'fbx' is not one of 'bvh', 'csv'" in err[-1]


def test_help_has_examples_and_every_option_help() -> None:
    cmd = export_cli.export
    assert cmd.help is not None
    assert inspect.cleandoc(cmd.help).endswith(
        "\n\nExamples:\n\n\b\n"
        "  posetrack export results/walk.h5 --out walk.bvh\n"
        "  posetrack export results/walk.h5 --out walk.csv --format csv"
    )
    assert cmd.get_short_help_str(59) == "Write a tracking result's motion as BVH or CSV."
    for p in cmd.params:
        if isinstance(p, click.Option):
            assert p.help, p.name
    assert (tuple(EXPORT_FORMATS), tuple(UNITS_M)) == (export_cli.FORMATS, export_cli.UNITS)


def test_the_command_module_imports_no_heavy_module() -> None:
    code = (
        "import sys, posetrack_cli.export; "
        "print(sorted(m for m in ('h5py', 'numpy', 'pandas', 'posetrack.export') "
        "if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
