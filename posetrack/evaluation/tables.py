"""The report's tables (the CSV files) and ``report.md``, from the typed report.

:func:`report_tables` makes ``per_sequence`` (one row per sequence and a ``COMBINED``
row per (mode, resolution), the columns of every metric in
:func:`~posetrack.evaluation.metrics.table_columns` order), ``per_joint``, ``timing``
(Table 1) and, with several modes, ``ablation`` (Fig. 5); :func:`report_markdown` the
Markdown report around them.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping

import pandas as pd

from posetrack.body.skeleton import JOINT_NAMES
from posetrack.evaluation.metrics import JointErrorCombined, TimingCombined
from posetrack.evaluation.schema import EvaluationReport, ablation_row
from posetrack.synth.run import SHORT_FRAMES

__all__ = ["csv_text", "fmt", "markdown_table", "report_markdown", "report_tables"]

_TIMING_COLUMNS = ["resolution", "mode", "stage", "mean_ms", "median_ms", "p95_ms", "share"]


def report_tables(report: EvaluationReport) -> dict[str, pd.DataFrame]:
    """``per_sequence``, ``per_joint``, ``timing`` and (several modes) ``ablation``."""
    seq_rows, joint_rows = [], []
    for g in report.groups:
        for s in (*g.sequences, g.overall):
            head = {"mode": g.mode, "resolution": g.resolution, "sequence": s.name}
            seq_rows.append({**head, **s.cells()})
            je = s.value(JointErrorCombined)
            pj = {} if je is None else je.per_joint_mm
            joint_rows.append({**head, **{j: pj.get(j) for j in JOINT_NAMES}})
    t_rows = []
    for resn, g in report.timing.items():
        t = g.overall.value(TimingCombined)
        for stage, v in ({} if t is None else t.table).items():
            t_rows.append({"resolution": resn, "mode": g.mode, "stage": stage, **v})
    tables = {
        "per_sequence": pd.DataFrame(seq_rows),
        "per_joint": pd.DataFrame(joint_rows),
        "timing": pd.DataFrame(t_rows, columns=_TIMING_COLUMNS),
    }
    ab = report.ablation
    if ab:
        cols = ["sequence", *ab.columns, *(f"{m}_std" for m in ab.columns)]
        rows = [ablation_row(r) for r in (*ab.rows, ab.combined)]
        tables["ablation"] = pd.DataFrame(rows, columns=cols)
    return tables


def fmt(v: object) -> str:
    """A cell of report.md: 3 significant digits below 1, one decimal above, "–" for none."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 1 else f"{v:.1f}"
    return str(v)


def markdown_table(df: pd.DataFrame) -> str:
    """A table as Markdown (cells by :func:`fmt`)."""
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "| " + " | ".join("---" for _ in cols) + " |"]
    for rec in df.to_dict(orient="records"):
        vals = [None if isinstance(v, float) and math.isnan(v) else v for v in rec.values()]
        lines.append("| " + " | ".join(fmt(v) for v in vals) + " |")
    return "\n".join(lines)


def csv_text(df: pd.DataFrame, regenerate: str) -> str:
    """A table as CSV text under a ``# <regenerate>`` comment line."""
    buf = io.StringIO()
    buf.write(f"# {regenerate}\n")
    df.to_csv(buf, index=False, lineterminator="\n")
    return buf.getvalue()


def _headline(report: EvaluationReport) -> list[str]:
    ov = report.overall.summary()
    p = report.primary
    return [
        f"Primary results: mode `{p.mode}`, resolution `{p.resolution}`. "
        f"Average marker error (eq. 7, over the tracked frames): "
        f"**{fmt(ov.get('mean_error_mm'))} mm** (std {fmt(ov.get('std_mm'))} mm); "
        f"frames tracked: {fmt(ov.get('n_tracked'))} of {fmt(ov.get('n_frames'))} "
        f"(share {fmt(ov.get('tracked_share'))}; without a person: "
        f"{fmt(ov.get('n_no_person'))}); frames within 10 cm: "
        f"{fmt(ov.get('within_10cm_share'))}; feature accuracy: "
        f"{fmt(ov.get('feature_accuracy'))} (paper 0.861); database won "
        f"{fmt(ov.get('database_share'))} of the tracked frames.",
        "",
    ]


