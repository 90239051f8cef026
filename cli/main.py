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
from typing import Any

import click
from posetrack_cli import interrupt

from posetrack import __version__
from posetrack.errors import PosetrackError, TasksFailed
from posetrack.io.atomic import blocking_file

#: Subcommand name → (module of posetrack_cli, attribute).  Modules are imported when a
#: command is used (or listed by --help), after the SIGINT handler is in place.
_COMMANDS: dict[str, tuple[str, str]] = {
    "build-db": ("build_db", "build_db"),
    "db-info": ("build_db", "db_info"),
    "make-motions": ("make_motions", "make_motions"),
    "model": ("model", "model"),
    "import": ("import_cmd", "import_depth"),
    "synth": ("synth", "synth"),
    "track": ("track", "track"),
    "compare": ("compare", "compare"),
    "datasets": ("datasets", "datasets"),
    "render": ("render", "render"),
    "evaluate": ("evaluate", "evaluate"),
    "bench-extrema": ("bench_extrema", "bench_extrema"),
    "sweep": ("sweep", "sweep"),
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
            module, attr = _COMMANDS[cmd_name]
            cmd = getattr(importlib.import_module(f"posetrack_cli.{module}"), attr)
            self.add_command(cmd, cmd_name)
        return super().get_command(ctx, cmd_name)


@click.group(cls=PosetrackGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="posetrack")
def cli() -> None:
    """Track full-body pose from a depth-camera stream, and evaluate the tracking."""


def main(argv: Sequence[str] | None = None) -> None:
    """Console-script entry point."""
    cli.main(args=list(argv) if argv is not None else None, prog_name="posetrack")


if __name__ == "__main__":  # pragma: no cover
    main(sys.argv[1:])
