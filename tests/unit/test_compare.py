"""``posetrack compare``: regressions beyond the tolerances, warnings, Markdown."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner
from posetrack_cli.main import cli

from posetrack.evaluation.compare import ReportError, compare_reports, read_report


def _report(
    path: Path,
    overall: float,
    seqs: dict[str, float],
    acc: float | None = None,
    config: dict[str, Any] | None = None,
) -> Path:
    data: dict[str, Any] = {
        "kind": "posetrack-evaluation",
        "overall": {"mean_error_mm": overall, "frames": 100},
        "sequences": {n: {"mean_error_mm": v, "max_error_mm": 2 * v} for n, v in seqs.items()},
        "schema_version": 1,
    }
    if acc is not None:
        data["overall"]["feature_accuracy"] = acc
    if config is not None:
        data["config"] = config
    path.write_text(json.dumps(data))
    return path


CFG = {"tracker": {"mode": "hybrid", "k": 5}}
#: The keys every report starts with (a report of schema 1), as JSON text.
HEAD = '"kind": "posetrack-evaluation", "schema_version": 1'


def test_within_tolerance_exits_0(tmp_path: Path, runner: CliRunner) -> None:
    a = _report(tmp_path / "a.json", 50.0, {"walk": 40.0, "kick": 60.0}, 0.90, CFG)
    b = _report(tmp_path / "b.json", 51.5, {"walk": 41.9, "kick": 55.0}, 0.85, CFG)
    r = runner.invoke(cli, ["compare", str(a), str(b)])
    assert r.exit_code == 0, r.output
    assert "walk" in r.output and "kick" in r.output and "overall" in r.output
    assert "+1.90" in r.output  # walk: 41.9 - 40.0
    assert "no regression" in r.output
    assert "warning" not in r.output


def test_sequence_regression_exits_1(tmp_path: Path, runner: CliRunner) -> None:
    a = _report(tmp_path / "a.json", 50.0, {"walk": 40.0, "kick": 60.0})
    b = _report(tmp_path / "b.json", 50.5, {"walk": 42.5, "kick": 59.0})
    r = runner.invoke(cli, ["compare", str(a), str(b)])
    assert r.exit_code == 1, r.output
    assert "REGRESSED" in r.output and "regression beyond tolerance: walk" in r.output
    # a wider tolerance accepts it
    r = runner.invoke(cli, ["compare", str(a), str(b), "--tolerance-mm", "3"])
    assert r.exit_code == 0, r.output


def test_overall_regression_exits_1(tmp_path: Path, runner: CliRunner) -> None:
    a = _report(tmp_path / "a.json", 50.0, {"walk": 40.0})
    b = _report(tmp_path / "b.json", 52.01, {"walk": 40.0})
    r = runner.invoke(cli, ["compare", str(a), str(b)])
    assert r.exit_code == 1, r.output
    assert "overall" in r.output.splitlines()[-1]


def test_feature_accuracy_drop(tmp_path: Path, runner: CliRunner) -> None:
    a = _report(tmp_path / "a.json", 50.0, {"walk": 40.0}, acc=0.90)
    b = _report(tmp_path / "b.json", 50.0, {"walk": 40.0}, acc=0.79)
    r = runner.invoke(cli, ["compare", str(a), str(b)])
    assert r.exit_code == 1, r.output
    assert "feature_accuracy" in r.output
    cmp = compare_reports(a, b)
    assert cmp.feature_accuracy is not None
    assert cmp.feature_accuracy.delta == pytest.approx(-11.0)
    r = runner.invoke(cli, ["compare", str(a), str(b), "--tolerance-pct", "12"])
    assert r.exit_code == 0, r.output
    # a rise is never a regression
    assert not compare_reports(b, a).regressed


def test_config_difference_warns(tmp_path: Path, runner: CliRunner) -> None:
    a = _report(tmp_path / "a.json", 50.0, {"walk": 40.0}, config=CFG)
    cfg2 = {"tracker": {"mode": "local", "k": 5, "new": 1}}
    b = _report(tmp_path / "b.json", 50.0, {"walk": 40.0}, config=cfg2)
    r = runner.invoke(cli, ["compare", str(a), str(b)])
    assert r.exit_code == 0, r.output
    warn = [ln for ln in r.output.splitlines() if ln.startswith("warning:")]
    assert len(warn) == 1
    assert "tracker.mode: 'hybrid' -> 'local'" in warn[0]
    assert "tracker.new: <absent> -> 1" in warn[0]


def test_sequence_in_one_report_is_listed_not_counted(tmp_path: Path, runner: CliRunner) -> None:
    a = _report(tmp_path / "a.json", 50.0, {"walk": 40.0, "gone": 10.0})
    b = _report(tmp_path / "b.json", 50.0, {"walk": 40.0, "added": 99.0})
    r = runner.invoke(cli, ["compare", str(a), str(b)])
    assert r.exit_code == 0, r.output
    assert "only in baseline" in r.output and "only in new" in r.output
    cmp = compare_reports(a, b)
    assert cmp.only_in_baseline == ("gone",) and cmp.only_in_new == ("added",)
    assert not cmp.regressed


def test_null_sequence_error_is_not_compared(tmp_path: Path) -> None:
    a = _report(tmp_path / "a.json", 50.0, {"walk": 40.0, "real": 30.0})
    b = tmp_path / "b.json"
    b.write_text(
        "{" + HEAD + ', "overall": {"mean_error_mm": 50.0}, "sequences": {"walk": '
        '{"mean_error_mm": 40.0}, "real": {"mean_error_mm": null}}}'
    )
    cmp = compare_reports(a, b)
    assert not cmp.regressed
    assert [d.status for d in cmp.sequences] == ["no value", "ok"]


def test_markdown_written(tmp_path: Path, runner: CliRunner) -> None:
    a = _report(tmp_path / "a.json", 50.0, {"walk": 40.0}, 0.9, CFG)
    b = _report(tmp_path / "b.json", 55.0, {"walk": 45.0}, 0.9, {"tracker": {"mode": "db"}})
    md = tmp_path / "sub" / "summary.md"
    r = runner.invoke(cli, ["compare", str(a), str(b), "--markdown", str(md)])
    assert r.exit_code == 1, r.output
    text = md.read_text()
    assert text.startswith("## posetrack compare")
    assert "**regression**" in text
    assert "| sequence | baseline | new | delta | status |" in text
    assert "| walk | 40.00 | 45.00 | +5.00 | REGRESSED |" in text
    assert "- warning: the configurations differ" in text


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        ("{not json", "not valid JSON"),
        ("{" + HEAD + ', "sequences": {}}', "overall.mean_error_mm"),
        ("{" + HEAD + ', "overall": {"mean_error_mm": 1}}', "'sequences'"),
        (
            "{" + HEAD + ', "overall": {"mean_error_mm": 1}, "sequences": {"w": {}}}',
            "sequences.w.mean_error_mm",
        ),
        ("{" + HEAD + ', "overall": {"mean_error_mm": "x"}, "sequences": {}}', "finite number"),
        ("[1, 2]", "not a JSON object"),
    ],
)
def test_bad_reports_fail_with_one_line(
    tmp_path: Path, runner: CliRunner, content: str, needle: str
) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(content)
    good = _report(tmp_path / "a.json", 50.0, {"walk": 40.0})
    with pytest.raises(ReportError, match=r"bad\.json"):
        read_report(bad)
    r = runner.invoke(cli, ["compare", str(good), str(bad)])
    assert r.exit_code == 2
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0] and "bad.json" in lines[0], r.output


def test_missing_file(tmp_path: Path, runner: CliRunner) -> None:
    good = _report(tmp_path / "a.json", 50.0, {"walk": 40.0})
    r = runner.invoke(cli, ["compare", str(good), str(tmp_path / "nope.json")])
    assert r.exit_code == 2
    assert "no such report file" in r.output


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"kind": "posetrack-synth-manifest"}, "not a posetrack evaluation report ('kind' is "),
        ({"kind": None}, "not a posetrack evaluation report ('kind' is None)"),
        ({"schema_version": 99}, "schema_version 99 not supported (this posetrack reads 1, 2)"),
        ({"schema_version": "2"}, "schema_version '2' not supported"),
        ({"schema_version": None}, "missing required key 'schema_version'"),
    ],
)
def test_a_report_of_another_kind_or_schema_is_refused(
    tmp_path: Path, runner: CliRunner, change: dict[str, Any], needle: str
) -> None:
    good = _report(tmp_path / "a.json", 50.0, {"walk": 40.0})
    bad = _report(tmp_path / "bad.json", 50.0, {"walk": 40.0})  # no regression by numbers
    data = json.loads(bad.read_text())
    data.update(change)
    data = {k: v for k, v in data.items() if v is not None}
    bad.write_text(json.dumps(data))
    r = runner.invoke(cli, ["compare", str(good), str(bad)])
    assert r.exit_code == 2, r.output  # it said "no regression" before
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and f"bad.json: {needle}" in lines[0], r.output


def test_a_report_folder_stands_for_its_report_json(tmp_path: Path, runner: CliRunner) -> None:
    (tmp_path / "base").mkdir()
    (tmp_path / "new").mkdir()
    _report(tmp_path / "base" / "report.json", 50.0, {"walk": 40.0})
    _report(tmp_path / "new" / "report.json", 53.0, {"walk": 43.0})
    r = runner.invoke(cli, ["compare", str(tmp_path / "base"), str(tmp_path / "new")])
    assert r.exit_code == 1, r.output
    assert "regression beyond tolerance: overall, walk" in r.output
    r = runner.invoke(cli, ["compare", str(tmp_path / "base"), str(tmp_path)])
    assert r.exit_code == 2
    assert "the folder holds no report.json" in r.output


def test_tracking_fewer_frames_is_a_regression(tmp_path: Path, runner: CliRunner) -> None:
    # errors count tracked frames only: a smaller error over fewer frames must not pass
    a = _report(tmp_path / "a.json", 50.0, {"walk": 40.0})
    b = _report(tmp_path / "b.json", 45.0, {"walk": 35.0})
    for path, n in ((a, 100), (b, 90)):
        data = json.loads(path.read_text())
        data["overall"].update({"n_tracked": n, "n_frames": 100})
        path.write_text(json.dumps(data))
    r = runner.invoke(cli, ["compare", str(a), str(b)])
    assert r.exit_code == 1, r.output
    assert "regression beyond tolerance: tracked_share" in r.output
    cmp = compare_reports(a, b)
    assert cmp.tracked_share is not None and cmp.tracked_share.delta == pytest.approx(-10.0)
    assert not compare_reports(a, b, tolerance_tracked_pct=10.5).regressed


def test_a_sequence_with_no_frame_tracked_is_a_regression(tmp_path: Path) -> None:
    a = _report(tmp_path / "a.json", 50.0, {"walk": 40.0, "kick": 60.0})
    b = tmp_path / "b.json"
    b.write_text(
        "{" + HEAD + ', "overall": {"mean_error_mm": 40.0}, "sequences": {"walk": '
        '{"mean_error_mm": 40.0}, "kick": {"mean_error_mm": null, "n_tracked": 0, '
        '"n_frames": 60}}}'
    )
    cmp = compare_reports(a, b)
    assert cmp.regressed
    assert [(d.name, d.status) for d in cmp.regressions] == [
        ("kick", "REGRESSED (no frame tracked)")
    ]


def test_an_incomplete_new_report_is_a_warning(tmp_path: Path, runner: CliRunner) -> None:
    a = _report(tmp_path / "a.json", 50.0, {"walk": 40.0})
    b = _report(tmp_path / "b.json", 50.0, {"walk": 40.0})
    data = json.loads(b.read_text())
    data.update({"schema_version": 2, "complete": False,
                 "missing": [{"sequence": "kick", "reason": "no local/full result"}]})  # fmt: skip
    b.write_text(json.dumps(data))
    r = runner.invoke(cli, ["compare", str(a), str(b)])
    assert r.exit_code == 0, r.output
    assert "warning: the new report's inputs were incomplete (1 missing): kick: no local/full" \
        in r.stderr  # fmt: skip
