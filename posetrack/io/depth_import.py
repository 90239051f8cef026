"""Import a recorded depth stream (a folder of 16-bit PNG frames) as a benchmark sequence.

The usual Kinect / RealSense / OpenNI dump is a folder of single-channel 16-bit PNGs, one
per frame, holding depth in millimetres (0 = no return), plus the camera intrinsics.
:func:`import_depth_folder` turns such a folder into a sequence file
(:mod:`posetrack.io.sequence`), streaming the frames so that long recordings never sit
in memory at once.  The inputs are documented in ``datasets/FORMAT.md`` ("Import
inputs"):

- **frames**: the files of the folder matching a pattern (``*.png``), ordered by the last
  number in their names (``depth_9.png`` before ``depth_10.png``); that number is the
  frame's ``source_frame`` and what the marker CSV's ``frame`` column refers to.
- **intrinsics** (JSON): ``fx, fy, cx, cy, width, height`` required; ``fps``,
  ``depth_kind`` and ``camera_name`` optional; RealSense spellings ``ppx``/``ppy`` and a
  nesting under ``"intrinsics"`` accepted.
- **background** (optional PNG): the scene without the actor.  Without it, the
  per-pixel maximum over the first ``background_frames`` frames is used.
- **markers** (optional CSV): ``frame,marker,x,y,z[,visible][,vertex]`` rows, metres,
  camera frame.

Depth values become metres as ``value / 1000`` in float32 (1234 mm → 1.234 m).
"""

from __future__ import annotations

import csv
import functools
import hashlib
import io
import itertools
import json
import math
import re
import struct
from collections.abc import Sequence as SequenceABC
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray
from PIL import Image

from posetrack.camera import Camera, DepthKind
from posetrack.errors import ConfigError, DepthImportError
from posetrack.io.files import not_a_file
from posetrack.io.sequence import (
    Sequence,
    SequenceWriter,
    body_mesh_vertex_count,
    name_problem,
)
from posetrack.progress import Progress, report
from posetrack.provenance import make_provenance

__all__ = [
    "DepthImportError",
    "FrameFile",
    "ImportParams",
    "MarkerTrack",
    "find_depth_frames",
    "import_depth_folder",
    "png_header",
    "read_depth_png",
    "read_intrinsics",
    "read_marker_csv",
]

FloatArray = NDArray[np.float64]
UInt16Array = NDArray[np.uint16]

#: PNG units per metre (the frames hold millimetres).
UNITS_PER_METRE = 1000.0
#: Largest marker coordinate a marker CSV may give, metres (no depth camera sees farther).
MAX_MARKER_M = 1000.0
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_IHDR_END = 29  # signature (8), IHDR length and type (8), IHDR data (13)
_PNG_END = b"\x00\x00\x00\x00IEND\xaeB`\x82"  # the IEND chunk: length, type, CRC
_COLOUR_TYPES = {0: "grayscale", 2: "RGB", 3: "palette", 4: "grayscale+alpha", 6: "RGBA"}
_NUMBER = re.compile(r"\d+")


@dataclass(frozen=True)
class ImportParams:
    """Settings of the depth-folder import.

    Attributes
    ----------
    pattern : str
        Glob of the frame files inside the folder.
    fps : float or None
        Frame rate, frames per second; ``None``: the intrinsics file's ``fps``, else 30.
    depth_kind : {"z", "radial"} or None
        What the PNG values measure; ``None``: the intrinsics file's, else ``"z"``
        (Kinect, RealSense and OpenNI give z depth).
    name : str or None
        Sequence name; ``None``: the folder's name.
    background_frames : int
        Without a background PNG, the background is the per-pixel maximum over this many
        first frames (>= 1).  0 is "no return", so the maximum is the farthest surface
        seen; the actor must have moved away from every pixel of the scene during these
        frames, or their silhouette stays in the background.
    """

    pattern: str = "*.png"
    fps: float | None = None
    depth_kind: DepthKind | None = None
    name: str | None = None
    background_frames: int = 30

    def __post_init__(self) -> None:
        if self.background_frames < 1:
            raise ConfigError(f"background_frames must be >= 1, got {self.background_frames}")
        if self.fps is not None and not (math.isfinite(self.fps) and self.fps > 0):
            raise ConfigError(f"fps must be > 0, got {self.fps}")
        if self.depth_kind is not None and self.depth_kind not in ("radial", "z"):
            raise ConfigError(f"depth_kind must be 'radial' or 'z', got {self.depth_kind!r}")
        if self.name is not None and name_problem(self.name) is not None:
            raise ConfigError(f"name {name_problem(self.name)}")


