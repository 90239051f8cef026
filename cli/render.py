"""``posetrack render``: draw tracked frames (depth + skeletons, mesh + point cloud)."""

from __future__ import annotations

from pathlib import Path

import click
from posetrack_cli.options import keyword_default, out_option, quiet_option, sequence_dirs_option
from posetrack_cli.progress import ClickProgress

from posetrack.database.store import read_database
from posetrack.io.result import ResultError, locate_sequence, read_result, tracking_folder
from posetrack.provenance import file_sha256
from posetrack.render import (
    BodyModel,
    FrameRangeError,
    database_from_provenance,
    output_kind,
    parse_frames,
    render_result,
)


@click.command("render")
@click.argument("result_path", metavar="RESULT", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--frames",
    "frames_spec",
    default=":",
    show_default=True,
    help="Frames A:B (0-based, B excluded, like a Python slice; ':' is every frame); a "
    "single N for one frame.",
)
@out_option(
    "any",
    help="A folder (one PNG per frame), a file name with {frame} (one PNG per frame), "
    "a .png file (one frame) or a .gif file (an animated GIF).",
)
@click.option(
    "--db",
    "db_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    show_default="the result's, if it still exists",
    help="The pose database whose body model is drawn (the result's provenance names the "
    "one it was tracked with).",
)
@click.option(
    "--sequence",
    "sequence_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    show_default="where the result says",
    help="The tracked sequence, when it is no longer where the result says (drawn on even "
    "if it changed since it was tracked, with a warning).",
)
@sequence_dirs_option
@click.option(
    "--dpi",
    type=click.FloatRange(min=10.0),
    default=keyword_default(render_result, "dpi"),
    show_default=True,
    help="Resolution of the images, dots per inch.",
)
@quiet_option
def render(
    result_path: Path,
    frames_spec: str,
    out: Path,
    db_path: Path | None,
    sequence_path: Path | None,
    sequence_dirs: tuple[Path, ...],
    dpi: float,
    quiet: bool,
) -> None:
    """Render tracked frames as PNG images or an animated GIF.

    Draws frames of RESULT (a result file of `posetrack track`): the depth image with
    the tracked and the true skeleton, and the body mesh with the point cloud.

    Examples:

    \b
      posetrack render results/walk_sr4000.hybrid.h5 --out walk.gif --frames 0:40
      posetrack render results/walk_sr4000.hybrid.h5 --out frames/ --frames 0:10
      posetrack render results/walk_sr4000.hybrid.h5 --out frame30.png --frames 30
    """
    res = read_result(result_path)
    try:
        frames = parse_frames(frames_spec, res.n_frames)
    except FrameRangeError as exc:
        raise click.BadParameter(str(exc), param_hint="'--frames'") from exc
    want = res.recorded_sequence_sha256
    if sequence_path is None:
        loc = locate_sequence(result_path, res, search_dirs=sequence_dirs)
        if loc.changed:
            raise ResultError(result_path, f"{loc.change()} (--sequence FILE draws on it anyway)")
        sequence_path = loc.path
    elif want is not None and file_sha256(sequence_path) != want:
        click.echo(
            f"warning: {sequence_path} is not the sequence {result_path} was tracked on "
            "(another SHA-256)",
            err=True,
        )
    db_file = (
        db_path
        if db_path is not None
        else database_from_provenance(res, base_dir=tracking_folder(result_path, res))
    )
    body = None
    if db_file is None:
        click.echo(
            "warning: no pose database (--db, or the result's provenance): "
            "drawing joints instead of the mesh",
            err=True,
        )
    else:
        body = BodyModel.from_database(read_database(db_file))
    with ClickProgress(enabled=not quiet) as bar:
        written = render_result(
            res, frames, out, sequence_path=sequence_path, body=body, dpi=dpi, progress=bar
        )
    first = written.paths[0]
    if written.kind == "gif" or output_kind(out) == "png":
        click.echo(f"{first}: {'GIF' if written.kind == 'gif' else 'PNG'}, {len(frames)} frames")
    else:
        click.echo(f"{first.parent}: {len(written.paths)} PNG files, {len(frames)} frames")
