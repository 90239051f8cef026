"""``posetrack evaluate`` and ``posetrack bench-extrema`` on results made in the test."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import pytest
from click.testing import CliRunner
from posetrack_cli.main import cli

from posetrack.camera import camera_profile
from posetrack.database.build import DatabaseParams, build_database
from posetrack.database.store import write_database
from posetrack.evaluation.tables import fmt
from posetrack.io.result import read_result, write_result
from posetrack.io.sequence import write_sequence
from posetrack.mocap.procedural import ProceduralParams, write_procedural_set
from posetrack.synth.scene import SceneParams
from posetrack.synth.sensor import SensorParams
from posetrack.synth.suites import procedural_as_motion
from posetrack.synth.synthesize import SynthParams, synthesize

# over 5 s each on this machine (module fixtures that render and track)
pytestmark = pytest.mark.slow


PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def tracked(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """(sequence file, database file, results folder: kick.{hybrid,local,db,hybrid.half}.h5)."""
    root = tmp_path_factory.mktemp("eval")
    motions = root / "motions"
    write_procedural_set(motions, ProceduralParams(seconds=4.0))
    db, _ = build_database([motions], params=DatabaseParams(threshold_m=0.03))
    db_path = root / "db.h5"
    write_database(db, db_path)
    prm = SynthParams(actor_height_scale=1.0, actor_girth_scale=1.0, max_seconds=1.0)
    seq = synthesize(
        procedural_as_motion("kick"), camera_profile("sr4000"), prm, SensorParams().clean(),
        SceneParams(), name="kick",
    )  # fmt: skip
    seq_path = root / "kick.h5"
    write_sequence(seq, seq_path)
    out = root / "res"
    runner = CliRunner()
    for mode in ("hybrid", "local", "db"):
        r = runner.invoke(
            cli,
            ["track", str(seq_path), "--db", str(db_path), "--out", str(out), "--mode", mode, "-q"],
        )
        assert r.exit_code == 0, r.output
    r = runner.invoke(
        cli,
        ["track", str(seq_path), "--db", str(db_path), "--out", str(out), "--resolution", "half",
         "-q"],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    return seq_path, db_path, out


def test_evaluate_writes_the_report(
    tracked: tuple[Path, Path, Path], tmp_path: Path, runner: CliRunner
) -> None:
    seq_path, _, res = tracked
    ext = tmp_path / "extrema.json"
    r = runner.invoke(cli, ["bench-extrema", str(seq_path), "--out", str(ext), "--frames", "2",
                            "--repeats", "1"])  # fmt: skip
    assert r.exit_code == 0, r.output
    cost = json.loads(ext.read_text())
    assert cost["n"][:2] == [1, 2] and len(cost["frames"]) == 2
    assert sum(cost["restart_visits"]) >= sum(cost["incremental_visits"])

    out = tmp_path / "report"
    files = [str(res / f"kick.{m}.h5") for m in ("hybrid", "local", "db")]
    r = runner.invoke(cli, ["evaluate", *files, "--out", str(out), "--extrema", str(ext)])
    assert r.exit_code == 0, r.output
    assert "report.md" in r.output and "mm" in r.output
    for name in ("report.json", "report.md", "report.html", "per_sequence.csv", "per_joint.csv",
                 "timing.csv"):  # fmt: skip
        assert (out / name).is_file(), name
    rep = json.loads((out / "report.json").read_text())
    mean = rep["overall"]["mean_error_mm"]
    assert 0 < mean < 200
    assert rep["sequences"]["kick"]["mean_error_mm"] == pytest.approx(mean)
    assert rep["sequences"]["kick"]["n_frames"] >= 30 and rep["sequences"]["kick"]["short"] is False
    assert "Short sequences" not in (out / "report.md").read_text()
    assert set(rep["modes"]) == {"local", "db", "hybrid"}
    for m in ("local", "db", "hybrid"):
        assert rep["modes"][m]["sequences"]["kick"]["mean_error_mm"] > 0
    assert rep["modes"]["db"]["overall"]["database_share"] == pytest.approx(1.0)
    assert rep["ablation"]["columns"] == ["local", "db", "hybrid"]
    assert rep["ablation"]["rows"][0]["sequence"] == "kick"
    assert 0.0 <= rep["overall"]["feature_accuracy"] <= 1.0
    assert rep["overall"]["n_tracked"] > 0
    assert set(rep["timing"]) == {"full"}
    shares = [rep["timing"]["full"]["table"][s]["share"] for s in rep["stages"]]
    assert sum(shares) == pytest.approx(1.0)
    assert len(rep["inputs"]) == 3 and all(len(i["sha256"]) == 64 for i in rep["inputs"])
    assert rep["inputs"][0]["provenance"]["command"].startswith("posetrack track")
    assert rep["provenance"]["command"].startswith("posetrack evaluate")
    assert rep["config"]["tracker"]["mode"] == "hybrid"
    with open(out / "per_sequence.csv", encoding="utf-8") as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    assert {(r["mode"], r["sequence"]) for r in rows} >= {
        ("hybrid", "kick"),
        ("hybrid", "COMBINED"),
    }
    with open(out / "ablation.csv", encoding="utf-8") as fh:
        header = next(line for line in fh if not line.startswith("#")).strip().split(",")
    assert header[:4] == ["sequence", "local", "db", "hybrid"]
    figs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert figs == ["ablation.png", "error_kick.png", "extrema_cost.png"]
    for p in (out / "figures").glob("*.png"):
        assert p.read_bytes()[:8] == PNG_MAGIC
    md = (out / "report.md").read_text()
    assert "| sequence | n_frames | local | db | hybrid |" in md
    assert "(figures/ablation.png)" in md and "(figures/extrema_cost.png)" in md
    # the headline: eq. 7 and the tracked share of each mode, the worst sequence, as in
    # report.json; the hashes only in the appendix at the end
    lines = [ln for ln in md.splitlines() if ln.startswith("**")]
    assert [ln.split("**")[1] for ln in lines[:3]] == [
        "Average marker error", "Frames tracked", "Worst sequence",
    ]  # fmt: skip
    for m in ("hybrid", "local", "db"):
        ov = rep["modes"][m]["overall"]
        assert f"{m} {fmt(ov['mean_error_mm'])}" in lines[0].replace("**", "")
        assert f"{m} {100 * ov['tracked_share']:.1f} % ({ov['n_tracked']} of" in lines[1]
    kick = rep["sequences"]["kick"]
    assert f"`kick` (mode hybrid, full resolution): {fmt(kick['mean_error_mm'])} mm" in lines[2]
    head, _, appendix = md.partition("## Appendix")
    assert all(i["sha256"] in appendix and i["sha256"] not in head for i in rep["inputs"])
    html = (out / "report.html").read_text(encoding="utf-8")
    assert html.count('src="data:image/png;base64,') == len(figs)
    assert "<strong>Worst sequence</strong>" in html


def test_evaluate_single_mode(tracked: tuple[Path, Path, Path], tmp_path: Path,
                              runner: CliRunner) -> None:  # fmt: skip
    _, _, res = tracked
    out = tmp_path / "r1"
    r = runner.invoke(cli, ["evaluate", str(res / "kick.hybrid.h5"), "--out", str(out)])
    assert r.exit_code == 0, r.output
    rep = json.loads((out / "report.json").read_text())
    assert rep["ablation"] is None and not (out / "ablation.csv").exists()
    assert set(rep["modes"]) == {"hybrid"}


def test_evaluate_folder_with_half_resolution(
    tracked: tuple[Path, Path, Path], tmp_path: Path, runner: CliRunner
) -> None:
    _, _, res = tracked
    out = tmp_path / "r2"
    r = runner.invoke(cli, ["evaluate", str(res), "--out", str(out)])
    assert r.exit_code == 0, r.output
    rep = json.loads((out / "report.json").read_text())
    assert rep["primary"] == {"mode": "hybrid", "resolution": "full"}
    assert set(rep["timing"]) == {"full", "half"}
    assert rep["modes"]["hybrid"]["resolution"] == "full"
    assert "hybrid/half" in rep["groups"]
    with open(out / "timing.csv", encoding="utf-8") as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    assert {r["resolution"] for r in rows} == {"full", "half"}
    for resn in ("full", "half"):
        shares = [
            float(r["share"]) for r in rows if r["resolution"] == resn and r["stage"] != "total"
        ]
        assert sum(shares) == pytest.approx(1.0)


def test_missing_sequence_file_is_one_line_exit_2(
    tracked: tuple[Path, Path, Path], tmp_path: Path, runner: CliRunner
) -> None:
    _, _, res = tracked
    r0 = read_result(res / "kick.hybrid.h5")
    moved = tmp_path / "moved.hybrid.h5"
    write_result(dataclasses.replace(r0, sequence_file=str(tmp_path / "gone.h5")), moved)
    r = runner.invoke(cli, ["evaluate", str(moved), "--out", str(tmp_path / "rep")])
    assert r.exit_code == 2
    lines = [line for line in r.output.splitlines() if line.strip()]
    assert len(lines) == 1 and "gone.h5" in lines[0] and "does not exist" in lines[0]
    assert not (tmp_path / "rep" / "report.json").exists()
