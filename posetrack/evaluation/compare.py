"""Compare two evaluation reports (``report.json`` of ``posetrack evaluate``).

A report is read by :func:`posetrack.evaluation.schema.read_report` into a
:class:`~posetrack.evaluation.schema.ReportHeadline`: a JSON object with ``kind`` =
``posetrack-evaluation`` and a ``schema_version`` of :data:`SUPPORTED_SCHEMA_VERSIONS`;
it holds at least ``overall.mean_error_mm`` and ``sequences.<name>.mean_error_mm``;
optionally ``overall.feature_accuracy`` (a share in [0, 1]), the tracked frames
(``overall.tracked_share``, or ``overall.n_tracked`` and ``overall.n_frames``),
``complete`` and ``missing`` (incomplete inputs), and ``config`` (the resolved tracker
configuration).  Any other key is ignored.  A report folder stands for its
``report.json``; a report in memory (:class:`~posetrack.evaluation.schema.EvaluationReport`)
is compared as the file it writes.

Regression rule
---------------
The new report *regresses* when

* its overall mean error, or the mean error of any sequence present in both reports,
  is larger than the baseline's by more than ``tolerance_mm`` millimetres; or
* its overall feature accuracy is lower than the baseline's by more than
  ``tolerance_pct`` points of percent (both reports must give it); or
* its share of tracked frames is lower than the baseline's by more than
  ``tolerance_tracked_pct`` points of percent (errors count tracked frames only, so a
  tracker must not look better by tracking less); or
* a sequence that has a mean error in the baseline has none in the new report because no
  frame of it was tracked.

A sequence present in only one report is listed (:attr:`Comparison.only_in_baseline`,
:attr:`Comparison.only_in_new`) but **not** counted as a regression: the two runs then
cover different suites, which the overall mean already reflects; the command-line layer
prints a warning line for it.  A difference in the configurations, and a report whose
inputs were incomplete, are warnings too.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from posetrack.errors import ReportError
from posetrack.evaluation.schema import (
    SUPPORTED_SCHEMA_VERSIONS,
    EvaluationReport,
    ReportHeadline,
    headline,
    read_report,
    report_json,
)

__all__ = [
    "SUPPORTED_SCHEMA_VERSIONS",
    "Comparison",
    "MetricDelta",
    "ReportError",
    "ReportHeadline",
    "compare_reports",
    "config_differences",
    "read_report",
]


@dataclass(frozen=True)
class MetricDelta:
    """One compared value.

    Attributes
    ----------
    name : str
        Sequence name, ``"overall"`` or ``"feature_accuracy"``.
    baseline, new : float or None
        The two values (``None`` where a report lacks it).  Errors in millimetres,
        feature accuracy in percent.
    delta : float or None
        ``new - baseline``.
    regressed : bool
        The change is worse than the tolerance.
    status : str
        ``"ok"``, ``"REGRESSED"``, ``"only in baseline"``, ``"only in new"`` or
        ``"no value"`` (a report gives ``null``).
    """

    name: str
    baseline: float | None
    new: float | None
    delta: float | None
    regressed: bool
    status: str = "ok"


@dataclass(frozen=True)
class Comparison:
    """The differences between a baseline report and a new one.

    Attributes
    ----------
    baseline_path, new_path : str
    sequences : tuple of MetricDelta
        Per sequence (sorted by name; mean error, millimetres), including those present
        in one report only (with ``None`` on the other side, never ``regressed``).
    overall : MetricDelta
        Overall mean error, millimetres.
    feature_accuracy : MetricDelta or None
        Overall feature accuracy, percent; ``None`` when neither report gives it.
    tracked_share : MetricDelta or None
        Share of frames tracked, percent; ``None`` when neither report gives it.
    only_in_baseline, only_in_new : tuple of str
        Sequences present in one report only.
    config_differences : tuple of str
        ``"key: baseline -> new"`` for every configuration value that differs (dotted
        keys); empty when equal or when a report has no configuration.
    tolerance_mm, tolerance_pct, tolerance_tracked_pct : float
        The tolerances used.
    new_missing : tuple of str
        The new report's incomplete inputs (a warning).
    """

    baseline_path: str
    new_path: str
    sequences: tuple[MetricDelta, ...]
    overall: MetricDelta
    feature_accuracy: MetricDelta | None
    only_in_baseline: tuple[str, ...]
    only_in_new: tuple[str, ...]
    config_differences: tuple[str, ...]
    tolerance_mm: float
    tolerance_pct: float
    tracked_share: MetricDelta | None = None
    tolerance_tracked_pct: float = 0.0
    new_missing: tuple[str, ...] = ()

    @property
    def regressions(self) -> tuple[MetricDelta, ...]:
        """Every compared value that regressed."""
        rows = [self.overall, *self.sequences]
        if self.feature_accuracy is not None:
            rows.append(self.feature_accuracy)
        if self.tracked_share is not None:
            rows.append(self.tracked_share)
        return tuple(r for r in rows if r.regressed)

    @property
    def regressed(self) -> bool:
        """True when any value regressed beyond its tolerance."""
        return bool(self.regressions)

    def rows(self) -> list[tuple[str, str, str, str, str]]:
        """The table: ``(name, baseline, new, delta, status)`` strings, overall rows last."""
        out = [_row(r, "mm") for r in self.sequences]
        out.append(_row(self.overall, "mm"))
        if self.feature_accuracy is not None:
            out.append(_row(self.feature_accuracy, "%"))
        if self.tracked_share is not None:
            out.append(_row(self.tracked_share, "%"))
        return out

    def to_text(self) -> str:
        """The table as aligned plain text (no trailing newline)."""
        head = ("sequence", "baseline", "new", "delta", "status")
        rows = [head, *self.rows()]
        widths = [max(len(r[i]) for r in rows) for i in range(5)]
        lines = []
        for r in rows:
            cells = [r[0].ljust(widths[0])] + [
                c.rjust(w) for c, w in zip(r[1:], widths[1:], strict=True)
            ]
            lines.append("  ".join(cells).rstrip())
        lines.insert(1, "  ".join("-" * w for w in widths))
        return "\n".join(lines)

    def to_markdown(self) -> str:
        """A Markdown summary (verdict, table, warnings), ending with a newline."""
        verdict = "**regression**" if self.regressed else "no regression"
        lines = [
            "## posetrack compare",
            "",
            f"Baseline `{self.baseline_path}`, new `{self.new_path}`: {verdict} "
            f"(tolerance {self.tolerance_mm:g} mm, {self.tolerance_pct:g} points of "
            f"feature accuracy, {self.tolerance_tracked_pct:g} points of frames tracked).",
            "",
            "| sequence | baseline | new | delta | status |",
            "| --- | ---: | ---: | ---: | --- |",
        ]
        lines += [f"| {' | '.join(r)} |" for r in self.rows()]
        warns = self.warnings()
        if warns:
            lines.append("")
            lines += [f"- warning: {w}" for w in warns]
        return "\n".join(lines) + "\n"

    def warnings(self) -> list[str]:
        """Warning lines (without a prefix): configuration and suite differences."""
        out = []
        if self.new_missing:
            out.append(
                f"the new report's inputs were incomplete ({len(self.new_missing)} missing): "
                + "; ".join(self.new_missing)
            )
        if self.config_differences:
            out.append("the configurations differ: " + "; ".join(self.config_differences))
        if self.only_in_baseline:
            out.append(
                "sequences only in the baseline (not counted): " + ", ".join(self.only_in_baseline)
            )
        if self.only_in_new:
            out.append(
                "sequences only in the new report (not counted): " + ", ".join(self.only_in_new)
            )
        return out


def _fmt(x: float | None, unit: str) -> str:
    if x is None:
        return "-"
    return f"{x:.2f}" if unit == "mm" else f"{x:.1f}"


def _row(d: MetricDelta, unit: str) -> tuple[str, str, str, str, str]:
    status = d.status
    digits = 2 if unit == "mm" else 1
    delta = "-" if d.delta is None else f"{d.delta:+.{digits}f}"
    name = d.name if unit == "mm" else f"{d.name} (%)"
    if d.name == "overall":
        name = "overall (mm)"
    return (name, _fmt(d.baseline, unit), _fmt(d.new, unit), delta, status)


def _flatten(d: Mapping[str, object], prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def config_differences(
    baseline: Mapping[str, Any] | None, new: Mapping[str, Any] | None
) -> tuple[str, ...]:
    """The configuration values that differ, as ``"key: baseline -> new"`` strings.

    Nested objects are compared key by key (dotted keys); a key present on one side only
    shows ``<absent>`` on the other.  Returns ``()`` when either side is ``None``.

    Examples
    --------
    >>> config_differences({"tracker": {"mode": "hybrid"}}, {"tracker": {"mode": "local"}})
    ("tracker.mode: 'hybrid' -> 'local'",)
    """
    if baseline is None or new is None:
        return ()
    a, b = _flatten(baseline), _flatten(new)
    out = []
    for key in sorted(set(a) | set(b)):
        va, vb = a.get(key, "<absent>"), b.get(key, "<absent>")
        if va != vb:
            ra = va if va == "<absent>" else repr(va)
            rb = vb if vb == "<absent>" else repr(vb)
            out.append(f"{key}: {ra} -> {rb}")
    return tuple(out)


def _delta(name: str, va: float | None, vb: float | None, tol: float, worse: int) -> MetricDelta:
    """``vb - va``, regressed when ``worse * delta`` exceeds ``tol``."""
    if va is None or vb is None:
        return MetricDelta(name, va, vb, None, False, "no value")
    d = vb - va
    bad = worse * d > tol
    return MetricDelta(name, va, vb, d, bad, "REGRESSED" if bad else "ok")


def _seq_delta(n: str, a: ReportHeadline, b: ReportHeadline, tol: float) -> MetricDelta:
    """Sequence ``n``'s mean error, in one report only, untracked in ``b``, or compared."""
    sa, sb = a.sequences_mean_error_mm, b.sequences_mean_error_mm
    if n not in sa or n not in sb:
        status = "only in new" if n in sb else "only in baseline"
        return MetricDelta(n, sa.get(n), sb.get(n), None, False, status)
    if sa[n] is not None and sb[n] is None and n in b.sequences_untracked:
        return MetricDelta(n, sa[n], None, None, True, "REGRESSED (no frame tracked)")
    return _delta(n, sa[n], sb[n], tol, 1)


