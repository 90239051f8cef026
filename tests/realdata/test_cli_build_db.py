"""``posetrack build-db``, ``db-info`` and ``make-motions`` through click's CliRunner."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from posetrack_cli.main import cli

from posetrack.body.skeleton import N_DOF, default_skeleton, group_slice
from posetrack.database.store import read_database
from posetrack.mocap.bvh_write import write_bvh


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
    # 8 motions x 180 frames, and their mirrors
    assert "selected from 2880 (1440 read from 8 files, 1440 mirrored)" in r.output
    db = read_database(db_path)
    assert db.threshold_m == 0.03
    assert db.mirror and db.n_input_mirrored == 1440 and 0 < db.n_mirrored < db.size
    assert 20 < db.size < 1440
    assert db.provenance["command"].startswith("posetrack build-db ")
    assert "--threshold-m 0.03" in db.provenance["command"]
    assert len(db.provenance["inputs"]) == 8
    r = runner.invoke(cli, ["db-info", str(db_path), "--json"])
    assert r.exit_code == 0, r.output
    info = json.loads(r.output)
    assert info["poses"] == db.size
    assert info["min_pair_distance_m"] >= 0.03
    assert info["input_poses"] == 2880 and info["mirrored_input_poses"] == 1440
    assert info["mirror"] is True and info["mirrored_poses"] == db.n_mirrored
    assert "motion_coverage" not in info
    r = runner.invoke(cli, ["db-info", str(db_path)])
    assert "smallest pair dist." in r.output
    assert f"mirrored poses        {db.n_mirrored} selected" in r.output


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
        assert h5.attrs["n_input_poses"] == 120  # 120 frames, every 2nd, and mirrors
        assert h5.attrs["n_input_mirrored"] == 60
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
    assert "selected from 1316 (658 read from 2 files, 658 mirrored)" in r.output  # 517 + 141
    db = read_database(out)
    assert {Path(s).name for s in db.source_file} == {"07_05.amc", "09_06.amc"}


def test_mirror_flag_and_config(runner: CliRunner, tmp_path: Path) -> None:
    mot = tmp_path / "m"
    runner.invoke(cli, ["make-motions", "--out", str(mot), "--seconds", "1", "--motion", "wave"])
    out = tmp_path / "a.h5"
    r = runner.invoke(cli, ["build-db", str(mot), "--out", str(out), "--no-mirror", "-q"])
    assert r.exit_code == 0, r.output
    assert "(no mirrored poses) selected from 120 (120 read from 1 files)" in r.output
    db = read_database(out)
    assert not db.mirror and db.n_mirrored == 0 and db.n_input_poses == 120
    assert db.provenance["config"]["database"]["mirror"] is False
    r = runner.invoke(cli, ["db-info", str(out)])
    assert "none (built without mirroring)" in r.output
    cfg = tmp_path / "c.toml"
    cfg.write_text("[database]\nmirror = false\n")
    r = runner.invoke(cli, ["build-db", str(mot), "--out", str(out), "--config", str(cfg)])
    assert r.exit_code == 0 and not read_database(out).mirror
    r = runner.invoke(
        cli, ["build-db", str(mot), "--out", str(out), "--config", str(cfg), "--mirror", "-q"]
    )
    assert r.exit_code == 0 and read_database(out).mirror  # the flag beats the file


def _still(path: Path, left_elbow_rad: float = 0.0) -> None:
    """A 10-frame BVH of one pose: T-pose, optionally the left elbow flexed."""
    theta = np.zeros((10, N_DOF))
    theta[:, 1] = 1.0  # pelvis 1 m up
    theta[:, 3] = 0.7  # some heading, which the normalisation removes
    theta[:, group_slice("left_elbow").start] = left_elbow_rad
    write_bvh(path, theta, default_skeleton(), 30.0)


def test_db_info_coverage_numbers(runner: CliRunner, tmp_path: Path) -> None:
    mot = tmp_path / "m"
    runner.invoke(cli, ["make-motions", "--out", str(mot), "--seconds", "1", "--motion", "wave"])
    wave_db = tmp_path / "wave.h5"
    assert runner.invoke(cli, ["build-db", str(mot), "--out", str(wave_db), "-q"]).exit_code == 0
    # a motion that is in the database: every frame within the threshold
    r = runner.invoke(
        cli, ["db-info", str(wave_db), "--coverage", str(mot / "wave.bvh"), "--json", "-q"]
    )
    assert r.exit_code == 0, r.output
    (cov,) = json.loads(r.stdout)["motion_coverage"]
    assert cov["file"] == str(mot / "wave.bvh") and cov["frames"] == 120
    assert cov["max_mm"] <= 18.0 and cov["within_threshold"] == 1.0
    assert cov["median_mm"] <= cov["p90_mm"] <= cov["p95_mm"] <= cov["max_mm"]

    # a database of one pose (the T-pose, which is its own mirror) and a motion offset
    # from it by a 90-degree left elbow flexion: the forearm's wrist and hand joints move
    # on circles of radius l_f and l_f + l_h about the elbow, so
    # d_P = 2 sin(45 deg) (2 l_f + l_h) / 20, with l_f = 0.28 m, l_h = 0.12 m
    _still(tmp_path / "still.bvh")
    _still(tmp_path / "elbow.bvh", np.pi / 2)
    one = tmp_path / "one.h5"
    r = runner.invoke(cli, ["build-db", str(tmp_path / "still.bvh"), "--out", str(one), "-q"])
    assert r.exit_code == 0, r.output
    assert read_database(one).size == 1
    want_mm = 2 * np.sin(np.pi / 4) * (2 * 0.28 + 0.12) / 20 * 1e3  # 48.08 mm
    r = runner.invoke(
        cli,
        ["db-info", str(one), "--coverage", str(tmp_path / "elbow.bvh"),
         str(tmp_path / "still.bvh"), "--json", "-q"],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    elbow, still = json.loads(r.stdout)["motion_coverage"]
    for key in ("mean_mm", "median_mm", "p95_mm", "max_mm"):
        assert elbow[key] == pytest.approx(want_mm, abs=1e-3)
        assert still[key] == pytest.approx(0.0, abs=1e-3)
    assert elbow["within_threshold"] == 0.0 and still["within_threshold"] == 1.0
    # the table
    r = runner.invoke(cli, ["db-info", str(one), "--coverage", str(tmp_path / "elbow.bvh"), "-q"])
    assert r.exit_code == 0, r.output
    row = next(line for line in r.output.splitlines() if "elbow.bvh" in line).split()
    assert row[1:7] == ["10", "48.1", "48.1", "48.1", "48.1", "48.1"]
    assert row[7:] == ["0.0%", "0.0%"]


def test_db_info_coverage_errors(runner: CliRunner, tmp_path: Path) -> None:
    _still(tmp_path / "still.bvh")
    db = tmp_path / "db.h5"
    assert runner.invoke(cli, ["build-db", str(tmp_path), "--out", str(db), "-q"]).exit_code == 0
    text = (tmp_path / "still.bvh").read_text().splitlines()
    bad = tmp_path / "bad.bvh"
    bad.write_text("\n".join(text[:-3]) + "\n")  # fewer frames than announced
    for args, where in (
        ([str(bad)], "bad.bvh"),
        ([str(tmp_path / "none.amc")], "none.amc"),
        ([str(tmp_path / "db.h5")], "db.h5"),
    ):
        r = runner.invoke(cli, ["db-info", str(db), "--coverage", *args, "-q"])
        assert r.exit_code == 2, r.output
        lines = r.output.strip().splitlines()
        assert len(lines) == 1 and where in lines[0] and "Traceback" not in r.output
    r = runner.invoke(cli, ["db-info", str(db), "--coverage"])
    assert r.exit_code == 2 and "needs at least one MOTION" in r.output
    r = runner.invoke(cli, ["db-info", str(db), str(tmp_path / "still.bvh")])
    assert r.exit_code == 2 and "without --coverage" in r.output


@pytest.mark.realdata
def test_build_db_with_bvh_and_coverage(runner: CliRunner, tmp_path: Path, cmu_dir: Path) -> None:
    out = tmp_path / "db.h5"
    amc = cmu_dir / "train/09/09_06.amc"
    bvh = cmu_dir / "bvh/49_06.bvh"  # cgspeed "Daz" BVH (T-pose frame dropped): 481 frames
    r = runner.invoke(
        cli, ["build-db", str(cmu_dir / "train/09"), str(bvh), "--out", str(out), "-q"]
    )
    assert r.exit_code == 0, r.output
    assert "selected from 1244 (622 read from 2 files, 622 mirrored)" in r.output
    db = read_database(out)
    assert {Path(s).name for s in db.source_file} == {"09_06.amc", "49_06.bvh"}
    assert {Path(x["path"]).name for x in db.provenance["inputs"]} == {
        "09.asf", "09_06.amc", "49_06.bvh"
    }  # fmt: skip
    frames = db.source_frame[np.char.endswith(db.source_file, "49_06.bvh")]
    assert frames.min() >= 2 and frames.max() == 482  # BVH frame lines, the T-pose dropped
    r = runner.invoke(cli, ["db-info", str(out), "--coverage", str(amc), str(bvh), "--json", "-q"])
    assert r.exit_code == 0, r.output
    covs = json.loads(r.stdout)["motion_coverage"]
    assert [c["frames"] for c in covs] == [141, 481]
    assert all(c["max_mm"] <= 18.0 and c["within_threshold"] == 1.0 for c in covs)
