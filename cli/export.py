"""``posetrack export``: write a tracking result's motion as BVH or CSV.

The library (:mod:`posetrack.export`, which imports h5py and NumPy) is imported when
the command runs, not when this module is imported.
"""

from __future__ import annotations

from pathlib import Path

import click
from posetrack_cli.options import command_line, out_option, sequence_dirs_option

#: The choices of ``--format`` and ``--units`` (``posetrack.export.EXPORT_FORMATS``
#: and ``UNITS_M``; tests/e2e/test_export_cli.py holds them equal).
FORMATS = ("bvh", "csv")
UNITS = ("m", "cm")


@click.command("export")
@click.argument("result_path", metavar="RESULT", type=click.Path(dir_okay=False, path_type=Path))
@out_option(
    "file",
    help="The file to write: a .bvh file (the motion, for animation tools) or a .csv file "
    "(a table of joint positions); replaced if it exists.",
)
@click.option(
    "--format",
    "format_",
    type=click.Choice(FORMATS),
    default=None,
    show_default="from the --out file's extension",
    help="Output format.",
)
@click.option(
    "--units",
    type=click.Choice(UNITS),
    default=None,
    show_default="cm",
    help="Length unit of the BVH file (cm is what most BVH tools expect; Blender imports "
    "m at scale 1).  The CSV is always in metres.",
)
@click.option(
    "--fps",
    type=click.FloatRange(min=0.0, min_open=True),
    default=None,
    show_default="the tracked sequence's",
    help="Frame rate of the motion, frames per second (found in the tracked sequence as "
    "posetrack render finds the sequence).",
)
@sequence_dirs_option
def export(
    result_path: Path,
    out_path: Path,
    format_: str | None,
    units: str | None,
    fps: float | None,
    sequence_dirs: tuple[Path, ...],
) -> None:
    """Write a tracking result's motion as BVH or CSV.

    RESULT is a result file of `posetrack track`.  The frame rate is the tracked
    sequence's (the result does not record it): give --fps when the sequence is gone.

    BVH: posetrack's 20-joint skeleton (with zero-length pivot joints where one joint
    starts several segments), rotations from the result's pose θ, bone lengths and
    root position from its joints.  Y up: the
    tracker's world frame, p_bvh = diag(1, -1, -1) p_cam (X = the camera's right, Y =
    up, Z = towards the camera; up is the camera's, the vertical for a level camera).
    Frames without a tracked person hold the pose the result stores for them (the
    tracker keeps the last tracked pose there).

    CSV: one row per frame and joint, columns frame,time_s,joint,x,y,z,tracked; the
    joints as the result stores them, in the camera frame (x right, y down, z forward),
    metres, full float64 precision; time_s = frame / fps.  Comment lines (#) first give
    the frame, the source file and its SHA-256, and the posetrack version: read it with
    pandas.read_csv(path, comment="#").

    Examples:

    \b
      posetrack export results/walk.h5 --out walk.bvh
      posetrack export results/walk.h5 --out walk.csv --format csv
    """
    from posetrack.export import ExportParams, export_result

    params = ExportParams(format=format_, units=units, fps=fps)  # type: ignore[arg-type]
    summary = export_result(
        result_path, out_path, params, search_dirs=sequence_dirs, command=command_line()
    )
    units_text = {"m": "metres", "cm": "centimetres"}[summary.units]
    tracked = f"{summary.n_tracked} tracked"
    click.echo(
        f"{summary.path}: {summary.format.upper()}, {summary.n_frames} frames ({tracked}) "
        f"at {summary.fps:g} fps, {units_text}"
    )
