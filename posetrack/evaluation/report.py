"""The evaluation report: results paired with their sequences, scored, written.

:func:`evaluate` reads tracking results (``posetrack track``), pairs each with the
sequence it was made from (:func:`posetrack.io.result.locate_sequence`), runs every
metric plug-in of :data:`posetrack.evaluation.metrics.METRICS` per sequence and combines
them, grouped by (mode, resolution), into an
:class:`~posetrack.evaluation.schema.EvaluationReport`.  :func:`write_report` writes
``report.json`` (:func:`~posetrack.evaluation.schema.report_json`), ``per_sequence.csv``,
``per_joint.csv``, ``timing.csv`` (``ablation.csv`` with several modes), ``report.md``
and ``report.html`` (one content, :mod:`posetrack.evaluation.tables`, written by
:mod:`~posetrack.evaluation.document` and :mod:`~posetrack.evaluation.html_report`)
and ``figures/*.png``, each atomically, and only once all of them are made.  The data
of Fig. 3 come from ``posetrack bench-extrema``
(:func:`posetrack.tracking.extrema_bench.bench_extrema`, read by
:func:`read_extrema_cost`).

Groups
------
* The *primary* group is (hybrid, full), else (hybrid, half), else the first; its numbers
  are ``overall`` and ``sequences.<name>`` of ``report.json``.
* ``modes.<mode>`` holds each mode's group at full resolution (else half).
* ``timing.<resolution>`` is Table 1 over the hybrid results at that resolution (else
  the first mode present there), over the frames after the first of each sequence.
* ``config`` is the resolved configuration of the first primary result, so that
  ``posetrack compare`` can list configuration differences.

Checks
------
Nothing is scored that cannot be scored right.  A result is refused (one-line
:class:`EvaluationError` or :class:`~posetrack.errors.ResultError`) when its sequence
cannot be found, is not the one it was tracked on (its SHA-256 differs from the one the
result records; ``allow_changed_sequence`` turns that into a warning), has another name,
frame or marker count, or when the result has NaN for a marker the sequence has a vertex
for in a tracked frame.  An *incomplete* input is reported, not refused: a sequence
listed in the ``suite.json`` of a sequence folder whose file is missing, or a sequence
that some (mode, resolution) group lacks; ``missing`` lists them, ``complete`` is false,
and the ablation's ``COMBINED`` row is computed only over the sequences every mode has
(``combined_sequences``).

Schema: :mod:`posetrack.evaluation.schema`.
"""

from __future__ import annotations

import dataclasses
import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from posetrack.batch import BatchParams, Task, TaskFailure, raise_failures, run_tasks
from posetrack.errors import EvaluationError
from posetrack.evaluation import plots
from posetrack.evaluation.document import to_markdown
from posetrack.evaluation.html_report import to_html
from posetrack.evaluation.metrics import (
    METRICS,
    MarkerErrorSequence,
    Metric,
    TrackedSequence,
    VoteSequence,
)
from posetrack.evaluation.schema import (
    KIND,
    SCHEMA_VERSION,
    Ablation,
    AblationRow,
    EvaluationReport,
    GroupReport,
    InputRecord,
    Missing,
    Scores,
    report_json,
)
from posetrack.evaluation.tables import FigurePaths, csv_text, report_document, report_tables
from posetrack.io.atomic import write_bytes_atomic
from posetrack.io.result import SequenceLocation, TrackResult, locate_sequence, read_result
from posetrack.io.sequence import Sequence as PtSequence
from posetrack.io.sequence import read_sequence
from posetrack.progress import Progress
from posetrack.provenance import file_sha256, make_provenance, to_json
from posetrack.synth.run import SHORT_FRAMES

__all__ = [
    "KIND",
    "SCHEMA_VERSION",
    "EvaluationError",
    "EvaluationReport",
    "evaluate",
    "read_extrema_cost",
    "write_report",
]

#: The modes in ablation order.
MODES = ("local", "db", "hybrid")
#: The manifest ``posetrack synth`` writes into a sequence folder.
SUITE_MANIFEST = "suite.json"
_SUITE_KIND = "posetrack-synth-manifest"


