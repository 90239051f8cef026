"""``posetrack evaluate``: the evaluation report of tracking results (paper §4)."""

from __future__ import annotations

from pathlib import Path

import click
from posetrack_cli.options import (
    batch_options,
    batch_params,
    command_line,
    out_option,
    quiet_option,
    sequence_dirs_option,
)
from posetrack_cli.progress import ClickProgress

#: Exit status when --strict finds incomplete inputs.
EXIT_INCOMPLETE = 3


@click.command("evaluate")
@click.argument("results", nargs=-1, required=True, type=click.Path(exists=True, path_type=Path))
@out_option("folder", help="Report folder (report.md, report.html, report.json, *.csv, figures/).")
@click.option(
    "--extrema",
    "extrema_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="Extrema cost per n (posetrack bench-extrema), for the Fig. 3 plot.",
)
@sequence_dirs_option
@click.option(
    "--allow-changed-sequence",
    is_flag=True,
    help="Score results whose sequence changed since it was tracked (a warning in the "
    "report) instead of refusing them.",
)
@click.option(
    "--strict",
    is_flag=True,
    help=f"Exit {EXIT_INCOMPLETE} when inputs are incomplete (a sequence of a suite.json, or "
    "of another mode, without a result); the report is written all the same.",
)
@batch_options
@quiet_option
def evaluate(
    results: tuple[Path, ...],
    out_dir: Path,
    extrema_path: Path | None,
    sequence_dirs: tuple[Path, ...],
    allow_changed_sequence: bool,
    strict: bool,
    jobs: int,
    scheduler: str | None,
    quiet: bool,
) -> None:
    """Evaluate tracking results against the ground truth.

    RESULTS are result files (.h5) of `posetrack track`, or folders of them.  Exits 0,
    2 on bad input (one line), 3 with --strict when inputs are incomplete.

    Examples:

    \b
      posetrack evaluate results/ --out report/
      posetrack evaluate results/ --out report/ --strict --jobs 2
      posetrack evaluate results/ --out report/ --extrema extrema.json
    """
    # the report's libraries (pandas, matplotlib, numba) only once the command runs
    from posetrack.evaluation.report import evaluate as run_evaluation
    from posetrack.evaluation.report import read_extrema_cost, write_report

    files: list[Path] = []
    for r in results:
        files.extend(sorted(r.glob("*.h5")) if r.is_dir() else [r])
    if not files:
        raise click.UsageError("no result files (*.h5) found")
    cost = read_extrema_cost(extrema_path) if extrema_path is not None else None
    with ClickProgress(enabled=not quiet) as bar:
        report = run_evaluation(
            files,
            extrema_cost=cost,
            command=command_line(),
            sequence_dirs=sequence_dirs,
            allow_changed_sequence=allow_changed_sequence,
            batch=batch_params(jobs, scheduler),
            progress=bar,
        )
    write_report(report, out_dir)
    mean = report.overall_mean_error_mm
    ov = report.overall.summary()
    p = report.primary
    click.echo(f"report: {out_dir / 'report.md'} (for a browser: {out_dir / 'report.html'})")
    if mean is not None:
        figure = f"{mean:.1f} mm"
    elif not ov.get("n_tracked"):
        figure = "n/a (no frame tracked)"
    else:
        figure = "n/a (no ground-truth markers)"
    click.echo(
        f"mean marker error ({p.mode}, {p.resolution}): {figure}, over the tracked "
        f"frames: {ov.get('n_tracked')} of {ov.get('n_frames')}"
    )
    for w in report.warnings:
        click.echo(f"warning: {w}", err=True)
    if not report.complete:
        click.echo(f"warning: incomplete inputs: {report.missing_summary()}", err=True)
        if strict:
            click.echo(
                f"posetrack: error: {len(report.missing)} missing input(s) (--strict)", err=True
            )
            raise click.exceptions.Exit(EXIT_INCOMPLETE)
