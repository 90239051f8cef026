"""The evaluation report: results paired with their sequences, metrics, tables, figures.

:func:`evaluate` reads tracking results (``posetrack track``), pairs each with the
sequence it was made from (:func:`posetrack.io.result.locate_sequence`), runs every
metric plug-in of :data:`posetrack.evaluation.metrics.METRICS` per sequence and combines
them, grouped by (mode, resolution).  :func:`write_report` writes ``report.json``,
``per_sequence.csv``, ``per_joint.csv``, ``timing.csv`` (``ablation.csv`` with several
modes), ``report.md`` and ``figures/*.png``, each atomically, and only once all of them
are made.  :func:`bench_extrema` makes the data of Fig. 3.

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
:class:`EvaluationError` or :class:`~posetrack.io.result.ResultError`) when its sequence
cannot be found, is not the one it was tracked on (its SHA-256 differs from the one the
result records; ``allow_changed_sequence`` turns that into a warning), has another name,
frame or marker count, or when the result has NaN for a marker the sequence has a vertex
for in a tracked frame.  An *incomplete* input is reported, not refused: a sequence
listed in the ``suite.json`` of a sequence folder whose file is missing, or a sequence
that some (mode, resolution) group lacks; ``missing`` lists them, ``complete`` is false,
and the ablation's ``COMBINED`` row is computed only over the sequences every mode has
(``combined_sequences``).

Schema
------
``schema_version`` 2 (``posetrack compare`` reads 1 and 2).  Since 1: errors count the
tracked frames only; ``tracked_share``, ``n_untracked`` and ``n_no_person`` beside them;
``complete``, ``missing``, ``warnings``; ``ablation.combined_sequences`` and
``ablation.excluded_sequences``; ``inputs[].sequence_sha256`` and
``inputs[].sequence_verified``.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from posetrack.body.skeleton import JOINT_NAMES
from posetrack.errors import InputFileError
from posetrack.evaluation import plots
from posetrack.evaluation.metrics import METRICS, Metric
from posetrack.io.atomic import write_bytes_atomic
from posetrack.io.result import STAGES, TrackResult, locate_sequence, read_result
from posetrack.io.sequence import Sequence as PtSequence
from posetrack.io.sequence import SequenceReader, read_sequence
from posetrack.provenance import file_sha256, make_provenance
from posetrack.synth.run import SHORT_FRAMES
from posetrack.tracking.extrema_bench import extrema_cost_per_n
from posetrack.tracking.prepare import prepare
from posetrack.tracking.tracker import TrackerParams

__all__ = [
    "KIND",
    "SCHEMA_VERSION",
    "EvaluationError",
    "EvaluationReport",
    "bench_extrema",
    "evaluate",
    "read_extrema_cost",
    "write_report",
]

MODES = ("local", "db", "hybrid")
KIND = "posetrack-evaluation"
SCHEMA_VERSION = 2
#: The manifest ``posetrack synth`` writes into a sequence folder.
SUITE_MANIFEST = "suite.json"
_SUITE_KIND = "posetrack-synth-manifest"


class EvaluationError(InputFileError):
    """An input of the evaluation is missing or does not match (one line, file named)."""


@dataclass(frozen=True, eq=False)
class EvaluationReport:
    """What :func:`evaluate` returns.

    Attributes
    ----------
    data : dict
        The JSON-able content of ``report.json``.
    tables : dict of str -> pandas.DataFrame
        ``per_sequence``, ``per_joint``, ``timing`` and, with several modes, ``ablation``.
    """

    data: dict[str, Any]
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)

    @property
    def overall_mean_error_mm(self) -> float | None:
        """Eq. 7 over all sequences of the primary group, millimetres."""
        v = self.data["overall"]["mean_error_mm"]
        return None if v is None else float(v)

    @property
    def complete(self) -> bool:
        """False when a sequence is missing somewhere (:attr:`missing`)."""
        return not self.data["missing"]

    @property
    def missing(self) -> list[dict[str, Any]]:
        """What is missing: ``sequence``, ``mode`` and ``resolution`` (or None), ``reason``."""
        out: list[dict[str, Any]] = self.data["missing"]
        return out

    @property
    def warnings(self) -> list[str]:
        """Warnings about the inputs (one line each), also in ``report.md``."""
        out: list[str] = self.data["warnings"]
        return out

    def missing_summary(self) -> str:
        """The missing inputs on one line (empty when complete)."""
        return "; ".join(f"{m['sequence']}: {m['reason']}" for m in self.missing)


def _public(d: Mapping[str, Any]) -> dict[str, Any]:
    """A metric dict without its internal (``_``) keys."""
    return {k: v for k, v in d.items() if not k.startswith("_")}


def _summary(metrics: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The headline numbers of one sequence (or a combination), flat."""
    me = metrics.get("marker_error", {})
    je = metrics.get("joint_error", {})
    fa = metrics.get("feature_accuracy", {})
    vo = metrics.get("vote", {})
    tr = metrics.get("tracked", {})
    worst = me.get("worst")
    if worst is None and me.get("worst_frame") is not None:
        worst = {"frame": me["worst_frame"], "error_mm": me["worst_frame_error_mm"]}
    return {
        "mean_error_mm": me.get("mean_error_mm"),
        "tracked_share": tr.get("tracked_share"),
        "std_mm": me.get("std_mm"),
        "median_mm": me.get("median_mm"),
        "p95_mm": me.get("p95_mm"),
        "frame_std_mm": me.get("frame_std_mm"),
        "worst_frame": worst,
        "within_10cm_share": me.get("within_share"),
        "joint_mean_error_mm": je.get("mean_error_mm"),
        "feature_accuracy": fa.get("share"),
        "database_share": vo.get("database_share"),
        "n_tracked": tr.get("n_tracked", vo.get("n_tracked")),
        "n_frames": tr.get("n_frames", vo.get("n_frames")),
        "n_untracked": tr.get("n_untracked"),
        "n_no_person": tr.get("n_no_person"),
    }


