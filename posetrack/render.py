"""Render tracking results: depth image with skeletons, and the posed mesh in 3-D.

Each frame is one figure of two panels:

* left, the depth image of the sequence with the estimated skeleton (the result's 20
  joints projected with the sequence camera, bones drawn; red) and, when the sequence
  has it, the ground-truth skeleton (green, dashed), with a colour bar of the depth in
  metres (the distance along the ray for a radial-distance camera);
* right, a 3-D view of the foreground point cloud (as the tracker prepares it,
  :func:`posetrack.tracking.prepare.prepare` with its default parameters: background
  subtracted, mixed pixels and specks of noise removed) and of the body mesh posed by the
  result's θ (tracker world frame ``W``, turned into the camera frame with
  :func:`posetrack.tracking.frames.world_to_cam`).  Drawn with the camera's y axis
  pointing down the screen's up direction, so that the person stands upright.

Figures are built with :class:`matplotlib.figure.Figure` and the Agg canvas (no pyplot,
no global state).  Output is one PNG per frame, or an animated GIF (Pillow); every file
is written atomically.
"""

from __future__ import annotations

import contextlib
import re
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection
from numpy.typing import NDArray
from PIL import Image

from posetrack.body.mesh import build_mesh
from posetrack.body.skeleton import PARENTS
from posetrack.camera import Camera, project
from posetrack.database.store import PoseDatabase, read_database
from posetrack.errors import (
    DatabaseError,
    FrameRangeError,
    OutputError,
    SequenceError,
)
from posetrack.io.atomic import atomic_path
from posetrack.io.result import TrackResult
from posetrack.io.sequence import Sequence, SequenceReader
from posetrack.progress import Progress, report
from posetrack.tracking.frames import world_to_cam
from posetrack.tracking.kinematics import SkinModel
from posetrack.tracking.prepare import prepare

FloatArray = NDArray[np.float64]

__all__ = [
    "BodyModel",
    "FrameRangeError",
    "RenderOutput",
    "database_from_provenance",
    "output_kind",
    "parse_frames",
    "render_frame",
    "render_result",
]

_MAX_CLOUD_POINTS = 4000
#: The colour bar's label of the depth panel, by the camera's ``depth_kind``.
_DEPTH_LABEL = {"radial": "distance along the ray (m)", "z": "depth (m)"}


@dataclass(frozen=True, eq=False)
class BodyModel:
    """The body mesh of a pose database, ready to be posed.

    Attributes
    ----------
    model : SkinModel
        Skinning tables of every mesh vertex.
    faces : (T, 3) int32
        Triangles.
    """

    model: SkinModel
    faces: NDArray[np.int32]

    @classmethod
    def from_database(cls, db: PoseDatabase) -> BodyModel:
        """The body model the database's poses (and the tracker) use."""
        mesh = build_mesh(db.skeleton)
        ids = np.arange(mesh.n_vertices, dtype=np.int64)
        return cls(SkinModel.build(db.skeleton, mesh, ids), mesh.faces)

    def vertices_cam(self, theta_w: NDArray[np.floating]) -> FloatArray:
        """Mesh vertices (V, 3), metres, camera frame, of a pose θ given in frame ``W``."""
        return world_to_cam(self.model.skin(theta_w))


@dataclass(frozen=True)
class RenderOutput:
    """What :func:`render_result` wrote.

    Attributes
    ----------
    paths : tuple of Path
        The PNG files (one per frame), or the one GIF.
    frames : tuple of int
        The frames rendered (0-based indices in the result).
    kind : {"png", "gif"}
    """

    paths: tuple[Path, ...]
    frames: tuple[int, ...]
    kind: str


