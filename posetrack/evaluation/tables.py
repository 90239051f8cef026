"""The report's tables (the CSV files), and the content of ``report.md`` and ``report.html``.

:func:`report_tables` makes ``per_sequence`` (one row per sequence and a ``COMBINED``
row per (mode, resolution), the columns of every metric in
:func:`~posetrack.evaluation.metrics.table_columns` order), ``per_joint``, ``timing``
(Table 1) and, with several modes, ``ablation``.  :func:`report_document` lays the
report out as a :class:`~posetrack.evaluation.document.Document`, which
:func:`~posetrack.evaluation.document.to_markdown` writes as ``report.md``
(:func:`report_markdown`) and :func:`~posetrack.evaluation.html_report.to_html` as
``report.html``.

The document opens with three headline lines (:func:`headline_lines`): eq. 7 per mode
beside what the paper gives for it (:data:`PAPER_MEAN_ERROR_MM`), the share of frames
tracked per mode, and the worst sequence of the primary results
(:func:`worst_sequence`).  Its tables have at most
:data:`~posetrack.evaluation.document.MAX_COLUMNS` columns (wider ones are split, the
sequence and its frame count leading every part); the SHA-256 of the inputs close it,
in an appendix.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import pandas as pd

from posetrack.body.skeleton import JOINT_NAMES
from posetrack.evaluation.document import (
    Block,
    Bullets,
    Code,
    Comment,
    Document,
    Heading,
    Image,
    Inline,
    Paragraph,
    Strong,
    Summary,
    Table,
    split_columns,
    to_markdown,
)
from posetrack.evaluation.metrics import JointErrorCombined, TimingCombined
from posetrack.evaluation.schema import EvaluationReport, GroupReport, Scores, ablation_row
from posetrack.synth.run import SHORT_FRAMES

__all__ = [
    "PAPER_DATABASE_SHARE",
    "PAPER_FEATURE_ACCURACY",
    "PAPER_MEAN_ERROR_MM",
    "PAPER_MEAN_ERROR_SOURCE",
    "FigurePaths",
    "csv_text",
    "fmt",
    "headline_lines",
    "report_document",
    "report_markdown",
    "report_tables",
    "table_cells",
    "worst_sequence",
]

_TIMING_COLUMNS = ["resolution", "mode", "stage", "mean_ms", "median_ms", "p95_ms", "share"]

#: Eq. 7 per method as the paper (Baak et al., ICCV 2011) prints it, millimetres; ``None``
#: where it prints no number.  Its Fig. 5 compares local optimisation only, database
#: lookup only and the hybrid on the ToF benchmark of Ganapathi et al. (CVPR 2010, 28
#: real SR4000 sequences) as bars, without values in the text: there is no number to
#: read, so all three are ``None`` and the headline says so.
PAPER_MEAN_ERROR_MM: Mapping[str, float | None] = MappingProxyType(
    {"hybrid": None, "local": None, "db": None}
)
#: Where :data:`PAPER_MEAN_ERROR_MM` comes from.
PAPER_MEAN_ERROR_SOURCE = "Fig. 5, real ToF benchmark of Ganapathi et al., CVPR 2010"
#: Share of frames whose five first extrema lie within 0.2 m of their end effectors (§4).
PAPER_FEATURE_ACCURACY = 0.861
#: Share of frames in which the database hypothesis won the vote (§4).
PAPER_DATABASE_SHARE = 0.225

#: The headline's order of the modes: the method first, then its ablations.
_HEADLINE_MODES = ("hybrid", "local", "db")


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


def _pct(share: object) -> str:
    """A share in [0, 1] as a percentage with one decimal (``"–"`` for none)."""
    if not isinstance(share, int | float) or isinstance(share, bool) or not math.isfinite(share):
        return "–"
    return f"{100.0 * share:.1f} %"


def table_cells(df: pd.DataFrame) -> tuple[list[str], list[list[str]]]:
    """The header and the rows of a table as report cells (:func:`fmt`)."""
    cols = [str(c) for c in df.columns]
    rows = []
    for rec in df.to_dict(orient="records"):
        vals = [None if isinstance(v, float) and math.isnan(v) else v for v in rec.values()]
        rows.append([fmt(v) for v in vals])
    return cols, rows


def csv_text(df: pd.DataFrame, regenerate: str) -> str:
    """A table as CSV text under a ``# <regenerate>`` comment line."""
    buf = io.StringIO()
    buf.write(f"# {regenerate}\n")
    df.to_csv(buf, index=False, lineterminator="\n")
    return buf.getvalue()