@dataclass
class _Group:
    mode: str
    resolution: str
    names: list[str] = field(default_factory=list)
    per_seq: list[dict[str, dict[str, Any]]] = field(default_factory=list)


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


def _missing(
    groups: Mapping[tuple[str, str], _Group], folders: Sequence[Path]
) -> list[dict[str, Any]]:
    """What is missing: every sequence of a group or of a suite manifest, in every group."""
    names: list[str] = []
    for g in groups.values():
        names.extend(n for n in g.names if n not in names)
    missing: list[dict[str, Any]] = []
    no_file: set[str] = set()
    for folder in folders:
        mf = folder / SUITE_MANIFEST
        listed = _read_manifest(mf) if mf.is_file() else None
        for name, file in listed or ():
            if name not in names:
                names.append(name)
            if not (folder / file).is_file() and name not in no_file:
                no_file.add(name)
                missing.append(
                    {
                        "sequence": name,
                        "mode": None,
                        "resolution": None,
                        "reason": f"listed in {mf} but its file {folder / file} is missing",
                    }
                )
    for (mode, resn), g in groups.items():
        for n in names:
            if n not in g.names and n not in no_file:
                missing.append(
                    {"sequence": n, "mode": mode, "resolution": resn,
                     "reason": f"no {mode}/{resn} result"}
                )  # fmt: skip
    return missing


