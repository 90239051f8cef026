"""The evaluation report as a typed object, and ``report.json``: written and read here only.

:func:`~posetrack.evaluation.report.evaluate` returns an :class:`EvaluationReport`; its
parts are frozen dataclasses (:class:`GroupReport`, :class:`Scores`, :class:`Ablation`,
:class:`Missing`, :class:`InputRecord`) holding the metric values of
:mod:`posetrack.evaluation.metrics`.  :func:`report_json` is the one serialiser of the
report (``report.json``, and :attr:`EvaluationReport.data`); :func:`read_report` is its
one reader, for ``posetrack compare``: it reads the part of a report a comparison needs
into a :class:`ReportHeadline`, from a file of any supported schema version, or
(:func:`headline`) from a report in memory.

``report.json``
---------------
``kind`` (:data:`KIND`), ``schema_version`` (:data:`SCHEMA_VERSION`), ``primary``
(``mode``, ``resolution``), ``overall`` and ``sequences.<name>`` (the primary group's),
``modes.<mode>`` and ``groups.<mode>/<resolution>`` (``mode``, ``resolution``,
``overall``, ``sequences``), ``timing.<resolution>`` (``mode`` and Table 1 as
``table``), ``ablation``, ``extrema_cost``, ``complete``, ``missing``, ``warnings``,
``inputs``, ``provenance``, ``stages``, ``config`` and ``mean_error_mm`` (the overall
one).  A sequence entry, and ``overall``, hold the summary fields of every metric (flat)
and their values under ``metrics.<name>``; a sequence's also ``short``.

Schema ``schema_version`` 2 (``posetrack compare`` reads 1 and 2).  Since 1: errors
count the tracked frames only; ``tracked_share``, ``n_untracked`` and ``n_no_person``
beside them; ``complete``, ``missing``, ``warnings``; ``ablation.combined_sequences``
and ``ablation.excluded_sequences``; ``inputs[].sequence_sha256`` and
``inputs[].sequence_verified``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from posetrack.errors import ReportError
from posetrack.evaluation.metrics import (
    MarkerErrorValue,
    Metric,
    MetricValue,
    TimingCombined,
    table_columns,
    value_items,
)
from posetrack.io.files import not_a_file
from posetrack.io.result import STAGES

__all__ = [
    "KIND",
    "SCHEMA_VERSION",
    "SUPPORTED_SCHEMA_VERSIONS",
    "Ablation",
    "AblationRow",
    "EvaluationReport",
    "GroupReport",
    "InputRecord",
    "Missing",
    "ReportHeadline",
    "Scores",
    "ablation_row",
    "headline",
    "jsonable",
    "read_report",
    "report_json",
]

#: ``kind`` of an evaluation report.
KIND = "posetrack-evaluation"
#: The ``schema_version`` :func:`report_json` writes.
SCHEMA_VERSION = 2
#: The ``schema_version`` values :func:`read_report` accepts.
SUPPORTED_SCHEMA_VERSIONS = (1, 2)

V = TypeVar("V", bound=MetricValue)


# ---------------------------------------------------------------------------------------
# the typed report


@dataclass(frozen=True, eq=False)
class Scores:
    """The metric values of one sequence, or of several combined (a table row).

    Attributes
    ----------
    name : str
        The sequence, or ``"COMBINED"``.
    metrics : tuple of Metric
        The plug-ins, in column order.
    values : tuple of MetricValue
        One per metric, same order.
    short : bool or None
        A sequence shorter than :data:`~posetrack.synth.run.SHORT_FRAMES` frames
        (``None`` for a combination).
    """

    name: str
    metrics: tuple[Metric[Any, Any], ...] = field(repr=False)
    values: tuple[MetricValue, ...]
    short: bool | None = None

    def value(self, kind: type[V]) -> V | None:
        """The value of type ``kind`` (e.g. :class:`~.metrics.VoteSequence`), if any."""
        return next((v for v in self.values if isinstance(v, kind)), None)

    def summary(self) -> dict[str, object]:
        """The flat summary: every metric's ``summary_fields`` (``None`` where unknown)."""
        out: dict[str, object] = {}
        for m, v in zip(self.metrics, self.values, strict=True):
            s = v.summary()
            out.update((k, s.get(k)) for k in m.summary_fields)
        return out

    def cells(self) -> dict[str, object]:
        """The metric columns of the per-sequence table (:func:`~.metrics.table_columns`)."""
        cells: dict[str, object] = {}
        for m, v in zip(self.metrics, self.values, strict=True):
            c = v.cells()
            cells.update((k, c.get(k)) for k in m.columns)
        return {c: cells[c] for c in table_columns(self.metrics)}

    @property
    def mean_error_mm(self) -> float | None:
        """Eq. 7 (the marker error's), millimetres."""
        me = self.value(MarkerErrorValue)
        return None if me is None else me.stats.mean_error_mm

    @property
    def std_mm(self) -> float | None:
        """The spread of the visible marker errors, millimetres."""
        me = self.value(MarkerErrorValue)
        return None if me is None else me.stats.std_mm


