"""The provenance record written beside (or into) every output, and posetrack's JSON.

The record says which command made the output, with which configuration, by which
version of posetrack (and git revision when run from a checkout), from which input files
(SHA-256).  :func:`to_json` is the one JSON encoder of posetrack's outputs (provenance,
settings, reports): sorted keys, numpy scalars and arrays as numbers and lists, paths as
text.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import platform
import subprocess
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from posetrack import __version__

__all__ = [
    "file_sha256",
    "finite_numbers",
    "git_revision",
    "json_default",
    "make_provenance",
    "provenance_json",
    "to_json",
]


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
    """The record as canonical JSON (sorted keys; :func:`to_json`)."""
    return to_json(record)


def to_json(value: object, *, indent: int | None = 1, finite: bool = False) -> str:
    """JSON text of an output: sorted keys, numpy values and paths encoded (:func:`json_default`).

    Parameters
    ----------
    value : object
        Dicts, lists, strings, numbers, booleans, ``None``, numpy scalars and arrays, paths.
    indent : int or None
        Spaces per level (``None``: all on one line).
    finite : bool
        Strict JSON: a NaN or infinite numpy scalar becomes ``null``, and any other
        non-finite number is a ``ValueError`` (else they are written as ``NaN``,
        ``Infinity``, which Python reads back).

    Raises
    ------
    TypeError
        A value of another type.

    Examples
    --------
    >>> to_json({"b": np.int64(2), "a": Path("x")}, indent=None)
    '{"a": "x", "b": 2}'
    >>> to_json([np.float32("nan")], indent=None, finite=True)
    '[null]'
    """
    return json.dumps(
        value,
        sort_keys=True,
        indent=indent,
        allow_nan=not finite,
        default=functools.partial(json_default, finite=finite),
    )


def finite_numbers(value: Any) -> Any:
    """A copy of a record (dicts, lists, tuples, scalars) with every non-finite float
    spelled as TOML spells it, ``"inf"``, ``"-inf"`` or ``"nan"``.

    Configuration values may be infinite (``[prep] max_range_m = inf``); strict JSON
    has no such number, and result files refuse ``Infinity`` in their attributes.

    Examples
    --------
    >>> finite_numbers({"a": [1.0, float("inf")], "b": (float("-inf"), "x", 2)})
    {'a': [1.0, 'inf'], 'b': ['-inf', 'x', 2]}
    """
    if isinstance(value, dict):
        return {k: finite_numbers(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_numbers(v) for v in value]
    if isinstance(value, float | np.floating) and not math.isfinite(float(value)):
        f = float(value)
        return "nan" if math.isnan(f) else ("inf" if f > 0 else "-inf")
    return value


def json_default(o: object, *, finite: bool = False) -> object:
    """The ``default`` of :func:`json.dumps` for :func:`to_json`.

    Numpy scalars become Python numbers (``None`` for a NaN or infinite one when
    ``finite``), numpy arrays lists, paths strings; anything else is a ``TypeError``.
    """
    if isinstance(o, np.generic):
        v = o.item()
        return None if finite and isinstance(v, float) and not math.isfinite(v) else v
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