def _share_delta(name: str, va: float | None, vb: float | None, tol: float) -> MetricDelta | None:
    """A share compared in percent (a drop regresses); ``None`` when neither report has it."""
    if va is None and vb is None:
        return None
    return _delta(
        name, None if va is None else 100.0 * va, None if vb is None else 100.0 * vb, tol, -1
    )


def _headline(report: ReportHeadline | EvaluationReport | str | Path) -> ReportHeadline:
    if isinstance(report, ReportHeadline):
        return report
    if isinstance(report, EvaluationReport):
        return headline(report_json(report), "<report in memory>")
    return read_report(report)


def compare_reports(
    baseline: ReportHeadline | EvaluationReport | str | Path,
    new: ReportHeadline | EvaluationReport | str | Path,
    *,
    tolerance_mm: float = 2.0,
    tolerance_pct: float = 10.0,
    tolerance_tracked_pct: float = 1.0,
) -> Comparison:
    """Compare a new evaluation report with a baseline.

    Parameters
    ----------
    baseline, new : ReportHeadline, EvaluationReport, str or Path
        Reports, or paths to read them from (:func:`~.schema.read_report`).
    tolerance_mm : float
        Largest allowed increase of a mean error, millimetres.
    tolerance_pct : float
        Largest allowed drop of the feature accuracy, points of percent.
    tolerance_tracked_pct : float
        Largest allowed drop of the share of frames tracked, points of percent.

    Returns
    -------
    Comparison
        See the module docstring for what counts as a regression.

    Raises
    ------
    ReportError
        A report cannot be read.
    ValueError
        A negative or non-finite tolerance.
    """
    for name, tol in (
        ("tolerance_mm", tolerance_mm),
        ("tolerance_pct", tolerance_pct),
        ("tolerance_tracked_pct", tolerance_tracked_pct),
    ):
        if not (math.isfinite(tol) and tol >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {tol}")
    a = _headline(baseline)
    b = _headline(new)
    names = sorted(set(a.sequences_mean_error_mm) | set(b.sequences_mean_error_mm))
    return Comparison(
        baseline_path=a.path,
        new_path=b.path,
        sequences=tuple(_seq_delta(n, a, b, tolerance_mm) for n in names),
        overall=_delta(
            "overall", a.overall_mean_error_mm, b.overall_mean_error_mm, tolerance_mm, 1
        ),
        feature_accuracy=_share_delta(
            "feature_accuracy", a.feature_accuracy, b.feature_accuracy, tolerance_pct
        ),
        only_in_baseline=tuple(n for n in names if n not in b.sequences_mean_error_mm),
        only_in_new=tuple(n for n in names if n not in a.sequences_mean_error_mm),
        config_differences=config_differences(a.config, b.config),
        tolerance_mm=float(tolerance_mm),
        tolerance_pct=float(tolerance_pct),
        tracked_share=_share_delta(
            "tracked_share", a.tracked_share, b.tracked_share, tolerance_tracked_pct
        ),
        tolerance_tracked_pct=float(tolerance_tracked_pct),
        new_missing=b.missing,
    )