@dataclass(frozen=True, eq=False)
class GroupReport:
    """The results of one (mode, resolution): per sequence, and combined (``overall``)."""

    mode: str
    resolution: str
    sequences: tuple[Scores, ...]
    overall: Scores

    @property
    def key(self) -> str:
        """``<mode>/<resolution>``."""
        return f"{self.mode}/{self.resolution}"

    @property
    def names(self) -> tuple[str, ...]:
        """The sequences, in input order."""
        return tuple(s.name for s in self.sequences)

    def sequence(self, name: str) -> Scores | None:
        """The scores of sequence ``name``, if the group has it."""
        return next((s for s in self.sequences if s.name == name), None)


@dataclass(frozen=True)
class AblationRow:
    """One row of the ablation table: mean marker error and its spread per mode, mm."""

    sequence: str
    mean_mm: Mapping[str, float | None]
    std_mm: Mapping[str, float | None]


@dataclass(frozen=True)
class Ablation:
    """The ablation table (Fig. 5); ``combined`` only over ``combined_sequences``."""

    columns: tuple[str, ...]
    rows: tuple[AblationRow, ...]
    combined: AblationRow
    combined_sequences: tuple[str, ...]
    excluded_sequences: tuple[str, ...]
    units: str = "mm"


@dataclass(frozen=True)
class Missing:
    """An incomplete input: a sequence without a result (``mode`` None: without a file)."""

    sequence: str
    mode: str | None
    resolution: str | None
    reason: str


@dataclass(frozen=True)
class InputRecord:
    """A result file evaluated, and the sequence file it was scored against."""

    path: str
    sha256: str
    sequence: str
    sequence_file: str
    sequence_sha256: str
    sequence_verified: bool
    mode: str
    resolution: str
    provenance: Mapping[str, Any]


@dataclass(frozen=True, eq=False)
class EvaluationReport:
    """What :func:`~posetrack.evaluation.report.evaluate` returns.

    Attributes
    ----------
    primary : GroupReport
        (hybrid, full), else (hybrid, half), else the first; its numbers are
        ``overall`` and ``sequences`` of ``report.json``.
    groups : tuple of GroupReport
        Every (mode, resolution), in input order.
    modes : mapping of str -> GroupReport
        Each mode's group at full resolution (else half), in ablation order.
    timing : mapping of str -> GroupReport
        Per resolution, the group whose Table 1 is reported (hybrid, else the first
        mode present there).
    ablation : Ablation or None
        With several modes.
    missing : tuple of Missing
    warnings : tuple of str
        About the inputs, one line each.
    inputs : tuple of InputRecord
    provenance : mapping
    config : mapping
        The resolved configuration of the first primary result.
    extrema_cost : mapping or None
        The data of Fig. 3 (``posetrack bench-extrema``).
    stages : tuple of str
        The timing stages.
    """

    primary: GroupReport
    groups: tuple[GroupReport, ...]
    modes: Mapping[str, GroupReport]
    timing: Mapping[str, GroupReport]
    ablation: Ablation | None
    missing: tuple[Missing, ...]
    warnings: tuple[str, ...]
    inputs: tuple[InputRecord, ...]
    provenance: Mapping[str, Any]
    config: Mapping[str, Any]
    extrema_cost: Mapping[str, Any] | None = None
    stages: tuple[str, ...] = STAGES

    @property
    def overall(self) -> Scores:
        """The primary group's combination."""
        return self.primary.overall

    @property
    def overall_mean_error_mm(self) -> float | None:
        """Eq. 7 over all sequences of the primary group, millimetres."""
        return self.overall.mean_error_mm

    @property
    def complete(self) -> bool:
        """False when a sequence is missing somewhere (:attr:`missing`)."""
        return not self.missing

    def missing_summary(self) -> str:
        """The missing inputs on one line (empty when complete)."""
        return "; ".join(f"{m.sequence}: {m.reason}" for m in self.missing)

    @property
    def data(self) -> dict[str, object]:
        """The content of ``report.json`` (:func:`report_json`)."""
        return report_json(self)


