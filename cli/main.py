"""Entry point: the ``posetrack`` command group, its error handling and exit codes.

Exit codes: 0 success; 1 a regression (``compare``); 2 bad input, including an output
path that cannot be written (one line naming the file and the reason); 3 incomplete: some
tasks of a parallel run failed after their retries (one line per task; the others were
written), or ``evaluate --strict`` found missing inputs; 130 interrupted (Ctrl-C; one line
saying what was written, :mod:`posetrack_cli.interrupt`).
"""

from __future__ import annotations

import contextlib
import errno
import importlib
import sys
from collections.abc import Iterator, Sequence
from typing import Any, NamedTuple

import click
from posetrack_cli import interrupt

from posetrack.errors import PosetrackError, TasksFailed
from posetrack.io.atomic import blocking_file


class LazyCommand(NamedTuple):
    """Where a subcommand lives, and its one-line help for ``posetrack --help``."""

    module: str  # module of posetrack_cli
    attr: str  # the click command in it
    short_help: str  # the command's own short help (tests/unit/test_cli_help.py)


#: Subcommand name → where it lives and its short help.  A module is imported only when
#: its command is used (after the SIGINT handler is in place); ``posetrack --help`` lists
#: the commands from this table without importing any of them (a second or more of numba,
#: scipy, matplotlib, pandas and h5py).  Each short help is the first sentence of the
#: command's docstring, at most 59 characters (one line of an 80-column terminal).
_COMMANDS: dict[str, LazyCommand] = {
    "build-db": LazyCommand(
        "build_db", "build_db", "Build a pose database from motion capture files."
    ),
    "db-info": LazyCommand(
        "build_db", "db_info", "Summarise a pose database and its coverage of motions."
    ),
    "make-motions": LazyCommand(
        "make_motions", "make_motions", "Write the built-in procedural motions as BVH files."
    ),
    "model": LazyCommand(
        "model", "model", "Write the body model's mesh as OBJ (and a PNG preview)."
    ),
    "import": LazyCommand(
        "import_cmd", "import_depth", "Import depth frames (PNG, TUM RGB-D, NumPy) as a sequence."
    ),
    "synth": LazyCommand("synth", "synth", "Render depth sequences with a simulated ToF camera."),
    "track": LazyCommand("track", "track", "Track full-body pose in depth sequences."),
    "compare": LazyCommand(
        "compare", "compare", "Compare two evaluation reports; exit 1 on a regression."
    ),
    "datasets": LazyCommand(
        "datasets", "datasets", "Download the external data sets posetrack uses."
    ),
    "render": LazyCommand(
        "render", "render", "Render tracked frames as PNG images or an animated GIF."
    ),
    "evaluate": LazyCommand(
        "evaluate", "evaluate", "Evaluate tracking results against the ground truth."
    ),
    "bench-extrema": LazyCommand(
        "bench_extrema", "bench_extrema", "Measure the Dijkstra cost of the geodesic extrema."
    ),
    "sweep": LazyCommand(
        "sweep", "sweep", "Track sequences under a grid of tracker configurations."
    ),
    "export": LazyCommand("export", "export", "Write a tracking result's motion as BVH or CSV."),
}

EXIT_BAD_INPUT = 2
#: Exit status when tasks of a parallel run failed after their retries (the others finished).
EXIT_TASKS_FAILED = 3


def describe_os_error(exc: OSError) -> str:
    """One line for an :class:`OSError` that reached the command line: file and reason.

    Parameters
    ----------
    exc : OSError

    Returns
    -------
    str
        ``"<file>: <reason>"``, where the reason names a folder component that is a
        regular file when that is the cause.
    """
    name = exc.filename
    if name is None:
        return str(exc)
    blocker = blocking_file(str(name))
    if blocker is not None and exc.errno in (errno.ENOTDIR, errno.EEXIST, errno.ENOENT):
        return f"{name}: {blocker} is a file, not a folder"
    if exc.errno == errno.EEXIST:
        return f"{name}: exists and is not a folder"
    reason = (exc.strerror or type(exc).__name__).rstrip(".")
    return f"{name}: {reason[:1].lower()}{reason[1:]}"