def _check_pair(rp: Path, res: TrackResult, sp: Path, seq: PtSequence) -> None:
    """The result belongs to this sequence, and has a number wherever one is scored."""
    if seq.name != res.sequence_name:
        raise EvaluationError(
            rp, f"result of sequence '{res.sequence_name}' but {sp} holds '{seq.name}'"
        )
    if seq.n_frames != res.n_frames:
        raise EvaluationError(rp, f"{res.n_frames} frames but {sp} has {seq.n_frames}")
    if seq.markers_cam is not None and seq.markers_cam.shape != res.markers_cam.shape:
        raise EvaluationError(rp, f"marker count differs from {sp}")
    if seq.marker_vertex is not None and res.markers_cam.shape[1] == seq.marker_vertex.size:
        has_vertex = np.asarray(seq.marker_vertex) >= 0
        bad = (
            ~np.isfinite(res.markers_cam).all(axis=-1)
            & has_vertex[None, :]
            & np.asarray(res.tracked, dtype=bool)[:, None]
        )
        if bad.any():
            k, j = (int(v) for v in np.argwhere(bad)[0])
            names = list(seq.marker_names or ())
            label = names[j] if j < len(names) else str(j)
            raise EvaluationError(
                rp, f"marker '{label}' is NaN in a tracked frame (the sequence has a vertex "
                "for it)", frame=k
            )  # fmt: skip


def _read_manifest(path: Path) -> list[tuple[str, str]] | None:
    """(name, file) of every sequence a ``suite.json`` lists; None if not a synth manifest."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        msg = " ".join(str(exc).split())
        raise EvaluationError(path, f"not a readable JSON suite manifest ({msg})") from None
    if not isinstance(doc, dict) or doc.get("kind") != _SUITE_KIND:
        return None
    seqs = doc.get("sequences")
    if not isinstance(seqs, list):
        raise EvaluationError(path, "'sequences' must be a list")
    out = []
    for i, e in enumerate(seqs):
        if not (isinstance(e, dict) and isinstance(e.get("name"), str)
                and isinstance(e.get("file"), str)):  # fmt: skip
            raise EvaluationError(path, f"sequences[{i}] needs a 'name' and a 'file'")
        out.append((e["name"], e["file"]))
    return out


def _missing(groups: Sequence[GroupReport], folders: Sequence[Path]) -> tuple[Missing, ...]:
    """What is missing: every sequence of a group or of a suite manifest, in every group."""
    names: list[str] = []
    for g in groups:
        names.extend(n for n in g.names if n not in names)
    missing: list[Missing] = []
    no_file: set[str] = set()
    for folder in folders:
        mf = folder / SUITE_MANIFEST
        listed = _read_manifest(mf) if mf.is_file() else None
        for name, file in listed or ():
            if name not in names:
                names.append(name)
            if not (folder / file).is_file() and name not in no_file:
                no_file.add(name)
                reason = f"listed in {mf} but its file {folder / file} is missing"
                missing.append(Missing(name, None, None, reason))
    for g in groups:
        for n in names:
            if n not in g.names and n not in no_file:
                missing.append(Missing(n, g.mode, g.resolution, f"no {g.key} result"))
    return tuple(missing)


@dataclass
class _Pairing:
    """The results read so far, each paired with its sequence and scored."""

    dirs: list[Path]
    allow_changed: bool
    metrics: tuple[Metric[Any, Any], ...]
    hashes: dict[Path, str] = field(default_factory=dict)
    sequences: dict[Path, PtSequence] = field(default_factory=dict)
    groups: dict[tuple[str, str], list[Scores]] = field(default_factory=dict)
    configs: dict[tuple[str, str], Mapping[str, Any]] = field(default_factory=dict)
    inputs: list[InputRecord] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    folders: list[Path] = field(default_factory=list)
    defer: bool = False
    pending: list[tuple[int, tuple[str, str], Path, Path]] = field(default_factory=list)

    def score_pending(self, batch: BatchParams, progress: Progress | None) -> None:
        """Score the deferred results as tasks of ``batch`` (:func:`score_pair`)."""
        tasks = [
            Task(f"{rp.name}", score_pair, (rp, sp, self.metrics)) for _, _, rp, sp in self.pending
        ]
        done = run_tasks(tasks, batch, progress=progress)
        raise_failures(done)
        for (i, key, _, _), values in zip(self.pending, done, strict=True):
            assert not isinstance(values, TaskFailure)  # raise_failures let none through
            old = self.groups[key][i]
            self.groups[key][i] = dataclasses.replace(old, values=values)
        self.pending.clear()

    def _located(self, rp: Path, loc: SequenceLocation) -> None:
        """Refuse a changed sequence (unless allowed), warn about an unverified one."""
        if loc.changed:
            if not self.allow_changed:
                raise EvaluationError(
                    rp, f"{loc.change()} (track it again, or --allow-changed-sequence)"
                )
            self.warnings.append(
                f"{rp} scored against {loc.path}, which changed since it was tracked "
                f"(SHA-256 {str(loc.recorded_sha256)[:12]}... then, {str(loc.sha256)[:12]}... now)"
            )
        elif not loc.verified:
            self.warnings.append(
                f"{rp} records no SHA-256 of its sequence: {loc.path} not verified"
            )

    def _sequence(self, sp: Path) -> PtSequence:
        key = sp.resolve()
        if key not in self.sequences:
            self.sequences[key] = read_sequence(sp, load_depth=False)
        if key.parent not in self.folders:
            self.folders.append(key.parent)
        return self.sequences[key]

    def add(self, rp: Path) -> None:
        """Read result ``rp``, find and check its sequence, score it."""
        res = read_result(rp)
        loc = locate_sequence(rp, res, search_dirs=self.dirs, hashes=self.hashes)
        self._located(rp, loc)
        sp = loc.path
        seq = self._sequence(sp)
        _check_pair(rp, res, sp, seq)
        key = (res.mode, res.resolution)
        group = self.groups.setdefault(key, [])
        if any(s.name == seq.name for s in group):
            raise EvaluationError(
                rp, f"sequence '{seq.name}' given twice for {res.mode}/{res.resolution}"
            )
        self.configs.setdefault(key, res.config)
        if self.defer:  # scored later, on the batch's workers (score_pair)
            values: tuple[Any, ...] = ()
            self.pending.append((len(group), key, rp, sp))
        else:
            values = tuple(m.eval_sequence(seq, res) for m in self.metrics)
        group.append(Scores(seq.name, self.metrics, values, short=res.n_frames < SHORT_FRAMES))
        self.inputs.append(
            InputRecord(
                path=str(rp),
                sha256=file_sha256(rp),
                sequence=seq.name,
                sequence_file=str(sp),
                sequence_sha256=loc.sha256 or self.hashes.get(sp.resolve()) or file_sha256(sp),
                sequence_verified=loc.verified,
                mode=res.mode,
                resolution=res.resolution,
                provenance=res.provenance,
            )
        )


def score_pair(
    result_path: Path, sequence_path: Path, metrics: tuple[Metric[Any, Any], ...]
) -> tuple[Any, ...]:
    """Every metric's value of one (checked) result and its sequence (a batch task)."""
    res = read_result(result_path)
    seq = read_sequence(sequence_path, load_depth=False)
    return tuple(m.eval_sequence(seq, res) for m in metrics)


