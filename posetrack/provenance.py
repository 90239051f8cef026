"""The provenance record written beside (or into) every output.

It says which command made the output, with which configuration, by which version of
posetrack (and git revision when run from a checkout), from which input files (SHA-256).
"""

from __future__ import annotations

import hashlib
import json
import platform
import subprocess
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from posetrack import __version__

__all__ = ["file_sha256", "git_revision", "make_provenance", "provenance_json"]


def file_sha256(path: str | Path, chunk_bytes: int = 1 << 20) -> str:
    """SHA-256 of a file's bytes, hexadecimal."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk_bytes):
            h.update(block)
    return h.hexdigest()


def git_revision() -> str | None:
    """The git revision of the source tree posetrack runs from, if it is a checkout."""
    src = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "-C", str(src), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    rev = out.stdout.strip()
    if out.returncode != 0 or not rev:
        return None
    dirty = subprocess.run(
        ["git", "-C", str(src), "status", "--porcelain", "--untracked-files=no"],
        capture_output=True,
        text=True,
        timeout=5,
        check=False,
    )
    return rev + ("-dirty" if dirty.stdout.strip() else "")


def make_provenance(
    *,
    command: str | None,
    config: Mapping[str, Any],
    inputs: Iterable[str | Path],
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Build the provenance record.

    Parameters
    ----------
    command : str or None
        The command line that made the output (the CLI passes ``sys.argv`` joined);
        ``None`` for library calls.
    config : mapping
        The resolved configuration (JSON-serialisable).
    inputs : iterable of paths
        Input files; each is recorded with its SHA-256 and size.
    extra : mapping, optional
        More fields to record.
    """
    files = []
    for p in inputs:
        path = Path(p)
        files.append({"path": str(path), "sha256": file_sha256(path), "bytes": path.stat().st_size})
    rec: dict[str, Any] = {
        "command": command,
        "posetrack_version": __version__,
        "git_revision": git_revision(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "platform": platform.platform(),
        "config": dict(config),
        "inputs": files,
    }
    if extra:
        rec.update(extra)
    return rec


def provenance_json(record: Mapping[str, Any]) -> str:
    """The record as canonical JSON (sorted keys)."""
    return json.dumps(record, sort_keys=True, indent=1, default=_default)


def _default(o: object) -> object:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
