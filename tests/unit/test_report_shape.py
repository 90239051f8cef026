"""The report's shape (issue 10.2): metric plug-ins with their own fields, a typed report
written in one place, pooled statistics computed once; on hand-made values."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from posetrack.evaluation.compare import compare_reports
from posetrack.evaluation.metrics import (
    METRICS,
    MarkerError,
    MarkerErrorSequence,
    MarkerErrorUnavailable,
    Metric,
    MetricValue,
    WorstFrame,
    marker_error_stats,
    table_columns,
)
from posetrack.evaluation.report import write_report
from posetrack.evaluation.schema import (
    EvaluationReport,
    GroupReport,
    Scores,
    headline,
    read_report,
    report_json,
)
from posetrack.evaluation.tables import report_tables
from posetrack.io.result import TrackResult
from posetrack.io.sequence import Sequence

#: The columns of per_sequence.csv before the plug-ins owned them (schema 2).
SEQ_COLS = (
    "mean_error_mm", "tracked_share", "std_mm", "median_mm", "p95_mm", "frame_std_mm",
    "worst_frame", "worst_frame_error_mm", "within_10cm_share", "joint_mean_error_mm",
    "feature_accuracy", "database_share", "n_tracked", "n_frames", "n_untracked",
    "n_no_person",
)  # fmt: skip


def _seq(name: str, err_mm: list[list[float]], visible: list[list[bool]]) -> MarkerErrorSequence:
    s = marker_error_stats(1e-3 * np.array(err_mm), np.array(visible))
    return dataclasses.replace(s, sequence=name)


def _a() -> MarkerErrorSequence:
    # frame 0: 10 and 30 mm (mean 20), frame 1: one marker, 50 mm
    return _seq("a", [[10.0, 30.0], [50.0, 0.0]], [[True, True], [True, False]])


def _b(last_mm: float = 50.0) -> MarkerErrorSequence:
    # frame 0: one marker, ``last_mm``; frame 1: no marker visible
    return _seq("b", [[last_mm, 0.0], [0.0, 0.0]], [[True, False], [False, False]])


def test_the_table_keeps_its_column_order() -> None:
    assert table_columns(METRICS) == SEQ_COLS


def test_pooled_marker_error_is_eq7_over_all_visible_errors() -> None:
    c = MarkerError().combine([_a(), MarkerErrorUnavailable(sequence="x"), _b()])
    st = c.stats
    assert st.mean_error_mm == pytest.approx((10 + 30 + 50 + 50) / 4)
    assert (st.n_visible, st.n_frames_with_markers, st.n_within) == (4, 3, 3)
    assert st.sum_mm == pytest.approx(140.0)
    assert st.frame_median_mm == pytest.approx(50.0)  # per-frame means 20, 50, 50
    assert st.frame_std_mm == pytest.approx(np.std([20.0, 50.0, 50.0]))
    assert st.within_share == pytest.approx(1.0)
    assert c.available
    # a tie: the first sequence's frame is the worst; a larger one later wins
    assert c.worst == WorstFrame("a", 1, 50.0)
    assert MarkerError().combine([_a(), _b(60.0)]).worst == WorstFrame("b", 0, 60.0)
    assert c.cells()["worst_frame"] == "a:1" and c.cells()["worst_frame_error_mm"] == 50.0
    assert c.summary()["worst_frame"] == {"sequence": "a", "frame": 1, "error_mm": 50.0}


def test_one_sequence_pooled_alone_gives_its_own_figures() -> None:
    a = _a()
    c = MarkerError().combine([a])
    assert dataclasses.asdict(c.stats) == dataclasses.asdict(a.stats)
    assert c.worst == WorstFrame("a", a.worst_frame or 0, a.worst_frame_error_mm)
    none = MarkerError().combine([MarkerErrorUnavailable(sequence="x")])
    assert not none.available and none.worst is None and none.stats.mean_error_mm is None


def test_the_plain_dict_keeps_the_keys_scripts_read() -> None:
    d = _a().as_dict()
    assert set(d) == {
        "available", "sequence", "mean_error_mm", "std_mm", "median_mm", "p95_mm",
        "frame_std_mm", "frame_median_mm", "frame_p95_mm", "worst_frame",
        "worst_frame_error_mm", "within_share", "n_visible", "n_frames_with_markers",
        "n_within", "sum_mm", "frame_error_mm", "_errors_mm",
    }  # fmt: skip
    assert d["frame_error_mm"] == [20.0, 50.0] and d["worst_frame"] == 1


# --- a metric plug-in added by one class and its registration ------------------------


@dataclass(frozen=True, kw_only=True)
class _Count(MetricValue):
    n_markers: int

    def summary(self) -> Mapping[str, object]:
        return {"toy_markers": self.n_markers}


class _Toy(Metric[_Count, _Count]):
    name = "toy"
    summary_fields = ("toy_markers",)

    def eval_sequence(self, seq: Sequence, result: TrackResult) -> _Count:
        return _Count(n_markers=int(result.markers_cam.shape[1]))

    def combine(self, per_sequence: SequenceABC[_Count]) -> _Count:
        return _Count(n_markers=sum(v.n_markers for v in per_sequence))


def _report() -> EvaluationReport:
    metrics: tuple[Metric[Any, Any], ...] = (MarkerError(), _Toy())
    seqs = (Scores("a", metrics, (_a(), _Count(n_markers=2)), short=True),
            Scores("b", metrics, (_b(), _Count(n_markers=3)), short=True))  # fmt: skip
    overall = Scores(
        "COMBINED",
        metrics,
        tuple(m.combine([s.values[i] for s in seqs]) for i, m in enumerate(metrics)),
    )
    g = GroupReport("hybrid", "full", seqs, overall)
    return EvaluationReport(
        primary=g,
        groups=(g,),
        modes={"hybrid": g},
        timing={},
        ablation=None,
        missing=(),
        warnings=(),
        inputs=(),
        provenance={"command": "test"},
        config={"tracker": {"mode": "hybrid"}},
    )


def test_a_new_metric_reaches_the_summary_the_table_and_the_json(tmp_path: Path) -> None:
    report = _report()
    data = report_json(report)
    seq = data["sequences"]["a"]
    assert seq["toy_markers"] == 2 and seq["metrics"]["toy"] == {"n_markers": 2}
    assert seq["short"] is True and seq["mean_error_mm"] == pytest.approx(30.0)
    assert "errors_mm" not in seq["metrics"]["marker_error"]  # internal: never written
    assert data["overall"]["toy_markers"] == 5
    assert "short" not in data["overall"]
    table = report_tables(report)["per_sequence"]
    assert list(table.columns) == [
        "mode", "resolution", "sequence", *table_columns(report.overall.metrics),
    ]  # fmt: skip
    assert list(table.columns)[-1] == "toy_markers" and list(table["toy_markers"]) == [2, 3, 5]
    written = write_report(report, tmp_path)
    assert json.loads(written["report.json"].read_text()) == json.loads(json.dumps(data))
    assert "toy_markers" in written["report.md"].read_text()
    # report.html renders the same content: the new metric's column reaches it as well
    assert "<th>toy_markers</th>" in written["report.html"].read_text(encoding="utf-8")
    # without a frame-count metric, the sequence alone leads every part of a table
    assert "| sequence | mean_error_mm |" in written["report.md"].read_text()


def test_a_report_in_memory_reads_back_as_its_file(tmp_path: Path) -> None:
    report = _report()
    write_report(report, tmp_path)
    from_file = read_report(tmp_path)
    in_memory = headline(report_json(report), tmp_path / "report.json")
    assert in_memory == from_file
    assert from_file.overall_mean_error_mm == pytest.approx(35.0)
    assert from_file.sequences_mean_error_mm == {"a": 30.0, "b": 50.0}
    cmp = compare_reports(report, tmp_path)
    assert not cmp.regressed and cmp.overall.delta == 0.0
