"""``posetrack import``: a folder of 16-bit PNG depth frames → a benchmark sequence file."""

from __future__ import annotations

from pathlib import Path
from typing import cast

import click
from posetrack_cli.options import command_line, field_default, out_option, quiet_option
from posetrack_cli.progress import ClickProgress

from posetrack.camera import DepthKind
from posetrack.io.atomic import check_output_path
from posetrack.io.depth_import import ImportParams, import_depth_folder


@click.command("import")
@click.argument(
    "folder", type=click.Path(exists=True, file_okay=False, dir_okay=True, path_type=Path)
)
@click.option(
    "--intrinsics",
    "intrinsics_path",
    required=True,
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="Camera intrinsics JSON: fx, fy, cx, cy, width, height [, fps, depth_kind].",
)
@out_option("file", help="The sequence file to write (HDF5).")
@click.option(
    "--background",
    "background_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="16-bit PNG of the scene without the actor [default: per-pixel maximum of the "
    "first --background-frames frames].",
)
@click.option(
    "--background-frames",
    type=click.IntRange(min=1),
    default=field_default(ImportParams, "background_frames"),
    show_default=True,
    help="Frames whose per-pixel maximum is the background when --background is not given.",
)
@click.option(
    "--markers",
    "markers_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="Ground-truth marker CSV: frame,marker,x,y,z[,visible][,vertex] (metres, camera frame).",
)
@click.option(
    "--fps",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    help="Frame rate [default: the intrinsics file's fps, else 30].",
)
@click.option(
    "--depth-kind",
    type=click.Choice(["z", "radial"]),
    default=None,
    help="What the PNG values measure [default: the intrinsics file's depth_kind, else z].",
)
@click.option("--name", default=None, help="Sequence name [default: the folder's name].")
@click.option(
    "--pattern",
    default=field_default(ImportParams, "pattern"),
    show_default=True,
    help="Glob of the depth frame files inside FOLDER.",
)
@quiet_option
def import_depth(
    folder: Path,
    intrinsics_path: Path,
    out_path: Path,
    background_path: Path | None,
    background_frames: int,
    markers_path: Path | None,
    fps: float | None,
    depth_kind: str | None,
    name: str | None,
    pattern: str,
    quiet: bool,
) -> None:
    """Import FOLDER of 16-bit PNG depth frames (millimetres, 0 = no return) as a sequence.

    Frames are ordered by the last number in their file names (the usual Kinect,
    RealSense or OpenNI dump).  The result is a sequence file for the tracker; with
    --markers it carries ground-truth markers for the evaluation.
    """
    check_output_path(out_path)
    params = ImportParams(
        pattern=pattern,
        fps=fps,
        depth_kind=cast(DepthKind | None, depth_kind),
        name=name,
        background_frames=background_frames,
    )
    with ClickProgress(enabled=not quiet) as bar:
        seq = import_depth_folder(
            folder,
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
    click.echo(
        f"wrote {out_path}: {seq.n_frames} frames {cam.width}x{cam.height} at {cam.fps:g} fps "
        f"({cam.depth_kind} depth), background {bg}, {markers}"
    )