@dataclass(frozen=True)
class FrameFile:
    """One depth frame file: its frame number (the last number in its name) and path."""

    number: int
    path: Path


@dataclass(frozen=True, eq=False)
class MarkerTrack:
    """Marker positions read from a marker CSV, aligned with the depth frames.

    Attributes
    ----------
    names : tuple of str, length M
        Marker names, in order of first appearance in the file.
    positions_cam : (F, M, 3) float64
        Metres, camera frame; NaN where the file gives no position.
    visible : (F, M) bool
        Whether the file gives the marker as visible in the frame (absent rows: False).
    vertex : (M,) int64
        Body-model vertex of each marker, ``-1`` when the file does not say.
    """

    names: tuple[str, ...]
    positions_cam: FloatArray
    visible: NDArray[np.bool_]
    vertex: NDArray[np.int64]


# --------------------------------------------------------------------------- PNG


def png_header(path: str | Path) -> tuple[int, int, int, str]:
    """Width, height, bit depth and colour type of a PNG, from its IHDR chunk.

    Raises
    ------
    DepthImportError
        The file cannot be read or is not a PNG.
    """
    problem = not_a_file(path, "PNG file")
    if problem:
        raise DepthImportError(Path(path), problem)
    try:
        with open(path, "rb") as fh:
            head = fh.read(_IHDR_END)
    except OSError as exc:
        raise DepthImportError(path, f"cannot read the file ({exc.strerror})") from exc
    return _parse_png_header(path, head)


def _parse_png_header(path: str | Path, head: bytes) -> tuple[int, int, int, str]:
    if len(head) < 26 or head[:8] != _PNG_SIGNATURE or head[12:16] != b"IHDR":
        raise DepthImportError(path, "not a PNG file")
    if len(head) < _IHDR_END or head[8:12] != b"\x00\x00\x00\x0d":
        raise DepthImportError(path, "unreadable PNG (damaged IHDR chunk)")
    width, height = struct.unpack(">II", head[16:24])
    compression, filtering, interlace = head[26], head[27], head[28]
    if width < 1 or height < 1:
        raise DepthImportError(path, f"unreadable PNG (its header says {width}x{height} pixels)")
    if compression != 0 or filtering != 0 or interlace not in (0, 1):
        raise DepthImportError(
            path,
            f"unreadable PNG (unknown compression {compression}, filter {filtering} or "
            f"interlace {interlace} method in its header)",
        )
    return int(width), int(height), head[24], _COLOUR_TYPES.get(head[25], f"type-{head[25]}")


def _require_16bit_gray(path: str | Path, header: tuple[int, int, int, str]) -> None:
    _, _, bits, colour = header
    if bits != 16 or colour != "grayscale":
        raise DepthImportError(
            path,
            f"{bits}-bit {colour} PNG; depth frames must be single-channel 16-bit PNGs "
            "(millimetres)",
        )


def _decode_png(path: str | Path, data: bytes) -> UInt16Array:
    header = _parse_png_header(path, data[:_IHDR_END])
    _require_16bit_gray(path, header)
    if not data.endswith(_PNG_END):
        # Pillow decodes a PNG whose end is cut off silently when its image data is whole
        raise DepthImportError(path, "unreadable PNG (truncated: no IEND chunk at the end)")
    try:
        with Image.open(io.BytesIO(data), formats=["PNG"]) as im:
            im.load()
            mode = im.mode
            # Pillow gives 16-bit grayscale as "I;16" (newer) or "I" (32-bit int, older)
            raw = np.asarray(im)
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as exc:
        raise DepthImportError(path, f"unreadable PNG ({' '.join(str(exc).split())})") from exc
    if not mode.startswith("I") or raw.ndim != 2:
        raise DepthImportError(path, f"PNG decodes as mode {mode}, not 16-bit grayscale")
    if raw.dtype.kind not in "iu" or (raw.size and (raw.min() < 0 or raw.max() > 0xFFFF)):
        raise DepthImportError(path, f"PNG decodes to values outside 0..65535 (mode {mode})")
    out: UInt16Array = raw.astype(np.uint16)
    if out.shape != (header[1], header[0]):
        raise DepthImportError(path, "decoded size differs from the PNG header")
    return out


