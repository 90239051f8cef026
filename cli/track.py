"""``posetrack track``: run the tracker over sequences."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
from posetrack_cli import interrupt
from posetrack_cli.options import (
    batch_options,
    batch_params,
    command_line,
    config_field_option,
    config_option,
    config_with_flags,
    db_option,
    out_option,
    quiet_option,
    resolution_option,
)
from posetrack_cli.progress import ClickProgress

from posetrack.batch import Task, TaskFailure, raise_failures, run_tasks
from posetrack.config import Config
from posetrack.io.atomic import output_folder
from posetrack.io.result import ResultError
from posetrack.runs import (
    TrackSummary,
    cached_database,
    result_name,
    sequence_inputs,
    track_to_file,
)


@click.command("track")
@click.argument("sequences", nargs=-1, required=True, type=click.Path(exists=True, path_type=Path))
@db_option
@out_option("folder", help="Folder for the result files (<sequence>.<mode>[.half].h5).")
@config_field_option(
    "tracker.mode",
    "--mode",
    help="hybrid (the paper's method), local (local optimisation only) or db "
    "(database lookup only).",
)
@resolution_option
@click.option(
    "--overwrite",
    is_flag=True,
    help="Replace result files that exist already; without it they are refused, so that "
    "two runs or two inputs never overwrite each other's results.",
)
@batch_options
@config_option
@quiet_option
def track(
    sequences: tuple[Path, ...],
    db_path: Path,
    out_dir: Path,
    mode: str,
    resolution: str,
    overwrite: bool,
    jobs: int,
    scheduler: str | None,
    config: Config,
    quiet: bool,
) -> None:
    """Track full-body pose in depth sequences.

    SEQUENCES are sequence files (.h5) or folders of them.  Every input needs its own
    sequence name, and result files that exist are not replaced without --overwrite
    (both are one-line errors, exit 2, before tracking). With --jobs N or --scheduler
    each sequence is a task on a Dask worker; the results are the same as in one process
    (but for the timing), and a task that fails after its retries is named on standard
    error (exit 3) while the others are written.

    Examples:

    \b
      posetrack track sequences/walk_sr4000.h5 --db db.h5 --out results/
      posetrack track sequences/ --db db.h5 --out results/ --jobs 2 --overwrite
      posetrack track sequences/ --db db.h5 --out results/ --mode local
    """
    params = config_with_flags(config).tracker_params  # --mode, --resolution over the file
    inputs = sequence_inputs(sequences)
    if not inputs:
        raise click.UsageError("no sequence files (*.h5) found")
    for seq in inputs:
        out = out_dir / result_name(seq.name, params.loop.mode, params.loop.resolution)
        if out.exists() and not overwrite:
            raise ResultError(out, "exists already; use --overwrite to replace it")
    cached_database(db_path)  # a bad database fails here, before any work
    conf = {"tracker": params.as_record()}
    batch = batch_params(jobs, scheduler)
    interrupt.expect_outputs(len(inputs), "results", out_dir)
    with output_folder(out_dir), ClickProgress(enabled=not quiet) as bar:
        tasks = []
        for seq in inputs:
            out = out_dir / result_name(seq.name, params.loop.mode, params.loop.resolution)
            kwargs: dict[str, Any] = {
                "command": command_line(),
                "config": conf,
                # on a cluster, a task run again after a lost worker replaces its own file
                "overwrite": overwrite or batch.distributed,
            }
            if not batch.distributed:
                kwargs["progress"] = bar  # per frame, in this process
            args = (seq.path, db_path, params, out)
            tasks.append(Task(seq.name, track_to_file, args, kwargs, seq.cost))
        done = run_tasks(tasks, batch, progress=bar, on_done=_said)
    raise_failures(done)


def _said(_: int, done: TrackSummary | TaskFailure) -> None:
    """The line of a finished sequence (and its warning)."""
    if isinstance(done, TaskFailure):
        return
    interrupt.output_written(done.path)
    click.echo(
        f"{done.path}: {done.n_frames} frames, {done.n_tracked} tracked, "
        f"database won {100 * done.database_share:.1f} %, {done.ms_per_frame:.1f} ms/frame"
    )
    if done.warning:
        click.echo(f"warning: {done.path}: {done.warning}", err=True)