@dataclass(frozen=True)
class FigurePaths:
    """The report's figures, as paths relative to the report folder.

    Attributes
    ----------
    frame_error : mapping of str -> str
        Per sequence of the primary results, its per-frame error plot.
    ablation : str, optional
        The per-mode error figure (several modes).
    extrema_cost : str, optional
        The extrema cost per n (``posetrack bench-extrema``).
    """

    frame_error: Mapping[str, str] = field(default_factory=dict)
    ablation: str | None = None
    extrema_cost: str | None = None


# ---------------------------------------------------------------------------------------
# the headline


def _mode_label(g: GroupReport, primary: GroupReport) -> str:
    return g.mode if g.resolution == primary.resolution else f"{g.mode} ({g.resolution})"


def _mode_rank(mode: str) -> int:
    return (*_HEADLINE_MODES, mode).index(mode)


def _headline_groups(report: EvaluationReport) -> list[GroupReport]:
    """The primary group, then each other mode's: hybrid, local, db, then others."""
    p = report.primary
    rest = [g for m, g in report.modes.items() if m != p.mode]
    rest.sort(key=lambda g: _mode_rank(g.mode))
    return [p, *rest]


def _ordered_groups(report: EvaluationReport) -> list[GroupReport]:
    """Every group: the primary first, then by mode (as the headline) and resolution."""
    rest = [g for g in report.groups if g is not report.primary]
    rest.sort(key=lambda g: (_mode_rank(g.mode), g.resolution != "full", g.resolution))
    return [report.primary, *rest]


def worst_sequence(group: GroupReport) -> Scores | None:
    """The sequence of ``group`` with the largest eq. 7.

    A sequence none of whose frames was tracked counts as worse than any number (its
    eq. 7 is unknown); sequences without ground-truth markers are left out.  ``None``
    when no sequence has a number or is wholly untracked.
    """
    untracked = [
        s
        for s in group.sequences
        if s.summary().get("n_tracked") == 0 and s.summary().get("n_frames")
    ]
    if untracked:
        return untracked[0]
    scored = [s for s in group.sequences if s.mean_error_mm is not None]
    return max(scored, key=lambda s: s.mean_error_mm or 0.0, default=None)


def _paper_mean_error(modes: Sequence[str]) -> list[Inline]:
    known = [(m, PAPER_MEAN_ERROR_MM.get(m)) for m in modes]
    given = [(m, v) for m, v in known if v is not None]
    if given:
        nums = ", ".join(f"{m} {fmt(v)}" for m, v in given)
        return [f" Paper ({PAPER_MEAN_ERROR_SOURCE}): {nums} mm."]
    return [
        f" Paper ({PAPER_MEAN_ERROR_SOURCE}): the three modes are drawn as bars without "
        "printed values, so there is no paper number to set beside ours; the hybrid is "
        "clearly the lowest there."
    ]


