"""``posetrack datasets fetch``: download external data sets.

This module imports no numeric library when it loads (``posetrack datasets --help``
stays quick): :mod:`posetrack.datasets_fetch` imports its mocap readers only to check a
downloaded file.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path
from types import TracebackType
from typing import TextIO

import click
from posetrack_cli import interrupt
from posetrack_cli.options import keyword_default, quiet_option

from posetrack.datasets_fetch import OVERALL_STAGE, fetch_cmu
from posetrack.io.atomic import check_output_path

_BAR = 10  # characters of each bar: the line fits 80 columns


def _bar(done: int, total: int) -> str:
    """``[####----]``, ``done`` of ``total`` (empty for an unknown total)."""
    filled = _BAR * min(done, total) // total if total > 0 else 0
    return "[" + "#" * filled + "-" * (_BAR - filled) + "]"


def _size(n: int) -> str:
    """Bytes for people: ``512 B``, ``27.1 kB``, ``3.4 MB`` (powers of 1000)."""
    if n < 1000:
        return f"{n} B"
    for unit, scale in (("kB", 1e3), ("MB", 1e6)):
        if n < 1000 * scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n / 1e9:.1f} GB"


class FetchProgress:
    """Adapter from :func:`~posetrack.datasets_fetch.fetch_cmu`'s two-level progress
    to one line on standard error: the overall bar (files) and the current file's bar
    (bytes).

    ``progress(OVERALL_STAGE, files_done, n_files)`` moves the overall bar; any other
    stage is a file's label, with its bytes received and announced (0: unknown, shown
    as a count without a bar).  On a
    terminal the line is redrawn in place::

        [###-------]  9/28 files | train/49/49_18.amc [####------]  41% of 2.9 MB

    elsewhere (a log) one line is written per file downloaded, when it is done
    (``[9/28] train/49/49_18.amc 2.9 MB``).  Each call, drawn or not, is a safe point to
    stop at after Ctrl-C (:mod:`posetrack_cli.interrupt`), as with
    :class:`~posetrack_cli.progress.ClickProgress`.
    """

    def __init__(self, enabled: bool = True, file: TextIO | None = None) -> None:
        self.enabled = enabled
        self.file = file if file is not None else sys.stderr
        self.tty = bool(getattr(self.file, "isatty", lambda: False)())
        self.files_done = 0
        self.files_total = 0
        self.label: str | None = None  # the file being downloaded since the last file done
        self.done = 0
        self.total = 0
        self._width = 0  # of the line last drawn, to blank it out

    def __call__(self, stage: str, done: int, total: int) -> None:
        interrupt.checkpoint()
        if not self.enabled:
            return
        if stage == OVERALL_STAGE:
            if done > self.files_done and self.label is not None and not self.tty:
                size = _size(self.done)
                click.echo(f"[{done}/{total}] {self.label} {size}", file=self.file)
            if done > self.files_done:
                self.label = None
            self.files_done, self.files_total = done, total
        else:
            self.label, self.done, self.total = stage, done, total
        if self.tty:
            self._draw()

    def line(self) -> str:
        """The progress line as drawn on a terminal (without the carriage return)."""
        n = self.files_total
        out = f"{_bar(self.files_done, n)} {self.files_done:>{len(str(n))}}/{n} files"
        if self.label is not None:
            out += f" | {self.label} "
            if self.total > 0:
                pct = 100 * min(self.done, self.total) // self.total
                out += f"{_bar(self.done, self.total)} {pct:3d}% of {_size(self.total)}"
            else:
                out += _size(self.done)
        return out

    def _draw(self) -> None:
        columns = shutil.get_terminal_size((80, 24)).columns
        text = self.line()[: max(columns - 1, 1)]
        pad = " " * max(self._width - len(text), 0)
        click.echo("\r" + text + pad, file=self.file, nl=False)
        self._width = len(text)

    def close(self) -> None:
        """End the line drawn on a terminal."""
        if self.enabled and self.tty and self._width:
            click.echo(file=self.file)
            self._width = 0

    def __enter__(self) -> FetchProgress:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


@click.group("datasets")
def datasets() -> None:
    """Download the external data sets posetrack uses.

    Files land in the data folder given with --to, laid out as posetrack's tests and
    benchmarks find them (POSETRACK_DATA names that folder).

    Examples:

    \b
      posetrack datasets fetch --help
    """


@datasets.command("fetch")
@click.argument("name", type=click.Choice(["cmu"]))
@click.option(
    "--to",
    "to",
    required=True,
    metavar="DIR",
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
    """Download data set NAME (cmu: the CMU ASF/AMC mocap files).

    cmu fetches the files of the standard suite and the default database.  Each file is
    checked by parsing it before it gets its final name; files already present and valid
    are skipped.  Progress (unless -q) shows a bar of the files and one of the current
    file's bytes.

    Examples:

    \b
      posetrack datasets fetch cmu --to data/
      posetrack datasets fetch cmu --to data/ --subjects 01,07 --retries 5
    """
    check_output_path(to, folder=True)
    wanted = [s for arg in subjects for s in arg.split(",") if s.strip()] or None
    with FetchProgress(enabled=not quiet) as bar:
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
