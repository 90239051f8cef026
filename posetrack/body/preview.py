"""A quick-look PNG of a mesh: front and side views, flat shaded, optional skeleton.

The views are orthographic and drawn with the painter's algorithm: back-facing triangles
are dropped, the rest are sorted far to near and filled with a Lambert shade of a light
that comes from the viewer and a little from above; both views have their axes in
metres, at one scale.  Only :class:`matplotlib.figure.Figure`
is used (no pyplot), so nothing leaks into matplotlib's global state.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter
from numpy.typing import NDArray

from posetrack.body.skeleton import N_JOINTS, PARENTS

__all__ = ["preview_figure", "render_preview"]

FloatArray = NDArray[np.float64]

# View bases: (right, up, towards the viewer), rows; the image shows (right, up).
_FRONT = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])  # camera on +Z
_SIDE = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])  # camera on +X
_BASE_RGB = np.array([0.78, 0.62, 0.52])


def _draw_view(
    ax: Axes,
    vertices: FloatArray,
    faces: NDArray[np.integer],
    basis: FloatArray,
    joints: FloatArray | None,
    label: str,
    axis_labels: tuple[str, str],
    negate_x: bool,
) -> None:
    p = vertices @ basis.T  # (V, 3): right, up, towards viewer
    tri = p[faces]  # (T, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 0.0
    n[ok] /= norm[ok, None]
    visible = ok & (n[:, 2] > 0.0)
    light = np.array([0.3, 0.5, 1.0]) / np.linalg.norm([0.3, 0.5, 1.0])
    shade = 0.25 + 0.75 * np.clip(n[visible] @ light, 0.0, 1.0)
    depth = tri[visible, :, 2].mean(axis=1)
    order = np.argsort(depth)  # far first
    polys = tri[visible][order][:, :, :2]
    colours = np.clip(shade[order, None] * _BASE_RGB, 0.0, 1.0)
    ax.add_collection(
        PolyCollection(list(polys), facecolors=colours, edgecolors=colours, linewidths=0.2)
    )
    if joints is not None:
        q = joints @ basis.T
        if q.shape[0] == N_JOINTS:
            segs = [[q[PARENTS[j], :2], q[j, :2]] for j in range(1, N_JOINTS)]
            ax.add_collection(LineCollection(segs, colors="tab:blue", linewidths=1.5))
        ax.scatter(q[:, 0], q[:, 1], s=9, c="tab:red", zorder=3)
    lo = p[:, :2].min(axis=0)
    hi = p[:, :2].max(axis=0)
    pad = 0.05 * float((hi - lo).max())
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_title(label, fontsize=10)
    if negate_x:  # the view's "right" is -Z: show the Z coordinate itself
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _pos: f"{-x + 0.0:.1f}"))
    ax.set_xlabel(axis_labels[0], fontsize=9)
    ax.set_ylabel(axis_labels[1], fontsize=9)
    ax.tick_params(labelsize=8)
    ax.grid(color="0.9", lw=0.6)
    ax.set_axisbelow(True)


def preview_figure(
    vertices: NDArray[np.floating],
    faces: NDArray[np.integer],
    *,
    joints: NDArray[np.floating] | None = None,
    title: str | None = None,
) -> Figure:
    """The preview's figure: a front and a side view, both axes in metres.

    Parameters are those of :func:`render_preview`.  The front view's axes are the body
    frame's X (towards the body's left) and Y (up); the side view's are Z (towards the
    front) and Y; both drawn at one scale.

    Returns
    -------
    matplotlib.figure.Figure
        With an Agg canvas attached.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices must have shape (V, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"faces must have shape (T, 3), got {f.shape}")
    j = None if joints is None else np.asarray(joints, dtype=np.float64)
    # panel widths follow the extents of the two views, so both are drawn at one scale
    widths = [max(float(np.ptp(v @ b[0])), 0.6) for b in (_FRONT, _SIDE)]
    fig = Figure(figsize=(9.0, 6.0), dpi=100)
    FigureCanvasAgg(fig)
    ax_front, ax_side = fig.subplots(1, 2, gridspec_kw={"width_ratios": widths})
    _draw_view(ax_front, v, f, _FRONT, j, "front (from +Z)", ("x, to the body's left (m)",
               "y, up (m)"), negate_x=False)  # fmt: skip
    _draw_view(ax_side, v, f, _SIDE, j, "left side (from +X)", ("z, to the front (m)", ""),
               negate_x=True)  # fmt: skip
    ax_side.tick_params(labelleft=False)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return fig


def render_preview(
    vertices: NDArray[np.floating],
    faces: NDArray[np.integer],
    path: str | Path,
    *,
    joints: NDArray[np.floating] | None = None,
    title: str | None = None,
) -> Path:
    """Write a PNG with a front view and a side view of a mesh (:func:`preview_figure`).

    Parameters
    ----------
    vertices : (V, 3) float
        Vertex positions, metres, body frame (Y up; the front view looks along -Z, the
        side view from +X, the body's left).
    faces : (T, 3) int
        Triangles, counter-clockwise seen from outside (back faces are culled).
    path : str or Path
        Output PNG; written atomically (a temporary file in the same folder, then
        :func:`os.replace`).
    joints : (J, 3) float, optional
        Joint positions drawn on top; with ``J = 20`` the bones are drawn too.
    title : str, optional
        Figure title.

    Returns
    -------
    Path
        The written file.
    """
    fig = preview_figure(vertices, faces, joints=joints, title=title)
    out = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent or ".")
    try:
        with os.fdopen(fd, "wb") as fh:
            fig.savefig(fh, format="png")
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out
