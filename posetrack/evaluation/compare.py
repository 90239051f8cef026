"""Compare two evaluation reports (``report.json`` of ``posetrack evaluate``).

A report is a JSON object with ``kind`` = ``posetrack-evaluation`` and a
``schema_version`` this module reads (:data:`SUPPORTED_SCHEMA_VERSIONS`); it holds at
least ``overall.mean_error_mm`` and ``sequences.<name>.mean_error_mm``; optionally
``overall.feature_accuracy`` (a share in [0, 1]), the tracked frames
(``overall.tracked_share``, or ``overall.n_tracked`` and ``overall.n_frames``),
``complete`` and ``missing`` (incomplete inputs), and ``config`` (the resolved tracker
configuration).  Any other key is ignored.  A report folder stands for its
``report.json``.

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

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from posetrack.errors import InputFileError
from posetrack.io.files import not_a_file

__all__ = [
    "SUPPORTED_SCHEMA_VERSIONS",
    "Comparison",
    "EvalReport",
    "MetricDelta",
    "ReportError",
    "compare_reports",
    "config_differences",
    "read_report",
]


#: ``kind`` of an evaluation report.
REPORT_KIND = "posetrack-evaluation"
#: The ``schema_version`` values :func:`read_report` accepts.
SUPPORTED_SCHEMA_VERSIONS = (1, 2)


class ReportError(InputFileError):
    """An evaluation report is unreadable or lacks a required key."""


@dataclass(frozen=True)
class EvalReport:
    """The parts of an evaluation report that a comparison uses.

    Attributes
    ----------
    path : str
        The file it was read from.
    overall_mean_error_mm : float
        Mean error over all sequences, millimetres.
    sequences_mean_error_mm : dict of str -> float or None
        Mean error of each sequence, millimetres; ``None`` where the report has ``null``
        (no ground truth to measure against).
    feature_accuracy : float or None
        Share of correct features in [0, 1], when the report gives it.
    config : dict or None
        The resolved tracker configuration, when the report gives it.
    tracked_share : float or None
        Share of frames tracked in [0, 1], when the report gives it.
    sequences_untracked : frozenset of str
        Sequences whose mean error is ``null`` because none of their frames was tracked.
    missing : tuple of str
        The report's incomplete inputs (``"sequence: reason"``); empty when complete.
    """

    path: str
    overall_mean_error_mm: float
    sequences_mean_error_mm: dict[str, float | None]
    feature_accuracy: float | None = None
    config: dict[str, Any] | None = None
    tracked_share: float | None = None
    sequences_untracked: frozenset[str] = frozenset()
    missing: tuple[str, ...] = ()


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


def _number(path: Path, value: Any, key: str) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    try:
        ok = ok and math.isfinite(value)
    except OverflowError:
        ok = False
    if not ok:
        shown = repr(value)
        shown = shown if len(shown) <= 40 else shown[:37] + "..."
        raise ReportError(path, f"'{key}' must be a finite number, got {shown}")
    return float(value)


def _count(value: Any) -> int | None:
    """A non-negative integer count, else None."""
    if isinstance(value, int) and not isinstance(value, bool) and value >= 0:
        return value
    return None


def _tracked_share(path: Path, overall: Mapping[str, Any]) -> float | None:
    if overall.get("tracked_share") is not None:
        share = _number(path, overall["tracked_share"], "overall.tracked_share")
        if not 0.0 <= share <= 1.0:
            raise ReportError(path, f"'overall.tracked_share' must be in [0, 1], got {share}")
        return share
    n, f = _count(overall.get("n_tracked")), _count(overall.get("n_frames"))
    if n is not None and f and n <= f:
        return n / f
    return None


def read_report(path: str | Path) -> EvalReport:
    """Read an evaluation report.

    Parameters
    ----------
    path : str or Path
        A ``report.json`` of ``posetrack evaluate``, or the report folder that holds it.

    Returns
    -------
    EvalReport

    Raises
    ------
    ReportError
        One line naming the file: missing, not JSON, not a posetrack evaluation report
        (``kind``), a ``schema_version`` not in :data:`SUPPORTED_SCHEMA_VERSIONS`, or a
        required key absent or not a number.  Extra keys are ignored.
    """
    p = Path(path)
    if p.is_dir():
        p = p / "report.json"
        if not p.is_file():
            raise ReportError(p, "no such report file (the folder holds no report.json)")
    problem = not_a_file(p, "report file")
    if problem:
        raise ReportError(p, problem)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ReportError(p, "no such report file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ReportError(p, f"cannot read the report ({' '.join(str(exc).split())})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ReportError(p, f"not valid JSON ({exc.msg})", line=exc.lineno) from None
    except (ValueError, RecursionError) as exc:
        raise ReportError(p, f"not valid JSON ({' '.join(str(exc).split())})") from None
    if not isinstance(data, dict):
        raise ReportError(p, "the report is not a JSON object")
    kind = data.get("kind")
    if kind != REPORT_KIND:
        shown = repr(kind) if len(repr(kind)) <= 40 else repr(kind)[:37] + "..."
        raise ReportError(p, f"not a posetrack evaluation report ('kind' is {shown})")
    ver = data.get("schema_version")
    if ver is None:
        raise ReportError(p, "missing required key 'schema_version'")
    if isinstance(ver, bool) or ver not in SUPPORTED_SCHEMA_VERSIONS:
        shown = repr(ver) if len(repr(ver)) <= 40 else repr(ver)[:37] + "..."
        versions = ", ".join(map(str, SUPPORTED_SCHEMA_VERSIONS))
        raise ReportError(
            p, f"schema_version {shown} not supported (this posetrack reads {versions})"
        )
    overall = data.get("overall")
    if not isinstance(overall, dict) or "mean_error_mm" not in overall:
        raise ReportError(p, "missing required key 'overall.mean_error_mm'")
    mean = _number(p, overall["mean_error_mm"], "overall.mean_error_mm")
    seqs = data.get("sequences")
    if not isinstance(seqs, dict):
        raise ReportError(p, "missing required key 'sequences' (an object of sequences)")
    per_seq: dict[str, float | None] = {}
    untracked: set[str] = set()
    for name, entry in seqs.items():
        key = f"sequences.{name}.mean_error_mm"
        if not isinstance(entry, dict) or "mean_error_mm" not in entry:
            raise ReportError(p, f"missing required key '{key}'")
        value = entry["mean_error_mm"]
        per_seq[str(name)] = None if value is None else _number(p, value, key)
        if value is None and _count(entry.get("n_tracked")) == 0 and _count(entry.get("n_frames")):
            untracked.add(str(name))
    acc: float | None = None
    if overall.get("feature_accuracy") is not None:
        acc = _number(p, overall["feature_accuracy"], "overall.feature_accuracy")
        if not 0.0 <= acc <= 1.0:
            raise ReportError(p, f"'overall.feature_accuracy' must be in [0, 1], got {acc}")
    cfg = data.get("config")
    if cfg is not None and not isinstance(cfg, dict):
        raise ReportError(p, "'config' must be a JSON object")
    missing: list[str] = []
    miss = data.get("missing")
    if miss is not None:
        if not isinstance(miss, list) or not all(isinstance(m, dict) for m in miss):
            raise ReportError(p, "'missing' must be a list of objects")
        missing = [f"{m.get('sequence')}: {m.get('reason')}" for m in miss]
    if data.get("complete") is False and not missing:
        missing = ["(not listed)"]
    return EvalReport(
        str(p),
        mean,
        per_seq,
        acc,
        cfg,
        tracked_share=_tracked_share(p, overall),
        sequences_untracked=frozenset(untracked),
        missing=tuple(missing),
    )


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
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


def compare_reports(
    baseline: EvalReport | str | Path,
    new: EvalReport | str | Path,
    *,
    tolerance_mm: float = 2.0,
    tolerance_pct: float = 10.0,
    tolerance_tracked_pct: float = 1.0,
) -> Comparison:
    """Compare a new evaluation report with a baseline.

    Parameters
    ----------
    baseline, new : EvalReport, str or Path
        Reports, or paths to read them from.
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
    a = baseline if isinstance(baseline, EvalReport) else read_report(baseline)
    b = new if isinstance(new, EvalReport) else read_report(new)

    def delta(name: str, va: float | None, vb: float | None, tol: float, worse: int) -> MetricDelta:
        if va is None or vb is None:
            return MetricDelta(name, va, vb, None, False, "no value")
        d = vb - va
        bad = worse * d > tol
        return MetricDelta(name, va, vb, d, bad, "REGRESSED" if bad else "ok")

    sa, sb = a.sequences_mean_error_mm, b.sequences_mean_error_mm
    names = sorted(set(sa) | set(sb))

    def seq_delta(n: str) -> MetricDelta:
        if n not in sa or n not in sb:
            status = "only in new" if n in sb else "only in baseline"
            return MetricDelta(n, sa.get(n), sb.get(n), None, False, status)
        if sa[n] is not None and sb[n] is None and n in b.sequences_untracked:
            return MetricDelta(n, sa[n], None, None, True, "REGRESSED (no frame tracked)")
        return delta(n, sa[n], sb[n], tolerance_mm, 1)

    seqs = tuple(seq_delta(n) for n in names)
    overall = delta("overall", a.overall_mean_error_mm, b.overall_mean_error_mm, tolerance_mm, 1)
    acc: MetricDelta | None = None
    if a.feature_accuracy is not None or b.feature_accuracy is not None:
        acc = delta(
            "feature_accuracy",
            None if a.feature_accuracy is None else 100.0 * a.feature_accuracy,
            None if b.feature_accuracy is None else 100.0 * b.feature_accuracy,
            tolerance_pct,
            -1,
        )
    tracked: MetricDelta | None = None
    if a.tracked_share is not None or b.tracked_share is not None:
        tracked = delta(
            "tracked_share",
            None if a.tracked_share is None else 100.0 * a.tracked_share,
            None if b.tracked_share is None else 100.0 * b.tracked_share,
            tolerance_tracked_pct,
            -1,
        )
    return Comparison(
        baseline_path=a.path,
        new_path=b.path,
        sequences=seqs,
        overall=overall,
        feature_accuracy=acc,
        only_in_baseline=tuple(n for n in names if n not in sb),
        only_in_new=tuple(n for n in names if n not in sa),
        config_differences=config_differences(a.config, b.config),
        tolerance_mm=float(tolerance_mm),
        tolerance_pct=float(tolerance_pct),
        tracked_share=tracked,
        tolerance_tracked_pct=float(tolerance_tracked_pct),
        new_missing=b.missing,
    )
