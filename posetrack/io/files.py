"""What is wrong with an input path that is not a regular file, in a few words.

Readers call :func:`not_a_file` before opening an input: a FIFO (named pipe) with an input's
name would otherwise block the reader forever, and a folder or a device gives a confusing
error from deep inside h5py or the JSON parser.
"""

from __future__ import annotations

import stat
from pathlib import Path

__all__ = ["not_a_file"]


def not_a_file(path: str | Path, what: str = "file") -> str | None:
    """Why ``path`` cannot be read as a regular file, or ``None`` when it can be opened.

    Parameters
    ----------
    path : str or Path
    what : str
        What the file should be (``"result file"``), for the message.

    Returns
    -------
    str or None
        ``"no such <what>"``, ``"is a folder, not a <what>"`` or ``"is a FIFO (named
        pipe), not a <what>"`` (socket, device likewise); ``None`` for a regular file
        (or a link to one).

    Examples
    --------
    >>> not_a_file("/nonexistent/x.h5", "result file")
    'no such result file'
    >>> not_a_file("/", "result file")
    'is a folder, not a result file'
    """
    p = Path(path)
    try:
        mode = p.stat().st_mode
    except FileNotFoundError:
        return f"no such {what}"
    except OSError as exc:
        return f"cannot read it ({(exc.strerror or type(exc).__name__).lower()})"
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISDIR(mode):
        kind = "a folder"
    elif stat.S_ISFIFO(mode):
        kind = "a FIFO (named pipe)"
    elif stat.S_ISSOCK(mode):
        kind = "a socket"
    else:
        kind = "a device"
    return f"is {kind}, not a {what}"
