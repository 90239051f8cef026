"""``posetrack evaluate``: the evaluation report of tracking results (paper §4)."""

from __future__ import annotations

from pathlib import Path

import click
from posetrack_cli.options import command_line

from posetrack.evaluation.report import evaluate as run_evaluation
from posetrack.evaluation.report import read_extrema_cost, write_report


@click.command("evaluate")
@click.argument("results", nargs=-1, required=True, type=click.Path(exists=True, path_type=Path))
@click.option(
    "--out",
    "out_dir",
    required=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="Report folder (report.json, report.md, *.csv, figures/).",
)
@click.option(
    "--extrema",
    "extrema_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="Extrema cost per n (posetrack bench-extrema), for the Fig. 3 plot.",
)
def evaluate(results: tuple[Path, ...], out_dir: Path, extrema_path: Path | None) -> None:
    """Evaluate tracking RESULTS (files, or folders of .h5 results) against ground truth."""
    files: list[Path] = []
    for r in results:
        files.extend(sorted(r.glob("*.h5")) if r.is_dir() else [r])
    if not files:
        raise click.UsageError("no result files (*.h5) found")
    cost = read_extrema_cost(extrema_path) if extrema_path is not None else None
    report = run_evaluation(files, extrema_cost=cost, command=command_line())
    write_report(report, out_dir)
    mean = report.overall_mean_error_mm
    p = report.data["primary"]
    click.echo(f"report: {out_dir / 'report.md'}")
    click.echo(
        f"mean marker error ({p['mode']}, {p['resolution']}): "
        + ("n/a (no ground-truth markers)" if mean is None else f"{mean:.1f} mm")
    )
