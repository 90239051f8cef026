"""The progress-callback protocol used by long-running library functions.

Library code never prints; it calls ``progress(stage, done, total)`` now and then, and
the command-line layer draws a bar.  ``None`` means no reporting.

A callback may raise :class:`~posetrack.errors.Interrupted` (the user pressed Ctrl-C) to
stop the work at that point; library code lets it pass, and removes its partial output
on the way (atomic writes, :mod:`posetrack.io.atomic`).
"""

from __future__ import annotations

from typing import Protocol


class Progress(Protocol):
    """``progress(stage, done, total)``: ``done`` of ``total`` units of ``stage`` finished."""

    def __call__(self, stage: str, done: int, total: int) -> None: ...


def report(progress: Progress | None, stage: str, done: int, total: int) -> None:
    """Call ``progress`` if there is one."""
    if progress is not None:
        progress(stage, done, total)