# ---------------------------------------------------------------------------------------
# writing: report.json


def jsonable(value: object) -> object:
    """A part of the report as plain JSON values.

    Dataclasses become objects (metric values by :func:`~.metrics.value_items`: their
    internal fields left out, inline ones flat), mappings objects, tuples lists; numpy
    values are left to the encoder (:func:`posetrack.provenance.to_json`).
    """
    if isinstance(value, MetricValue):
        return {k: jsonable(v) for k, v in value_items(value)}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    return value  # numbers, strings (numpy values: the encoder's, json_default)


def _scores_json(s: Scores) -> dict[str, object]:
    out = s.summary()
    if s.short is not None:
        out["short"] = s.short
    out["metrics"] = {m.name: jsonable(v) for m, v in zip(s.metrics, s.values, strict=True)}
    return out


def _group_json(g: GroupReport) -> dict[str, object]:
    return {
        "mode": g.mode,
        "resolution": g.resolution,
        "overall": _scores_json(g.overall),
        "sequences": {s.name: _scores_json(s) for s in g.sequences},
    }


def ablation_row(row: AblationRow) -> dict[str, object]:
    """A row of the ablation table as written: ``sequence``, ``<mode>``, ``<mode>_std``."""
    out: dict[str, object] = {"sequence": row.sequence}
    for m in row.mean_mm:
        out[m] = row.mean_mm[m]
        out[f"{m}_std"] = row.std_mm[m]
    return out


def _ablation_json(a: Ablation) -> dict[str, object]:
    return {
        "columns": list(a.columns),
        "rows": [ablation_row(r) for r in a.rows],
        "combined": ablation_row(a.combined),
        "combined_sequences": list(a.combined_sequences),
        "excluded_sequences": list(a.excluded_sequences),
        "units": a.units,
    }


def _timing_json(g: GroupReport) -> dict[str, object]:
    t = g.overall.value(TimingCombined)
    return {"mode": g.mode, **({} if t is None else {"table": jsonable(t.table)})}


def report_json(report: EvaluationReport) -> dict[str, object]:
    """The content of ``report.json`` (module docstring), JSON-able."""
    p = report.primary
    overall = _scores_json(p.overall)
    return {
        "kind": KIND,
        "schema_version": SCHEMA_VERSION,
        "primary": {"mode": p.mode, "resolution": p.resolution},
        "overall": overall,
        "sequences": {s.name: _scores_json(s) for s in p.sequences},
        "modes": {m: _group_json(g) for m, g in report.modes.items()},
        "groups": {g.key: _group_json(g) for g in report.groups},
        "timing": {r: _timing_json(g) for r, g in report.timing.items()},
        "ablation": None if report.ablation is None else _ablation_json(report.ablation),
        "extrema_cost": None if report.extrema_cost is None else dict(report.extrema_cost),
        "complete": report.complete,
        "missing": jsonable(report.missing),
        "warnings": list(report.warnings),
        "inputs": jsonable(report.inputs),
        "provenance": dict(report.provenance),
        "stages": list(report.stages),
        # the resolved tracker configuration of the primary results (posetrack compare)
        "config": dict(report.config),
        "mean_error_mm": overall.get("mean_error_mm"),
    }


# ---------------------------------------------------------------------------------------
# reading: the headline numbers a comparison needs


@dataclass(frozen=True)
class ReportHeadline:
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
    config: Mapping[str, Any] | None = None
    tracked_share: float | None = None
    sequences_untracked: frozenset[str] = frozenset()
    missing: tuple[str, ...] = ()


def _shown(value: object) -> str:
    shown = repr(value)
    return shown if len(shown) <= 40 else shown[:37] + "..."


def _number(path: Path, value: object, key: str) -> float:
    if isinstance(value, int | float) and not isinstance(value, bool):
        try:
            if math.isfinite(value):
                return float(value)
        except OverflowError:  # an integer beyond any float
            pass
    raise ReportError(path, f"'{key}' must be a finite number, got {_shown(value)}")


def _count(value: object) -> int | None:
    """A non-negative integer count, else None."""
    if isinstance(value, int) and not isinstance(value, bool) and value >= 0:
        return value
    return None


