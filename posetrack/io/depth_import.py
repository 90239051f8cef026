"""Import a recorded depth stream as a benchmark sequence.

Three layouts of recording are read, each documented in ``datasets/FORMAT.md`` ("Import
inputs"):

- **PNG folder** (``"png"``): the usual Kinect / RealSense / OpenNI dump, a folder of
  single-channel 16-bit PNGs, one per frame, holding depth in millimetres (0 = no
  return).  The frames are the files matching a pattern (``*.png``), ordered by the
  last number in their names (``depth_9.png`` before ``depth_10.png``); that number is
  the frame's ``source_frame`` and what the marker CSV's ``frame`` column refers to.
- **TUM RGB-D folder** (``"tum"``): a folder with ``depth.txt``, whose lines
  ``timestamp filename`` list 16-bit PNGs holding depth × 5000 (5000 units per metre).
  The frames come in the order of the list; ``source_frame`` is the 0-based position in
  it, and the frame times are the timestamps (seconds from the first).
- **NumPy stack** (``"npy"``): a ``.npy`` file, or one array of a ``.npz`` file, of
  shape (F, H, W), in metres or millimetres (``npy_units``); ``source_frame`` is the
  index along the first axis.  A ``.npy`` file is memory-mapped, so that long stacks
  stream.

:func:`import_depth` turns any of them into a sequence file
(:mod:`posetrack.io.sequence`), streaming the frames so that long recordings never sit
in memory at once.  Each layout is a :class:`FrameSource`, which gives the frames as
float32 metres; from there on (the background estimate, the marker CSV, the sequence
writer and the provenance with the inputs' hashes) the layouts share one path.  The
other inputs:

- **intrinsics** (JSON): ``fx, fy, cx, cy, width, height`` required; ``fps``,
  ``depth_kind`` and ``camera_name`` optional; RealSense spellings ``ppx``/``ppy`` and a
  nesting under ``"intrinsics"`` accepted.
- **background** (optional): the scene without the actor, in the frames' layout (a
  16-bit PNG of the same scale, or a (H, W) ``.npy`` array in the stack's units).
  Without it, the per-pixel maximum over the first ``background_frames`` frames is used.
- **markers** (optional CSV): ``frame,marker,x,y,z[,visible][,vertex]`` rows, metres,
  camera frame.

PNG values become metres as ``value / units_per_metre`` in float32, correctly rounded
(1234 mm → the float32 nearest to 1.234 m; 6170 TUM units → the nearest to 1.234 m).
"""

from __future__ import annotations

import abc
import csv
import functools
import hashlib
import io
import itertools
import json
import math
import os
import re
import struct
import zipfile
import zlib
from collections.abc import Iterator
from collections.abc import Sequence as SequenceABC
from contextlib import contextmanager
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np
from numpy.typing import NDArray
from PIL import Image

from posetrack.camera import FPS_RANGE, Camera, DepthKind
from posetrack.errors import ConfigError, DepthImportError
from posetrack.io.files import not_a_file
from posetrack.io.sequence import (
    MAX_ABS_VALUE,
    Sequence,
    SequenceWriter,
    body_mesh_vertex_count,
    name_problem,
)
from posetrack.progress import Progress, report
from posetrack.provenance import make_provenance

__all__ = [
    "LAYOUTS",
    "DepthImportError",
    "FrameFile",
    "FrameSource",
    "ImportParams",
    "MarkerTrack",
    "TumFrame",
    "detect_layout",
    "find_depth_frames",
    "import_depth",
    "open_depth_stack",
    "open_frame_source",
    "png_header",
    "read_depth_png",
    "read_intrinsics",
    "read_marker_csv",
    "read_tum_depth_list",
]

FloatArray = NDArray[np.float64]
Float32Array = NDArray[np.float32]
UInt16Array = NDArray[np.uint16]
Layout = Literal["png", "tum", "npy"]
NpyUnits = Literal["m", "mm"]

#: The layouts of an import input (module docstring).
LAYOUTS: tuple[Layout, ...] = ("png", "tum", "npy")
#: PNG units per metre of a PNG folder (the frames hold millimetres).
UNITS_PER_METRE = 1000.0
#: PNG units per metre of a TUM RGB-D folder's depth PNGs.
TUM_UNITS_PER_METRE = 5000.0
#: The file of a TUM RGB-D folder that lists its depth frames.
TUM_DEPTH_LIST = "depth.txt"
#: Largest magnitude of a TUM timestamp, seconds (the year 33658; Unix time is ~1.7e9).
MAX_TIMESTAMP_S = 1e12
#: Largest depth a NumPy stack in metres may hold; a larger value suggests millimetres.
MAX_STACK_DEPTH_M = 20.0
#: A stack in millimetres whose largest depth is at most this (2 cm) is taken for metres.
MIN_STACK_MAX_MM = 20.0
#: Frame rate when neither the flag, the intrinsics nor the timestamps give one.
DEFAULT_FPS = 30.0
#: Largest marker coordinate a marker CSV may give, metres (no depth camera sees farther).
MAX_MARKER_M = 1000.0
#: The largest 16-bit PNG value.
_PNG_MAX = 65535
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_IHDR_END = 29  # signature (8), IHDR length and type (8), IHDR data (13)
_PNG_END = b"\x00\x00\x00\x00IEND\xaeB`\x82"  # the IEND chunk: length, type, CRC
_COLOUR_TYPES = {0: "grayscale", 2: "RGB", 3: "palette", 4: "grayscale+alpha", 6: "RGBA"}
_NUMBER = re.compile(r"\d+")
_DEFAULT_PATTERN = "*.png"
_NPY_MAGIC = b"\x93NUMPY"
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")  # a zip's first entry, or an empty zip
# what numpy's .npy/.npz reader and zipfile raise on a damaged or foreign file
_NUMPY_READ_ERRORS = (
    ValueError,
    OSError,
    EOFError,
    OverflowError,
    MemoryError,
    TypeError,
    SyntaxError,
    KeyError,
    NotImplementedError,
    RuntimeError,
    zipfile.BadZipFile,
    zlib.error,
)


