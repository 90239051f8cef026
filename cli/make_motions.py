"""``posetrack make-motions``: the built-in procedural motions, written as BVH."""

from __future__ import annotations

from pathlib import Path

import click
from posetrack_cli.options import field_default, out_option

from posetrack.io.atomic import check_output_path
from posetrack.mocap.procedural import PROCEDURAL_MOTIONS, ProceduralParams, write_procedural_set


@click.command("make-motions")
@out_option("folder", help="Folder to write <name>.bvh files into.")
@click.option(
    "--seconds",
    type=click.FloatRange(0.1, 600.0),
    default=field_default(ProceduralParams, "seconds"),
    help="Length of each motion, seconds.",
)
@click.option(
    "--fps",
    type=click.FloatRange(1.0, 1000.0),
    default=field_default(ProceduralParams, "fps"),
    help="Frames per second of the BVH files.",
)
@click.option(
    "--seed",
    type=int,
    default=field_default(ProceduralParams, "seed"),
    help="Seed of the small per-motion variations (amplitudes, phases, tempo).",
)
@click.option(
    "--motion",
    "names",
    multiple=True,
    type=click.Choice(list(PROCEDURAL_MOTIONS)),
    show_default="all",
    help="Only this motion (repeatable).",
)
def make_motions(
    out_dir: Path, seconds: float, fps: float, seed: int, names: tuple[str, ...]
) -> None:
    """Write the built-in procedural motions as BVH files.

    The motions (walk, wave, squat, ...) are posetrack's stand-in when no motion capture
    is at hand: smooth joint-angle curves on the default body, far less varied than real
    recordings.

    Examples:

    \b
      posetrack make-motions --out motions/
      posetrack make-motions --out motions/ --motion walk --seconds 8
    """
    check_output_path(out_dir, folder=True)
    files = write_procedural_set(
        out_dir, ProceduralParams(fps=fps, seconds=seconds, seed=seed), names=names or None
    )
    click.echo(f"wrote {len(files)} motions to {out_dir}: {', '.join(f.stem for f in files)}")
