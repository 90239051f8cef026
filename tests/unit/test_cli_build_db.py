"""``posetrack build-db``, ``db-info`` and ``make-motions`` through click's CliRunner."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import pytest
from click.testing import CliRunner
from posetrack_cli.main import cli

from posetrack.database.store import read_database


def test_procedural_motions_build_a_database(runner: CliRunner, tmp_path: Path) -> None:
    mot = tmp_path / "motions"
    r = runner.invoke(cli, ["make-motions", "--out", str(mot), "--seconds", "1.5"])
    assert r.exit_code == 0, r.output
    files = sorted(p.name for p in mot.glob("*.bvh"))
    assert files == sorted(
        f"{n}.bvh" for n in ("walk", "wave", "squat", "kick", "punch", "jacks", "turn", "reach")
    )
    db_path = tmp_path / "db.h5"
    r = runner.invoke(
        cli, ["build-db", str(mot), "--out", str(db_path), "--threshold-m", "0.03", "-q"]
    )
    assert r.exit_code == 0, r.output
    assert "poses selected from 1440" in r.output  # 8 motions x 180 frames
    db = read_database(db_path)
    assert db.threshold_m == 0.03
    assert 20 < db.size < 1440
    assert db.provenance["command"].startswith("posetrack build-db ")
    assert "--threshold-m 0.03" in db.provenance["command"]
    assert len(db.provenance["inputs"]) == 8
    r = runner.invoke(cli, ["db-info", str(db_path), "--json"])
    assert r.exit_code == 0, r.output
    info = json.loads(r.output)
    assert info["poses"] == db.size
    assert info["min_pair_distance_m"] >= 0.03
    assert info["input_poses"] == 1440
    r = runner.invoke(cli, ["db-info", str(db_path)])
    assert "smallest pair dist." in r.output


def test_config_file_and_flag_precedence(runner: CliRunner, tmp_path: Path) -> None:
    mot = tmp_path / "m"
    runner.invoke(cli, ["make-motions", "--out", str(mot), "--seconds", "1", "--motion", "walk"])
    cfg = tmp_path / "c.toml"
    cfg.write_text("[database]\nthreshold_m = 0.05\nframe_step = 2\n")
    out = tmp_path / "a.h5"
    r = runner.invoke(cli, ["build-db", str(mot), "--out", str(out), "--config", str(cfg), "-q"])
    assert r.exit_code == 0, r.output
    with h5py.File(out) as h5:
        assert h5.attrs["threshold_m"] == 0.05
        assert h5.attrs["n_input_poses"] == 60  # 120 frames, every 2nd
    r = runner.invoke(
        cli,
        ["build-db", str(mot), "--out", str(out), "--config", str(cfg), "--threshold-m", "0.02"],
    )
    assert r.exit_code == 0, r.output
    assert read_database(out).threshold_m == 0.02  # the flag beats the file


def test_bad_input_is_one_line_and_keeps_old_output(runner: CliRunner, tmp_path: Path) -> None:
    mot = tmp_path / "m"
    runner.invoke(cli, ["make-motions", "--out", str(mot), "--seconds", "1", "--motion", "wave"])
    out = tmp_path / "db.h5"
    assert runner.invoke(cli, ["build-db", str(mot), "--out", str(out), "-q"]).exit_code == 0
    before = out.read_bytes()
    bad = mot / "broken.bvh"
    text = (mot / "wave.bvh").read_text().splitlines()
    bad.write_text("\n".join(text[:-5]) + "\n")  # truncated: fewer frames than announced
    r = runner.invoke(cli, ["build-db", str(mot), "--out", str(out), "-q"])
    assert r.exit_code == 2
    err = r.output.strip().splitlines()
    assert len(err) == 1 and "broken.bvh" in err[0] and "Traceback" not in r.output
    assert out.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["db.h5", "m"]


def test_bad_config_and_db(runner: CliRunner, tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text("[database]\nthreshold = 1\n")
    mot = tmp_path / "m"
    runner.invoke(cli, ["make-motions", "--out", str(mot), "--seconds", "0.5", "--motion", "walk"])
    r = runner.invoke(
        cli, ["build-db", str(mot), "--out", str(tmp_path / "x.h5"), "--config", str(cfg)]
    )
    assert r.exit_code == 2 and "unknown key(s) threshold" in r.output
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"\x00" * 64)
    r = runner.invoke(cli, ["db-info", str(junk)])
    assert r.exit_code == 2 and "junk.h5" in r.output and len(r.output.strip().splitlines()) == 1


@pytest.mark.realdata
def test_build_db_on_real_files(runner: CliRunner, tmp_path: Path, cmu_dir: Path) -> None:
    out = tmp_path / "db.h5"
    files = [str(cmu_dir / "train/07/07_05.amc"), str(cmu_dir / "train/09")]
    r = runner.invoke(cli, ["build-db", *files, "--out", str(out), "-q"])
    assert r.exit_code == 0, r.output
    assert "poses selected from 658" in r.output  # 517 + 141 frames
    db = read_database(out)
    assert {Path(s).name for s in db.source_file} == {"07_05.amc", "09_06.amc"}
