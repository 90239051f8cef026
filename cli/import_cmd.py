"""``posetrack import``: recorded depth frames → a benchmark sequence file.

The input is a folder of 16-bit PNG frames, a TUM RGB-D folder (``depth.txt``) or a
``.npy``/``.npz`` stack (:mod:`posetrack.io.depth_import`).  This module imports no
numeric library when it loads (``posetrack import --help`` stays quick): the library
module is imported by the command, and the defaults the options show are read from it
only when shown or used (:class:`_ImportDefault`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import click
from posetrack_cli.options import command_line, field_default, out_option, quiet_option
from posetrack_cli.progress import ClickProgress

from posetrack.io.atomic import check_output_path

if TYPE_CHECKING:
    from posetrack.camera import DepthKind
    from posetrack.io.depth_import import Layout, NpyUnits

#: What ``wrote ...`` says the frames came from, by layout.
_FROM = {"png": "PNG files", "tum": "a TUM RGB-D depth.txt", "npy": "a NumPy stack"}


class _ImportDefault:
    """The default of an :class:`~posetrack.io.depth_import.ImportParams` field, read
    when click needs it (to use it, or to show it in ``--help``), not when this module
    loads: the library module imports numpy, Pillow and h5py.  Click calls a callable
    default and shows one that is not a function as its ``str``."""

    def __init__(self, name: str) -> None:
        self.name = name

    def __call__(self) -> Any:
        from posetrack.io.depth_import import ImportParams

        return field_default(ImportParams, self.name)

    def __str__(self) -> str:
        return str(self())


@click.command("import")
@click.argument("source", metavar="INPUT", type=click.Path(exists=True, path_type=Path))
@click.option(
    "--intrinsics",
    "intrinsics_path",
    required=True,
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="Camera intrinsics JSON: fx, fy, cx, cy, width, height [, fps, depth_kind].",
)
@out_option("file", help="The sequence file to write (HDF5).")
@click.option(
    "--layout",
    type=click.Choice(["png", "tum", "npy"]),
    default=None,
    show_default="detected from INPUT",
    help="What INPUT is: png (a folder of PNG frames), tum (a folder with depth.txt) or "
    "npy (a .npy/.npz file).",
)
@click.option(
    "--depth-scale",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    show_default="1000 (millimetres) for PNG frames, 5000 for TUM RGB-D",
    help="PNG units per metre of the frames (PNG folders and TUM RGB-D).",
)
@click.option(
    "--npy-units",
    type=click.Choice(["m", "mm"]),
    default=None,
    help="Units of a NumPy stack's values, metres or millimetres (required for a stack).",
)
@click.option(
    "--npz-key",
    default=None,
    show_default="the .npz file's only array",
    help="The array of a .npz file to import.",
)
@click.option(
    "--background",
    "background_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    show_default="per-pixel maximum of the first --background-frames frames",
    help="The scene without the actor, like the frames: a 16-bit PNG of their scale, or "
    "a (H, W) .npy in a stack's units.",
)
@click.option(
    "--background-frames",
    type=click.IntRange(min=1),
    default=_ImportDefault("background_frames"),
    show_default=True,
    help="Frames whose per-pixel maximum is the background when --background is not given.",
)
@click.option(
    "--markers",
    "markers_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="Ground-truth marker CSV: frame,marker,x,y,z[,visible][,vertex] (metres, camera "
    "frame); frame is the frame's source_frame.",
)
@click.option(
    "--fps",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    show_default="the intrinsics file's fps, else that of TUM's timestamps, else 30",
    help="Frame rate, frames per second.",
)
@click.option(
    "--depth-kind",
    type=click.Choice(["z", "radial"]),
    default=None,
    show_default="the intrinsics file's depth_kind, else z",
    help="What the depth values measure.",
)
@click.option(
    "--name",
    default=None,
    show_default="INPUT's name, without a stack's suffix",
    help="Sequence name.",
)
@click.option(
    "--pattern",
    default=_ImportDefault("pattern"),
    show_default=True,
    help="Glob of the depth frame files inside a PNG folder.",
)
@quiet_option
def import_depth(
    source: Path,
    intrinsics_path: Path,
    out_path: Path,
    layout: str | None,
    depth_scale: float | None,
    npy_units: str | None,
    npz_key: str | None,
    background_path: Path | None,
    background_frames: int,
    markers_path: Path | None,
    fps: float | None,
    depth_kind: str | None,
    name: str | None,
    pattern: str,
    quiet: bool,
) -> None:
    """Import depth frames (PNG, TUM RGB-D, NumPy) as a sequence.

    INPUT is a folder of 16-bit PNG frames in millimetres, ordered by the last number in
    their file names (the usual Kinect, RealSense or OpenNI dump); a TUM RGB-D folder,
    whose depth.txt lists its PNGs (5000 units per metre) with their timestamps; or a
    .npy/.npz stack of shape (frames, height, width) in --npy-units.  0 is no return.
    The result is a sequence file for the tracker; with --markers it carries
    ground-truth markers for the evaluation.  Inputs: datasets/FORMAT.md.

    Examples:

    \b
      posetrack import recording/ --intrinsics cam.json --out seq.h5
      posetrack import tum_freiburg1_xyz/ --intrinsics tum.json --out tum.h5
      posetrack import depth.npy --npy-units mm --intrinsics cam.json --out seq.h5
    """
    from posetrack.io.depth_import import ImportParams
    from posetrack.io.depth_import import import_depth as run_import

    check_output_path(out_path)
    params = ImportParams(
        pattern=pattern,
        fps=fps,
        depth_kind=cast("DepthKind | None", depth_kind),
        name=name,
        background_frames=background_frames,
        layout=cast("Layout | None", layout),
        depth_scale=depth_scale,
        npy_units=cast("NpyUnits | None", npy_units),
        npz_key=npz_key,
    )
    with ClickProgress(enabled=not quiet) as bar:
        seq = run_import(
            source,
            intrinsics_path,
            out_path,
            background_path=background_path,
            markers_path=markers_path,
            params=params,
            command=command_line(),
            progress=bar,
        )
    cam = seq.camera
    bg = (
        "file"
        if background_path is not None
        else f"max of {min(background_frames, seq.n_frames)} frames"
    )
    markers = f"{seq.n_markers} markers" if seq.has_ground_truth else "no ground truth"
    came_from = _FROM[str(seq.synth_config["layout"])]
    click.echo(
        f"wrote {out_path}: {seq.n_frames} frames {cam.width}x{cam.height} at {cam.fps:g} fps "
        f"({cam.depth_kind} depth) from {came_from}, background {bg}, {markers}"
    )