@dataclass(frozen=True)
class ImportParams:
    """Settings of the depth import.

    Attributes
    ----------
    pattern : str
        Glob of the frame files inside a PNG folder (other layouts list their frames).
    fps : float or None
        Frame rate, frames per second; ``None``: the intrinsics file's ``fps``, else (TUM)
        one over the median interval of the timestamps, else 30.
    depth_kind : {"z", "radial"} or None
        What the depth values measure; ``None``: the intrinsics file's, else ``"z"``
        (Kinect, RealSense, OpenNI and TUM give z depth).
    name : str or None
        Sequence name; ``None``: the folder's name (a stack: the file's name without its
        suffix).
    background_frames : int
        Without a background file, the background is the per-pixel maximum over this
        many first frames (>= 1).  0 is "no return", so the maximum is the farthest
        surface seen; the actor must have moved away from every pixel of the scene during
        these frames, or their silhouette stays in the background.
    layout : {"png", "tum", "npy"} or None
        The input's layout; ``None``: detected (:func:`detect_layout`).
    depth_scale : float or None
        PNG units per metre (PNG folders and TUM); ``None``: 1000 (millimetres) for a PNG
        folder, 5000 for TUM.  At least 65.535, so that 65535 is at most 1000 m.
    npy_units : {"m", "mm"} or None
        Units of a NumPy stack's values; required for a stack, not given otherwise.
    npz_key : str or None
        The array of a ``.npz`` file to import; ``None``: its only array.
    """

    pattern: str = _DEFAULT_PATTERN
    fps: float | None = None
    depth_kind: DepthKind | None = None
    name: str | None = None
    background_frames: int = 30
    layout: Layout | None = None
    depth_scale: float | None = None
    npy_units: NpyUnits | None = None
    npz_key: str | None = None

    def __post_init__(self) -> None:
        if self.background_frames < 1:
            raise ConfigError(f"background_frames must be >= 1, got {self.background_frames}")
        if self.fps is not None and not (math.isfinite(self.fps) and self.fps > 0):
            raise ConfigError(f"fps must be > 0, got {self.fps}")
        if self.depth_kind is not None and self.depth_kind not in ("radial", "z"):
            raise ConfigError(f"depth_kind must be 'radial' or 'z', got {self.depth_kind!r}")
        if self.name is not None and name_problem(self.name) is not None:
            raise ConfigError(f"name {name_problem(self.name)}")
        if self.layout is not None and self.layout not in LAYOUTS:
            raise ConfigError(f"layout must be one of {', '.join(LAYOUTS)}, got {self.layout!r}")
        if self.depth_scale is not None and not (
            math.isfinite(self.depth_scale) and _PNG_MAX / self.depth_scale <= MAX_ABS_VALUE
        ):
            raise ConfigError(
                f"depth_scale must be a finite number of units per metre of at least "
                f"{_PNG_MAX / MAX_ABS_VALUE:g} (65535 units at most {MAX_ABS_VALUE:g} m), "
                f"got {self.depth_scale}"
            )
        if self.npy_units is not None and self.npy_units not in ("m", "mm"):
            raise ConfigError(f"npy_units must be 'm' or 'mm', got {self.npy_units!r}")


@dataclass(frozen=True)
class FrameFile:
    """One depth frame file: its frame number (the last number in its name) and path."""

    number: int
    path: Path


@dataclass(frozen=True)
class TumFrame:
    """One frame listed by a TUM RGB-D ``depth.txt``.

    Attributes
    ----------
    line : int
        Its line in ``depth.txt`` (1-based).
    timestamp_s : float
        Its timestamp, seconds (TUM: since the Unix epoch).
    name : str
        The file name as listed, relative to the folder (``depth/1305031102.160407.png``).
    path : Path
        The file.
    """

    line: int
    timestamp_s: float
    name: str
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


def _units_name(units_per_metre: float) -> str:
    """``"millimetres"`` for 1000, else ``"<n> units per metre"``, for messages."""
    return "millimetres" if units_per_metre == UNITS_PER_METRE else f"{units_per_metre:g} per metre"


def _require_16bit_gray(
    path: str | Path,
    header: tuple[int, int, int, str],
    units_per_metre: float = UNITS_PER_METRE,
) -> None:
    _, _, bits, colour = header
    if bits != 16 or colour != "grayscale":
        raise DepthImportError(
            path,
            f"{bits}-bit {colour} PNG; depth frames must be single-channel 16-bit PNGs "
            f"({_units_name(units_per_metre)})",
        )


