"""Parameter sweeps: track sequences under a grid of tracker configurations and score them.

A grid file (TOML) names parameter axes by stage and field, each with its values::

    "localopt.iterations" = [4, 6, 8]
    "lookup.k_nearest" = [8, 16, 32]
    modes = ["hybrid", "local"]        # optional: the tracker.mode axis
    resolution = ["full", "half"]      # optional: the tracker.resolution axis

Stages are the tracker's tables of a configuration file: ``tracker`` (the loop),
``prep``, ``viewdir``, ``extrema``, ``lookup``, ``localopt``.  :func:`run_sweep` tracks
every sequence under every point of the grid's product (or ``sample`` random points of
it), one task per (point, sequence) on :mod:`posetrack.batch`, scores each result
(eq. 7, feature accuracy, vote share, share tracked, median ms per frame) and writes:

- ``DIR/runs/<config hash>-<sequence SHA-256>.h5`` and ``.json``: the result and its
  scores; a rerun skips every pair whose ``.json`` exists (the key is a hash of the full
  tracker configuration and the sequence file's SHA-256, so a changed sequence or
  configuration is tracked again);
- ``DIR/sweep.csv``: one row per configuration × sequence, every swept parameter a column;
- ``DIR/sweep.md``: the configurations ranked by pooled eq. 7, the default
  configuration's row marked;
- ``DIR/sweep_<axis>.png``: one figure per axis, pooled error against the parameter
  value, one line per sequence (the mean over the other axes' points).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import random
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from posetrack.batch import BatchParams, Task, TaskFailure, run_tasks
from posetrack.errors import ConfigError
from posetrack.evaluation.metrics import FeatureAccuracy, MarkerError, TrackedFrames, VoteShare
from posetrack.io.atomic import atomic_path, output_folder, write_text_atomic
from posetrack.io.result import read_result
from posetrack.io.sequence import read_sequence
from posetrack.params import params_from_mapping
from posetrack.progress import Progress
from posetrack.provenance import file_sha256, to_json
from posetrack.runs import sequence_cost, track_to_file
from posetrack.tracking.tracker import TrackerParams

__all__ = [
    "STAGES",
    "SweepGrid",
    "SweepOutcome",
    "config_hash",
    "grid_points",
    "params_at",
    "read_grid",
    "run_sweep",
]

#: Grid stages: the ``[tracker]`` table is the loop, the others the stage tables.
STAGES = ("tracker", "prep", "viewdir", "extrema", "lookup", "localopt")
#: Short keys of the grid file for the two loop axes.
_SHORT = {"modes": "tracker.mode", "resolution": "tracker.resolution"}
_ROW_VERSION = 1


@dataclass(frozen=True)
class SweepGrid:
    """The axes of a sweep: (``"stage.field"``, values) in the file's order."""

    axes: tuple[tuple[str, tuple[Any, ...]], ...]

    @property
    def names(self) -> tuple[str, ...]:
        """The axes' ``stage.field`` names."""
        return tuple(a for a, _ in self.axes)

    @property
    def size(self) -> int:
        """Points in the full product."""
        return int(np.prod([len(v) for _, v in self.axes], dtype=np.int64))


