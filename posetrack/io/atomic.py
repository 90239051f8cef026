"""Atomic file writing: write to a temporary file beside the target, then rename.

A crash, an error or an interrupt (Ctrl-C) half-way leaves the old file (or nothing) in
place, never a half-written one.

Temporary files
---------------
A temporary file is hidden and named after its target, the host and the process::

    .<target name>.posetrack-<host>-<pid>-<random><suffix>
    .db.h5.posetrack-lab3-48121-k2v9x0aq.h5.tmp

It is removed when the write fails or is interrupted.  Only a process killed outright
(SIGKILL, a power cut) can leave one behind, so every write first removes the stale
temporary files of posetrack in its folder (:func:`remove_stale_temp_files`): those of
this host whose process no longer runs, and those of any host not modified for
:data:`STALE_AFTER_S` (24 hours; a pid can be reused, and a folder can be shared with
other machines).  Files of other programs, and posetrack's temporary files of running
processes, are never touched.

Output paths
------------
A path that cannot be written (a component of its folder is a regular file, a folder
without write permission, a read-only file system) raises :class:`OutputError` with one
line naming the path and the reason, never a bare :class:`OSError`.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import socket
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from posetrack.errors import OutputError

__all__ = [
    "STALE_AFTER_S",
    "atomic_path",
    "blocking_file",
    "check_output_path",
    "ensure_folder",
    "output_error",
    "output_folder",
    "remove_stale_temp_files",
    "temp_prefix",
    "write_bytes_atomic",
    "write_text_atomic",
]

#: Age (seconds since the last modification) after which a temporary file of posetrack
#: is stale whatever process made it.
STALE_AFTER_S = 24 * 3600.0

_TAG = "posetrack"
_TEMP_RE = re.compile(rf"^\..+\.{_TAG}-(?P<host>[A-Za-z0-9]*)-(?P<pid>[0-9]+)-")


def _host() -> str:
    return re.sub(r"[^A-Za-z0-9]", "", socket.gethostname())[:24]


def temp_prefix(target: str | Path) -> str:
    """The name prefix of this process's temporary files for ``target``.

    Parameters
    ----------
    target : str or Path
        The file to be written.

    Returns
    -------
    str
        ``".<name>.posetrack-<host>-<pid>-"``; :func:`tempfile.mkstemp` appends a
        random part and the suffix.
    """
    return f".{Path(target).name}.{_TAG}-{_host()}-{os.getpid()}-"


def _pid_alive(pid: int) -> bool:
    if os.name == "nt":  # os.kill(pid, 0) would terminate the process there
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: it runs, as another user
        return True
    return True


def remove_stale_temp_files(folder: str | Path, *, now_s: float | None = None) -> list[Path]:
    """Remove the stale temporary files that posetrack left in ``folder``.

    A file is posetrack's when its name has the form of :func:`temp_prefix`; it is stale
    when it is not this process's and either its process (on this host) no longer runs,
    or it was last modified more than :data:`STALE_AFTER_S` ago.  Errors (a folder that
    does not exist, a file removed meanwhile) are ignored.

    Parameters
    ----------
    folder : str or Path
    now_s : float, optional
        The current time (seconds since the epoch), for tests.

    Returns
    -------
    list of Path
        The files removed.
    """
    now = time.time() if now_s is None else now_s
    host, own = _host(), os.getpid()
    removed: list[Path] = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        m = _TEMP_RE.match(entry.name)
        if m is None:
            continue
        try:
            if not entry.is_file(follow_symlinks=False):
                continue
            old = now - entry.stat(follow_symlinks=False).st_mtime > STALE_AFTER_S
            pid = int(m["pid"])
            dead = m["host"] == host and pid != own and not _pid_alive(pid)
            if old or dead:
                os.unlink(entry.path)
                removed.append(Path(entry.path))
        except OSError:
            continue
    return removed


def blocking_file(path: str | Path) -> Path | None:
    """The first of ``path``'s folders that exists as something else than a folder.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Path or None
        That component (e.g. ``results`` for ``results/track/a.h5`` when ``results`` is
        a regular file), or ``None``.
    """
    for parent in reversed(Path(path).parents):
        if parent == Path(parent.anchor) or str(parent) in ("", "."):
            continue
        if parent.exists() and not parent.is_dir():
            return parent
    return None


def _nearest_existing(path: Path) -> Path:
    for parent in path.parents:
        if parent.exists():
            return parent
    return Path(".")


def output_error(path: str | Path, exc: OSError | None = None) -> OutputError:
    """The :class:`OutputError` for an output ``path`` that could not be written.

    Parameters
    ----------
    path : str or Path
        The output file or folder the user named.
    exc : OSError, optional
        The error writing it raised; its kind refines the reason.

    Returns
    -------
    OutputError
        Its message names ``path`` and the reason: a component that is a regular file,
        the folder without write permission, a read-only file system, or the system's
        own words.
    """
    p = Path(path)
    blocker = blocking_file(p)
    if blocker is not None:
        return OutputError(p, f"{blocker} is a file, not a folder")
    code = exc.errno if exc is not None else None
    if p.exists() and not p.is_dir() and code in (errno.EEXIST, errno.ENOTDIR):
        return OutputError(p, "it is a file, not a folder")
    if code == errno.EROFS:
        return OutputError(p, f"{_nearest_existing(p)} is on a read-only file system")
    if isinstance(exc, PermissionError) or code in (errno.EACCES, errno.EPERM):
        return OutputError(p, f"permission denied in {_nearest_existing(p)}")
    if isinstance(exc, IsADirectoryError):
        return OutputError(p, "it is a folder")
    if exc is not None:
        return OutputError(p, (exc.strerror or str(exc)).rstrip(".").lower())
    return OutputError(p, "it cannot be created")


def check_output_path(path: str | Path, *, folder: bool = False) -> None:
    """Raise :class:`OutputError` early when ``path`` clearly cannot be written.

    Checks that no component of its folders is a regular file, that it is not of the
    wrong kind (a folder for a file output, a file for a folder output), and that the
    nearest existing folder is writable (as far as :func:`os.access` tells; the write
    itself reports the rest).

    Parameters
    ----------
    path : str or Path
        An output file, or with ``folder`` an output folder.
    folder : bool
        Whether ``path`` is a folder to write files into.
    """
    p = Path(path)
    blocker = blocking_file(p)
    if blocker is not None:
        raise OutputError(p, f"{blocker} is a file, not a folder")
    if folder and p.exists() and not p.is_dir():
        raise OutputError(p, "it is a file, not a folder")
    if not folder and p.is_dir():
        raise OutputError(p, "it is a folder")
    base = p if folder and p.is_dir() else _nearest_existing(p)
    if not os.access(base, os.W_OK | os.X_OK):
        raise OutputError(p, f"permission denied in {base}")


def ensure_folder(path: str | Path) -> list[Path]:
    """Create folder ``path`` and its missing parents.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    list of Path
        The folders created here, outermost first (empty when ``path`` existed).

    Raises
    ------
    OutputError
        When it cannot be created (a component is a file, no permission, ...).
    """
    p = Path(path)
    missing = [q for q in (p, *p.parents) if not q.exists()][::-1]
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise output_error(p, exc) from None
    if not p.is_dir():
        raise output_error(p)
    return missing


@contextlib.contextmanager
def output_folder(path: str | Path) -> Iterator[Path]:
    """Create output folder ``path`` for a ``with`` block; undo that if the block fails.

    On an exception (or an interrupt) the folders this call created are removed again
    if they are still empty, innermost first; folders that existed before, or that hold
    files, are left alone.

    Parameters
    ----------
    path : str or Path

    Yields
    ------
    Path
        ``path``.
    """
    p = Path(path)
    created = ensure_folder(p)
    try:
        yield p
    except BaseException:
        for folder in reversed(created):
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise


@contextlib.contextmanager
def atomic_path(
    target: str | Path, suffix: str | None = None, *, exclusive: bool = False
) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; rename it onto ``target`` on success.

    On an exception (including :class:`KeyboardInterrupt`) the temporary file is
    removed and ``target`` is left untouched.  The target's folder is created if
    needed, and stale temporary files of posetrack in it are removed first (see the
    module's notes).

    Parameters
    ----------
    target : str or Path
    suffix : str, optional
        The temporary file's suffix [``".tmp"``].
    exclusive : bool
        Never replace ``target``: the finished file is hard-linked onto it (an atomic
        exclusive create; where the file system has no hard links, the name is reserved
        with ``O_EXCL`` and the file moved onto it).

    Raises
    ------
    OutputError
        When ``target``'s folder cannot be created or written.
    FileExistsError
        With ``exclusive``, when ``target`` exists before or appears meanwhile.
    """
    dest = Path(target)
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise output_error(dest, exc) from None
    if exclusive and dest.exists():
        raise FileExistsError(errno.EEXIST, "exists already", str(dest))
    remove_stale_temp_files(dest.parent)
    try:
        fd, tmp_name = tempfile.mkstemp(
            prefix=temp_prefix(dest),
            suffix=suffix if suffix is not None else ".tmp",
            dir=dest.parent,
        )
    except OSError as exc:
        raise output_error(dest, exc) from None
    tmp = Path(tmp_name)
    try:
        os.close(fd)
        # mkstemp makes the file private (0600); give it the permissions of a normal new file
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        yield tmp
        if exclusive:
            _link_exclusive(tmp, dest, umask)
        else:
            try:
                os.replace(tmp, dest)
            except IsADirectoryError as exc:
                raise output_error(dest, exc) from None
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def _link_exclusive(tmp: Path, dest: Path, umask: int) -> None:
    """Put finished ``tmp`` at ``dest`` unless ``dest`` exists (FileExistsError)."""
    try:
        os.link(tmp, dest)
    except FileExistsError:
        raise
    except OSError:  # no hard links here: reserve the name, then move onto it
        os.close(os.open(dest, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666 & ~umask))
        os.replace(tmp, dest)
        return
    tmp.unlink()


def write_bytes_atomic(target: str | Path, data: bytes) -> None:
    """Write ``data`` to ``target`` atomically."""
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)


def write_text_atomic(target: str | Path, text: str) -> None:
    """Write UTF-8 ``text`` to ``target`` atomically."""
    write_bytes_atomic(target, text.encode("utf-8"))