def headline_lines(
    report: EvaluationReport, figs: FigurePaths | None = None
) -> tuple[Paragraph, Paragraph, Paragraph]:
    """The three lines ``report.md`` opens with.

    (a) eq. 7 per mode, millimetres, lower is better, and the paper's (or that it
    prints none); (b) the share of frames tracked per mode; (c) the worst sequence of
    the primary results (:func:`worst_sequence`): name, mode, eq. 7, frames.  The
    numbers are those of ``report.json`` (``modes.<mode>.overall`` and ``sequences``)
    as :func:`fmt` and percentages with one decimal print them.
    """
    groups = _headline_groups(report)
    p = report.primary
    a: list[Inline] = [Strong("Average marker error"), " (eq. 7, mm; lower is better): "]
    for i, g in enumerate(groups):
        if i:
            a.append(", ")
        value = fmt(g.overall.mean_error_mm)
        a += [f"{_mode_label(g, p)} ", Strong(value) if g is p else value]
    a.append(".")
    a += _paper_mean_error([g.mode for g in groups])

    b: list[Inline] = [Strong("Frames tracked"), ": "]
    for i, g in enumerate(groups):
        ov = g.overall.summary()
        sep = ", " if i else ""
        b.append(
            f"{sep}{_mode_label(g, p)} {_pct(ov.get('tracked_share'))} "
            f"({fmt(ov.get('n_tracked'))} of {fmt(ov.get('n_frames'))})"
        )
    b.append("; the errors count the tracked frames only, so read both together.")

    c: list[Inline] = [Strong("Worst sequence"), ": "]
    w = worst_sequence(p)
    if w is None:
        c.append(f"none to name (no sequence of {p.key} has ground-truth markers).")
    else:
        ws = w.summary()
        figure = (
            "n/a, no frame tracked" if w.mean_error_mm is None else f"{fmt(w.mean_error_mm)} mm"
        )
        c += [
            Code(w.name),
            f" (mode {p.mode}, {p.resolution} resolution): {figure} (eq. 7) over "
            f"{fmt(ws.get('n_frames'))} frames, {_pct(ws.get('tracked_share'))} tracked",
        ]
        fe = None if figs is None else figs.frame_error.get(w.name)
        c.append(f"; its per-frame error is plotted below ({fe})." if fe else ".")
    return Paragraph(tuple(a)), Paragraph(tuple(b)), Paragraph(tuple(c))


def _details(report: EvaluationReport) -> Paragraph:
    ov = report.overall.summary()
    p = report.primary
    return Paragraph(
        (
            "Primary results: mode ",
            Code(p.mode),
            ", resolution ",
            Code(p.resolution),
            f"; eq. 7 std {fmt(ov.get('std_mm'))} mm; frames within 10 cm: "
            f"{fmt(ov.get('within_10cm_share'))}; frames without a person: "
            f"{fmt(ov.get('n_no_person'))}; feature accuracy "
            f"{fmt(ov.get('feature_accuracy'))} (paper §4: {PAPER_FEATURE_ACCURACY}); the "
            f"database pose won {fmt(ov.get('database_share'))} of the tracked frames "
            f"(paper §4: {PAPER_DATABASE_SHARE}).",
        )
    )


# ---------------------------------------------------------------------------------------
# sections


def _inputs_issues(report: EvaluationReport) -> list[Block]:
    parts: list[Block] = []
    if report.missing:
        parts += [
            Heading(2, "Incomplete inputs"),
            Paragraph(
                (
                    "Missing below; each mode's numbers are over the sequences it has, the "
                    "ablation's COMBINED row over those every mode has.",
                )
            ),
            Bullets(tuple((f"{m.sequence}: {m.reason}",) for m in report.missing)),
        ]
    if report.warnings:
        parts += [Heading(2, "Warnings"), Bullets(tuple((w,) for w in report.warnings))]
    return parts


def _lead(cols: Sequence[str], first: Sequence[str]) -> list[str]:
    """``cols`` with those of ``first`` that it has moved to the front."""
    lead = [c for c in first if c in cols]
    return [*lead, *(c for c in cols if c not in lead)]