def read_grid(path: str | Path, base: TrackerParams | None = None) -> SweepGrid:
    """Read and check a grid file (module docstring).

    Every value of every axis is checked by building the tracker's parameters with it
    (on top of ``base``), so a bad value fails here, before any tracking.

    Raises
    ------
    ConfigError
        Not TOML, an unknown stage or field, an axis that is not a non-empty list, or a
        value the stage rejects; the message names the file and the axis.
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise ConfigError(f"{p}: no such grid file") from exc
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: not a valid TOML grid: {exc}") from exc
    start = base if base is not None else TrackerParams()
    axes: list[tuple[str, tuple[Any, ...]]] = []
    for key, values in data.items():
        name = _SHORT.get(key, key)
        stage, _, field = name.partition(".")
        if stage not in STAGES or not field:
            raise ConfigError(
                f'{p}: {key!r} is not an axis: use "stage.field" with stage one of '
                f"{', '.join(STAGES)}, or modes / resolution"
            )
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{p}: {key}: give a non-empty list of values")
        if name in dict(axes):
            raise ConfigError(f"{p}: {key}: the axis {name} is given twice")
        for v in values:
            params_at(start, {name: v}, where=f"{p}: {key}")
        if len(set(map(repr, values))) != len(values):
            raise ConfigError(f"{p}: {key}: a value is repeated")
        axes.append((name, tuple(values)))
    if not axes:
        raise ConfigError(f"{p}: the grid has no axis")
    return SweepGrid(tuple(axes))


def grid_points(grid: SweepGrid, sample: int | None = None, seed: int = 0) -> list[dict[str, Any]]:
    """The grid's points (axis → value), all of the product or ``sample`` of them.

    A sample is drawn without replacement with ``random.Random(seed)`` and kept in the
    product's order, so the same seed gives the same points.

    Examples
    --------
    >>> g = SweepGrid((("localopt.iterations", (4, 6)), ("tracker.mode", ("hybrid", "db"))))
    >>> [tuple(p.values()) for p in grid_points(g)]
    [(4, 'hybrid'), (4, 'db'), (6, 'hybrid'), (6, 'db')]
    >>> len(grid_points(g, sample=3, seed=1))
    3
    """
    names = grid.names
    points = [
        dict(zip(names, combo, strict=True))
        for combo in itertools.product(*(v for _, v in grid.axes))
    ]
    if sample is None or sample >= len(points):
        return points
    if sample < 1:
        raise ConfigError(f"--sample must be >= 1, got {sample}")
    keep = sorted(random.Random(seed).sample(range(len(points)), sample))
    return [points[i] for i in keep]


def params_at(
    base: TrackerParams, point: Mapping[str, Any], *, where: str = "sweep"
) -> TrackerParams:
    """``base`` with the point's ``stage.field`` values set (validated by each stage)."""
    by_stage: dict[str, dict[str, Any]] = {}
    for name, value in point.items():
        stage, _, field = name.partition(".")
        by_stage.setdefault(stage, {})[field] = value
    out = base
    for stage, values in by_stage.items():
        attr = "loop" if stage == "tracker" else stage
        current = getattr(out, attr)
        new = params_from_mapping(type(current), values, where=where, base=current)
        out = replace(out, **{attr: new})
    return out


