"""``posetrack bench-extrema``: nodes visited and time per extremum (paper Fig. 3)."""

from __future__ import annotations

from pathlib import Path

import click
from posetrack_cli.options import (
    command_line,
    config_option,
    config_with_flags,
    keyword_default,
    out_option,
    resolution_option,
)

from posetrack.config import Config
from posetrack.io.atomic import check_output_path, write_text_atomic
from posetrack.provenance import to_json
from posetrack.tracking.extrema_bench import bench_extrema as run_bench


@click.command("bench-extrema")
@click.argument("sequence", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@out_option("file", help="JSON file for the per-n costs (read by posetrack evaluate --extrema).")
@click.option(
    "--frames",
    type=click.IntRange(min=1),
    default=keyword_default(run_bench, "frames"),
    show_default=True,
    help="Frames measured, evenly spaced over the sequence.",
)
@click.option(
    "--repeats",
    type=click.IntRange(min=1),
    default=keyword_default(run_bench, "repeats"),
    show_default=True,
    help="Timed runs per measurement (medians are kept).",
)
@resolution_option
@config_option
def bench_extrema(
    sequence: Path,
    out_path: Path,
    frames: int,
    repeats: int,
    resolution: str,
    config: Config,
) -> None:
    """Measure the Dijkstra cost of the geodesic extrema.

    Measures the incremental and the restart Dijkstra per extremum (nodes visited and
    time) on frames of SEQUENCE, for the Fig. 3 plot of `posetrack evaluate --extrema`.

    Examples:

    \b
      posetrack bench-extrema sequences/walk_sr4000.h5 --out extrema.json
      posetrack bench-extrema sequences/wave_sr4000.h5 --out wave.json --frames 5
    """
    check_output_path(out_path)
    params = config_with_flags(config).tracker_params  # --resolution over the file
    conf = {"tracker": params.as_record()}
    data = run_bench(
        sequence, params, frames=frames, repeats=repeats, command=command_line(), config=conf
    )
    write_text_atomic(out_path, to_json(data, indent=1))
    ratio = data["visits_ratio"]
    click.echo(
        f"{out_path}: {len(data['frames'])} frames, n up to {len(data['n'])}, "
        f"restart/incremental visits = {'n/a' if ratio is None else f'{ratio:.2f}'}"
    )
