"""Figures of an evaluation report, built only from the report's saved numbers.

Every function returns PNG bytes made with :class:`matplotlib.figure.Figure` on the Agg
canvas (no pyplot, no global state); the caller writes them (atomically).
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["ablation_png", "extrema_cost_png", "frame_error_png"]

_MODE_COLOURS = {"local": "tab:orange", "db": "tab:green", "hybrid": "tab:blue"}


def _png(fig: Figure) -> bytes:
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, metadata={"Software": None})
    return buf.getvalue()


def _arr(values: Sequence[float | None]) -> np.ndarray[Any, np.dtype[np.float64]]:
    return np.array([np.nan if v is None else v for v in values], dtype=np.float64)


def frame_error_png(
    name: str,
    frame_error_mm: Sequence[float | None],
    database_frames: Sequence[int],
    *,
    mean_error_mm: float | None = None,
) -> bytes:
    """Per-frame mean marker error of one sequence, the frames the database won marked.

    Parameters
    ----------
    name : str
        Sequence name (the title).
    frame_error_mm : (F,) floats or None
        Per-frame mean error of the visible markers, millimetres (None = no marker).
    database_frames : ints
        Frame indices where the database hypothesis won the vote.
    mean_error_mm : float, optional
        Eq. 7, drawn as a horizontal line.
    """
    e = _arr(frame_error_mm)
    fig = Figure(figsize=(8, 3.2))
    ax = fig.add_subplot()
    k = np.arange(e.size)
    ax.plot(k, e, color="tab:blue", lw=1.0, label="mean marker error")
    db = np.asarray(database_frames, dtype=np.int64)
    db = db[(db >= 0) & (db < e.size)]
    if db.size:
        ax.scatter(db, e[db], s=10, color="tab:red", zorder=3, label="database won")
    if mean_error_mm is not None:
        ax.axhline(mean_error_mm, color="0.4", ls="--", lw=0.8, label="eq. 7 mean")
    ax.set_xlabel("frame")
    ax.set_ylabel("error (mm)")
    ax.set_title(name)
    ax.set_ylim(bottom=0)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return _png(fig)


def ablation_png(
    sequences: Sequence[str],
    means_mm: Mapping[str, Sequence[float | None]],
    stds_mm: Mapping[str, Sequence[float | None]],
) -> bytes:
    """Fig. 5 style bar chart: mean marker error per sequence and mode, std bars.

    Parameters
    ----------
    sequences : S names
    means_mm, stds_mm : mode -> S floats or None
        Per mode (``local``, ``db``, ``hybrid``), millimetres.
    """
    modes = list(means_mm)
    fig = Figure(figsize=(max(5.0, 1.2 * len(sequences) + 2), 3.6))
    ax = fig.add_subplot()
    x = np.arange(len(sequences), dtype=np.float64)
    w = 0.8 / max(1, len(modes))
    for i, m in enumerate(modes):
        ax.bar(
            x + (i - (len(modes) - 1) / 2) * w,
            np.nan_to_num(_arr(means_mm[m])),
            w,
            yerr=np.nan_to_num(_arr(stds_mm[m])),
            capsize=2,
            color=_MODE_COLOURS.get(m),
            label=m,
        )
    ax.set_xticks(x, list(sequences), rotation=30, ha="right")
    ax.set_ylabel("mean marker error (mm)")
    ax.set_title("local optimisation / database / hybrid (Fig. 5)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _png(fig)


def extrema_cost_png(cost: Mapping[str, Any]) -> bytes:
    """Fig. 3: nodes visited and time for the n-th extremum, incremental and restart.

    Parameters
    ----------
    cost : mapping
        ``n``, ``incremental_visits``, ``restart_visits``, ``incremental_ms``,
        ``restart_ms`` (lists indexed by n − 1), as written by ``posetrack bench-extrema``.
    """
    n = np.asarray(cost["n"], dtype=np.float64)
    fig = Figure(figsize=(8, 3.2))
    ax1, ax2 = fig.subplots(1, 2)
    for ax, key, label in (
        (ax1, "visits", "nodes visited"),
        (ax2, "ms", "time (ms)"),
    ):
        ax.plot(n, _arr(cost[f"restart_{key}"]), "o-", ms=3, label="restart", color="tab:red")
        ax.plot(
            n, _arr(cost[f"incremental_{key}"]), "o-", ms=3, label="incremental", color="tab:blue"
        )
        ax.set_xlabel("n (extremum)")
        ax.set_ylabel(label)
        ax.set_ylim(bottom=0)
        ax.legend(fontsize=8)
    ax1.set_title("nodes visited for the n-th extremum")
    ax2.set_title("time for the n-th extremum")
    fig.tight_layout()
    return _png(fig)


def sweep_axis_png(
    axis: str, values: Sequence[str], curves: Mapping[str, Sequence[float | None]]
) -> bytes:
    """One axis of a parameter sweep: eq. 7 against the axis' values, a line per sequence.

    Parameters
    ----------
    axis : str
        The parameter, ``stage.field`` (the x label).
    values : K str
        The axis' values, as labels, in the grid's order (evenly spaced on the x axis).
    curves : name -> K floats or None
        Per sequence, and ``"pooled"`` (drawn thick and black): eq. 7 in millimetres at
        each value (the mean over the other axes' points); None where nothing was scored.
    """
    fig = Figure(figsize=(7.5, 4.0))
    ax = fig.add_subplot()
    x = np.arange(len(values), dtype=np.float64)
    for name, line in curves.items():
        y = _arr(line)
        if name == "pooled":
            ax.plot(x, y, color="black", lw=2.4, marker="o", label="all sequences (pooled)")
        else:
            ax.plot(x, y, lw=1.0, marker=".", label=name)
    ax.set_xticks(x, list(values))
    ax.set_xlabel(axis)
    ax.set_ylabel("mean marker error, eq. 7 (mm; lower is better)")
    ax.set_title(f"sweep over {axis}")
    top = max((v for line in curves.values() for v in line if v is not None), default=1.0)
    ax.set_ylim(0, 1.12 * top)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    return _png(fig)
