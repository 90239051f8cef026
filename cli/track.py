"""``posetrack track``: run the tracker over sequences."""

from __future__ import annotations

from pathlib import Path

import click
from posetrack_cli import interrupt
from posetrack_cli.options import (
    command_line,
    config_field_option,
    config_option,
    config_with_flags,
    out_option,
    quiet_option,
    resolution_option,
)
from posetrack_cli.progress import ClickProgress

from posetrack.config import Config
from posetrack.database.store import read_database
from posetrack.errors import SequenceError
from posetrack.evaluation.metrics import no_person_frames
from posetrack.io.atomic import output_folder
from posetrack.io.result import ResultError, TrackResult, write_result
from posetrack.io.sequence import SequenceReader
from posetrack.provenance import make_provenance
from posetrack.tracking.tracker import track_sequence


def result_name(sequence_name: str, mode: str, resolution: str) -> str:
    """File name of a result: ``<sequence>.<mode>[.half].h5``."""
    return f"{sequence_name}.{mode}{'.half' if resolution == 'half' else ''}.h5"


@click.command("track")
@click.argument("sequences", nargs=-1, required=True, type=click.Path(exists=True, path_type=Path))
@click.option(
    "--db",
    "db_path",
    required=True,
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    help="The pose database (posetrack build-db).",
)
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
    help="Replace result files that exist already (default: refuse, so that two runs or "
    "two inputs never overwrite each other's results).",
)
@config_option
@quiet_option
def track(
    sequences: tuple[Path, ...],
    db_path: Path,
    out_dir: Path,
    mode: str,
    resolution: str,
    overwrite: bool,
    config: Config,
    quiet: bool,
) -> None:
    """Track full-body pose in depth SEQUENCES (files or folders of .h5 sequences).

    Every input needs its own sequence name, and result files that exist are not
    replaced without --overwrite (both are one-line errors, exit 2, before tracking).
    """
    params = config_with_flags(config).tracker_params  # --mode, --resolution over the file
    files: list[Path] = []
    for s in sequences:
        if s.is_dir():
            files.extend(sorted(p for p in s.glob("*.h5")))
        else:
            files.append(s)
    if not files:
        raise click.UsageError("no sequence files (*.h5) found")
    taken: dict[str, Path] = {}
    for f in files:
        with SequenceReader(f) as reader:
            name = reader.sequence.name
        if name in taken:
            raise SequenceError(
                f, f"sequence name '{name}' is taken already by {taken[name]} in this run "
                "(their results would overwrite each other)"
            )  # fmt: skip
        taken[name] = f
        out = out_dir / result_name(name, params.loop.mode, params.loop.resolution)
        if out.exists() and not overwrite:
            raise ResultError(out, "exists already; use --overwrite to replace it")
    db = read_database(db_path)
    conf = {"tracker": params.as_record()}
    interrupt.expect_outputs(len(files), "results", out_dir)
    with output_folder(out_dir), ClickProgress(enabled=not quiet) as bar:
        for f in files:
            prov = make_provenance(command=command_line(), config=conf, inputs=[f, db_path])
            res = track_sequence(f, db, params, progress=bar, provenance=prov, config=conf)
            out = out_dir / result_name(res.sequence_name, params.loop.mode, params.loop.resolution)
            write_result(res, out, overwrite=overwrite)
            interrupt.output_written(out)
            share = float((res.winner == 1).sum()) / max(1, int(res.tracked.sum()))
            click.echo(
                f"{out}: {res.n_frames} frames, {int(res.tracked.sum())} tracked, "
                f"database won {100 * share:.1f} %, "
                f"{res.timing_ms.sum(axis=1).mean():.1f} ms/frame"
            )
            warning = untracked_warning(res, params.loop.min_points)
            if warning:
                click.echo(f"warning: {out}: {warning}", err=True)


def untracked_warning(res: TrackResult, min_points: int) -> str | None:
    """The warning "no person found in N of M frames" (and how many more untracked), or None."""
    none = no_person_frames(res, min_points)
    n_none = 0 if none is None else int(none.sum())
    n_untracked = res.n_frames - res.n_tracked
    if not n_untracked:
        return None
    more = n_untracked - n_none
    if not n_none:
        return f"{more} of {res.n_frames} frames not tracked"
    text = f"no person found in {n_none} of {res.n_frames} frames"
    return text + (f", {more} more not tracked" if more else "")