@contextlib.contextmanager
def _exit_codes(ctx: click.Context) -> Iterator[None]:
    """Turn an interrupt, a PosetrackError or an OSError into one line and an exit code."""
    try:
        yield
    except BaseException as exc:
        guard = interrupt.current()
        if isinstance(exc, KeyboardInterrupt) or (guard is not None and guard.requested):
            if sys.stderr.isatty():
                click.echo(err=True)  # after the terminal's "^C"
            click.echo(interrupt.summary(), err=True)
            ctx.exit(interrupt.EXIT_INTERRUPTED)
        if isinstance(exc, TasksFailed):
            for name, reason in exc.failures:
                click.echo(f"posetrack: error: task {name} failed: {reason}", err=True)
            click.echo(f"posetrack: error: {exc}", err=True)
            ctx.exit(EXIT_TASKS_FAILED)
        if isinstance(exc, PosetrackError):
            click.echo(f"posetrack: error: {exc}", err=True)
            ctx.exit(EXIT_BAD_INPUT)
        if isinstance(exc, OSError) and exc.errno != errno.EPIPE:
            click.echo(f"posetrack: error: {describe_os_error(exc)}", err=True)
            ctx.exit(EXIT_BAD_INPUT)
        raise


class PosetrackGroup(click.Group):
    """The ``posetrack`` group: exit codes, Ctrl-C, raw arguments, lazy subcommands.

    Every :class:`PosetrackError` (and an :class:`OSError` that escaped the library)
    becomes one line and exit code 2; Ctrl-C stops the command cleanly with exit code
    130 (:class:`~posetrack_cli.interrupt.InterruptGuard`).  The raw arguments are kept,
    so that outputs can record their command line.
    """

    def main(self, *args: Any, **kwargs: Any) -> Any:
        with interrupt.InterruptGuard():
            return super().main(*args, **kwargs)

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        ctx.meta["posetrack.argv"] = list(args)
        with _exit_codes(ctx):
            return super().parse_args(ctx, args)

    def invoke(self, ctx: click.Context) -> Any:
        with _exit_codes(ctx):
            rv = super().invoke(ctx)
            interrupt.checkpoint()  # Ctrl-C that came too late to stop the command
            return rv

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted({*self.commands, *_COMMANDS})

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name not in self.commands and cmd_name in _COMMANDS:
            entry = _COMMANDS[cmd_name]
            cmd = getattr(importlib.import_module(f"posetrack_cli.{entry.module}"), entry.attr)
            self.add_command(cmd, cmd_name)
        return super().get_command(ctx, cmd_name)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """The list of commands with their short help, from :data:`_COMMANDS`: listing
        them imports none of their modules."""
        names = self.list_commands(ctx)
        if not names:
            return
        limit = formatter.width - 6 - max(len(name) for name in names)
        rows = []
        for name in names:
            if name in _COMMANDS:
                rows.append((name, _COMMANDS[name].short_help))
                continue
            cmd = self.get_command(ctx, name)
            if cmd is not None and not cmd.hidden:
                rows.append((name, cmd.get_short_help_str(limit)))
        with formatter.section("Commands"):
            formatter.write_dl(rows)


def _print_version(ctx: click.Context, param: click.Parameter, value: bool) -> None:
    """``--version``, as :func:`click.version_option` prints it; the version (package
    metadata) is looked up only when asked for."""
    if not value or ctx.resilient_parsing:
        return
    from posetrack import __version__

    click.echo(f"posetrack, version {__version__}")
    ctx.exit()


@click.group(
    cls=PosetrackGroup,
    context_settings={"help_option_names": ["-h", "--help"], "show_default": True},
    epilog="Run 'posetrack COMMAND --help' for a command's options and examples.",
)
@click.option(
    "--version",
    is_flag=True,
    expose_value=False,
    is_eager=True,
    callback=_print_version,
    help="Show the version and exit.",
)
def cli() -> None:
    """Track full-body pose from a depth-camera stream, and evaluate the tracking.

    Examples:

    \b
      posetrack make-motions --out motions/
      posetrack build-db motions/ --out db.h5
      posetrack synth --suite procedural --out sequences/ --jobs 2
      posetrack track sequences/ --db db.h5 --out results/ --jobs 2
      posetrack evaluate results/ --out report/
    """


def main(argv: Sequence[str] | None = None) -> None:
    """Console-script entry point."""
    cli.main(args=list(argv) if argv is not None else None, prog_name="posetrack")


if __name__ == "__main__":  # pragma: no cover
    main(sys.argv[1:])
