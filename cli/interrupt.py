"""Ctrl-C that stops a command cleanly: one line on standard error, exit status 130.

Strategy
--------
:class:`InterruptGuard` replaces Python's SIGINT handler while a command runs.  The
first SIGINT only records the request; the command stops at the next safe point, the
next call of its progress callback (:class:`~posetrack_cli.progress.ClickProgress` calls
:func:`checkpoint`), which raises :class:`~posetrack.errors.Interrupted` through the
library.  Library code lets it pass, and its atomic writes remove their temporary files
on the way (:func:`posetrack.io.atomic.atomic_path`).  Raising only there matters: a
:class:`KeyboardInterrupt` raised at an arbitrary point can land inside a numba kernel
(a ``SystemError`` from ``CPUDispatcher``) or in a callback whose caller swallows it
("Exception ignored ..."), and the command would run on.

A command that reaches no safe point within :data:`GRACE_S` (one without progress
reports, or blocked in a system call) gets a :class:`KeyboardInterrupt` wherever its
main thread is, and again every :data:`GRACE_S` until it stops; a second Ctrl-C does
the same at once.  Whatever exception then ends the command, the group
(:class:`~posetrack_cli.main.PosetrackGroup`) prints :meth:`InterruptGuard.summary`
(``interrupted; 2 of 12 sequences written to bench/``) and exits with
:data:`EXIT_INTERRUPTED`.

Commands that write several outputs say what they expect and what they finished
(:func:`expect_outputs`, :func:`output_written`); for the others the summary lists the
files under the command's ``--out`` (or ``--png``, ``--markdown``, ``--to``) modified
since the command started.
"""

from __future__ import annotations

import _thread
import contextvars
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import FrameType, TracebackType
from typing import Any

import click

from posetrack.errors import Interrupted

__all__ = [
    "EXIT_INTERRUPTED",
    "GRACE_S",
    "OUTPUT_PARAMS",
    "InterruptGuard",
    "checkpoint",
    "current",
    "expect_outputs",
    "output_written",
    "summary",
]

#: Exit status of an interrupted command (128 + SIGINT, as a shell reports it).
EXIT_INTERRUPTED = 130

#: Seconds a command gets to reach a safe point after Ctrl-C before it is stopped
#: wherever it is.
GRACE_S = 1.0

#: Names of the command parameters that hold outputs (files or folders).
OUTPUT_PARAMS = ("out_dir", "out_path", "out", "png_path", "markdown_path", "to")

_CURRENT: contextvars.ContextVar[InterruptGuard | None] = contextvars.ContextVar(
    "posetrack_interrupt_guard", default=None
)

_Handler = Callable[[int, FrameType | None], Any] | int | None


@dataclass(frozen=True)
class _Expected:
    total: int
    noun: str
    folder: Path