def read_depth_png(path: str | Path) -> UInt16Array:
    """The exact values of a 16-bit grayscale PNG.

    Returns
    -------
    (H, W) uint16
        The stored values (millimetres for a depth frame; 0 = no return).

    Raises
    ------
    DepthImportError
        Unreadable file, not a PNG, or not single-channel 16-bit.
    """
    return _decode_png(path, _read_bytes(Path(path)))


def _to_metres(raw: UInt16Array) -> NDArray[np.float32]:
    # float32 division is correctly rounded: 1234 → the float32 nearest to 1.234
    out: NDArray[np.float32] = raw.astype(np.float32) / np.float32(UNITS_PER_METRE)
    return out


# --------------------------------------------------------------------------- frames


def _natural_key(name: str) -> tuple[Any, ...]:
    parts = re.split(r"(\d+)", name)
    return tuple(int(p) if i % 2 else p.lower() for i, p in enumerate(parts))


def find_depth_frames(folder: str | Path, pattern: str = "*.png") -> list[FrameFile]:
    """The depth frame files of a folder, in frame order.

    Files matching ``pattern`` (not recursive) are ordered by the last number in their
    name, then naturally by name.

    Raises
    ------
    DepthImportError
        No matching file, a file name without a number, or two files with one number.
    """
    root = Path(folder)
    if not root.is_dir():
        raise DepthImportError(root, "not a folder")
    frames: list[FrameFile] = []
    for p in root.glob(pattern):
        if not p.is_file():
            continue
        numbers = _NUMBER.findall(p.stem)
        if not numbers:
            raise DepthImportError(p, "file name has no frame number")
        frames.append(FrameFile(int(numbers[-1]), p))
    if not frames:
        raise DepthImportError(root, f"no files matching {pattern!r}")
    frames.sort(key=lambda f: (f.number, _natural_key(f.path.name)))
    for a, b in itertools.pairwise(frames):
        if a.number == b.number:
            raise DepthImportError(
                b.path, f"frame number {b.number} is also the number of {a.path.name}"
            )
    return frames


# --------------------------------------------------------------------------- intrinsics

_REQUIRED = ("fx", "fy", "cx", "cy", "width", "height")
_ALIASES = {"ppx": "cx", "ppy": "cy"}
_OPTIONAL = ("fps", "depth_kind", "camera_name")
_IGNORED = ("model", "coeffs")  # RealSense distortion description; not applied
_NUMBERS = ("fx", "fy", "cx", "cy", "fps", "width", "height")