def evaluate(
    result_paths: Sequence[str | Path],
    *,
    extrema_cost: Mapping[str, Any] | None = None,
    metrics: Sequence[Metric] = METRICS,
    command: str | None = None,
    sequence_dirs: Sequence[str | Path] = (),
    allow_changed_sequence: bool = False,
) -> EvaluationReport:
    """Evaluate tracking results against the ground truth of their sequences (§4).

    Parameters
    ----------
    result_paths : paths
        Result files (``posetrack track``); several modes and resolutions may be mixed.
    extrema_cost : mapping, optional
        The data of Fig. 3 (:func:`bench_extrema`, ``posetrack bench-extrema``).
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
    hashes: dict[Path, str] = {}
    seq_cache: dict[Path, PtSequence] = {}
    groups: dict[tuple[str, str], _Group] = {}
    inputs: list[dict[str, Any]] = []
    configs: dict[tuple[str, str], dict[str, Any]] = {}
    warnings: list[str] = []
    folders: list[Path] = []
    for rp in map(Path, result_paths):
        res = read_result(rp)
        loc = locate_sequence(rp, res, search_dirs=dirs, hashes=hashes)
        sp = loc.path
        if loc.changed:
            if not allow_changed_sequence:
                raise EvaluationError(
                    rp, f"{loc.change()} (track it again, or --allow-changed-sequence)"
                )
            warnings.append(
                f"{rp} scored against {sp}, which changed since it was tracked "
                f"(SHA-256 {str(loc.recorded_sha256)[:12]}... then, {str(loc.sha256)[:12]}... now)"
            )
        elif not loc.verified:
            warnings.append(f"{rp} records no SHA-256 of its sequence: {sp} not verified")
        key_path = sp.resolve()
        if key_path not in seq_cache:
            seq_cache[key_path] = read_sequence(sp, load_depth=False)
        if key_path.parent not in folders:
            folders.append(key_path.parent)
        seq = seq_cache[key_path]
        _check_pair(rp, res, sp, seq)
        g = groups.setdefault((res.mode, res.resolution), _Group(res.mode, res.resolution))
        if seq.name in g.names:
            raise EvaluationError(
                rp, f"sequence '{seq.name}' given twice for {res.mode}/{res.resolution}"
            )
        g.names.append(seq.name)
        configs.setdefault((res.mode, res.resolution), res.config)
        g.per_seq.append({m.name: m.compute(seq, res) for m in metrics})
        inputs.append(
            {
                "path": str(rp),
                "sha256": file_sha256(rp),
                "sequence": seq.name,
                "sequence_file": str(sp),
                "sequence_sha256": loc.sha256 or hashes.get(key_path) or file_sha256(sp),
                "sequence_verified": loc.verified,
                "mode": res.mode,
                "resolution": res.resolution,
                "provenance": res.provenance,
            }
        )
    for d in dirs:
        if d.resolve() not in folders:
            folders.append(d.resolve())
    missing = _missing(groups, folders)

    def group_data(g: _Group) -> dict[str, Any]:
        combined = {m.name: _public(m.combine([p[m.name] for p in g.per_seq])) for m in metrics}
        seqs = {}
        for name, p in zip(g.names, g.per_seq, strict=True):
            pm = {k: _public(v) for k, v in p.items()}
            summ = _summary(pm)
            n = summ.get("n_frames")
            summ["short"] = bool(isinstance(n, int) and n < SHORT_FRAMES)
            seqs[name] = {**summ, "metrics": pm}
        return {
            "mode": g.mode,
            "resolution": g.resolution,
            "overall": {**_summary(combined), "metrics": combined},
            "sequences": seqs,
        }

    gdata = {k: group_data(g) for k, g in groups.items()}
    keys = list(gdata)
    primary = next(
        (k for k in (("hybrid", "full"), ("hybrid", "half")) if k in gdata), sorted(keys)[0]
    )
    modes: dict[str, Any] = {}
    mode_groups: dict[str, _Group] = {}
    for mode in sorted(
        {k[0] for k in keys}, key=lambda m: (m not in MODES, MODES.index(m) if m in MODES else 0, m)
    ):
        k = (mode, "full") if (mode, "full") in gdata else (mode, "half")
        modes[mode] = gdata[k]
        mode_groups[mode] = groups[k]
    timing: dict[str, Any] = {}
    for resn in ("full", "half"):
        cands = [k for k in keys if k[1] == resn]
        if not cands:
            continue
        k = (
            ("hybrid", resn)
            if ("hybrid", resn) in gdata
            else sorted(cands, key=lambda c: MODES.index(c[0]) if c[0] in MODES else 9)[0]
        )
        timing[resn] = {"mode": k[0], **gdata[k]["overall"]["metrics"].get("timing", {})}

    ablation = _ablation(modes, mode_groups, metrics) if len(modes) > 1 else None
    extra_inputs = [i["path"] for i in inputs]
    data: dict[str, Any] = {
        "kind": KIND,
        "schema_version": SCHEMA_VERSION,
        "primary": {"mode": primary[0], "resolution": primary[1]},
        "overall": gdata[primary]["overall"],
        "sequences": gdata[primary]["sequences"],
        "modes": modes,
        "groups": {f"{m}/{r}": v for (m, r), v in gdata.items()},
        "timing": timing,
        "ablation": ablation,
        "extrema_cost": dict(extrema_cost) if extrema_cost is not None else None,
        "complete": not missing,
        "missing": missing,
        "warnings": warnings,
        "inputs": inputs,
        "provenance": make_provenance(command=command, config={}, inputs=extra_inputs),
        "stages": list(STAGES),
        # the resolved tracker configuration of the primary results (posetrack compare)
        "config": configs.get(primary, {}),
    }
    data["mean_error_mm"] = data["overall"]["mean_error_mm"]
    report = EvaluationReport(data=data)
    report.tables.update(_tables(data))
    return report


def _ablation(
    modes: Mapping[str, Any], mode_groups: Mapping[str, _Group], metrics: Sequence[Metric]
) -> dict[str, Any]:
    """The ablation table; its COMBINED row only over sequences present in every mode."""
    names: list[str] = []
    for m in modes.values():
        names.extend(n for n in m["sequences"] if n not in names)
    cols = [m for m in MODES if m in modes] + [m for m in modes if m not in MODES]
    rows = []
    for n in names:
        row: dict[str, Any] = {"sequence": n}
        for m in cols:
            s = modes[m]["sequences"].get(n)
            row[m] = None if s is None else s["mean_error_mm"]
            row[f"{m}_std"] = None if s is None else s["std_mm"]
        rows.append(row)
    common = [n for n in names if all(n in mode_groups[m].names for m in cols)]
    comb: dict[str, Any] = {"sequence": "COMBINED"}
    for m in cols:
        g = mode_groups[m]
        if len(g.names) == len(common):  # the mode's own overall row
            s = modes[m]["overall"]
        else:
            sub = [p for n, p in zip(g.names, g.per_seq, strict=True) if n in common]
            s = _summary({mt.name: mt.combine([p[mt.name] for p in sub]) for mt in metrics})
        comb[m] = s["mean_error_mm"]
        comb[f"{m}_std"] = s["std_mm"]
    return {
        "columns": cols,
        "rows": rows,
        "combined": comb,
        "combined_sequences": common,
        "excluded_sequences": [n for n in names if n not in common],
        "units": "mm",
    }


_SEQ_COLS = (
    "mean_error_mm",
    "tracked_share",
    "std_mm",
    "median_mm",
    "p95_mm",
    "frame_std_mm",
    "worst_frame",
    "worst_frame_error_mm",
    "within_10cm_share",
    "joint_mean_error_mm",
    "feature_accuracy",
    "database_share",
    "n_tracked",
    "n_frames",
    "n_untracked",
    "n_no_person",
)


def _row(name: str, s: Mapping[str, Any]) -> dict[str, Any]:
    w = s.get("worst_frame") or {}
    row: dict[str, Any] = {"sequence": name}
    for c in _SEQ_COLS:
        if c == "worst_frame":
            row[c] = w.get("frame") if name != "COMBINED" else _worst_label(w)
        elif c == "worst_frame_error_mm":
            row[c] = w.get("error_mm")
        else:
            row[c] = s.get(c)
    return row


def _worst_label(w: Mapping[str, Any]) -> str | None:
    if not w:
        return None
    return f"{w.get('sequence')}:{w.get('frame')}"


def _tables(data: Mapping[str, Any]) -> dict[str, pd.DataFrame]:
    seq_rows, joint_rows = [], []
    for g in data["groups"].values():
        items = [*g["sequences"].items(), ("COMBINED", g["overall"])]
        for name, s in items:
            seq_rows.append({"mode": g["mode"], "resolution": g["resolution"], **_row(name, s)})
            pj = s["metrics"].get("joint_error", {}).get("per_joint_mm", {})
            joint_rows.append(
                {
                    "mode": g["mode"],
                    "resolution": g["resolution"],
                    "sequence": name,
                    **{j: pj.get(j) for j in JOINT_NAMES},
                }
            )
    t_rows = []
    for resn, t in data["timing"].items():
        for stage, v in t.get("table", {}).items():
            t_rows.append({"resolution": resn, "mode": t["mode"], "stage": stage, **v})
    tables = {
        "per_sequence": pd.DataFrame(seq_rows),
        "per_joint": pd.DataFrame(joint_rows),
        "timing": pd.DataFrame(
            t_rows,
            columns=["resolution", "mode", "stage", "mean_ms", "median_ms", "p95_ms", "share"],
        ),
    }
    ab = data.get("ablation")
    if ab:
        cols = ["sequence", *ab["columns"], *(f"{m}_std" for m in ab["columns"])]
        tables["ablation"] = pd.DataFrame([*ab["rows"], ab["combined"]], columns=cols)
    return tables


# ---------------------------------------------------------------------------------------
# writing


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name) or "sequence"


def _fmt(v: Any) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 1 else f"{v:.1f}"
    return str(v)


def _md_table(df: pd.DataFrame) -> str:
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "| " + " | ".join("---" for _ in cols) + " |"]
    for rec in df.to_dict(orient="records"):
        vals = [None if isinstance(v, float) and math.isnan(v) else v for v in rec.values()]
        lines.append("| " + " | ".join(_fmt(v) for v in vals) + " |")
    return "\n".join(lines)


def _csv(df: pd.DataFrame, regenerate: str) -> str:
    buf = io.StringIO()
    buf.write(f"# {regenerate}\n")
    df.to_csv(buf, index=False, lineterminator="\n")
    return buf.getvalue()


def write_report(report: EvaluationReport, out_dir: str | Path) -> dict[str, Path]:
    """Write the report files into ``out_dir`` (created), each atomically.

    Every file is made in memory first, so that a failure writes nothing.

    Returns
    -------
    dict of str -> Path
        The files written (``report.json``, ``report.md``, the CSV tables, the figures).
    """
    out = Path(out_dir)
    data = report.data
    regen = f"made by: {data['provenance'].get('command') or 'posetrack.evaluation.evaluate'}"
    files: dict[str, bytes] = {}

    # figures
    fig_links: dict[str, str] = {}
    for name, s in data["sequences"].items():
        me = s["metrics"].get("marker_error", {})
        if not me.get("available"):
            continue
        rel = f"figures/error_{_safe(name)}.png"
        files[rel] = plots.frame_error_png(
            name,
            me["frame_error_mm"],
            s["metrics"].get("vote", {}).get("database_frames", []),
            mean_error_mm=me.get("mean_error_mm"),
        )
        fig_links[f"per-frame error, {name}"] = rel
    ab = data.get("ablation")
    if ab:
        seqs = [r["sequence"] for r in ab["rows"]]
        means = {m: [r[m] for r in ab["rows"]] for m in ab["columns"]}
        stds = {m: [r[f"{m}_std"] for r in ab["rows"]] for m in ab["columns"]}
        files["figures/ablation.png"] = plots.ablation_png(seqs, means, stds)
        fig_links["ablation (Fig. 5)"] = "figures/ablation.png"
    if data.get("extrema_cost"):
        files["figures/extrema_cost.png"] = plots.extrema_cost_png(data["extrema_cost"])
        fig_links["extrema cost per n (Fig. 3)"] = "figures/extrema_cost.png"

    # tables
    for tname, df in report.tables.items():
        files[f"{tname}.csv"] = _csv(df, regen).encode("utf-8")
    text = json.dumps(data, sort_keys=True, indent=1, allow_nan=False, default=_json_default)
    files["report.json"] = text.encode("utf-8")
    files["report.md"] = _markdown(report, fig_links, regen).encode("utf-8")

    written: dict[str, Path] = {}
    (out / "figures").mkdir(parents=True, exist_ok=True)
    for rel, b in files.items():
        write_bytes_atomic(out / rel, b)
        written[rel] = out / rel
    return written


def _json_default(o: object) -> object:
    if isinstance(o, np.generic):
        v = o.item()
        return None if isinstance(v, float) and not math.isfinite(v) else v
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _markdown(report: EvaluationReport, figs: Mapping[str, str], regen: str) -> str:
    d = report.data
    t = report.tables
    ov = d["overall"]
    p = d["primary"]
    parts = [
        "# posetrack evaluation",
        "",
        f"<!-- {regen} -->",
        "",
        f"Primary results: mode `{p['mode']}`, resolution `{p['resolution']}`. "
        f"Average marker error (eq. 7, over the tracked frames): "
        f"**{_fmt(ov['mean_error_mm'])} mm** (std {_fmt(ov['std_mm'])} mm); "
        f"frames tracked: {_fmt(ov.get('n_tracked'))} of {_fmt(ov.get('n_frames'))} "
        f"(share {_fmt(ov.get('tracked_share'))}; without a person: "
        f"{_fmt(ov.get('n_no_person'))}); frames within 10 cm: "
        f"{_fmt(ov['within_10cm_share'])}; feature accuracy: {_fmt(ov['feature_accuracy'])} "
        f"(paper 0.861); database won {_fmt(ov['database_share'])} of the tracked frames.",
        "",
    ]
    if d.get("missing"):
        parts += [
            "## Incomplete inputs",
            "",
            "Missing below; each mode's numbers are over the sequences it has, the "
            "ablation's COMBINED row over those every mode has.",
            "",
        ]
        parts += [f"- {m['sequence']}: {m['reason']}" for m in d["missing"]]
        parts += [""]
    if d.get("warnings"):
        parts += ["## Warnings", ""]
        parts += [f"- {w}" for w in d["warnings"]]
        parts += [""]
    parts += [
        "## Per sequence",
        "",
        "Errors in mm over the tracked frames; `tracked_share` of all frames, `n_untracked` "
        "frames not tracked, `n_no_person` of them without a person; `std/median/p95` over "
        "the visible marker errors, `frame_std` over per-frame means; shares in [0, 1].",
        "",
        _md_table(t["per_sequence"]),
        "",
    ]
    short = sorted(
        {
            f"{name} ({s.get('n_frames')} frames)"
            for g in d["groups"].values()
            for name, s in g["sequences"].items()
            if s.get("short")
        }
    )
    if short:
        parts += [
            f"Short sequences (fewer than {SHORT_FRAMES} frames at the camera's rate: too "
            "short to judge a tracker on alone; they count in COMBINED): " + ", ".join(short) + ".",
            "",
        ]
    if "ablation" in t:
        parts += ["## Ablation (Fig. 5), mean marker error, mm", ""]
        ab = d["ablation"]
        if ab.get("excluded_sequences"):
            parts += [
                "COMBINED over "
                + (", ".join(ab["combined_sequences"]) or "no sequence")
                + " (the sequences every mode has; left out: "
                + ", ".join(ab["excluded_sequences"])
                + ").",
                "",
            ]
        parts += [_md_table(t["ablation"]), ""]
    parts += [
        "## Run time per stage (Table 1), ms",
        "",
        "Over every frame after the first of each sequence (the first would carry the"
        " one-off compilation of the numeric kernels).",
        "",
        _md_table(t["timing"]),
        "",
    ]
    parts += ["## Per joint, mean error, mm", "", _md_table(t["per_joint"]), ""]
    ec = d.get("extrema_cost")
    if ec:
        parts += [
            "## Extrema cost per n (Fig. 3)",
            "",
            f"Sequence `{ec.get('sequence')}`, {len(ec.get('frames', []))} frames; restart "
            f"visits / incremental visits = {_fmt(ec.get('visits_ratio'))}.",
            "",
        ]
    if figs:
        parts += ["## Figures", ""]
        parts += [f"- [{label}]({rel})" for label, rel in figs.items()]
        parts += [""]
    parts += ["## Inputs", ""]
    parts += [
        f"- `{i['path']}` ({i['mode']}/{i['resolution']}) sha256 `{i['sha256']}`"
        for i in d["inputs"]
    ]
    parts += [""]
    return "\n".join(parts)


# ---------------------------------------------------------------------------------------
# Fig. 3 data


def bench_extrema(
    sequence_path: str | Path,
    params: TrackerParams | None = None,
    *,
    frames: int = 10,
    repeats: int = 3,
    command: str | None = None,
    config: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Nodes visited and time for the n-th extremum over frames of a sequence (Fig. 3).

    ``frames`` frames evenly spaced over the sequence are prepared as the tracker does
    (``params.prep`` at ``params.resolution``) and measured with
    :func:`~posetrack.tracking.extrema_bench.extrema_cost_per_n`; frames with fewer than
    ``params.min_points`` points are skipped.  The per-n numbers are means over the
    frames that reach that n.

    Returns
    -------
    dict
        ``n``, ``incremental_visits``, ``restart_visits`` (mean nodes settled),
        ``incremental_ms``, ``restart_ms`` (mean of the per-frame median times, ms),
        ``visits_ratio``, ``frames`` (indices measured), ``per_frame`` (the raw
        :class:`~posetrack.tracking.extrema_bench.ExtremaCost` dicts), ``sequence``,
        ``sequence_file``, ``resolution``, ``provenance``.
    """
    prm = params if params is not None else TrackerParams()
    if frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    prep = dataclasses.replace(prm.prep, resolution=prm.resolution)
    per_frame: list[dict[str, Any]] = []
    used: list[int] = []
    with SequenceReader(sequence_path) as reader:
        seq = reader.sequence
        f = reader.n_frames
        picks = np.unique(np.linspace(0, f - 1, min(f, frames)).round().astype(np.int64))
        for k in picks:
            fr = prepare(reader.read_frame(int(k)), seq.background_m, seq.camera, prep)
            if fr.n_points < max(prm.min_points, 2):
                continue
            cost = extrema_cost_per_n(
                fr.cloud_w, fr.pixel_index, fr.mask.shape, prm.extrema, repeats=repeats
            )
            per_frame.append(dict(cost))
            used.append(int(k))
    n_max = max((len(c["n"]) for c in per_frame), default=0)

    def mean_at(key: str) -> list[float]:
        out = []
        for i in range(n_max):
            vals = [float(c[key][i]) for c in per_frame if len(c[key]) > i]
            out.append(float(np.mean(vals)))
        return out

    inc, rst = mean_at("incremental_visits"), mean_at("restart_visits")
    return {
        "kind": "posetrack-extrema-cost",
        "sequence": seq.name,
        "sequence_file": str(sequence_path),
        "resolution": prm.resolution,
        "frames": used,
        "n": list(range(1, n_max + 1)),
        "incremental_visits": inc,
        "restart_visits": rst,
        "incremental_ms": mean_at("incremental_ms"),
        "restart_ms": mean_at("restart_ms"),
        "visits_ratio": (sum(rst) / sum(inc)) if sum(inc) > 0 else None,
        "same_extrema": all(bool(c["same_extrema"]) for c in per_frame),
        "per_frame": per_frame,
        "provenance": make_provenance(
            command=command, config=dict(config or {}), inputs=[sequence_path]
        ),
    }


def read_extrema_cost(path: str | Path) -> dict[str, Any]:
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