def _inputs_issues(report: EvaluationReport) -> list[str]:
    parts: list[str] = []
    if report.missing:
        parts += [
            "## Incomplete inputs",
            "",
            "Missing below; each mode's numbers are over the sequences it has, the "
            "ablation's COMBINED row over those every mode has.",
            "",
        ]
        parts += [f"- {m.sequence}: {m.reason}" for m in report.missing]
        parts += [""]
    if report.warnings:
        parts += ["## Warnings", ""]
        parts += [f"- {w}" for w in report.warnings]
        parts += [""]
    return parts


def _per_sequence(report: EvaluationReport, tables: Mapping[str, pd.DataFrame]) -> list[str]:
    parts = [
        "## Per sequence",
        "",
        "Errors in mm over the tracked frames; `tracked_share` of all frames, `n_untracked` "
        "frames not tracked, `n_no_person` of them without a person; `std/median/p95` over "
        "the visible marker errors, `frame_std` over per-frame means; shares in [0, 1].",
        "",
        markdown_table(tables["per_sequence"]),
        "",
    ]
    short = sorted(
        {
            f"{s.name} ({s.summary().get('n_frames')} frames)"
            for g in report.groups
            for s in g.sequences
            if s.short
        }
    )
    if short:
        parts += [
            f"Short sequences (fewer than {SHORT_FRAMES} frames at the camera's rate: too "
            "short to judge a tracker on alone; they count in COMBINED): " + ", ".join(short) + ".",
            "",
        ]
    return parts


def _ablation(report: EvaluationReport, tables: Mapping[str, pd.DataFrame]) -> list[str]:
    ab = report.ablation
    if "ablation" not in tables or ab is None:
        return []
    parts = ["## Ablation (Fig. 5), mean marker error, mm", ""]
    if ab.excluded_sequences:
        parts += [
            "COMBINED over "
            + (", ".join(ab.combined_sequences) or "no sequence")
            + " (the sequences every mode has; left out: "
            + ", ".join(ab.excluded_sequences)
            + ").",
            "",
        ]
    return [*parts, markdown_table(tables["ablation"]), ""]


def _timing_joints(tables: Mapping[str, pd.DataFrame]) -> list[str]:
    return [
        "## Run time per stage (Table 1), ms",
        "",
        "Over every frame after the first of each sequence (the first would carry the"
        " one-off compilation of the numeric kernels).",
        "",
        markdown_table(tables["timing"]),
        "",
        "## Per joint, mean error, mm",
        "",
        markdown_table(tables["per_joint"]),
        "",
    ]


def _extrema_figures_inputs(report: EvaluationReport, figs: Mapping[str, str]) -> list[str]:
    parts: list[str] = []
    ec = report.extrema_cost
    if ec:
        parts += [
            "## Extrema cost per n (Fig. 3)",
            "",
            f"Sequence `{ec.get('sequence')}`, {len(ec.get('frames', []))} frames; restart "
            f"visits / incremental visits = {fmt(ec.get('visits_ratio'))}.",
            "",
        ]
    if figs:
        parts += ["## Figures", ""]
        parts += [f"- [{label}]({rel})" for label, rel in figs.items()]
        parts += [""]
    parts += ["## Inputs", ""]
    parts += [f"- `{i.path}` ({i.mode}/{i.resolution}) sha256 `{i.sha256}`" for i in report.inputs]
    return [*parts, ""]


def report_markdown(
    report: EvaluationReport,
    tables: Mapping[str, pd.DataFrame],
    figs: Mapping[str, str],
    regen: str,
) -> str:
    """``report.md``: the headline numbers, the tables, the figures' links, the inputs.

    Parameters
    ----------
    report : EvaluationReport
    tables : mapping of str -> DataFrame
        :func:`report_tables` of the report.
    figs : mapping of str -> str
        Figure label -> path relative to the report folder.
    regen : str
        The ``made by: <command>`` line.
    """
    parts = ["# posetrack evaluation", "", f"<!-- {regen} -->", ""]
    parts += _headline(report)
    parts += _inputs_issues(report)
    parts += _per_sequence(report, tables)
    parts += _ablation(report, tables)
    parts += _timing_joints(tables)
    parts += _extrema_figures_inputs(report, figs)
    return "\n".join(parts)
