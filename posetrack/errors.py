"""The exception tree of posetrack.

Every error that bad input can cause is a :class:`PosetrackError`.  Its message is one
line that names the file, where in it (line or frame) and what is wrong, so that the
command-line layer can print it as it is and exit non-zero.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

__all__ = [
    "ConfigError",
    "DatabaseError",
    "DepthImportError",
    "EvaluationError",
    "FetchError",
    "FrameRangeError",
    "ImageShapeError",
    "InputFileError",
    "Interrupted",
    "MocapFormatError",
    "OutputError",
    "PosetrackError",
    "ReportError",
    "ResultError",
    "SequenceError",
    "SkeletonMapError",
]


class PosetrackError(Exception):
    """Base class of all errors posetrack raises on purpose."""


class InputFileError(PosetrackError):
    """A problem in an input file, located by file and optionally line or frame.

    Parameters
    ----------
    path : str or Path
        The file that holds the problem.
    message : str
        What is wrong, without the location.
    line : int, optional
        1-based line number in ``path``.
    frame : int, optional
        Frame number as the file numbers it.
    """

    def __init__(
        self,
        path: str | Path,
        message: str,
        *,
        line: int | None = None,
        frame: int | None = None,
    ) -> None:
        self.path = str(path)
        self.line = line
        self.frame = frame
        self.reason = message
        where = self.path
        if line is not None:
            where += f":{line}"
        if frame is not None:
            where += f" (frame {frame})"
        super().__init__(f"{where}: {message}")


class MocapFormatError(InputFileError):
    """A motion-capture file (ASF, AMC, BVH) is malformed or does not match its skeleton."""


class SkeletonMapError(InputFileError):
    """A source skeleton cannot be mapped onto posetrack's 20-joint model."""


class DatabaseError(InputFileError):
    """A pose-database file is missing, malformed or of an unknown schema."""


class SequenceError(InputFileError):
    """A benchmark sequence file is missing, malformed, truncated or of an unknown schema."""


class ResultError(InputFileError):
    """A tracking-result file is missing, malformed or of an unknown schema."""


class DepthImportError(InputFileError):
    """An input of ``posetrack import`` is unreadable or inconsistent.

    A depth PNG (not a PNG, not 16-bit grayscale, another size), the intrinsics JSON
    (missing or bad keys) or the marker CSV (a bad line, located by line number).
    """


class ConfigError(PosetrackError):
    """A configuration file or value is invalid (unknown key, wrong type, out of range)."""


class OutputError(PosetrackError):
    """An output file or folder cannot be written where the user asked for it.

    Parameters
    ----------
    path : str or Path
        The output that cannot be written.
    reason : str
        Why, e.g. ``"results is a file, not a folder"`` or ``"permission denied in /data"``.
    """

    def __init__(self, path: str | Path, reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{self.path}: cannot write: {reason}")


class TasksFailed(PosetrackError):
    """Tasks of a parallel run failed after their retries; the other tasks finished.

    Parameters
    ----------
    failures : sequence of (str, str)
        (task name, one-line reason) of each failed task.
    total : int
        Tasks in the run.
    """

    def __init__(self, failures: Sequence[tuple[str, str]], total: int) -> None:
        self.failures = list(failures)
        self.total = total
        super().__init__(f"{len(self.failures)} of {total} tasks failed; the others were written")


class Interrupted(KeyboardInterrupt):
    """The user asked the running command to stop (Ctrl-C).

    Raised by a progress callback (:mod:`posetrack.progress`) at a point where stopping
    is safe.  It derives from :class:`KeyboardInterrupt`, not from
    :class:`PosetrackError`: ``except Exception`` does not catch it, and library code
    lets it pass after removing its partial output (temporary files are removed by
    :func:`posetrack.io.atomic.atomic_path`).
    """


class EvaluationError(InputFileError):
    """An input of the evaluation is missing or does not match (one line, file named)."""


class ReportError(InputFileError):
    """An evaluation report is unreadable or lacks a required key."""


class FetchError(PosetrackError):
    """A file could not be downloaded or does not parse (one line naming it)."""


class FrameRangeError(PosetrackError):
    """A frame range that is malformed or outside the result's frames."""


class ImageShapeError(PosetrackError, ValueError):
    """A depth image (or background) whose shape does not fit the camera it is used with.

    It is a :class:`ValueError` too, so that callers that catch the programming error
    still do; the command line reports it as one line.
    """
