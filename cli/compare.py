"""``posetrack compare``: compare two evaluation reports; exit 1 on a regression."""

from __future__ import annotations

from pathlib import Path

import click
from posetrack_cli.options import keyword_default

from posetrack.evaluation.compare import compare_reports
from posetrack.io.atomic import write_text_atomic


@click.command("compare")
@click.argument("baseline", type=click.Path(path_type=Path))
@click.argument("new", type=click.Path(path_type=Path))
@click.option(
    "--tolerance-mm",
    type=click.FloatRange(min=0.0),
    default=keyword_default(compare_reports, "tolerance_mm"),
    show_default=True,
    help="Largest allowed increase of a mean error (overall or per sequence), millimetres.",
)
@click.option(
    "--tolerance-pct",
    type=click.FloatRange(min=0.0),
    default=keyword_default(compare_reports, "tolerance_pct"),
    show_default=True,
    help="Largest allowed drop of the feature accuracy, points of percent.",
)
@click.option(
    "--tolerance-tracked-pct",
    type=click.FloatRange(min=0.0),
    default=keyword_default(compare_reports, "tolerance_tracked_pct"),
    show_default=True,
    help="Largest allowed drop of the share of frames tracked, points of percent.",
)
@click.option(
    "--markdown",
    "markdown_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Also write the comparison as Markdown (e.g. a CI job summary).",
)
def compare(
    baseline: Path,
    new: Path,
    tolerance_mm: float,
    tolerance_pct: float,
    tolerance_tracked_pct: float,
    markdown_path: Path | None,
) -> None:
    """Compare two evaluation reports; exit 1 on a regression.

    BASELINE and NEW are reports of `posetrack evaluate` (report.json or its folder).
    Exits 1 when NEW regresses beyond a tolerance, 0 otherwise (2 on bad input, such as
    a file that is not a posetrack report of a known schema_version).  A sequence present
    in one report only is listed with a warning, not counted as a regression.

    Examples:

    \b
      posetrack compare results/baseline/report.json results/demo-quick/report/
      posetrack compare old/report.json new/ --tolerance-mm 2 --markdown cmp.md
    """
    cmp = compare_reports(
        baseline,
        new,
        tolerance_mm=tolerance_mm,
        tolerance_pct=tolerance_pct,
        tolerance_tracked_pct=tolerance_tracked_pct,
    )
    click.echo(cmp.to_text())
    for w in cmp.warnings():
        click.echo(f"warning: {w}", err=True)
    if markdown_path is not None:
        write_text_atomic(markdown_path, cmp.to_markdown())
    if cmp.regressed:
        names = ", ".join(r.name for r in cmp.regressions)
        click.echo(f"regression beyond tolerance: {names}")
        raise click.exceptions.Exit(1)
    click.echo("no regression beyond tolerance")