def config_hash(params: TrackerParams) -> str:
    """16 hex digits of the SHA-256 of the full tracker configuration (its record)."""
    return hashlib.sha256(to_json(params.as_record(), indent=None).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class SweepOutcome:
    """What :func:`run_sweep` wrote and found.

    Attributes
    ----------
    rows : list of dict
        One per configuration × sequence (the rows of ``sweep.csv``).
    files : dict of str -> Path
        ``csv``, ``md`` and one ``figure:<axis>`` per axis.
    skipped : int
        Pairs whose scores existed already (a resumed sweep).
    failures : list of TaskFailure
        Pairs that failed on a cluster after their retries (not in ``rows``).
    """

    rows: list[dict[str, Any]]
    files: dict[str, Path]
    skipped: int
    failures: list[TaskFailure]


def sweep_pair(
    sequence: Path,
    sequence_sha256: str,
    db_path: Path,
    params: TrackerParams,
    point: dict[str, Any],
    run_dir: Path,
    command: str | None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Track one sequence under one configuration, score it and write both (a task).

    Returns the row: the point's values, ``config``, ``sequence`` and the scores
    (``progress``: per frame, stage ``"tracking <name>"``).
    """
    cfg = config_hash(params)
    key = f"{cfg}-{sequence_sha256[:16]}"
    out = run_dir / f"{key}.h5"
    conf = {"tracker": params.as_record()}
    # overwrite: a task run again after a lost worker replaces its own file
    track_to_file(
        sequence, db_path, params, out, command=command, config=conf, overwrite=True,
        progress=progress,
    )  # fmt: skip
    row = {**point, "config": cfg, **_scores(sequence, out)}
    write_text_atomic(
        run_dir / f"{key}.json", to_json({"version": _ROW_VERSION, "row": row}) + "\n"
    )
    return row


def _scores(sequence: Path, result_path: Path) -> dict[str, Any]:
    """The scores of one result: eq. 7 with its pooling sums, feature accuracy, vote and
    tracked shares, median ms per frame (all tracked frames but the first)."""
    seq = read_sequence(sequence, load_depth=False)
    res = read_result(result_path)
    me = MarkerError().eval_sequence(seq, res)
    fa = FeatureAccuracy().eval_sequence(seq, res)
    vote = VoteShare().eval_sequence(seq, res)
    tr = TrackedFrames().eval_sequence(seq, res)
    errors = getattr(me, "errors_mm", np.empty(0))
    ms = res.timing_ms.sum(axis=1)[1:][res.tracked[1:]]
    return {
        "sequence": seq.name,
        "n_frames": res.n_frames,
        "mean_error_mm": float(errors.mean()) if errors.size else None,
        "feature_accuracy": fa.share,
        "database_share": vote.database_share,
        "tracked_share": tr.tracked_share,
        "median_ms_per_frame": float(np.median(ms)) if ms.size else None,
        "marker_error_sum_mm": float(errors.sum()),
        "marker_count": int(errors.size),
        "feature_correct": fa.n_correct,
        "feature_frames": fa.n_frames,
    }


def _read_row(path: Path) -> dict[str, Any] | None:
    """A stored row, or None if it is missing or unreadable (then the pair runs again)."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("version") != _ROW_VERSION:
        return None
    row = doc.get("row")
    return row if isinstance(row, dict) else None


def run_sweep(
    grid: SweepGrid,
    sequences: Sequence[Path],
    db_path: Path,
    out_dir: Path,
    *,
    base: TrackerParams | None = None,
    sample: int | None = None,
    seed: int = 0,
    batch: BatchParams | None = None,
    command: str | None = None,
    progress: Progress | None = None,
) -> SweepOutcome:
    """Run a sweep (module docstring) and write its tables and figures.

    Parameters
    ----------
    grid : SweepGrid
    sequences : sequence of Path
        Sequence files (distinct sequence names).
    db_path : Path
        The pose database.
    out_dir : Path
        The sweep's folder (created); ``runs/`` in it holds every pair's result.
    base : TrackerParams, optional
        The configuration the grid's values are set on (default: the defaults); it is
        the "default" row of ``sweep.md``.
    sample : int, optional
        Run this many random points of the product instead of all of it.
    seed : int
        Seed of that sample.
    batch : BatchParams, optional
        Where the pairs run (:mod:`posetrack.batch`).
    command : str, optional
        The command line, for the results' provenance.
    progress : Progress, optional
        Per task (cluster) or per frame of each pair (in this process).

    Returns
    -------
    SweepOutcome
    """
    start = base if base is not None else TrackerParams()
    points = grid_points(grid, sample, seed)
    prm = batch if batch is not None else BatchParams()
    with output_folder(out_dir) as out:
        run_dir = out / "runs"
        run_dir.mkdir(exist_ok=True)
        shas = {p: file_sha256(p) for p in sequences}
        cost = {p: sequence_cost(p) for p in sequences}
        rows: list[dict[str, Any] | None] = []
        tasks: list[Task[dict[str, Any]]] = []
        slots: list[int] = []
        for point in points:
            params = params_at(start, point)
            for p in sequences:
                key = f"{config_hash(params)}-{shas[p][:16]}"
                row = _read_row(run_dir / f"{key}.json")
                rows.append(row)
                if row is None:
                    slots.append(len(rows) - 1)
                    args = (p, shas[p], db_path, params, point, run_dir, command)
                    kwargs = {} if prm.distributed else {"progress": progress}
                    tasks.append(Task(f"{p.stem} {key[:16]}", sweep_pair, args, kwargs, cost[p]))
        skipped = len(rows) - len(tasks)
        done = run_tasks(tasks, prm, progress=progress)
        failures = [d for d in done if isinstance(d, TaskFailure)]
        for slot, d in zip(slots, done, strict=True):
            rows[slot] = None if isinstance(d, TaskFailure) else d
        kept = [r for r in rows if r is not None]
        files = write_sweep(kept, grid, out, default_config=config_hash(start))
    return SweepOutcome(rows=kept, files=files, skipped=skipped, failures=failures)


def pooled(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per configuration: pooled eq. 7 (all markers of all its sequences), feature
    accuracy and the mean median ms, best first (ties: the first configuration)."""
    by: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        by.setdefault(str(r["config"]), []).append(r)
    out: list[dict[str, Any]] = []
    for cfg, rs in by.items():
        n = sum(int(r["marker_count"]) for r in rs)
        nf = sum(int(r["feature_frames"]) for r in rs)
        ms = [float(r["median_ms_per_frame"]) for r in rs if r["median_ms_per_frame"] is not None]
        out.append(
            {
                "config": cfg,
                "sequences": len(rs),
                "mean_error_mm": sum(float(r["marker_error_sum_mm"]) for r in rs) / n
                if n
                else None,
                "feature_accuracy": sum(int(r["feature_correct"]) for r in rs) / nf if nf else None,
                "median_ms_per_frame": float(np.mean(ms)) if ms else None,
                "point": {k: v for k, v in rs[0].items() if "." in k},
            }
        )

    def rank(c: dict[str, Any]) -> float:
        e = c["mean_error_mm"]
        return float("inf") if e is None else float(e)

    out.sort(key=rank)
    return out


def write_sweep(
    rows: Sequence[Mapping[str, Any]], grid: SweepGrid, out: Path, *, default_config: str
) -> dict[str, Path]:
    """``sweep.csv``, ``sweep.md`` and one figure per axis (module docstring)."""
    import pandas as pd

    from posetrack.evaluation import plots

    files: dict[str, Path] = {}
    axis_cols = list(grid.names)
    score_cols = [
        "config", "sequence", "n_frames", "mean_error_mm", "feature_accuracy",
        "database_share", "tracked_share", "median_ms_per_frame",
    ]  # fmt: skip
    table = pd.DataFrame([{c: r.get(c) for c in axis_cols + score_cols} for r in rows])
    table = table.reindex(columns=axis_cols + score_cols)
    csv = out / "sweep.csv"
    with atomic_path(csv) as tmp:
        table.to_csv(tmp, index=False)
    files["csv"] = csv
    files["md"] = out / "sweep.md"
    write_text_atomic(files["md"], _markdown(pooled(rows), axis_cols, default_config, len(rows)))
    for axis, values in grid.axes:
        png = out / f"sweep_{axis.replace('.', '_')}.png"
        curves = _axis_curves(rows, axis, values)
        with atomic_path(png) as tmp:
            tmp.write_bytes(plots.sweep_axis_png(axis, [str(v) for v in values], curves))
        files[f"figure:{axis}"] = png
    return files


def _axis_curves(
    rows: Sequence[Mapping[str, Any]], axis: str, values: Sequence[Any]
) -> dict[str, list[float | None]]:
    """Per sequence (and ``"pooled"``): eq. 7 at each value of ``axis``, the mean over
    the rows of the other axes' points (pooled: over all markers of those rows)."""
    names = sorted({str(r["sequence"]) for r in rows})
    curves: dict[str, list[float | None]] = {}
    for name in [*names, "pooled"]:
        line: list[float | None] = []
        for v in values:
            rs = [
                r for r in rows if r.get(axis) == v and (name == "pooled" or r["sequence"] == name)
            ]
            n = sum(int(r["marker_count"]) for r in rs)
            line.append(sum(float(r["marker_error_sum_mm"]) for r in rs) / n if n else None)
        curves[name] = line
    return curves


def _markdown(
    configs: Sequence[Mapping[str, Any]], axes: Sequence[str], default: str, n_rows: int
) -> str:
    """``sweep.md``: the configurations ranked by pooled eq. 7."""

    def fmt(x: object, digits: int = 1) -> str:
        if x is None:
            return "–"
        if isinstance(x, float):
            return f"{x:.{digits}f}"
        return str(x)

    lines = [
        "# Parameter sweep",
        "",
        f"{len(configs)} configurations, {n_rows} configuration × sequence pairs; ranked by "
        "eq. 7 pooled over every marker of every sequence (lower is better). "
        "**default** marks the configuration the grid was set on.",
        "",
    ]
    head = ["rank", *axes, "eq. 7 (mm)", "feature acc. (%)", "ms/frame", "sequences", "config"]
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    marked = False
    for i, c in enumerate(configs, start=1):
        tag = c["config"]
        if tag == default:
            tag, marked = f"{tag} **default**", True
        fa = None if c["feature_accuracy"] is None else 100 * c["feature_accuracy"]
        cells = [
            str(i), *(fmt(c["point"].get(a)) for a in axes), fmt(c["mean_error_mm"]),
            fmt(fa), fmt(c["median_ms_per_frame"]), str(c["sequences"]), tag,
        ]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    if not marked:
        lines += ["", "The default configuration is not a point of this grid."]
    return "\n".join(lines) + "\n"