def read_intrinsics(
    path: str | Path, *, fps: float | None = None, depth_kind: DepthKind | None = None
) -> Camera:
    """The camera of an intrinsics JSON file.

    Parameters
    ----------
    path : str or Path
        JSON object with ``fx, fy, cx, cy`` (pixels) and ``width, height`` (pixels,
        integers); optional ``fps``, ``depth_kind`` (``"z"`` or ``"radial"``) and
        ``camera_name``.  ``ppx``/``ppy`` are accepted for ``cx``/``cy``, and the values
        may sit in an ``"intrinsics"`` object (RealSense style; keys outside it still
        count).  ``model`` and ``coeffs`` (distortion) are ignored; other keys are errors.
    fps, depth_kind : optional
        Override the file's values.  Defaults when neither gives one: 30 fps, ``"z"``.

    Raises
    ------
    DepthImportError
        Not UTF-8, not JSON (naming the line), a missing, unknown, duplicated or
        ill-typed key, or invalid values (see :class:`~posetrack.camera.Camera` for the
        ranges).
    """
    p = Path(path)
    vals = _intrinsic_values(p, _read_json_object(p))
    kind = depth_kind if depth_kind is not None else vals.get("depth_kind", "z")
    if not isinstance(kind, str):
        raise DepthImportError(p, f'\'depth_kind\' must be "z" or "radial", got {_short(kind)}')
    name = vals.get("camera_name", "custom")
    if not isinstance(name, str):
        raise DepthImportError(p, f"'camera_name' must be a string, got {_short(name)}")
    number = cast(dict[str, float], {k: v for k, v in vals.items() if k in _NUMBERS})
    try:
        return Camera(
            width=int(number["width"]),
            height=int(number["height"]),
            fx=float(number["fx"]),
            fy=float(number["fy"]),
            cx=float(number["cx"]),
            cy=float(number["cy"]),
            fps=float(fps if fps is not None else number.get("fps", 30.0)),
            depth_kind=cast(DepthKind, kind),
            name=name,
        )
    except ConfigError as exc:
        raise DepthImportError(p, str(exc)) from exc