def _combine(per_sequence: Sequence[Scores], metrics: tuple[Metric[Any, Any], ...]) -> Scores:
    """Every metric combined over the sequences: the ``COMBINED`` row."""
    values = tuple(m.combine([s.values[i] for s in per_sequence]) for i, m in enumerate(metrics))
    return Scores("COMBINED", metrics, values)


def _mode_order(mode: str) -> tuple[bool, int, str]:
    return (mode not in MODES, MODES.index(mode) if mode in MODES else 0, mode)


def _modes(groups: Mapping[tuple[str, str], GroupReport]) -> dict[str, GroupReport]:
    """Each mode's group at full resolution, else half, in :data:`MODES` order."""
    modes = sorted({k[0] for k in groups}, key=_mode_order)
    return {m: groups[(m, "full")] if (m, "full") in groups else groups[(m, "half")] for m in modes}


def _timing(groups: Mapping[tuple[str, str], GroupReport]) -> dict[str, GroupReport]:
    """Per resolution, the group of Table 1: hybrid, else the first mode in MODES order."""
    out: dict[str, GroupReport] = {}
    for resn in ("full", "half"):
        cands = sorted(
            (k for k in groups if k[1] == resn),
            key=lambda k: MODES.index(k[0]) if k[0] in MODES else len(MODES),
        )
        if cands:
            out[resn] = groups[("hybrid", resn) if ("hybrid", resn) in groups else cands[0]]
    return out


def _ablation_row(name: str, scores: Mapping[str, Scores | None]) -> AblationRow:
    return AblationRow(
        name,
        {m: None if s is None else s.mean_error_mm for m, s in scores.items()},
        {m: None if s is None else s.std_mm for m, s in scores.items()},
    )