def parse_frames(spec: str, n_frames: int) -> range:
    """Parse a frame range ``A:B`` (0-based, ``B`` excluded, like a Python slice).

    ``A`` or ``B`` may be left out (``:10``, ``5:``, ``:``); a single number ``N`` is
    the one frame ``N``.

    Parameters
    ----------
    spec : str
    n_frames : int
        Frames in the result.

    Returns
    -------
    range
        Non-empty, within ``0 .. n_frames - 1``.

    Raises
    ------
    FrameRangeError
        Malformed, empty or outside the frames; the message names the valid range.

    Examples
    --------
    >>> parse_frames("2:5", 10)
    range(2, 5)
    >>> parse_frames("7", 10)
    range(7, 8)
    """
    valid = f"the result has {n_frames} frames: use A:B with 0 <= A < B <= {n_frames}"
    m = re.fullmatch(r"\s*(\d*)\s*(:?)\s*(\d*)\s*", spec)
    if m is None or (not m.group(2) and not m.group(1)) or (not m.group(2) and m.group(3)):
        raise FrameRangeError(f"frame range {spec!r} is not of the form A:B ({valid})")
    a = int(m.group(1)) if m.group(1) else 0
    b = (int(m.group(3)) if m.group(3) else n_frames) if m.group(2) else a + 1
    if not 0 <= a < b <= n_frames:
        raise FrameRangeError(f"frame range {spec!r} is empty or outside the frames ({valid})")
    return range(a, b)