def _read_json_object(p: Path) -> dict[str, object]:
    """The JSON object of an intrinsics file (UTF-8, no key twice)."""
    problem = not_a_file(p, "intrinsics file")
    if problem:
        raise DepthImportError(p, problem)
    try:
        text = p.read_bytes().decode("utf-8-sig")
    except OSError as exc:
        raise DepthImportError(p, f"cannot read the file ({exc.strerror})") from exc
    except UnicodeDecodeError as exc:
        raise DepthImportError(p, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from exc
    try:
        doc = json.loads(text, object_pairs_hook=functools.partial(_no_duplicate_keys, p))
    except json.JSONDecodeError as exc:
        raise DepthImportError(
            p, f"not valid JSON ({exc.msg} at column {exc.colno})", line=exc.lineno
        ) from exc
    except RecursionError as exc:
        raise DepthImportError(p, "not valid JSON (nested too deeply)") from exc
    if not isinstance(doc, dict):
        raise DepthImportError(p, "intrinsics must be a JSON object")
    return doc


def _intrinsic_values(p: Path, doc: dict[str, object]) -> dict[str, object]:
    """The known keys (aliases resolved, the ``intrinsics`` object merged), types checked."""
    items: list[tuple[str, object]] = []
    for key, value in doc.items():
        if key == "intrinsics":
            if not isinstance(value, dict):
                raise DepthImportError(p, "'intrinsics' must be a JSON object")
            items.extend(value.items())
        else:
            items.append((key, value))
    vals: dict[str, object] = {}
    known = (*_REQUIRED, *_OPTIONAL, *_ALIASES, *_IGNORED)
    for key, value in items:
        if key in _IGNORED:
            continue
        if key not in known:
            raise DepthImportError(p, f"unknown key '{key}' (accepted: {', '.join(sorted(known))})")
        name = _ALIASES.get(key, key)
        if name in vals:
            raise DepthImportError(p, f"key '{name}' is given twice")
        vals[name] = value
    missing = [k for k in _REQUIRED if k not in vals]
    if missing:
        raise DepthImportError(p, "missing key " + ", ".join(f"'{k}'" for k in missing))
    for key in _NUMBERS:
        if key not in vals:
            continue
        v = vals[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not _finite(v):
            raise DepthImportError(p, f"'{key}' must be a finite number, got {_short(v)}")
        if key in ("width", "height") and v != int(v):
            raise DepthImportError(p, f"'{key}' must be an integer, got {v!r}")
    return vals


def _no_duplicate_keys(path: Path, pairs: list[tuple[str, object]]) -> dict[str, object]:
    """``json.loads`` hook: a key given twice in one object is an error (JSON keeps the last)."""
    out: dict[str, object] = {}
    for key, value in pairs:
        if key in out:
            raise DepthImportError(path, f"key '{key}' is given twice")
        out[key] = value
    return out


def _finite(v: float) -> bool:
    try:
        return math.isfinite(v)
    except OverflowError:  # an integer beyond the float range
        return False


def _short(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


# --------------------------------------------------------------------------- markers

_CSV_REQUIRED = ("frame", "marker", "x", "y", "z")
_CSV_OPTIONAL = ("visible", "vertex")
_TRUE = {"1", "true", "yes", "y", "t"}
_FALSE = {"0", "false", "no", "n", "f"}


def read_marker_csv(path: str | Path, frame_numbers: SequenceABC[int]) -> MarkerTrack:
    """Marker positions from a CSV, aligned with the depth frames.

    Parameters
    ----------
    path : str or Path
        CSV with a header line naming the columns ``frame, marker, x, y, z`` and
        optionally ``visible`` (1/0, true/false; default 1) and ``vertex`` (body-model
        vertex, integer, -1 = none; default -1; the same on every row of a marker), in
        any order.  One row per marker and frame; ``frame`` is a depth frame's number
        (the number in its file name); ``x, y, z`` metres, camera frame.  A row with
        ``visible = 0`` may leave ``x, y, z`` empty.  Blank lines and lines starting
        with ``#`` are skipped.
    frame_numbers : sequence of int, length F
        The depth frames' numbers, in sequence order.

    Raises
    ------
    DepthImportError
        An unreadable file (or not UTF-8), a bad header, or a bad line (located by line
        number): a wrong number of fields, a value that does not parse, a coordinate
        beyond :data:`MAX_MARKER_M`, a visible marker without finite coordinates, an
        unknown frame, a repeated (frame, marker), a vertex that is not -1 or a vertex
        of the body mesh, or one that disagrees with an earlier row.
    """
    p = Path(path)
    problem = not_a_file(p)
    if problem:
        raise DepthImportError(p, problem)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise DepthImportError(p, f"cannot read the file ({exc.strerror})") from exc
    except UnicodeDecodeError as exc:
        raise DepthImportError(p, f"not UTF-8 text ({exc.reason})") from exc
    row_of_frame = {int(n): k for k, n in enumerate(frame_numbers)}
    n_vertices = body_mesh_vertex_count()
    columns: dict[str, int] | None = None
    names: list[str] = []
    index: dict[str, int] = {}
    vertex: list[int] = []
    rows: list[tuple[int, int, tuple[float, float, float], bool]] = []
    seen: dict[tuple[int, int], int] = {}
    for line_no, fields in _csv_lines(p, text):
        if columns is None:
            columns = _csv_header(p, line_no, fields)
            continue
        row = _marker_row(p, line_no, fields, columns, row_of_frame, n_vertices)
        if row.marker not in index:
            index[row.marker] = len(names)
            names.append(row.marker)
            vertex.append(row.vertex)
        j = index[row.marker]
        if vertex[j] != row.vertex:
            raise DepthImportError(
                p,
                f"marker '{row.marker}' has vertex {row.vertex} here but {vertex[j]} before",
                line=line_no,
            )
        k = row_of_frame[row.frame]
        if (k, j) in seen:
            raise DepthImportError(
                p,
                f"marker '{row.marker}' in frame {row.frame} again (first on line {seen[(k, j)]})",
                line=line_no,
            )
        seen[(k, j)] = line_no
        rows.append((k, j, row.xyz, row.visible))
    if columns is None:
        raise DepthImportError(p, "empty file (no header line)")
    if not rows:
        raise DepthImportError(p, "no marker rows")
    return _marker_track(len(frame_numbers), names, vertex, rows)


def _marker_track(
    n: int,
    names: list[str],
    vertex: list[int],
    rows: list[tuple[int, int, tuple[float, float, float], bool]],
) -> MarkerTrack:
    """The (frame, marker) rows as arrays: NaN and not visible where a row is missing."""
    m = len(names)
    pos = np.full((n, m, 3), np.nan, dtype=np.float64)
    vis = np.zeros((n, m), dtype=np.bool_)
    for k, j, xyz, visible in rows:
        pos[k, j] = xyz
        vis[k, j] = visible
    return MarkerTrack(tuple(names), pos, vis, np.asarray(vertex, dtype=np.int64))


@dataclass(frozen=True)
class _MarkerRow:
    """One row of a marker CSV, checked on its own."""

    frame: int
    marker: str
    xyz: tuple[float, float, float]
    visible: bool
    vertex: int


def _marker_row(
    p: Path,
    line_no: int,
    fields: list[str],
    columns: dict[str, int],
    row_of_frame: dict[int, int],
    n_vertices: int,
) -> _MarkerRow:
    """The values of a row: its field count, a depth frame, a name, x y z, the vertex."""
    if len(fields) != len(columns):
        raise DepthImportError(p, f"{len(fields)} fields, expected {len(columns)}", line=line_no)
    get = {c: fields[i].strip() for c, i in columns.items()}
    frame = _csv_int(p, line_no, "frame", get["frame"])
    if frame not in row_of_frame:
        raise DepthImportError(p, f"frame {frame} is not among the depth frames", line=line_no)
    marker = get["marker"]
    if not marker:
        raise DepthImportError(p, "empty marker name", line=line_no)
    visible = _csv_bool(p, line_no, get.get("visible", "1"))
    x, y, z = (_csv_float(p, line_no, c, get[c], allow_empty=not visible) for c in "xyz")
    if visible and not all(math.isfinite(v) for v in (x, y, z)):
        raise DepthImportError(p, "a visible marker needs finite x, y, z", line=line_no)
    vtx = _csv_int(p, line_no, "vertex", get.get("vertex", "-1"))
    if vtx < -1:
        raise DepthImportError(p, f"vertex {vtx} is below -1", line=line_no)
    if vtx >= n_vertices:
        raise DepthImportError(
            p,
            f"vertex {vtx} is not a vertex of posetrack's body mesh (0 to {n_vertices - 1})",
            line=line_no,
        )
    return _MarkerRow(frame, marker, (x, y, z), visible, vtx)


def _csv_lines(path: Path, text: str) -> list[tuple[int, list[str]]]:
    out: list[tuple[int, list[str]]] = []
    # lines end at "\n" only (as editors count them), with an optional "\r" before it
    for line_no, raw in enumerate(text.split("\n"), start=1):
        line = raw.removesuffix("\r")
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        try:
            out.append((line_no, next(csv.reader([line]))))
        except csv.Error as exc:
            raise DepthImportError(path, f"not a CSV line ({exc})", line=line_no) from exc
    return out


def _csv_header(path: Path, line_no: int, fields: list[str]) -> dict[str, int]:
    cols = [f.strip().lower() for f in fields]
    for c in cols:
        if c not in (*_CSV_REQUIRED, *_CSV_OPTIONAL):
            raise DepthImportError(
                path,
                f"unknown column '{c}' (columns: {', '.join(_CSV_REQUIRED + _CSV_OPTIONAL)})",
                line=line_no,
            )
    if len(set(cols)) != len(cols):
        raise DepthImportError(path, "a column is named twice", line=line_no)
    missing = [c for c in _CSV_REQUIRED if c not in cols]
    if missing:
        raise DepthImportError(path, f"header lacks column(s) {', '.join(missing)}", line=line_no)
    return {c: i for i, c in enumerate(cols)}


def _plain(text: str) -> bool:
    # Python's int and float also read "1_0" (10) and non-ASCII digits; a CSV holds neither
    return text.isascii() and "_" not in text


def _csv_int(path: Path, line_no: int, col: str, text: str) -> int:
    if len(text) > 18:  # more than int64 holds, and more than any frame or vertex needs
        raise DepthImportError(path, f"{col} {_short(text)} has more than 18 digits", line=line_no)
    try:
        if not _plain(text):
            raise ValueError(text)
        return int(text)
    except ValueError:
        raise DepthImportError(path, f"{col} {text!r} is not an integer", line=line_no) from None


def _csv_float(path: Path, line_no: int, col: str, text: str, *, allow_empty: bool) -> float:
    if allow_empty and text == "":
        return math.nan
    try:
        if not _plain(text):
            raise ValueError(text)
        v = float(text)
    except ValueError:
        raise DepthImportError(
            path, f"{col} {_short(text)} is not a number", line=line_no
        ) from None
    if math.isfinite(v) and abs(v) > MAX_MARKER_M:
        raise DepthImportError(
            path, f"{col} {text} is out of range (at most {MAX_MARKER_M:g} m)", line=line_no
        )
    return v


def _csv_bool(path: Path, line_no: int, text: str) -> bool:
    t = text.lower()
    if t in _TRUE:
        return True
    if t in _FALSE:
        return False
    raise DepthImportError(path, f"visible {text!r} is not 1/0 or true/false", line=line_no)


# --------------------------------------------------------------------------- import


def _check_frame_size(
    path: Path, header: tuple[int, int, int, str], camera: Camera, intrinsics: Path
) -> None:
    w, h = header[0], header[1]
    if (w, h) != (camera.width, camera.height):
        raise DepthImportError(
            path,
            f"frame size {w}x{h} does not match the intrinsics' {camera.width}x{camera.height} "
            f"({intrinsics})",
        )


def import_depth_folder(
    folder: str | Path,
    intrinsics_path: str | Path,
    out_path: str | Path,
    *,
    background_path: str | Path | None = None,
    markers_path: str | Path | None = None,
    params: ImportParams | None = None,
    command: str | None = None,
    progress: Progress | None = None,
) -> Sequence:
    """Convert a folder of 16-bit PNG depth frames (millimetres) into a sequence file.

    Every frame's header is checked before anything is written; the frames are then
    decoded one at a time and streamed into the file (written atomically).

    Parameters
    ----------
    folder : str or Path
        The folder of depth frames (see :func:`find_depth_frames`).
    intrinsics_path : str or Path
        Camera intrinsics JSON (see :func:`read_intrinsics`).
    out_path : str or Path
        The sequence file to write (HDF5).
    background_path : str or Path, optional
        A 16-bit PNG of the scene without the actor, same size as the frames.  Without
        it, the per-pixel maximum over the first ``params.background_frames`` frames.
    markers_path : str or Path, optional
        Marker CSV (see :func:`read_marker_csv`); gives ground-truth markers.
    params : ImportParams, optional
        Import settings (defaults when ``None``).
    command : str, optional
        The command line, for the provenance record.
    progress : Progress, optional
        Called as ``progress("import depth frames", done, total)``.

    Returns
    -------
    Sequence
        The written sequence without its depth frames (``depth_m`` is ``None``).

    Raises
    ------
    DepthImportError
        A bad frame, background, intrinsics or marker file; the message names the file.
    """
    prm = params if params is not None else ImportParams()
    root = Path(folder)
    intr = Path(intrinsics_path)
    camera = read_intrinsics(intr, fps=prm.fps, depth_kind=prm.depth_kind)
    frames = find_depth_frames(root, prm.pattern)
    bg_file = Path(background_path) if background_path is not None else None
    if bg_file is not None:
        frames = [f for f in frames if f.path.resolve() != bg_file.resolve()]
        if not frames:
            raise DepthImportError(root, f"no files matching {prm.pattern!r} but the background")
    _check_frame_headers(frames, camera, intr)
    numbers = [f.number for f in frames]
    markers = read_marker_csv(markers_path, numbers) if markers_path is not None else None
    background, n_bg = _background(bg_file, frames, prm, camera, intr)
    name = prm.name if prm.name is not None else (root.resolve().name or "sequence")
    settings = _import_settings(
        root, intr, bg_file, n_bg, markers_path, camera=camera, name=name, params=prm
    )
    inputs = [intr, *([bg_file] if bg_file is not None else [])]
    if markers_path is not None:
        inputs.append(Path(markers_path))
    header_seq = _header(name, camera, background, root, numbers, settings, markers)
    # the frames are hashed as they are read, and the provenance (which records the
    # hashes) is set once all frames are in
    with SequenceWriter(out_path, header_seq) as writer:
        frames_record = _write_frames(writer, frames, root, progress)
        prov = make_provenance(
            command=command, config=settings, inputs=inputs, extra={"frames": frames_record}
        )
        writer.set_provenance(prov)
    return replace(header_seq, provenance=prov)


def _header(
    name: str,
    camera: Camera,
    background: NDArray[np.float32],
    root: Path,
    numbers: list[int],
    settings: dict[str, object],
    markers: MarkerTrack | None,
) -> Sequence:
    """The imported sequence without its frames and provenance."""
    return Sequence(
        name=name,
        camera=camera,
        depth_m=None,
        background_m=background,
        frame_times_s=np.arange(len(numbers), dtype=np.float64) / camera.fps,
        source_files=(str(root),),
        source_frame=np.asarray(numbers, dtype=np.int64),
        origin="imported",
        synth_config=settings,
        provenance={},  # set once the frames are read and hashed
        markers_cam=None if markers is None else markers.positions_cam,
        marker_visible=None if markers is None else markers.visible,
        marker_vertex=None if markers is None else markers.vertex,
        marker_names=None if markers is None else markers.names,
    )


def _check_frame_headers(frames: list[FrameFile], camera: Camera, intrinsics: Path) -> None:
    """Every frame a 16-bit grayscale PNG, the first of the intrinsics' size, all alike."""
    first: tuple[int, int, int, str] | None = None
    for f in frames:
        header = png_header(f.path)
        _require_16bit_gray(f.path, header)
        if first is None:
            _check_frame_size(f.path, header, camera, intrinsics)
            first = header
        elif header[:2] != first[:2]:
            raise DepthImportError(
                f.path,
                f"frame size {header[0]}x{header[1]} differs from {first[0]}x{first[1]} of "
                f"{frames[0].path.name}",
            )


def _background(
    bg_file: Path | None,
    frames: list[FrameFile],
    prm: ImportParams,
    camera: Camera,
    intrinsics: Path,
) -> tuple[NDArray[np.float32], int | None]:
    """The background, metres, and the number of frames it is the maximum of (or None)."""
    if bg_file is not None:
        header = png_header(bg_file)
        _require_16bit_gray(bg_file, header)
        _check_frame_size(bg_file, header, camera, intrinsics)
        return _to_metres(read_depth_png(bg_file)), None
    n_bg = min(prm.background_frames, len(frames))
    bg_raw = np.zeros(camera.shape, dtype=np.uint16)
    for f in frames[:n_bg]:
        np.maximum(bg_raw, read_depth_png(f.path), out=bg_raw)
    return _to_metres(bg_raw), n_bg


def _import_settings(
    root: Path,
    intrinsics: Path,
    bg_file: Path | None,
    n_bg: int | None,
    markers_path: str | Path | None,
    *,
    camera: Camera,
    name: str,
    params: ImportParams,
) -> dict[str, object]:
    """The import settings, resolved (stored as the sequence's ``synth_config``)."""
    return {
        "importer": "posetrack import",
        "folder": str(root),
        "pattern": params.pattern,
        "intrinsics": str(intrinsics),
        "background": (
            {"method": "file", "file": str(bg_file)}
            if bg_file is not None
            else {"method": "per-pixel maximum of the first frames", "frames": n_bg}
        ),
        "markers": None if markers_path is None else str(markers_path),
        "depth_units_per_metre": UNITS_PER_METRE,
        "fps": camera.fps,
        "depth_kind": camera.depth_kind,
        "name": name,
        "params": asdict(params),
    }


def _write_frames(
    writer: SequenceWriter, frames: list[FrameFile], root: Path, progress: Progress | None
) -> dict[str, object]:
    """Decode and write every frame; the provenance's record of them (with their hash)."""
    digest = hashlib.sha256()
    n = len(frames)
    for k, f in enumerate(frames):
        data = _read_bytes(f.path)
        digest.update(f"{f.path.name} {hashlib.sha256(data).hexdigest()}\n".encode())
        writer.write_depth(k, _to_metres(_decode_png(f.path, data)))
        report(progress, "import depth frames", k + 1, n)
    return {
        "folder": str(root),
        "count": n,
        "first": frames[0].path.name,
        "last": frames[-1].path.name,
        "sha256": digest.hexdigest(),
        "sha256_of": "the lines '<file name> <sha256 of the file>\\n' in frame order",
    }


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        raise DepthImportError(path, f"cannot read the file ({exc.strerror})") from exc
