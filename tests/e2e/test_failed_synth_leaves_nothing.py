"""A ``synth`` that fails leaves nothing: no empty output folder, no temporary files.

Only the folders the command made are removed; a folder that existed stays.
"""

from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner
from posetrack_cli.main import cli

from posetrack.io.sequence import read_sequence
from posetrack.mocap.procedural import ProceduralParams, write_procedural_set


def _motion(tmp_path: Path) -> Path:
    motions = tmp_path / "motions"
    write_procedural_set(motions, ProceduralParams(seconds=0.5), names=["walk"])
    return motions / "walk.bvh"


def test_too_short_leaves_no_folder(runner: CliRunner, tmp_path: Path) -> None:
    walk = _motion(tmp_path)
    out = tmp_path / "new" / "seq"
    r = runner.invoke(cli, ["synth", str(walk), "--out", str(out), "--max-seconds", "0.01", "-q"])
    assert r.exit_code == 2, r.output
    assert "leaves no frames" in r.output
    assert not (tmp_path / "new").exists()  # both folders it made are gone


def test_a_folder_that_existed_stays(runner: CliRunner, tmp_path: Path) -> None:
    walk = _motion(tmp_path)
    out = tmp_path / "seq"
    out.mkdir()
    r = runner.invoke(cli, ["synth", str(walk), "--out", str(out), "--max-seconds", "0.01", "-q"])
    assert r.exit_code == 2, r.output
    assert out.is_dir() and list(out.iterdir()) == []


def test_sequences_finished_before_a_failure_stay(runner: CliRunner, tmp_path: Path) -> None:
    walk = _motion(tmp_path)
    broken = walk.parent / "zz_broken.bvh"
    broken.write_text("HIERARCHY\nROOT Hips\n{\n")
    out = tmp_path / "seq"
    r = runner.invoke(
        cli, ["synth", str(walk.parent), "--out", str(out), "--max-seconds", "0.2", "-q"]
    )
    assert r.exit_code == 2, r.output
    assert "zz_broken.bvh" in r.output
    assert [p.name for p in out.iterdir()] == ["walk_sr4000.h5"]  # no suite.json, no temp file
    assert read_sequence(out / "walk_sr4000.h5", load_depth=False).n_frames > 0
