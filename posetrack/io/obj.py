"""Wavefront OBJ meshes: write a triangle mesh, read one back.

Only what posetrack needs: ``v`` lines (positions) and ``f`` lines (faces, 1-based,
optionally ``v/vt/vn`` references, negative indices relative to the end); polygons with
more than three corners are split into a fan of triangles.  Other known statements
(``vt``, ``vn``, ``o``, ``g``, ``s``, ``usemtl``, ...) are skipped; an unknown statement
or a malformed line is an :class:`~posetrack.errors.InputFileError` naming the line.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from posetrack import __version__
from posetrack.errors import InputFileError

__all__ = ["read_obj", "write_obj"]

FloatArray = NDArray[np.float64]

_SKIPPED = frozenset({"vt", "vn", "vp", "o", "g", "s", "usemtl", "mtllib", "l", "p"})


def write_obj(
    path: str | Path,
    vertices: NDArray[np.floating],
    faces: NDArray[np.integer],
    *,
    comment: str | None = None,
) -> Path:
    """Write a triangle mesh as Wavefront OBJ, atomically.

    Parameters
    ----------
    path : str or Path
        Output file; a temporary file in the same folder is renamed over it when done.
    vertices : (V, 3) float
        Positions (posetrack writes metres), six decimals.
    faces : (T, 3) int
        0-based vertex indices; written 1-based.
    comment : str, optional
        Extra header text (what the mesh is); each line becomes a ``#`` line.

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    ValueError
        If the arrays have the wrong shape, are not finite, or faces index outside
        ``[0, V)``.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices must have shape (V, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"faces must be an integer array of shape (T, 3), got {f.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError("vertices must be finite")
    if f.size and (f.min() < 0 or f.max() >= v.shape[0]):
        raise ValueError(f"faces index outside [0, {v.shape[0]})")
    head = [f"# written by posetrack {__version__} (posetrack.io.obj.write_obj)"]
    if comment:
        head.extend(f"# {line}" for line in comment.splitlines())
    head.append(f"# {v.shape[0]} vertices, {f.shape[0]} faces")
    parts = ["\n".join(head), "\n"]
    if v.shape[0]:
        parts.append("\n".join(f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in v.tolist()))
        parts.append("\n")
    if f.shape[0]:
        parts.append("\n".join(f"f {a} {b} {c}" for a, b, c in (f + 1).tolist()))
        parts.append("\n")
    out = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            fh.write("".join(parts))
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out


def _vertex_ref(token: str, n_vertices: int, path: Path, line_no: int) -> int:
    head = token.split("/", 1)[0]
    try:
        k = int(head)
    except ValueError:
        msg = f"bad vertex reference {token!r} in a face"
        raise InputFileError(path, msg, line=line_no) from None
    if k == 0:
        raise InputFileError(path, "vertex index 0 in a face (OBJ is 1-based)", line=line_no)
    idx = k - 1 if k > 0 else n_vertices + k
    if not 0 <= idx < n_vertices:
        raise InputFileError(
            path,
            f"face refers to vertex {k}, but only {n_vertices} vertices are defined so far",
            line=line_no,
        )
    return idx


def read_obj(path: str | Path) -> tuple[FloatArray, NDArray[np.int32]]:
    """Read the positions and triangles of a Wavefront OBJ file.

    Parameters
    ----------
    path : str or Path
        The OBJ file.

    Returns
    -------
    vertices : (V, 3) float64
        Positions, in the file's units.
    faces : (T, 3) int32
        0-based triangles (polygons split into fans).

    Raises
    ------
    InputFileError
        If the file cannot be read, or a line is malformed (the error names the line):
        a ``v`` line without three numbers, a face with fewer than three corners or a
        reference to a vertex not yet defined, an unknown statement.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(p, f"cannot read OBJ file: {exc}") from exc
    verts: list[tuple[float, float, float]] = []
    tris: list[tuple[int, int, int]] = []
    for line_no, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        key, *rest = line.split()
        if key == "v":
            if len(rest) not in (3, 4, 6, 7):
                raise InputFileError(
                    p, f"a 'v' line needs 3 coordinates, got {len(rest)} values", line=line_no
                )
            try:
                x, y, z = (float(t) for t in rest[:3])
            except ValueError:
                msg = f"bad number in 'v' line: {line!r}"
                raise InputFileError(p, msg, line=line_no) from None
            if not all(np.isfinite((x, y, z))):
                raise InputFileError(p, "non-finite vertex coordinate", line=line_no)
            verts.append((x, y, z))
        elif key == "f":
            if len(rest) < 3:
                raise InputFileError(
                    p, f"a face needs at least 3 vertices, got {len(rest)}", line=line_no
                )
            ids = [_vertex_ref(t, len(verts), p, line_no) for t in rest]
            tris.extend((ids[0], ids[k], ids[k + 1]) for k in range(1, len(ids) - 1))
        elif key not in _SKIPPED:
            raise InputFileError(p, f"unknown OBJ statement {key!r}", line=line_no)
    v = np.array(verts, dtype=np.float64).reshape(-1, 3)
    f = np.array(tris, dtype=np.int32).reshape(-1, 3)
    return v, f