#: Image suffixes that ``render`` cannot write (a folder of that name would surprise).
_OTHER_IMAGE_SUFFIXES = (".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".ppm", ".svg")


def output_kind(out: str | Path) -> str:
    """What ``out`` asks :func:`render_result` for.

    Returns
    -------
    str
        ``"gif"`` (the name ends in ``.gif``), ``"pattern"`` (it contains ``{frame}``),
        ``"png"`` (it ends in ``.png``: one PNG file, for one frame) or ``"dir"``.

    Raises
    ------
    OutputError
        The name ends in another image suffix (``.jpg``, ``.tif``, ...) and is not an
        existing folder.
    """
    p = Path(out)
    name = p.name.lower()
    if "{frame" in p.name:
        return "pattern"
    if p.is_dir():
        return "dir"
    if name.endswith(".gif"):
        return "gif"
    if name.endswith(".png"):
        return "png"
    if p.suffix.lower() in _OTHER_IMAGE_SUFFIXES:
        raise OutputError(p, f"render writes PNG or GIF, not {p.suffix}")
    return "dir"


def database_from_provenance(
    result: TrackResult, *, base_dir: str | Path | None = None
) -> Path | None:
    """The pose database named among the result's provenance inputs, if it still exists.

    The first input that exists and reads as a pose database is taken.  A relative path
    is tried as it is (the current folder) and then against ``base_dir`` (the folder the
    tracker ran in, :func:`posetrack.io.result.tracking_folder`).
    """
    inputs = result.provenance.get("inputs", [])
    if not isinstance(inputs, list):
        return None
    seq = Path(result.sequence_file)
    for entry in inputs:
        path = entry.get("path") if isinstance(entry, dict) else None
        if not isinstance(path, str) or path == result.sequence_file:
            continue
        cands = [Path(path)]
        if base_dir is not None and not Path(path).is_absolute():
            cands.append(Path(base_dir) / path)
        for cand in cands:
            if not cand.is_file() or (seq.is_file() and cand.resolve() == seq.resolve()):
                continue
            with contextlib.suppress(DatabaseError):
                read_database(cand)
                return cand
    return None


def _draw_skeleton(ax: Any, uv: FloatArray, style: dict[str, Any]) -> None:
    for j, p in enumerate(PARENTS):
        if p < 0:
            continue
        seg = uv[[p, j]]
        if np.isfinite(seg).all():
            ax.plot(seg[:, 0], seg[:, 1], **style)
    ok = np.isfinite(uv).all(axis=1)
    ax.scatter(uv[ok, 0], uv[ok, 1], s=8, color=style.get("color", "r"), zorder=3)


def _cloud(
    depth_m: NDArray[np.floating], background_m: NDArray[np.floating], cam: Camera
) -> FloatArray:
    """The foreground points the tracker sees (:func:`~posetrack.tracking.prepare.prepare`
    with its defaults), metres, camera frame; at most :data:`_MAX_CLOUD_POINTS`."""
    prep = prepare(depth_m, background_m, cam)
    pts = prep.points_cam[prep.mask]
    if pts.shape[0] > _MAX_CLOUD_POINTS:
        step = int(np.ceil(pts.shape[0] / _MAX_CLOUD_POINTS))
        pts = pts[::step]
    out: FloatArray = pts
    return out


def _up(points_cam: FloatArray) -> FloatArray:
    """Camera frame (x right, y down, z forward) → plot axes (x, z, −y)."""
    return np.stack([points_cam[..., 0], points_cam[..., 2], -points_cam[..., 1]], axis=-1)


def render_frame(
    result: TrackResult,
    sequence: Sequence,
    k: int,
    depth_m: NDArray[np.floating],
    body: BodyModel | None = None,
    *,
    dpi: float = 80.0,
) -> Figure:
    """The figure of one frame (module docstring).

    Parameters
    ----------
    result : TrackResult
    sequence : Sequence
        The tracked sequence (camera, background, ground truth); ``depth_m`` may be
        ``None``.
    k : int
        Frame index, 0-based.
    depth_m : (H, W) float
        The frame's depth image, metres, ``sequence.camera.depth_kind``.
    body : BodyModel, optional
        The body model; without it the 3-D panel shows the estimated joints instead of
        the mesh.
    dpi : float
        Resolution of the figure (it is 10 x 4.5 inches).

    Returns
    -------
    matplotlib.figure.Figure
        With an Agg canvas attached.
    """
    cam = sequence.camera
    fig = Figure(figsize=(10.0, 4.5), dpi=dpi)
    FigureCanvasAgg(fig)
    status = "" if bool(result.tracked[k]) else " (not tracked)"
    fig.suptitle(f"{result.sequence_name} [{result.mode}] frame {k}{status}")

    ax = fig.add_subplot(1, 2, 1)
    d = np.asarray(depth_m, dtype=np.float64)
    valid = d[d > 0]
    vmin, vmax = (float(valid.min()), float(valid.max())) if valid.size else (0.0, 1.0)
    im = ax.imshow(np.ma.masked_less_equal(d, 0.0), cmap="viridis", vmin=vmin, vmax=vmax)
    ax.set_facecolor("black")
    cbar = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.02)
    cbar.set_label(_DEPTH_LABEL.get(cam.depth_kind, "depth (m)"))
    cbar.ax.tick_params(labelsize=8)
    if sequence.joints_cam is not None:
        uv_gt, _ = project(sequence.joints_cam[k], cam)
        _draw_skeleton(ax, uv_gt, {"color": "lime", "linestyle": "--", "linewidth": 1.5})
    uv_est, _ = project(result.joints_cam[k], cam)
    _draw_skeleton(ax, uv_est, {"color": "red", "linewidth": 2.0})
    ax.set_xlim(-0.5, cam.width - 0.5)
    ax.set_ylim(cam.height - 0.5, -0.5)
    ax.set_title(
        "depth, estimate (red)" + (", truth (green)" if sequence.joints_cam is not None else "")
    )
    ax.set_xticks([])
    ax.set_yticks([])

    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    cloud = _up(_cloud(d, sequence.background_m, cam))
    shown = [cloud]
    if cloud.size:
        ax3.scatter(cloud[:, 0], cloud[:, 1], cloud[:, 2], s=1, color="tab:blue", alpha=0.5)
    if body is not None:
        verts = _up(body.vertices_cam(result.theta[k]))
        poly = Poly3DCollection(verts[body.faces], facecolor="tab:orange", alpha=0.35, linewidth=0)
        ax3.add_collection3d(poly)
        shown.append(verts)
        ax3.set_title("point cloud and posed mesh")
    else:
        joints = _up(result.joints_cam[k])
        for j, p in enumerate(PARENTS):
            if p >= 0:
                seg = joints[[p, j]]
                ax3.plot(seg[:, 0], seg[:, 1], seg[:, 2], color="red")
        shown.append(joints)
        ax3.set_title("point cloud and estimated joints (no body model)")
    allp = np.concatenate([s for s in shown if s.size], axis=0)
    allp = allp[np.isfinite(allp).all(axis=1)]
    if allp.size:
        centre = 0.5 * (allp.min(axis=0) + allp.max(axis=0))
        half = max(0.5 * float((allp.max(axis=0) - allp.min(axis=0)).max()), 0.5)
        ax3.set_xlim(centre[0] - half, centre[0] + half)
        ax3.set_ylim(centre[1] - half, centre[1] + half)
        ax3.set_zlim(centre[2] - half, centre[2] + half)
    ax3.set_box_aspect((1.0, 1.0, 1.0))
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("z (m)")
    ax3.set_zlabel("up (m)")
    ax3.locator_params(nbins=4)
    ax3.view_init(elev=15.0, azim=-70.0)
    return fig


