"""``posetrack sweep``: track sequences under a grid of tracker configurations."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import click
from posetrack_cli import interrupt
from posetrack_cli.options import (
    batch_options,
    batch_params,
    command_line,
    config_option,
    db_option,
    out_option,
    quiet_option,
)
from posetrack_cli.progress import ClickProgress

if TYPE_CHECKING:
    from posetrack.config import Config


@click.command("sweep")
@click.argument("grid_path", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.argument("sequences", nargs=-1, required=True, type=click.Path(exists=True, path_type=Path))
@db_option
@out_option("folder", help="Sweep folder: sweep.csv, sweep.md, sweep_<axis>.png, runs/.")
@click.option(
    "--sample",
    type=click.IntRange(min=1),
    default=None,
    show_default="the whole grid",
    help="Run this many random points of the grid instead of all of it.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the --sample draw.")
@batch_options
@config_option
@quiet_option
def sweep(
    grid_path: Path,
    sequences: tuple[Path, ...],
    db_path: Path,
    out_dir: Path,
    sample: int | None,
    seed: int,
    jobs: int,
    scheduler: str | None,
    config: Config,
    quiet: bool,
) -> None:
    """Track sequences under a grid of tracker configurations.

    Tracks SEQUENCES (files or folders) under every point of the grid GRID_PATH and
    scores each result.  GRID_PATH is a TOML file of axes, e.g. "localopt.iterations" =
    [4, 6, 8], plus optional modes = [...] and resolution = [...]; the grid is set on
    the defaults (or on --config).  A rerun skips the pairs whose scores exist (keyed by
    the full configuration's hash and the sequence's SHA-256).

    Examples:

    \b
      posetrack sweep grid.toml sequences/ --db db.h5 --out sweep/
      posetrack sweep grid.toml sequences/ --db db.h5 --out sweep/ --sample 4 -j 2
    """
    # the tracker's libraries (numba, scipy, h5py) only once the command runs
    from posetrack.batch import raise_failures
    from posetrack.runs import cached_database, sequence_inputs
    from posetrack.sweep import read_grid, run_sweep

    base = config.tracker_params
    grid = read_grid(grid_path, base)
    files = [seq.path for seq in sequence_inputs(sequences)]
    if not files:
        raise click.UsageError("no sequence files (*.h5) found")
    cached_database(db_path)  # a bad database fails here, before any work
    interrupt.expect_outputs(1, "sweeps", out_dir)
    with ClickProgress(enabled=not quiet) as bar:
        outcome = run_sweep(
            grid, files, db_path, out_dir, base=base, sample=sample, seed=seed,
            batch=batch_params(jobs, scheduler), command=command_line(), progress=bar,
        )  # fmt: skip
    configs = len({r["config"] for r in outcome.rows})
    click.echo(
        f"{outcome.files['md']}: {configs} configurations × {len(files)} sequences "
        f"({outcome.skipped} pairs reused), table {outcome.files['csv']}"
    )
    raise_failures(outcome.failures, len(outcome.rows) - outcome.skipped + len(outcome.failures))