class InterruptGuard:
    """Catch SIGINT for the duration of a ``with`` block (see the module's notes).

    Parameters
    ----------
    grace_s : float
        Seconds to wait for a safe point before stopping the main thread wherever it is.

    Notes
    -----
    The handler can only be installed from the main thread; elsewhere the guard still
    records outputs, and Ctrl-C keeps Python's behaviour.
    """

    def __init__(self, *, grace_s: float = GRACE_S) -> None:
        self.grace_s = grace_s
        self.requested = False
        # files modified from here on were written by this command (mtime granularity)
        self.started_ns = time.time_ns() - 50_000_000
        self._expected: _Expected | None = None
        self._written: list[Path] = []
        self._outputs: list[Path] = []
        self._lock = threading.RLock()  # the handler may run while the main thread holds it
        self._active = False
        self._timer: threading.Timer | None = None
        self._installed = False
        self._previous: _Handler = None
        self._previous_hook = sys.unraisablehook
        self._token: contextvars.Token[InterruptGuard | None] | None = None

    # ------------------------------------------------------------------ context manager

    def __enter__(self) -> InterruptGuard:
        self._token = _CURRENT.set(self)
        self._previous_hook = sys.unraisablehook
        sys.unraisablehook = self._unraisable
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._on_sigint)
            self._installed = True
        self._active = True
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        with self._lock:
            self._active = False
            if self._timer is not None:
                self._timer.cancel()
        if self._installed:
            previous = self._previous if self._previous is not None else signal.SIG_DFL
            signal.signal(signal.SIGINT, previous)
            self._installed = False
        sys.unraisablehook = self._previous_hook
        if self._token is not None:
            _CURRENT.reset(self._token)
            self._token = None

    # ------------------------------------------------------------------ the signal

    def _on_sigint(self, signum: int, frame: FrameType | None) -> None:
        if not self._active:
            return
        if self.requested:
            # a second Ctrl-C, or the grace period is over: stop here
            self._arm()
            raise KeyboardInterrupt
        self.requested = True
        self._outputs = _output_params()
        self._arm()

    def _arm(self) -> None:
        with self._lock:
            if not self._active:
                return
            if self._timer is not None:
                self._timer.cancel()
            self._timer = threading.Timer(self.grace_s, self._force)
            self._timer.daemon = True
            self._timer.start()

    def _force(self) -> None:
        main = threading.main_thread().ident
        with self._lock:
            if not self._active or main is None:
                return
            if hasattr(signal, "pthread_kill"):
                # a real signal also breaks a blocking system call of the main thread
                signal.pthread_kill(main, signal.SIGINT)
            else:  # pragma: no cover (Windows)
                _thread.interrupt_main(signal.SIGINT)

    def _unraisable(self, unraisable: Any) -> None:
        # a KeyboardInterrupt that landed in a destructor or a C callback after Ctrl-C:
        # it is not lost (the request stays recorded), so do not print it
        exc_type = getattr(unraisable, "exc_type", None)
        if self.requested and exc_type is not None and issubclass(exc_type, KeyboardInterrupt):
            return
        self._previous_hook(unraisable)

    # ------------------------------------------------------------------ safe points

    def check(self) -> None:
        """Raise :class:`~posetrack.errors.Interrupted` if Ctrl-C was pressed."""
        if self.requested:
            raise Interrupted("interrupted")

    # ------------------------------------------------------------------ the summary

    def expect(self, total: int, noun: str, folder: Path) -> None:
        """Say that the command writes ``total`` ``noun`` (e.g. sequences) into ``folder``."""
        self._expected = _Expected(total, noun, Path(folder))
        self._written = []

    def written(self, path: Path) -> None:
        """Record that output ``path`` is complete."""
        self._written.append(Path(path))

    def summary(self) -> str:
        """The one line printed when the command was interrupted.

        Returns
        -------
        str
            ``"interrupted; N of M <noun> written to DIR"`` after :meth:`expect`,
            otherwise the files written under the command's outputs, or
            ``"interrupted; nothing written"``.
        """
        if self._expected is not None:
            n = len(self._written)
            if n == 0:
                return "interrupted; nothing written"
            e = self._expected
            return f"interrupted; {n} of {e.total} {e.noun} written to {e.folder}"
        parts = []
        for out in self._outputs:
            if out.is_dir():
                n = len(self._new_files(out, recursive=True))
                if n:
                    parts.append(f"{n} file{'s' if n != 1 else ''} written to {out}")
            elif out.is_file():
                if out.stat().st_mtime_ns >= self.started_ns:
                    parts.append(f"{out} written")
            elif "{" in out.name and out.parent.is_dir():  # a name pattern
                n = len(self._new_files(out.parent, recursive=False))
                if n:
                    parts.append(f"{n} file{'s' if n != 1 else ''} written to {out.parent}")
        return "interrupted; " + ("; ".join(parts) if parts else "nothing written")

    def _new_files(self, folder: Path, *, recursive: bool) -> list[Path]:
        found = []
        for p in folder.rglob("*") if recursive else folder.iterdir():
            rel = p.relative_to(folder)
            if any(part.startswith(".") for part in rel.parts):
                continue
            try:
                if p.is_file() and p.stat().st_mtime_ns >= self.started_ns:
                    found.append(p)
            except OSError:
                continue
        return found


def _output_params() -> list[Path]:
    """The output paths of the command running now (from its click context)."""
    ctx = click.get_current_context(silent=True)
    if ctx is None:
        return []
    outs = []
    for name in OUTPUT_PARAMS:
        value = ctx.params.get(name)
        if isinstance(value, str | Path):
            outs.append(Path(value))
    return outs


def current() -> InterruptGuard | None:
    """The guard of the running command, if any."""
    return _CURRENT.get()


def checkpoint() -> None:
    """A safe point: raise :class:`~posetrack.errors.Interrupted` if Ctrl-C was pressed."""
    guard = _CURRENT.get()
    if guard is not None:
        guard.check()


def expect_outputs(total: int, noun: str, folder: Path) -> None:
    """Tell the running guard that the command writes ``total`` ``noun`` into ``folder``."""
    guard = _CURRENT.get()
    if guard is not None:
        guard.expect(total, noun, folder)


def output_written(path: Path) -> None:
    """Tell the running guard that output ``path`` is complete."""
    guard = _CURRENT.get()
    if guard is not None:
        guard.written(path)


def summary() -> str:
    """The interrupted line of the running guard (``"interrupted"`` without one)."""
    guard = _CURRENT.get()
    return guard.summary() if guard is not None else "interrupted"
