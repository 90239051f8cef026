"""Figures of an evaluation report, built only from the report's saved numbers.

Every ``*_png`` function returns PNG bytes made with :class:`matplotlib.figure.Figure`
on the Agg canvas (no pyplot, no global state); the caller writes them (atomically).
``*_figure`` gives the figure itself, for a test to inspect.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

__all__ = [
    "POOLED",
    "Spread",
    "ablation_figure",
    "ablation_png",
    "error_spread",
    "extrema_cost_png",
    "frame_error_figure",
    "frame_error_png",
    "sweep_axis_png",
]

#: The label of the ablation figure's last group, all sequences' frames pooled.
POOLED = "all sequences"
_MODE_COLOURS = {"local": "tab:orange", "db": "tab:green", "hybrid": "tab:blue"}


def _png(fig: Figure) -> bytes:
    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight", pad_inches=0.1,
                metadata={"Software": None})  # fmt: skip
    return buf.getvalue()


def _arr(values: Sequence[float | None]) -> np.ndarray[Any, np.dtype[np.float64]]:
    return np.array([np.nan if v is None else v for v in values], dtype=np.float64)


@dataclass(frozen=True)
class Spread:
    """The median and two central ranges of a set of errors (the ablation figure's glyph).

    Attributes
    ----------
    median_mm, q25_mm, q75_mm, q05_mm, q95_mm : float or None
        The 50th, 25th, 75th, 5th and 95th percentiles (linear interpolation,
        :func:`numpy.percentile`), millimetres; ``None`` without a value.
    n : int
        The finite values they are over.
    """

    median_mm: float | None
    q25_mm: float | None
    q75_mm: float | None
    q05_mm: float | None
    q95_mm: float | None
    n: int


def error_spread(values_mm: Sequence[float | None]) -> Spread:
    """The :class:`Spread` of the finite values (``None`` and NaN are left out).

    Parameters
    ----------
    values_mm : floats or None
        E.g. the per-frame mean marker errors of a sequence, millimetres.

    Examples
    --------
    >>> s = error_spread([float(v) for v in range(101)] + [None])
    >>> s.median_mm, s.q05_mm, s.q25_mm, s.q75_mm, s.q95_mm, s.n
    (50.0, 5.0, 25.0, 75.0, 95.0, 101)
    """
    v = _arr(values_mm)
    v = v[np.isfinite(v)]
    if not v.size:
        return Spread(None, None, None, None, None, 0)
    q05, q25, q50, q75, q95 = (float(x) for x in np.percentile(v, [5, 25, 50, 75, 95]))
    return Spread(q50, q25, q75, q05, q95, int(v.size))


def _runs(frames: Sequence[int], n: int) -> list[tuple[int, int]]:
    """Runs ``(first, last)`` of consecutive frame indices within ``0 .. n - 1``."""
    ks = sorted({int(k) for k in frames if 0 <= int(k) < n})
    runs: list[tuple[int, int]] = []
    for k in ks:
        if runs and k == runs[-1][1] + 1:
            runs[-1] = (runs[-1][0], k)
        else:
            runs.append((k, k))
    return runs


def frame_error_png(
    name: str,
    frame_error_mm: Sequence[float | None],
    database_frames: Sequence[int],
    *,
    mode: str | None = None,
    untracked_frames: Sequence[int] = (),
    mean_error_mm: float | None = None,
) -> bytes:
    """:func:`frame_error_figure` as PNG bytes."""
    return _png(
        frame_error_figure(
            name, frame_error_mm, database_frames, mode=mode,
            untracked_frames=untracked_frames, mean_error_mm=mean_error_mm,
        )
    )  # fmt: skip


def frame_error_figure(
    name: str,
    frame_error_mm: Sequence[float | None],
    database_frames: Sequence[int],
    *,
    mode: str | None = None,
    untracked_frames: Sequence[int] = (),
    mean_error_mm: float | None = None,
) -> Figure:
    """Per-frame mean marker error of one sequence, the frames the database won marked.

    Parameters
    ----------
    name : str
        Sequence name (in the title).
    frame_error_mm : (F,) floats or None
        Per-frame mean error of the visible markers, millimetres (None = no marker, or
        not tracked).
    database_frames : ints
        Frame indices where the database hypothesis won the vote.
    mode : str, optional
        The tracking mode (and resolution), in the title.
    untracked_frames : ints
        Frame indices the tracker did not track, shaded grey.
    mean_error_mm : float, optional
        Eq. 7, drawn as a horizontal line.
    """
    e = _arr(frame_error_mm)
    fig = Figure(figsize=(9, 3.4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    k = np.arange(e.size)
    for i, (a, b) in enumerate(_runs(untracked_frames, e.size)):
        ax.axvspan(a - 0.5, b + 0.5, color="0.85", lw=0, label="not tracked" if i == 0 else None)
    ax.plot(k, e, color="tab:blue", lw=1.0, label="mean marker error of the frame")
    db = np.asarray(database_frames, dtype=np.int64)
    db = db[(db >= 0) & (db < e.size)]
    if db.size:
        ax.scatter(db, e[db], s=10, color="tab:red", zorder=3, label="database pose won")
    if mean_error_mm is not None:
        ax.axhline(
            mean_error_mm, color="0.3", ls="--", lw=0.9,
            label=f"eq. 7 average: {mean_error_mm:.1f} mm",
        )  # fmt: skip
    ax.set_xlabel("frame")
    ax.set_ylabel("marker error (mm)\nlower is better")
    ax.set_title(f"{name}: marker error per frame" + (f", mode {mode}" if mode else ""))
    finite = e[np.isfinite(e)]
    ax.set_xlim(-0.5, max(e.size, 1) - 0.5)
    ax.set_ylim(0, 1.08 * float(finite.max()) if finite.size and finite.max() > 0 else 1.0)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8)
    fig.tight_layout()
    return fig


def ablation_png(
    groups: Sequence[str],
    frame_errors_mm: Mapping[str, Sequence[Sequence[float | None]]],
) -> bytes:
    """:func:`ablation_figure` as PNG bytes."""
    return _png(ablation_figure(groups, frame_errors_mm))


def ablation_figure(
    groups: Sequence[str],
    frame_errors_mm: Mapping[str, Sequence[Sequence[float | None]]],
) -> Figure:
    """Per-frame marker error per sequence and mode: median, 25–75 % and 5–95 % ranges.

    Each (sequence, mode) is drawn as a box from the 25th to the 75th percentile of its
    per-frame errors, a line from the 5th to the 95th and a black bar at the median
    (:func:`error_spread`); the ranges cannot go below 0 mm, as a ±1 std bar could.

    Parameters
    ----------
    groups : S names
        The x positions: the sequences, and last, optionally, :data:`POOLED` (the frames
        of several sequences together, set off by a dotted line).
    frame_errors_mm : mode -> S sequences of floats or None
        Per mode (``local``, ``db``, ``hybrid``), for each group the per-frame mean marker
        errors, millimetres (empty where the mode lacks that sequence).
    """
    modes = list(frame_errors_mm)
    fig = Figure(figsize=(max(6.5, 1.1 * len(groups) + 3.5), 4.4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    w = 0.8 / max(1, len(modes))
    top = 0.0
    for j, m in enumerate(modes):
        colour = _MODE_COLOURS.get(m, f"C{j}")
        for i, values in enumerate(frame_errors_mm[m]):
            x = i + (j - (len(modes) - 1) / 2) * w
            s = error_spread(values)
            if s.median_mm is None:
                ax.text(x, 0, "n/a", ha="center", va="bottom", fontsize=7, rotation=90)
                continue
            assert s.q05_mm is not None and s.q95_mm is not None
            assert s.q25_mm is not None and s.q75_mm is not None
            ax.vlines(x, s.q05_mm, s.q95_mm, color=colour, lw=1.3)
            ax.bar(x, s.q75_mm - s.q25_mm, 0.7 * w, bottom=s.q25_mm, color=colour, alpha=0.85)
            ax.hlines(s.median_mm, x - 0.35 * w, x + 0.35 * w, color="black", lw=2.0)
            top = max(top, s.q95_mm)
    handles: list[Any] = [Patch(color=_MODE_COLOURS.get(m, f"C{j}"), label=m)
                          for j, m in enumerate(modes)]  # fmt: skip
    handles += [
        Line2D([], [], color="black", lw=2.0, label="median"),
        Patch(facecolor="0.6", label="25–75 % of frames"),
        Line2D([], [], color="0.4", lw=1.3, label="5–95 % of frames"),
    ]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0),
              borderaxespad=0.0, fontsize=8)  # fmt: skip
    ax.set_xticks(np.arange(len(groups), dtype=np.float64), list(groups), rotation=25,
                  ha="right")  # fmt: skip
    ax.set_xlim(-0.6, len(groups) - 0.4)
    ax.set_ylim(0, 1.08 * top if top > 0 else 1.0)
    if groups and groups[-1] == POOLED:
        ax.axvline(len(groups) - 1.5, color="0.5", ls=":", lw=1.0)
    ax.set_xlabel("sequence")
    ax.set_ylabel("marker error per frame (mm)")
    ax.set_title("Marker error per frame by tracking mode (lower is better)")
    ax.grid(axis="y", color="0.9", lw=0.8)
    ax.set_axisbelow(True)
    fig.tight_layout()
    return fig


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