def _decode_png(
    path: str | Path, data: bytes, units_per_metre: float = UNITS_PER_METRE
) -> UInt16Array:
    header = _parse_png_header(path, data[:_IHDR_END])
    _require_16bit_gray(path, header, units_per_metre)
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
    if raw.dtype.kind not in "iu" or (raw.size and (raw.min() < 0 or raw.max() > _PNG_MAX)):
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
        The stored values (millimetres for a depth frame of a PNG folder, 1/5000 m for
        TUM; 0 = no return).

    Raises
    ------
    DepthImportError
        Unreadable file, not a PNG, or not single-channel 16-bit.
    """
    return _decode_png(path, _read_bytes(Path(path)))


def _to_metres(raw: UInt16Array, units_per_metre: float = UNITS_PER_METRE) -> Float32Array:
    """``raw / units_per_metre`` as float32, correctly rounded.

    The quotient is taken in float64 and rounded to float32: for a scale that float32
    holds exactly (1000, 5000) that is the correctly rounded float32 quotient, since
    float64 has more than twice float32's precision (1234 → the float32 nearest to 1.234).
    """
    out: Float32Array = (raw.astype(np.float64) / float(units_per_metre)).astype(np.float32)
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
    path: str | Path,
    *,
    fps: float | None = None,
    depth_kind: DepthKind | None = None,
    default_fps: float = DEFAULT_FPS,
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
        Override the file's values.  Defaults when neither gives one: ``default_fps``,
        ``"z"``.
    default_fps : float
        Frame rate when neither ``fps`` nor the file gives one (an import of TUM frames
        passes the rate of their timestamps).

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
            fps=float(fps if fps is not None else number.get("fps", default_fps)),
            depth_kind=cast(DepthKind, kind),
            name=name,
        )
    except ConfigError as exc:
        raise DepthImportError(p, str(exc)) from exc


def _read_utf8(p: Path) -> str:
    """A text file's contents (UTF-8, an optional BOM; line ends kept as they are)."""
    try:
        return p.read_bytes().decode("utf-8-sig")
    except OSError as exc:
        raise DepthImportError(p, f"cannot read the file ({exc.strerror})") from exc
    except UnicodeDecodeError as exc:
        raise DepthImportError(p, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from exc


def _read_json_object(p: Path) -> dict[str, object]:
    """The JSON object of an intrinsics file (UTF-8, no key twice)."""
    problem = not_a_file(p, "intrinsics file")
    if problem:
        raise DepthImportError(p, problem)
    text = _read_utf8(p)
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
    text = _read_utf8(p)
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


def _plain_number(path: Path, line_no: int, what: str, text: str) -> float:
    """``text`` as a float when it is a plain decimal number (:func:`_plain`), else a
    one-line error naming the file, the line and ``what`` the value is."""
    try:
        if not _plain(text):
            raise ValueError(text)
        return float(text)
    except ValueError:
        raise DepthImportError(
            path, f"{what} {_short(text)} is not a number", line=line_no
        ) from None


def _csv_float(path: Path, line_no: int, col: str, text: str, *, allow_empty: bool) -> float:
    if allow_empty and text == "":
        return math.nan
    v = _plain_number(path, line_no, col, text)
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


# --------------------------------------------------------------------------- TUM RGB-D


def read_tum_depth_list(folder: str | Path) -> list[TumFrame]:
    """The frames a TUM RGB-D folder's ``depth.txt`` lists, in its order.

    Parameters
    ----------
    folder : str or Path
        A folder holding ``depth.txt``: UTF-8 text whose lines are ``timestamp
        filename`` (separated by spaces or tabs; the timestamp in seconds, the file name
        relative to the folder), after comment lines starting with ``#``; blank lines
        are skipped.

    Returns
    -------
    list of TumFrame
        At least one, with strictly increasing timestamps.

    Raises
    ------
    DepthImportError
        ``depth.txt`` missing or unreadable, or a line (named by its number) that is not
        ``timestamp filename``, a timestamp that is not a finite number (of at most
        :data:`MAX_TIMESTAMP_S` in magnitude) or not after the one before, a listed file
        that does not exist or is listed twice; or no frame listed.
    """
    root = Path(folder)
    p = root / TUM_DEPTH_LIST
    problem = not_a_file(p, "file")
    if problem:
        raise DepthImportError(
            p, f"{problem} (a TUM RGB-D folder lists its depth frames in {TUM_DEPTH_LIST})"
        )
    text = _read_utf8(p)
    frames: list[TumFrame] = []
    stamps: list[str] = []
    seen: dict[str, int] = {}
    # lines end at "\n" only (as editors count them), with an optional "\r" before it
    for line_no, raw in enumerate(text.split("\n"), start=1):
        line = raw.removesuffix("\r").strip(" \t")
        if not line or line.startswith("#"):
            continue
        fields = re.split(r"[ \t]+", line)
        if len(fields) != 2:
            raise DepthImportError(
                p, f"expected 'timestamp filename', got {len(fields)} fields", line=line_no
            )
        stamp, name = fields
        t = _timestamp(p, line_no, stamp)
        if frames and not t > frames[-1].timestamp_s:
            prev = frames[-1]
            raise DepthImportError(
                p,
                f"timestamp {stamp} is not after {stamps[-1]} (line {prev.line}); "
                "the timestamps must increase",
                line=line_no,
            )
        if "\x00" in name:
            raise DepthImportError(p, "file name holds a NUL character", line=line_no)
        key = os.path.normpath(name)
        if key in seen:
            raise DepthImportError(
                p, f"{name} is listed again (first on line {seen[key]})", line=line_no
            )
        seen[key] = line_no
        path = root / name
        problem = not_a_file(path, "file")
        if problem:
            raise DepthImportError(p, f"{name}: {problem}", line=line_no)
        frames.append(TumFrame(line_no, t, name, path))
        stamps.append(stamp)
    if not frames:
        raise DepthImportError(p, "lists no depth frames (no line 'timestamp filename')")
    return frames


def _timestamp(path: Path, line_no: int, text: str) -> float:
    t = _plain_number(path, line_no, "timestamp", text)
    if not (math.isfinite(t) and abs(t) <= MAX_TIMESTAMP_S):
        raise DepthImportError(
            path,
            f"timestamp {_short(text)} is not a finite number of at most {MAX_TIMESTAMP_S:g} s",
            line=line_no,
        )
    return t


def _tum_times(path: Path, frames: list[TumFrame]) -> tuple[FloatArray, float | None]:
    """Frame times from the first (s) and the rate of the median interval (or None)."""
    stamps = np.array([f.timestamp_s for f in frames], dtype=np.float64)
    times = stamps - stamps[0]
    steps = np.diff(times)
    if steps.size and not (steps > 0).all():
        k = int(np.argmin(steps > 0)) + 1
        raise DepthImportError(
            path,
            "timestamp too close to the one before to be told apart after the first is subtracted",
            line=frames[k].line,
        )
    if not steps.size:
        return times, None
    median_s = float(np.median(steps))
    fps = 1.0 / median_s
    if not FPS_RANGE[0] <= fps <= FPS_RANGE[1]:
        raise DepthImportError(
            path,
            f"the median interval between timestamps, {median_s:g} s, is {fps:g} frames per "
            f"second, outside [{FPS_RANGE[0]:g}, {FPS_RANGE[1]:g}]",
        )
    return times, fps


# --------------------------------------------------------------------------- NumPy stacks


def open_depth_stack(
    path: str | Path, *, npz_key: str | None = None
) -> tuple[NDArray[Any], str | None]:
    """The depth array of a ``.npy`` or ``.npz`` file, checked for shape and dtype.

    Parameters
    ----------
    path : str or Path
        A ``.npy`` file (told by its content, not its name), memory-mapped read-only so
        that its frames are read one at a time; or a ``.npz`` file, whose array is
        loaded whole.  Object arrays (pickles) are refused.
    npz_key : str, optional
        The array of a ``.npz`` file; default its only array.  Not for a ``.npy`` file.

    Returns
    -------
    array : (F, H, W) integer or float array
        F >= 1.
    key : str or None
        The ``.npz`` array's name (``None`` for a ``.npy`` file).

    Raises
    ------
    DepthImportError
        Not a NumPy file, an unreadable or truncated one, an ``.npz`` without the array
        asked for (naming the arrays it has) or with several and no ``npz_key``, an array
        whose dtype is not an integer or float, or whose shape is not (F, H, W) with F >= 1.
    """
    p = Path(path)
    problem = not_a_file(p, "NumPy file")
    if problem:
        raise DepthImportError(p, problem)
    try:
        with p.open("rb") as fh:
            magic = fh.read(6)
    except OSError as exc:
        raise DepthImportError(p, f"cannot read the file ({exc.strerror})") from exc
    key: str | None = None
    if magic == _NPY_MAGIC:
        if npz_key is not None:
            raise DepthImportError(
                p, f"a .npy file holds one array; an npz key ({npz_key!r}) is for .npz files"
            )
        try:
            arr = np.load(p, mmap_mode="r", allow_pickle=False)
        except _NUMPY_READ_ERRORS as exc:
            raise DepthImportError(p, f"unreadable .npy file ({_one_line(exc)})") from exc
    elif magic[:4] in _ZIP_MAGIC:
        arr, key = _npz_array(p, npz_key)
    else:
        raise DepthImportError(p, "not a NumPy .npy or .npz file")
    if not isinstance(arr, np.ndarray):
        raise DepthImportError(p, f"member {key!r} is not a .npy array")
    if arr.dtype.kind not in "iuf":
        raise DepthImportError(
            p, f"depth of dtype {arr.dtype} is not numeric (integers or floats wanted)"
        )
    if arr.ndim != 3:
        hint = "; a single frame is a stack of shape (1, H, W)" if arr.ndim == 2 else ""
        raise DepthImportError(
            p, f"array of shape {arr.shape}: depth stacks are (frames, height, width){hint}"
        )
    if arr.shape[0] == 0:
        raise DepthImportError(p, f"the stack holds no frame (shape {arr.shape})")
    return arr, key


def _npz_array(p: Path, npz_key: str | None) -> tuple[Any, str]:
    """The chosen array of a .npz file, loaded, and its name."""
    try:
        # numpy leaves a file it opened itself open when the zip turns out damaged
        with p.open("rb") as fh, np.load(fh, allow_pickle=False) as npz:
            keys = list(npz.files)
            if npz_key is None:
                if len(keys) != 1:
                    what = "no array" if not keys else f"{len(keys)} arrays ({', '.join(keys)})"
                    choose = "" if not keys else "; choose one with --npz-key"
                    raise DepthImportError(p, f"holds {what}{choose}")
                key = keys[0]
            elif npz_key not in keys:
                raise DepthImportError(
                    p, f"holds no array {npz_key!r} (arrays: {', '.join(keys) or 'none'})"
                )
            else:
                key = npz_key
            return npz[key], key
    except _NUMPY_READ_ERRORS as exc:
        raise DepthImportError(p, f"unreadable .npz file ({_one_line(exc)})") from exc


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 200 else text[:197] + "..."


def _stack_frame_m(
    path: Path, raw: NDArray[Any], units: NpyUnits, *, frame: int | None
) -> Float32Array:
    """A stack frame (or background) as float32 metres, after checking its values.

    Raises
    ------
    DepthImportError
        A value that is NaN or infinite, negative, above :data:`MAX_STACK_DEPTH_M` in
        metres or above :data:`MAX_ABS_VALUE` metres in millimetres.
    """

    def where(mask: NDArray[np.bool_]) -> tuple[int, int, float]:
        v, u = (int(i) for i in np.argwhere(mask)[0])
        return u, v, float(raw[v, u])

    if raw.dtype.kind == "f":
        bad = ~np.isfinite(raw)
        if bad.any():
            u, v, x = where(bad)
            raise DepthImportError(
                path,
                f"depth {x} at pixel (u={u}, v={v}) is not a finite number (0 is no return)",
                frame=frame,
            )
    neg = raw < 0
    if neg.any():
        u, v, x = where(neg)
        raise DepthImportError(
            path, f"negative depth {x:g} {units} at pixel (u={u}, v={v})", frame=frame
        )
    limit = MAX_STACK_DEPTH_M if units == "m" else MAX_ABS_VALUE * 1000.0
    over = raw > limit
    if over.any():
        u, v, x = where(over)
        why = (
            f"more than {MAX_STACK_DEPTH_M:g} m: is the stack in millimetres (--npy-units mm)?"
            if units == "m"
            else f"more than {MAX_ABS_VALUE:g} m, the most a sequence holds"
        )
        raise DepthImportError(
            path, f"depth {x:g} {units} at pixel (u={u}, v={v}) is {why}", frame=frame
        )
    if units == "m":
        return raw.astype(np.float32)
    out: Float32Array = (raw.astype(np.float64) / 1000.0).astype(np.float32)
    return out


# --------------------------------------------------------------------------- frame sources


def detect_layout(source: str | Path) -> Layout:
    """The layout of an import input.

    Returns
    -------
    {"png", "tum", "npy"}
        ``"tum"`` for a folder holding ``depth.txt``, ``"png"`` for another folder,
        ``"npy"`` for a file named ``*.npy`` or ``*.npz``.

    Raises
    ------
    DepthImportError
        No such file or folder, or a file of another kind.
    """
    p = Path(source)
    if p.is_dir():
        return "tum" if (p / TUM_DEPTH_LIST).exists() else "png"
    if not p.exists():
        raise DepthImportError(p, "no such file or folder")
    if p.suffix.lower() in (".npy", ".npz"):
        return "npy"
    raise DepthImportError(
        p,
        "not a folder of depth frames nor a .npy/.npz stack (a stack of another name needs "
        "the npy layout, --layout npy)",
    )


class FrameSource(abc.ABC):
    """The depth frames of an import input, as float32 metres, whatever its layout.

    Made by :func:`open_frame_source`, which has checked the listing (a PNG folder's
    files, ``depth.txt``, a stack's shape and dtype).  :meth:`check` then checks what
    needs the camera without reading the frames' values; :meth:`stream_m` gives every
    frame once, in order, checking it as it is read, and :meth:`record` says afterwards
    what was read (with its hash) for the provenance.

    Attributes
    ----------
    layout : {"png", "tum", "npy"}
    path : Path
        The folder or the stack file.
    source_frame : (F,) int64
        Each frame's number in its source (what a marker CSV's ``frame`` names).
    frame_times_s : (F,) float64 or None
        Frame times, seconds from the first frame, when the source has them (TUM);
        ``None``: ``k / fps``.
    fps : float or None
        The frame rate the source's timestamps give (their median interval), if any.
    units_per_metre : float
        Units of the stored values per metre (for the import settings).
    """

    layout: Layout
    path: Path
    source_frame: NDArray[np.int64]
    frame_times_s: FloatArray | None = None
    fps: float | None = None
    units_per_metre: float

    @property
    def n_frames(self) -> int:
        """Number of frames F."""
        return int(self.source_frame.shape[0])

    @abc.abstractmethod
    def check(self, camera: Camera, intrinsics: Path) -> None:
        """Check the frames' size (and kind) against the camera, before anything is read.

        Raises
        ------
        DepthImportError
            Naming the frame file (and frame) and the intrinsics file.
        """

    @abc.abstractmethod
    def frame_m(self, k: int) -> Float32Array:
        """Frame ``k`` (0-based), (H, W) float32 metres, checked (not hashed)."""

    def stream_m(self) -> Iterator[Float32Array]:
        """Every frame once, in order, (H, W) float32 metres, checked as it is read."""
        for k in range(self.n_frames):
            yield self.frame_m(k)

    def finish(self) -> None:
        """Checks of the whole stream, once :meth:`stream_m` is exhausted (none here)."""
        return None

    @abc.abstractmethod
    def background_m(self, path: Path, camera: Camera, intrinsics: Path) -> Float32Array:
        """A background file in this layout, (H, W) float32 metres."""

    @abc.abstractmethod
    def record(self) -> dict[str, object]:
        """What was read, for the provenance (after :meth:`stream_m`)."""

    def inputs(self) -> list[Path]:
        """Files of the input the provenance hashes as a whole (not frame by frame)."""
        return []

    @abc.abstractmethod
    def settings(self) -> dict[str, object]:
        """The layout's part of the import settings."""


class _PngFrames(FrameSource):
    """16-bit PNG frame files: a PNG folder's, or those a TUM ``depth.txt`` lists."""

    def __init__(
        self,
        layout: Layout,
        path: Path,
        files: list[Path],
        names: list[str],
        source_frame: NDArray[np.int64],
        units_per_metre: float,
    ) -> None:
        self.layout = layout
        self.path = path
        self.files = files
        self.names = names  # as messages and the hash name them
        self.source_frame = source_frame
        self.units_per_metre = units_per_metre
        self._sha256: str | None = None

    @contextmanager
    def _at(self, k: int) -> Iterator[None]:
        """A TUM frame's errors say which frame (a PNG folder's file names say it)."""
        try:
            yield
        except DepthImportError as exc:
            if self.layout != "tum" or exc.frame is not None or exc.line is not None:
                raise
            raise DepthImportError(exc.path, exc.reason, frame=int(self.source_frame[k])) from exc

    def check(self, camera: Camera, intrinsics: Path) -> None:
        first: tuple[int, int, int, str] | None = None
        for k, f in enumerate(self.files):
            with self._at(k):
                header = png_header(f)
                _require_16bit_gray(f, header, self.units_per_metre)
                if first is None:
                    _check_frame_size(f, header[:2], camera, intrinsics)
                    first = header
                elif header[:2] != first[:2]:
                    raise DepthImportError(
                        f,
                        f"frame size {header[0]}x{header[1]} differs from {first[0]}x{first[1]} "
                        f"of {self.names[0]}",
                    )

    def frame_m(self, k: int) -> Float32Array:
        with self._at(k):
            raw = _decode_png(self.files[k], _read_bytes(self.files[k]), self.units_per_metre)
        return _to_metres(raw, self.units_per_metre)

    def stream_m(self) -> Iterator[Float32Array]:
        digest = hashlib.sha256()
        for k, f in enumerate(self.files):
            with self._at(k):
                data = _read_bytes(f)
                digest.update(f"{self.names[k]} {hashlib.sha256(data).hexdigest()}\n".encode())
                raw = _decode_png(f, data, self.units_per_metre)
            yield _to_metres(raw, self.units_per_metre)
        self._sha256 = digest.hexdigest()

    def background_m(self, path: Path, camera: Camera, intrinsics: Path) -> Float32Array:
        header = png_header(path)
        _require_16bit_gray(path, header, self.units_per_metre)
        _check_frame_size(path, header[:2], camera, intrinsics)
        return _to_metres(read_depth_png(path), self.units_per_metre)

    def record(self) -> dict[str, object]:
        name = "file name as listed in depth.txt" if self.layout == "tum" else "file name"
        rec: dict[str, object] = {
            "folder": str(self.path),
            "count": self.n_frames,
            "first": self.names[0],
            "last": self.names[-1],
            "sha256": self._sha256,
            "sha256_of": f"the lines '<{name}> <sha256 of the file>\\n' in frame order",
        }
        if self.layout == "tum":
            rec["list"] = TUM_DEPTH_LIST
        return rec

    def inputs(self) -> list[Path]:
        return [self.path / TUM_DEPTH_LIST] if self.layout == "tum" else []

    def settings(self) -> dict[str, object]:
        out: dict[str, object] = {"depth_units_per_metre": self.units_per_metre}
        if self.layout == "tum":
            out["depth_list"] = TUM_DEPTH_LIST
        return out


class _TumFrames(_PngFrames):
    """The frames of a TUM RGB-D folder: a PNG list with timestamps."""

    def __init__(self, path: Path, listed: list[TumFrame], units_per_metre: float) -> None:
        super().__init__(
            "tum",
            path,
            [f.path for f in listed],
            [f.name for f in listed],
            np.arange(len(listed), dtype=np.int64),
            units_per_metre,
        )
        self.frame_times_s, self.fps = _tum_times(path / TUM_DEPTH_LIST, listed)
        self.first_timestamp_s = listed[0].timestamp_s

    def settings(self) -> dict[str, object]:
        return {**super().settings(), "first_timestamp_s": self.first_timestamp_s}


class _NpyFrames(FrameSource):
    """The frames of a (F, H, W) array of a .npy (memory-mapped) or .npz file."""

    def __init__(self, path: Path, array: NDArray[Any], key: str | None, units: NpyUnits):
        self.layout = "npy"
        self.path = path
        self.array = array
        self.key = key
        self.units: NpyUnits = units
        self.units_per_metre = 1.0 if units == "m" else 1000.0
        self.source_frame = np.arange(array.shape[0], dtype=np.int64)
        self._largest = 0.0

    def check(self, camera: Camera, intrinsics: Path) -> None:
        h, w = int(self.array.shape[1]), int(self.array.shape[2])
        swapped = (h, w) == (camera.width, camera.height)
        hint = " (is the stack (F, W, H)? it must be (F, H, W))" if swapped else ""
        _check_frame_size(self.path, (w, h), camera, intrinsics, hint)

    def frame_m(self, k: int) -> Float32Array:
        return _stack_frame_m(self.path, np.asarray(self.array[k]), self.units, frame=k)

    def stream_m(self) -> Iterator[Float32Array]:
        for k in range(self.n_frames):
            raw = np.asarray(self.array[k])
            out = _stack_frame_m(self.path, raw, self.units, frame=k)
            if raw.size:
                self._largest = max(self._largest, float(raw.max()))
            yield out

    def finish(self) -> None:
        if self.units == "mm" and 0 < self._largest <= MIN_STACK_MAX_MM:
            raise DepthImportError(
                self.path,
                f"the largest depth of the stack is {self._largest:g} mm: is it in metres "
                "(--npy-units m)?",
            )

    def background_m(self, path: Path, camera: Camera, intrinsics: Path) -> Float32Array:
        problem = not_a_file(path, "background file")
        if problem:
            raise DepthImportError(path, problem)
        try:
            with path.open("rb") as fh:
                is_npy = fh.read(6) == _NPY_MAGIC
            arr = np.load(path, allow_pickle=False) if is_npy else None
        except _NUMPY_READ_ERRORS as exc:
            raise DepthImportError(path, f"unreadable .npy file ({_one_line(exc)})") from exc
        if not isinstance(arr, np.ndarray):
            raise DepthImportError(
                path, "the background of a NumPy stack must be a .npy file of shape (H, W)"
            )
        if arr.dtype.kind not in "iuf" or arr.ndim != 2:
            raise DepthImportError(
                path,
                f"array of shape {arr.shape} and dtype {arr.dtype}: a background is (H, W) "
                "integers or floats",
            )
        _check_frame_size(path, (int(arr.shape[1]), int(arr.shape[0])), camera, intrinsics)
        return _stack_frame_m(path, arr, self.units, frame=None)

    def record(self) -> dict[str, object]:
        return {
            "file": str(self.path),
            "key": self.key,
            "count": self.n_frames,
            "shape": [int(n) for n in self.array.shape],
            "dtype": str(self.array.dtype),
            "sha256_of": "the file (inputs)",
        }

    def inputs(self) -> list[Path]:
        return [self.path]

    def settings(self) -> dict[str, object]:
        return {
            "npy_units": self.units,
            "npz_key": self.key,
            "depth_units_per_metre": self.units_per_metre,
        }


def open_frame_source(
    source: str | Path, params: ImportParams, *, exclude: Path | None = None
) -> FrameSource:
    """The frames of an import input, its listing checked.

    Parameters
    ----------
    source : str or Path
        A PNG folder, a TUM RGB-D folder or a NumPy stack (module docstring).
    params : ImportParams
        ``layout`` (else :func:`detect_layout`), ``pattern`` (PNG folders),
        ``depth_scale`` (PNG folders, TUM), ``npy_units`` and ``npz_key`` (stacks).
    exclude : Path, optional
        A file of a PNG folder that is not a frame (the background).

    Raises
    ------
    DepthImportError
        A bad listing (see :func:`find_depth_frames`, :func:`read_tum_depth_list`,
        :func:`open_depth_stack`), an input that is not of the layout asked for, or a
        setting of another layout.
    """
    src = Path(source)
    layout = params.layout if params.layout is not None else detect_layout(src)
    _check_layout_params(src, layout, params)
    if layout == "npy":
        if src.is_dir():
            raise DepthImportError(src, "a folder, not a .npy/.npz stack")
        arr, key = open_depth_stack(src, npz_key=params.npz_key)
        return _NpyFrames(src, arr, key, cast(NpyUnits, params.npy_units))
    if not src.is_dir():
        raise DepthImportError(src, f"not a folder (the {layout} layout is a folder)")
    if layout == "tum":
        scale = params.depth_scale if params.depth_scale is not None else TUM_UNITS_PER_METRE
        return _TumFrames(src, read_tum_depth_list(src), scale)
    frames = find_depth_frames(src, params.pattern)
    if exclude is not None:
        frames = [f for f in frames if f.path.resolve() != exclude.resolve()]
        if not frames:
            raise DepthImportError(src, f"no files matching {params.pattern!r} but the background")
    scale = params.depth_scale if params.depth_scale is not None else UNITS_PER_METRE
    return _PngFrames(
        "png",
        src,
        [f.path for f in frames],
        [f.path.name for f in frames],
        np.asarray([f.number for f in frames], dtype=np.int64),
        scale,
    )


def _check_layout_params(src: Path, layout: Layout, params: ImportParams) -> None:
    """Settings of another layout than the input's are errors, not ignored."""
    what = {"png": "a PNG folder", "tum": "a TUM RGB-D folder", "npy": "a NumPy stack"}[layout]
    if layout == "npy":
        if params.npy_units is None:
            raise DepthImportError(
                src, "a NumPy stack needs the units of its values: --npy-units m or mm"
            )
        if params.depth_scale is not None:
            raise DepthImportError(
                src, "--depth-scale is for PNG frames; a NumPy stack's units are --npy-units"
            )
        return
    if params.npy_units is not None or params.npz_key is not None:
        flag = "--npy-units" if params.npy_units is not None else "--npz-key"
        raise DepthImportError(src, f"{flag} is for NumPy stacks, and this is {what}")
    if layout == "tum" and params.pattern != _DEFAULT_PATTERN:
        raise DepthImportError(
            src, f"--pattern is for PNG folders; {what} lists its frames in {TUM_DEPTH_LIST}"
        )


# --------------------------------------------------------------------------- import


def _check_frame_size(
    path: Path, size: tuple[int, int], camera: Camera, intrinsics: Path, hint: str = ""
) -> None:
    """``size`` (width, height) is the camera's; else an error ending in ``hint``."""
    w, h = size
    if (w, h) != (camera.width, camera.height):
        raise DepthImportError(
            path,
            f"frame size {w}x{h} does not match the intrinsics' {camera.width}x{camera.height} "
            f"({intrinsics}){hint}",
        )


def import_depth(
    source: str | Path,
    intrinsics_path: str | Path,
    out_path: str | Path,
    *,
    background_path: str | Path | None = None,
    markers_path: str | Path | None = None,
    params: ImportParams | None = None,
    command: str | None = None,
    progress: Progress | None = None,
) -> Sequence:
    """Convert a recorded depth stream into a sequence file.

    Everything that can be checked without the frames' values (the listing, every PNG
    header, a stack's shape and dtype, the intrinsics, the markers, the background) is
    checked before anything is written; the frames are then read one at a time, checked
    and streamed into the file, which is written atomically: a frame found bad on the way
    leaves no file.

    Parameters
    ----------
    source : str or Path
        A folder of 16-bit PNG frames (see :func:`find_depth_frames`), a TUM RGB-D folder
        (see :func:`read_tum_depth_list`) or a ``.npy``/``.npz`` stack (see
        :func:`open_depth_stack`); the layout is ``params.layout`` or detected
        (:func:`detect_layout`).
    intrinsics_path : str or Path
        Camera intrinsics JSON (see :func:`read_intrinsics`).
    out_path : str or Path
        The sequence file to write (HDF5).
    background_path : str or Path, optional
        The scene without the actor, in the input's layout: a 16-bit PNG of the frames'
        scale (PNG folder, TUM), or a (H, W) ``.npy`` array in the stack's units.  Without
        it, the per-pixel maximum over the first ``params.background_frames`` frames.
    markers_path : str or Path, optional
        Marker CSV (see :func:`read_marker_csv`); gives ground-truth markers.  Its
        ``frame`` column names the frames' ``source_frame``.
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
        A bad input (frames, listing, stack, background, intrinsics or marker file), or a
        setting of another layout; one line naming the file, the line or frame, and what
        is wrong.
    """
    prm = params if params is not None else ImportParams()
    src = Path(source)
    intr = Path(intrinsics_path)
    bg_file = Path(background_path) if background_path is not None else None
    frames = open_frame_source(src, prm, exclude=bg_file)
    default_fps = frames.fps if frames.fps is not None else DEFAULT_FPS
    camera = read_intrinsics(intr, fps=prm.fps, depth_kind=prm.depth_kind, default_fps=default_fps)
    frames.check(camera, intr)
    numbers = frames.source_frame.tolist()
    markers = read_marker_csv(markers_path, numbers) if markers_path is not None else None
    background, n_bg = _background(bg_file, frames, prm, camera, intr)
    default_name = src.resolve().stem if frames.layout == "npy" else src.resolve().name
    name = prm.name if prm.name is not None else (default_name or "sequence")
    if name_problem(name) is not None:  # e.g. a stack named ".npy"
        name = "sequence"
    settings = _import_settings(
        frames, intr, bg_file, n_bg, markers_path, camera=camera, name=name, params=prm
    )
    inputs = [intr, *([bg_file] if bg_file is not None else [])]
    if markers_path is not None:
        inputs.append(Path(markers_path))
    inputs.extend(frames.inputs())
    header_seq = _header(name, camera, background, frames, settings, markers)
    n = frames.n_frames
    # the frames are hashed as they are read, and the provenance (which records the
    # hashes) is set once all frames are in
    with SequenceWriter(out_path, header_seq) as writer:
        for k, depth_m in enumerate(frames.stream_m()):
            writer.write_depth(k, depth_m)
            report(progress, "import depth frames", k + 1, n)
        frames.finish()
        prov = make_provenance(
            command=command, config=settings, inputs=inputs, extra={"frames": frames.record()}
        )
        writer.set_provenance(prov)
    return replace(header_seq, provenance=prov)


def _header(
    name: str,
    camera: Camera,
    background: Float32Array,
    frames: FrameSource,
    settings: dict[str, object],
    markers: MarkerTrack | None,
) -> Sequence:
    """The imported sequence without its frames and provenance."""
    times = frames.frame_times_s
    if times is None:
        times = np.arange(frames.n_frames, dtype=np.float64) / camera.fps
    return Sequence(
        name=name,
        camera=camera,
        depth_m=None,
        background_m=background,
        frame_times_s=times,
        source_files=(str(frames.path),),
        source_frame=frames.source_frame,
        origin="imported",
        synth_config=settings,
        provenance={},  # set once the frames are read and hashed
        markers_cam=None if markers is None else markers.positions_cam,
        marker_visible=None if markers is None else markers.visible,
        marker_vertex=None if markers is None else markers.vertex,
        marker_names=None if markers is None else markers.names,
    )


def _background(
    bg_file: Path | None,
    frames: FrameSource,
    prm: ImportParams,
    camera: Camera,
    intrinsics: Path,
) -> tuple[Float32Array, int | None]:
    """The background, metres, and the number of frames it is the maximum of (or None)."""
    if bg_file is not None:
        return frames.background_m(bg_file, camera, intrinsics), None
    # the maximum of the metres is the metres of the maximum: the conversion is monotone
    n_bg = min(prm.background_frames, frames.n_frames)
    bg = np.zeros(camera.shape, dtype=np.float32)
    for k in range(n_bg):
        np.maximum(bg, frames.frame_m(k), out=bg)
    return bg, n_bg


def _import_settings(
    frames: FrameSource,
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
        "layout": frames.layout,
        "source": str(frames.path),
        **({"pattern": params.pattern} if frames.layout == "png" else {}),
        **frames.settings(),
        "intrinsics": str(intrinsics),
        "background": (
            {"method": "file", "file": str(bg_file)}
            if bg_file is not None
            else {"method": "per-pixel maximum of the first frames", "frames": n_bg}
        ),
        "markers": None if markers_path is None else str(markers_path),
        "fps": camera.fps,
        "frame_times": "timestamps" if frames.frame_times_s is not None else "k / fps",
        "depth_kind": camera.depth_kind,
        "name": name,
        "params": asdict(params),
    }


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        raise DepthImportError(path, f"cannot read the file ({exc.strerror})") from exc