def _rgb(fig: Figure) -> Image.Image:
    canvas = fig.canvas
    assert isinstance(canvas, FigureCanvasAgg)
    canvas.draw()  # type: ignore[no-untyped-call]
    rgba = np.asarray(canvas.buffer_rgba())  # type: ignore[no-untyped-call]
    return Image.fromarray(np.ascontiguousarray(rgba[..., :3]), mode="RGB")


def _png_path(out: Path, kind: str, name: str, k: int) -> Path:
    if kind == "png":
        return out
    if kind == "pattern":
        return out.with_name(out.name.format(frame=k))
    return out / f"{name}_{k:05d}.png"


def render_result(
    result: TrackResult,
    frames: SequenceABC[int],
    out: str | Path,
    *,
    sequence_path: str | Path | None = None,
    body: BodyModel | None = None,
    dpi: float = 80.0,
    progress: Progress | None = None,
) -> RenderOutput:
    """Render frames of a result to PNG files or an animated GIF.

    Parameters
    ----------
    result : TrackResult
    frames : sequence of int
        0-based frame indices (e.g. from :func:`parse_frames`).
    out : str or Path
        A path ending in ``.gif`` (one animated GIF at the sequence's frame rate), a
        file name containing ``{frame}`` (one PNG per frame; ``{frame:05d}`` works too),
        a path ending in ``.png`` (that one file, for a single frame) or a folder
        (``<sequence>_<frame:05d>.png`` in it).
    sequence_path : str or Path, optional
        The tracked sequence; default ``result.sequence_file`` (relative to the current
        folder; :func:`posetrack.io.result.locate_sequence` finds it from anywhere, and
        checks that it is the sequence that was tracked).
    body : BodyModel, optional
        The body model for the mesh (:meth:`BodyModel.from_database`).
    dpi : float
    progress : callable, optional
        ``progress("render", done, total)``.

    Returns
    -------
    RenderOutput

    Raises
    ------
    FrameRangeError
        No frames, or a frame outside the result.
    OutputError
        ``out`` ends in ``.png`` but several frames are asked for, or in another image
        suffix than ``.png`` and ``.gif``.
    SequenceError
        The sequence cannot be read, or does not match the result's frame count.
    """
    n = result.n_frames
    ks = [int(k) for k in frames]
    if not ks or min(ks) < 0 or max(ks) >= n:
        raise FrameRangeError(f"frames must lie in 0..{n - 1} (the result has {n} frames)")
    seq_path = Path(sequence_path if sequence_path is not None else result.sequence_file)
    kind = output_kind(out)
    out_p = Path(out)
    if kind == "png" and len(ks) != 1:
        raise OutputError(
            out_p,
            f"one PNG file holds one frame, not {len(ks)}: give a folder, a name with "
            "{frame} or a .gif",
        )
    images: list[Image.Image] = []
    paths: list[Path] = []
    with SequenceReader(seq_path) as reader:
        seq = reader.sequence
        if seq.n_frames != n:
            raise SequenceError(
                seq_path, f"has {seq.n_frames} frames, the result {n}: not the tracked sequence"
            )
        for i, k in enumerate(ks):
            fig = render_frame(result, seq, k, reader.read_frame(k), body, dpi=dpi)
            if kind == "gif":
                images.append(_rgb(fig))
            else:
                path = _png_path(out_p, kind, result.sequence_name, k)
                with atomic_path(path, suffix=".png.tmp") as tmp:
                    fig.savefig(tmp, format="png")
                paths.append(path)
            report(progress, "render", i + 1, len(ks))
    if kind == "gif":
        duration_ms = max(20, round(1000.0 / seq.fps))
        with atomic_path(out_p, suffix=".gif.tmp") as tmp:
            images[0].save(
                tmp,
                format="GIF",
                save_all=True,
                append_images=images[1:],
                duration=duration_ms,
                loop=0,
            )
        paths.append(out_p)
    return RenderOutput(tuple(paths), tuple(ks), "gif" if kind == "gif" else "png")
