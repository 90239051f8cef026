"""``posetrack datasets fetch``: download external data sets."""

from __future__ import annotations

from pathlib import Path

import click
from posetrack_cli.options import keyword_default, quiet_option
from posetrack_cli.progress import ClickProgress

from posetrack.datasets_fetch import fetch_cmu
from posetrack.io.atomic import check_output_path


@click.group("datasets")
def datasets() -> None:
    """Download the external data sets posetrack uses."""


@datasets.command("fetch")
@click.argument("name", type=click.Choice(["cmu"]))
@click.option(
    "--to",
    "to",
    required=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="The data folder; files go to DIR/cmu-mocap/{train,heldout}/SS/.",
)
@click.option(
    "--base-url",
    default=keyword_default(fetch_cmu, "base_url"),
    show_default=True,
    help="URL of the folder holding SS/SS.asf and SS/SS_TT.amc.",
)
@click.option(
    "--subjects",
    multiple=True,
    help="Only these subjects (repeat, or separate by commas), e.g. --subjects 01,07.",
)
@click.option(
    "--retries",
    type=click.IntRange(min=0),
    default=keyword_default(fetch_cmu, "retries"),
    show_default=True,
    help="Further attempts per file after a broken transfer.",
)
@click.option(
    "--timeout",
    "timeout_s",
    type=click.FloatRange(min=0.0, min_open=True),
    default=keyword_default(fetch_cmu, "timeout_s"),
    show_default=True,
    help="Socket timeout per request, seconds.",
)
@click.option(
    "--retry-wait",
    "backoff_s",
    type=click.FloatRange(min=0.0),
    default=keyword_default(fetch_cmu, "backoff_s"),
    show_default=True,
    help="Seconds to wait before retry k, times k.",
)
@quiet_option
def fetch(
    name: str,
    to: Path,
    base_url: str,
    subjects: tuple[str, ...],
    retries: int,
    timeout_s: float,
    backoff_s: float,
    quiet: bool,
) -> None:
    """Download data set NAME (cmu: the CMU ASF/AMC files of the standard suite).

    Each file is checked by parsing it before it gets its final name; files already
    present and valid are skipped.
    """
    check_output_path(to, folder=True)
    wanted = [s for arg in subjects for s in arg.split(",") if s.strip()] or None
    with ClickProgress(enabled=not quiet) as bar:
        rep = fetch_cmu(
            to,
            base_url=base_url,
            subjects=wanted,
            retries=retries,
            timeout_s=timeout_s,
            backoff_s=backoff_s,
            progress=bar,
        )
    click.echo(
        f"{rep.root}: {len(rep.downloaded)} files downloaded ({rep.bytes_downloaded} bytes), "
        f"{len(rep.skipped)} already present"
    )