def _ablation(modes: Mapping[str, GroupReport], metrics: tuple[Metric[Any, Any], ...]) -> Ablation:
    """The ablation table; its COMBINED row only over sequences present in every mode."""
    names: list[str] = []
    for g in modes.values():
        names.extend(n for n in g.names if n not in names)
    cols = [m for m in MODES if m in modes] + [m for m in modes if m not in MODES]
    rows = tuple(_ablation_row(n, {m: modes[m].sequence(n) for m in cols}) for n in names)
    common = [n for n in names if all(n in modes[m].names for m in cols)]
    combined: dict[str, Scores | None] = {}
    for m in cols:
        g = modes[m]
        if len(g.names) == len(common):  # the mode's own overall row
            combined[m] = g.overall
        else:
            combined[m] = _combine([s for s in g.sequences if s.name in common], metrics)
    return Ablation(
        columns=tuple(cols),
        rows=rows,
        combined=_ablation_row("COMBINED", combined),
        combined_sequences=tuple(common),
        excluded_sequences=tuple(n for n in names if n not in common),
    )


def _report(
    pairing: _Pairing, extrema_cost: Mapping[str, Any] | None, command: str | None
) -> EvaluationReport:
    """The report of the paired results."""
    metrics = pairing.metrics
    groups = {
        k: GroupReport(k[0], k[1], tuple(seqs), _combine(seqs, metrics))
        for k, seqs in pairing.groups.items()
    }
    primary = next(
        (k for k in (("hybrid", "full"), ("hybrid", "half")) if k in groups), sorted(groups)[0]
    )
    modes = _modes(groups)
    return EvaluationReport(
        primary=groups[primary],
        groups=tuple(groups.values()),
        modes=modes,
        timing=_timing(groups),
        ablation=_ablation(modes, metrics) if len(modes) > 1 else None,
        missing=_missing(tuple(groups.values()), pairing.folders),
        warnings=tuple(pairing.warnings),
        inputs=tuple(pairing.inputs),
        provenance=make_provenance(
            command=command, config={}, inputs=[i.path for i in pairing.inputs]
        ),
        config=pairing.configs.get(primary, {}),
        extrema_cost=dict(extrema_cost) if extrema_cost is not None else None,
    )


def evaluate(
    result_paths: Sequence[str | Path],
    *,
    extrema_cost: Mapping[str, Any] | None = None,
    metrics: Sequence[Metric[Any, Any]] = METRICS,
    command: str | None = None,
    sequence_dirs: Sequence[str | Path] = (),
    allow_changed_sequence: bool = False,
    batch: BatchParams | None = None,
    progress: Progress | None = None,
) -> EvaluationReport:
    """Evaluate tracking results against the ground truth of their sequences (§4).

    Parameters
    ----------
    result_paths : paths
        Result files (``posetrack track``); several modes and resolutions may be mixed.
    extrema_cost : mapping, optional
        The data of Fig. 3 (:func:`~posetrack.tracking.extrema_bench.bench_extrema`,
        ``posetrack bench-extrema``).
    metrics : sequence of Metric
        The plug-ins (default :data:`~posetrack.evaluation.metrics.METRICS`).
    command : str, optional
        The command line, for the provenance record.
    sequence_dirs : paths
        Folders to look for the sequences in first (moved sequences, found by name or by
        SHA-256; :func:`~posetrack.io.result.locate_sequence`).  Their ``suite.json`` is
        checked as well.
    allow_changed_sequence : bool
        Score a result against a sequence whose SHA-256 differs from the one it was
        tracked on (a warning in the report) instead of refusing it.
    batch : BatchParams, optional
        On a cluster (:mod:`posetrack.batch`) every result is checked here and scored on
        the workers, one task per result; the report is the same.
    progress : Progress, optional
        Finished scoring tasks, on a cluster.

    Returns
    -------
    EvaluationReport
        Its :attr:`~EvaluationReport.missing` lists incomplete inputs (module docstring).

    Raises
    ------
    EvaluationError
        A result's sequence file is missing, changed since it was tracked or does not
        match the result, a marker is NaN in a tracked frame, or a (sequence, mode,
        resolution) is given twice.
    ResultError, SequenceError
        An unreadable or degenerate input.
    """
    if not result_paths:
        raise ValueError("no result files")
    dirs = [Path(d) for d in sequence_dirs]
    for d in dirs:
        if not d.is_dir():
            raise EvaluationError(d, "not a folder (of sequences)")
    prm = batch if batch is not None else BatchParams()
    pairing = _Pairing(dirs, allow_changed_sequence, tuple(metrics), defer=prm.distributed)
    for rp in map(Path, result_paths):
        pairing.add(rp)
    pairing.score_pending(prm, progress)
    for d in dirs:
        if d.resolve() not in pairing.folders:
            pairing.folders.append(d.resolve())
    return _report(pairing, extrema_cost, command)


