"""A progress reporter for library callbacks, drawn with click on standard error.

It is also where a command notices Ctrl-C: every call is a safe point at which
:func:`posetrack_cli.interrupt.checkpoint` may raise
:class:`~posetrack.errors.Interrupted` into the library.
"""

from __future__ import annotations

import sys
from types import TracebackType

import click
from posetrack_cli import interrupt


class ClickProgress:
    """Adapter from the library's ``progress(stage, done, total)`` callback to click bars.

    A new bar starts whenever the stage label changes.  Bars go to standard error, so
    that standard output stays machine-readable.  Each call, with bars or without, is a
    safe point to stop at after Ctrl-C (:mod:`posetrack_cli.interrupt`).
    """

    def __init__(self, enabled: bool = True) -> None:
        self.enabled = enabled
        self._stage: str | None = None
        self._bar: object | None = None
        self._done = 0

    def __call__(self, stage: str, done: int, total: int) -> None:
        interrupt.checkpoint()
        if not self.enabled:
            return
        if stage != self._stage:
            self.close()
            self._stage = stage
            self._done = 0
            bar = click.progressbar(length=max(total, 1), label=stage, file=sys.stderr)
            bar.__enter__()
            self._bar = bar
        step = done - self._done
        if step > 0 and self._bar is not None:
            self._bar.update(step)  # type: ignore[attr-defined]
            self._done = done

    def close(self) -> None:
        if self._bar is not None:
            self._bar.__exit__(None, None, None)  # type: ignore[attr-defined]
            self._bar = None
        self._stage = None

    def __enter__(self) -> ClickProgress:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