def _share(path: Path, overall: Mapping[str, object], key: str) -> float | None:
    """``overall.<key>``, a share in [0, 1], if given."""
    if overall.get(key) is None:
        return None
    share = _number(path, overall[key], f"overall.{key}")
    if not 0.0 <= share <= 1.0:
        raise ReportError(path, f"'overall.{key}' must be in [0, 1], got {share}")
    return share


def _tracked_share(path: Path, overall: Mapping[str, object]) -> float | None:
    share = _share(path, overall, "tracked_share")
    if share is not None:
        return share
    n, f = _count(overall.get("n_tracked")), _count(overall.get("n_frames"))
    if n is not None and f and n <= f:
        return n / f
    return None


def _load(path: str | Path) -> tuple[Path, object]:
    """The report file (a folder stands for its report.json) and its parsed JSON."""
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
        return p, json.loads(text)
    except json.JSONDecodeError as exc:
        raise ReportError(p, f"not valid JSON ({exc.msg})", line=exc.lineno) from None
    except (ValueError, RecursionError) as exc:
        raise ReportError(p, f"not valid JSON ({' '.join(str(exc).split())})") from None


def _check_kind(p: Path, data: object) -> Mapping[str, object]:
    """The report object, once its ``kind`` and ``schema_version`` are known ones."""
    if not isinstance(data, dict):
        raise ReportError(p, "the report is not a JSON object")
    kind = data.get("kind")
    if kind != KIND:
        raise ReportError(p, f"not a posetrack evaluation report ('kind' is {_shown(kind)})")
    ver = data.get("schema_version")
    if ver is None:
        raise ReportError(p, "missing required key 'schema_version'")
    if isinstance(ver, bool) or ver not in SUPPORTED_SCHEMA_VERSIONS:
        versions = ", ".join(map(str, SUPPORTED_SCHEMA_VERSIONS))
        raise ReportError(
            p, f"schema_version {_shown(ver)} not supported (this posetrack reads {versions})"
        )
    return data


def _sequences(p: Path, seqs: object) -> tuple[dict[str, float | None], frozenset[str]]:
    """Each sequence's mean error, and those with no frame tracked."""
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
    return per_seq, frozenset(untracked)


def _missing(p: Path, data: Mapping[str, object]) -> tuple[str, ...]:
    miss = data.get("missing")
    missing: list[str] = []
    if miss is not None:
        if not isinstance(miss, list) or not all(isinstance(m, dict) for m in miss):
            raise ReportError(p, "'missing' must be a list of objects")
        missing = [f"{m.get('sequence')}: {m.get('reason')}" for m in miss]
    if data.get("complete") is False and not missing:
        missing = ["(not listed)"]
    return tuple(missing)


def headline(data: object, path: str | Path) -> ReportHeadline:
    """The headline numbers of a report's content.

    Parameters
    ----------
    data : object
        ``report.json`` parsed, or :func:`report_json` of a report in memory.
    path : str or Path
        What an error names.

    Raises
    ------
    ReportError
        As :func:`read_report`.
    """
    p = Path(path)
    doc = _check_kind(p, data)
    overall = doc.get("overall")
    if not isinstance(overall, dict) or "mean_error_mm" not in overall:
        raise ReportError(p, "missing required key 'overall.mean_error_mm'")
    mean = _number(p, overall["mean_error_mm"], "overall.mean_error_mm")
    per_seq, untracked = _sequences(p, doc.get("sequences"))
    acc = _share(p, overall, "feature_accuracy")
    cfg = doc.get("config")
    if cfg is not None and not isinstance(cfg, dict):
        raise ReportError(p, "'config' must be a JSON object")
    missing = _missing(p, doc)
    return ReportHeadline(
        str(p),
        mean,
        per_seq,
        acc,
        cfg,
        tracked_share=_tracked_share(p, overall),
        sequences_untracked=untracked,
        missing=missing,
    )


def read_report(path: str | Path) -> ReportHeadline:
    """Read an evaluation report.

    Parameters
    ----------
    path : str or Path
        A ``report.json`` of ``posetrack evaluate``, or the report folder that holds it.

    Returns
    -------
    ReportHeadline

    Raises
    ------
    ReportError
        One line naming the file: missing, not JSON, not a posetrack evaluation report
        (``kind``), a ``schema_version`` not in :data:`SUPPORTED_SCHEMA_VERSIONS`, or a
        required key absent or not a number.  Extra keys are ignored.
    """
    p, data = _load(path)
    return headline(data, p)