# ---------------------------------------------------------------------------------------
# writing


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name) or "sequence"


def _figures(report: EvaluationReport) -> tuple[dict[str, bytes], FigurePaths]:
    """The figures' PNG bytes by path in the report folder, and where each one is."""
    files: dict[str, bytes] = {}
    frame_error: dict[str, str] = {}
    p = report.primary
    for s in p.sequences:
        me = s.value(MarkerErrorSequence)
        if me is None:
            continue
        vote = s.value(VoteSequence)
        tr = s.value(TrackedSequence)
        rel = f"figures/error_{_safe(s.name)}.png"
        files[rel] = plots.frame_error_png(
            s.name,
            me.frame_error_mm,
            vote.database_frames if vote is not None else [],
            mode=p.key,
            untracked_frames=tr.untracked_frames if tr is not None else (),
            mean_error_mm=me.stats.mean_error_mm,
        )
        frame_error[s.name] = rel
    ab = report.ablation
    ablation = None
    if ab:
        groups = [r.sequence for r in ab.rows]
        errors: dict[str, list[list[float | None]]] = {}
        for m in ab.columns:
            per_seq = []
            for name in groups:
                sc = report.modes[m].sequence(name)
                me = None if sc is None else sc.value(MarkerErrorSequence)
                per_seq.append(list(me.frame_error_mm) if me is not None else [])
            pooled = [v for name, e in zip(groups, per_seq, strict=True)
                      if name in ab.combined_sequences for v in e]  # fmt: skip
            errors[m] = [*per_seq, pooled] if len(groups) > 1 else per_seq
        labels = [*groups, plots.POOLED] if len(groups) > 1 else groups
        ablation = "figures/ablation.png"
        files[ablation] = plots.ablation_png(labels, errors)
    extrema = None
    if report.extrema_cost:
        extrema = "figures/extrema_cost.png"
        files[extrema] = plots.extrema_cost_png(report.extrema_cost)
    return files, FigurePaths(frame_error, ablation, extrema)


def write_report(report: EvaluationReport, out_dir: str | Path) -> dict[str, Path]:
    """Write the report files into ``out_dir`` (created), each atomically.

    Every file is made in memory first, so that a failure writes nothing.
    ``report.md`` and ``report.html`` render one
    :func:`~posetrack.evaluation.tables.report_document`; the HTML file embeds the
    figures, so that it can be opened, or sent, on its own.

    Returns
    -------
    dict of str -> Path
        The files written (``report.json``, ``report.md``, ``report.html``, the CSV
        tables, the figures).
    """
    out = Path(out_dir)
    regen = f"made by: {report.provenance.get('command') or 'posetrack.evaluation.evaluate'}"
    files, fig_paths = _figures(report)
    tables = report_tables(report)
    for tname, df in tables.items():
        files[f"{tname}.csv"] = csv_text(df, regen).encode("utf-8")
    files["report.json"] = to_json(report_json(report), finite=True).encode("utf-8")
    doc = report_document(report, tables, fig_paths, regen)
    files["report.md"] = to_markdown(doc).encode("utf-8")
    files["report.html"] = to_html(doc, files).encode("utf-8")
    written: dict[str, Path] = {}
    (out / "figures").mkdir(parents=True, exist_ok=True)
    for rel, b in files.items():
        write_bytes_atomic(out / rel, b)
        written[rel] = out / rel
    return written


def read_extrema_cost(path: str | Path) -> Mapping[str, Any]:
    """Read a ``posetrack bench-extrema`` JSON file (:class:`EvaluationError` if bad)."""
    p = Path(path)
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise EvaluationError(p, f"not a readable JSON file ({exc})") from exc
    need = ("n", "incremental_visits", "restart_visits", "incremental_ms", "restart_ms")
    if not isinstance(d, dict) or any(k not in d for k in need):
        raise EvaluationError(p, f"not an extrema-cost file (needs keys {', '.join(need)})")
    return d