def _per_sequence(report: EvaluationReport, tables: Mapping[str, pd.DataFrame]) -> list[Block]:
    parts: list[Block] = [
        Heading(2, "Per sequence"),
        Paragraph(
            (
                "Errors in mm over the tracked frames (lower is better); ",
                Code("n_frames"),
                " frames in the sequence, ",
                Code("tracked_share"),
                " of them tracked, ",
                Code("n_untracked"),
                " not tracked, ",
                Code("n_no_person"),
                " of these without a person; ",
                Code("std/median/p95"),
                " over the visible marker errors, ",
                Code("frame_std"),
                " over per-frame means; shares in [0, 1]. One table per mode and "
                "resolution; all columns in ",
                Code("per_sequence.csv"),
                ".",
            )
        ),
    ]
    df = tables["per_sequence"]
    for g in _ordered_groups(report):
        sub = df[(df["mode"] == g.mode) & (df["resolution"] == g.resolution)]
        sub = sub.drop(columns=["mode", "resolution"])
        cols = _lead([str(c) for c in sub.columns], ("sequence", "n_frames"))
        head, rows = table_cells(sub[cols])
        keys = 2 if "n_frames" in cols else 1
        parts.append(Heading(3, f"{g.mode} / {g.resolution}"))
        parts += split_columns(head, rows, keys=keys, caption=f"{g.key}")
    short = sorted(
        {
            f"{s.name} ({s.summary().get('n_frames')} frames)"
            for g in report.groups
            for s in g.sequences
            if s.short
        }
    )
    if short:
        parts.append(
            Paragraph(
                (
                    f"Short sequences (fewer than {SHORT_FRAMES} frames at the camera's rate: "
                    "too short to judge a tracker on alone; they count in COMBINED): "
                    + ", ".join(short)
                    + ".",
                )
            )
        )
    return parts


def _frame_figures(report: EvaluationReport, figs: FigurePaths) -> list[Block]:
    if not figs.frame_error:
        return []
    p = report.primary
    return [
        Heading(2, f"Marker error per frame ({p.key})"),
        Paragraph(
            (
                "The mean error of the visible markers in each frame (lower is better); red "
                "dots where the database pose won the vote, grey where the frame was not "
                "tracked, the dashed line the sequence's eq. 7.",
            )
        ),
        *(Image(f"marker error per frame, {name}, {p.key}", path)
          for name, path in figs.frame_error.items()),
    ]  # fmt: skip


def _frames_of(report: EvaluationReport, name: str) -> object:
    """The frame count of sequence ``name`` (from whichever mode has it)."""
    for g in report.modes.values():
        s = g.sequence(name)
        if s is not None and s.summary().get("n_frames") is not None:
            return s.summary().get("n_frames")
    return None


def _ablation(
    report: EvaluationReport, tables: Mapping[str, pd.DataFrame], figs: FigurePaths
) -> list[Block]:
    ab = report.ablation
    if "ablation" not in tables or ab is None:
        return []
    parts: list[Block] = [
        Heading(2, "Ablation: eq. 7 per mode, mm (lower is better)"),
        Paragraph(
            (
                "Local optimisation only (",
                Code("local"),
                "), database lookup only (",
                Code("db"),
                ") and the hybrid (",
                Code("hybrid"),
                "): the average marker error, and in the ",
                Code("_std"),
                " columns its spread over the visible marker errors.",
            )
        ),
    ]
    if ab.excluded_sequences:
        parts.append(
            Paragraph(
                (
                    "COMBINED over "
                    + (", ".join(ab.combined_sequences) or "no sequence")
                    + " (the sequences every mode has; left out: "
                    + ", ".join(ab.excluded_sequences)
                    + ").",
                )
            )
        )
    df = tables["ablation"].copy()
    frames: list[object] = [_frames_of(report, r.sequence) for r in ab.rows]
    known = [_frames_of(report, n) for n in ab.combined_sequences]
    frames.append(sum(int(f) for f in known if isinstance(f, int)) if None not in known else None)
    df.insert(1, "n_frames", frames)
    head, rows = table_cells(df)
    parts += split_columns(head, rows, keys=2, caption="eq. 7 per mode")
    if figs.ablation:
        parts += [
            Paragraph(
                (
                    "The figure shows, per sequence and mode, how the per-frame errors "
                    "spread: the median (black bar), the middle half of the frames (box, "
                    "25–75 %) and 90 % of them (line, 5–95 %).",
                )
            ),
            Image("marker error per frame by mode", figs.ablation),
        ]
    return parts


def _timing(tables: Mapping[str, pd.DataFrame]) -> list[Block]:
    head, rows = table_cells(tables["timing"])
    return [
        Heading(2, "Run time per stage (Table 1), ms"),
        Paragraph(
            (
                "Over every frame after the first of each sequence (the first would carry "
                "the one-off compilation of the numeric kernels).",
            )
        ),
        *split_columns(head, rows, keys=3),
    ]


def _per_joint(report: EvaluationReport, tables: Mapping[str, pd.DataFrame]) -> list[Block]:
    """Per group, a table of joints (rows) by sequences (columns), frame counts first."""
    parts: list[Block] = [
        Heading(2, "Per joint, mean error, mm"),
        Paragraph(
            (
                "One table per mode and resolution: a row per joint, a column per sequence "
                "(the first row gives its frame count); by sequence in ",
                Code("per_joint.csv"),
                ".",
            )
        ),
    ]
    df = tables["per_joint"]
    for g in _ordered_groups(report):
        sub = df[(df["mode"] == g.mode) & (df["resolution"] == g.resolution)]
        names = [str(n) for n in sub["sequence"]]
        scores = [*g.sequences, g.overall]
        head = ["joint", *names]
        rows = [["n_frames", *(fmt(s.summary().get("n_frames")) for s in scores)]]
        _, cells = table_cells(sub[[c for c in sub.columns if c in JOINT_NAMES]])
        for j, joint in enumerate(c for c in sub.columns if c in JOINT_NAMES):
            rows.append([str(joint), *(r[j] for r in cells)])
        parts.append(Heading(3, f"{g.mode} / {g.resolution}"))
        parts += split_columns(head, rows, keys=1, caption=f"{g.key}, mm")
    return parts


def _extrema(report: EvaluationReport, figs: FigurePaths) -> list[Block]:
    ec = report.extrema_cost
    if not ec:
        return []
    parts: list[Block] = [
        Heading(2, "Extrema cost per n (Fig. 3)"),
        Paragraph(
            (
                "Sequence ",
                Code(str(ec.get("sequence"))),
                f", {len(ec.get('frames', []))} frames; restart visits / incremental visits "
                f"= {fmt(ec.get('visits_ratio'))} (higher: the incremental search saves more).",
            )
        ),
    ]
    if figs.extrema_cost:
        parts.append(Image("nodes visited and time for the n-th extremum", figs.extrema_cost))
    return parts


def _appendix(report: EvaluationReport) -> list[Block]:
    rows = [(i.path, i.mode, i.resolution, i.sequence, i.sha256) for i in report.inputs]
    return [
        Heading(2, "Appendix: inputs and their SHA-256"),
        Paragraph(
            (
                "The result files evaluated (their sequences' SHA-256 are in ",
                Code("report.json"),
                ", ",
                Code("inputs"),
                ").",
            )
        ),
        Table(("result", "mode", "resolution", "sequence", "SHA-256"), tuple(rows)),
    ]


def report_document(
    report: EvaluationReport,
    tables: Mapping[str, pd.DataFrame],
    figs: FigurePaths,
    regen: str,
) -> Document:
    """The report's content, for ``report.md`` and ``report.html`` alike.

    Parameters
    ----------
    report : EvaluationReport
    tables : mapping of str -> DataFrame
        :func:`report_tables` of the report.
    figs : FigurePaths
        The figures written beside the report.
    regen : str
        The ``made by: <command>`` line.
    """
    blocks: list[Block] = [Summary(headline_lines(report, figs)), _details(report), Comment(regen)]
    blocks += _inputs_issues(report)
    blocks += _per_sequence(report, tables)
    blocks += _frame_figures(report, figs)
    blocks += _ablation(report, tables, figs)
    blocks += _timing(tables)
    blocks += _per_joint(report, tables)
    blocks += _extrema(report, figs)
    blocks += _appendix(report)
    return Document("posetrack evaluation", tuple(blocks))


def report_markdown(
    report: EvaluationReport,
    tables: Mapping[str, pd.DataFrame],
    figs: FigurePaths,
    regen: str,
) -> str:
    """``report.md``: :func:`report_document` as Markdown."""
    return to_markdown(report_document(report, tables, figs, regen))
