"""Benchmark sequences: depth frames, background, camera and ground truth in one HDF5 file.

A sequence is what the tracker runs on and what the evaluation compares against: the
depth frames of one recording (synthetic, ``posetrack synth``; or real, ``posetrack
import``), the scene without the actor, the camera, and, when known, the ground truth
(markers, joints, pose θ).  The file layout is documented in ``datasets/FORMAT.md``
("Benchmark sequence").

Reading validates the whole file except the depth values in :class:`SequenceReader`'s
constructor; the depth frames are validated (finite, not negative) block by block as
they are read, so a long sequence can be streamed without loading it
(:meth:`SequenceReader.iter_depth`, :func:`iter_depth`).  Every failure is a
:class:`~posetrack.errors.SequenceError` with a one-line message naming the file, what
is wrong and, where there is one, the frame (0-based index in the file).

Writing is atomic (temporary file, then rename) and deterministic: the same content
gives a byte-identical file (no time stamps, fixed HDF5 format bounds, fixed order of
writes).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import math
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Literal, cast

import h5py
import numpy as np
from numpy.typing import ArrayLike, NDArray

from posetrack.body.skeleton import JOINT_NAMES, N_DOF, N_JOINTS, BodyShape, dof_names
from posetrack.camera import Camera
from posetrack.errors import ConfigError, SequenceError
from posetrack.io.atomic import atomic_path
from posetrack.io.files import not_a_file
from posetrack.provenance import provenance_json

__all__ = [
    "CAMERA_FRAME",
    "KIND",
    "MAX_ABS_VALUE",
    "SCHEMA_VERSION",
    "Origin",
    "Sequence",
    "SequenceReader",
    "SequenceWriter",
    "body_mesh_vertex_count",
    "iter_depth",
    "name_problem",
    "one_line",
    "open_failure",
    "read_sequence",
    "write_sequence",
]

Float32Array = NDArray[np.float32]
FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]
Origin = Literal["synthetic", "imported"]

SCHEMA_VERSION = 1
KIND = "posetrack-sequence"
#: The camera-frame convention, stored in the file's ``camera_frame`` attribute.
CAMERA_FRAME = (
    "metres, right-handed: x right, y down, z forward (optical axis), origin at the centre "
    "of projection; pixel (u, v) = (column, row), 0-based, looks along "
    "((u - cx)/fx, (v - cy)/fy, 1)"
)

# HDF5 format bounds: fixed, so that the bytes do not depend on library defaults
_LIBVER = ("v110", "v110")
_GZIP_LEVEL = 4
# the ground-truth datasets a synthetic sequence must carry
_GT_FIELDS = (
    "markers_cam",
    "marker_visible",
    "marker_vertex",
    "marker_names",
    "joints_cam",
    "theta",
    "camera_rotation",
    "camera_translation_m",
)
_ROTATION_TOL = 1e-6
#: Largest magnitude of a depth, background, marker, joint or camera-translation value
#: (metres) or of a θ value a sequence file may hold.
MAX_ABS_VALUE = 1e3


@dataclass(frozen=True, eq=False)
class Sequence:
    """One benchmark sequence: depth frames, background, camera and ground truth.

    Arrays are converted to the documented dtypes on construction; shapes are checked
    (``ValueError`` on a mismatch, which is a programming error, not bad input).

    Attributes
    ----------
    name : str
        Sequence name (non-empty).
    camera : Camera
        Intrinsics, frame rate and depth kind (``camera.depth_kind``) of the frames.
    depth_m : (F, H, W) float32 or None
        Depth frames, metres, in ``camera.depth_kind``; 0 where the sensor returned
        nothing.  ``None`` when read with ``load_depth=False`` (stream the frames with
        :class:`SequenceReader` instead).
    background_m : (H, W) float32
        The scene without the actor, metres, same depth kind; 0 = no return.
    frame_times_s : (F,) float64
        Time of each frame, seconds, strictly increasing (usually ``k / fps``).
    source_files : tuple of str
        The motion file(s) the frames were made from (``posetrack synth``), or the
        depth-frame folder (``posetrack import``); at least one.
    source_frame : (F,) int64
        Frame number of each frame in its source (motion-file frame; for imports the
        number in the PNG file name).
    source_file_index : (F,) int64, optional
        Index into ``source_files`` of each frame's source; ``None`` = all from the first.
    origin : {"synthetic", "imported"}
        How the sequence was made.  Only imported sequences may lack ground truth.
    body_shape : BodyShape or None
        The actor's body shape (synthetic sequences); ``None`` when unknown.
    synth_config : dict
        Every simulator setting and the seed (synthetic), or the import settings.
    provenance : dict
        Command line, configuration, version and input hashes
        (:func:`posetrack.provenance.make_provenance`).
    markers_cam : (F, M, 3) float64 or None
        Ground-truth marker positions, metres, camera frame.  Finite wherever the marker
        is visible; may be NaN where it is not (unknown position in an import).
    marker_visible : (F, M) bool or None
        Whether each marker is seen (synthetic: not occluded; imported: present in the
        marker file).
    marker_vertex : (M,) int64 or None
        The body-model mesh vertex each marker belongs to, ``-1`` if none (imports).
    marker_names : tuple of str, length M, or None
    joints_cam : (F, 20, 3) float64 or None
        Ground-truth joint positions (``JOINT_NAMES`` order), metres, camera frame.
    theta : (F, 42) float64 or None
        Ground-truth pose vector θ in the world (body-model) frame.
    camera_rotation : (3, 3) float64 or None
        World→camera rotation: ``p_cam = camera_rotation @ p_world + camera_translation_m``.
    camera_translation_m : (3,) float64 or None
        World→camera translation, metres.

    Markers (the four ``marker*`` fields) are all given or all ``None``; likewise the
    two camera-transform fields.
    """

    name: str
    camera: Camera
    depth_m: Float32Array | None
    background_m: Float32Array
    frame_times_s: FloatArray
    source_files: tuple[str, ...]
    source_frame: IntArray
    source_file_index: IntArray | None = None
    origin: Origin = "synthetic"
    body_shape: BodyShape | None = None
    synth_config: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)
    markers_cam: FloatArray | None = None
    marker_visible: BoolArray | None = None
    marker_vertex: IntArray | None = None
    marker_names: tuple[str, ...] | None = None
    joints_cam: FloatArray | None = None
    theta: FloatArray | None = None
    camera_rotation: FloatArray | None = None
    camera_translation_m: FloatArray | None = None

    def __post_init__(self) -> None:
        h, w = self.camera.shape
        put = object.__setattr__
        if not isinstance(self.name, str) or name_problem(self.name) is not None:
            raise ValueError(
                f"Sequence.name must be a non-empty string that is a file name, got {self.name!r}"
            )
        if self.origin not in ("synthetic", "imported"):
            raise ValueError(
                f"Sequence.origin must be 'synthetic' or 'imported', got {self.origin!r}"
            )
        t = _coerce("frame_times_s", self.frame_times_s, np.float64, (None,))
        n = t.shape[0]
        if n < 1:
            raise ValueError("a sequence needs at least one frame")
        put(self, "frame_times_s", t)
        if self.depth_m is not None:
            put(self, "depth_m", _coerce("depth_m", self.depth_m, np.float32, (n, h, w)))
        put(self, "background_m", _coerce("background_m", self.background_m, np.float32, (h, w)))
        put(self, "source_frame", _coerce("source_frame", self.source_frame, np.int64, (n,)))
        files = tuple(str(f) for f in self.source_files)
        if not files:
            raise ValueError("Sequence.source_files needs at least one entry")
        put(self, "source_files", files)
        if self.source_file_index is None:
            idx = np.zeros(n, dtype=np.int64)
        else:
            idx = _coerce("source_file_index", self.source_file_index, np.int64, (n,))
            if idx.size and (idx.min() < 0 or idx.max() >= len(files)):
                raise ValueError("Sequence.source_file_index is outside source_files")
        put(self, "source_file_index", idx)
        put(self, "synth_config", dict(self.synth_config))
        put(self, "provenance", dict(self.provenance))

        mk = (self.markers_cam, self.marker_visible, self.marker_vertex, self.marker_names)
        if any(x is not None for x in mk) and any(x is None for x in mk):
            raise ValueError(
                "markers_cam, marker_visible, marker_vertex and marker_names go together"
            )
        if self.markers_cam is not None and self.marker_names is not None:
            markers = _coerce("markers_cam", self.markers_cam, np.float64, (n, None, 3))
            m = markers.shape[1]
            if m < 1:
                raise ValueError("markers are given but there are none (M = 0)")
            put(self, "markers_cam", markers)
            put(
                self,
                "marker_visible",
                _coerce("marker_visible", self.marker_visible, np.bool_, (n, m)),
            )
            put(self, "marker_vertex", _coerce("marker_vertex", self.marker_vertex, np.int64, (m,)))
            names = tuple(str(s) for s in self.marker_names)
            if len(names) != m:
                raise ValueError(f"{len(names)} marker_names for {m} markers")
            put(self, "marker_names", names)
        if self.joints_cam is not None:
            put(
                self,
                "joints_cam",
                _coerce("joints_cam", self.joints_cam, np.float64, (n, N_JOINTS, 3)),
            )
        if self.theta is not None:
            put(self, "theta", _coerce("theta", self.theta, np.float64, (n, N_DOF)))
        if (self.camera_rotation is None) != (self.camera_translation_m is None):
            raise ValueError("camera_rotation and camera_translation_m go together")
        if self.camera_rotation is not None:
            put(
                self,
                "camera_rotation",
                _coerce("camera_rotation", self.camera_rotation, np.float64, (3, 3)),
            )
            put(
                self,
                "camera_translation_m",
                _coerce("camera_translation_m", self.camera_translation_m, np.float64, (3,)),
            )
        if self.origin == "synthetic":
            missing = [f for f in _GT_FIELDS if getattr(self, f) is None]
            if missing:
                raise ValueError(
                    "a synthetic sequence needs all ground truth; missing " + ", ".join(missing)
                )

    @property
    def n_frames(self) -> int:
        """Number of frames F."""
        return int(self.frame_times_s.shape[0])

    @property
    def n_markers(self) -> int:
        """Number of markers M (0 without markers)."""
        return 0 if self.marker_names is None else len(self.marker_names)

    @property
    def has_ground_truth(self) -> bool:
        """Whether ground-truth markers are present (always for synthetic sequences).

        Joints, θ and the camera transform may still be absent in an imported sequence;
        check those fields for ``None``.
        """
        return self.markers_cam is not None

    @property
    def depth_kind(self) -> str:
        """``"radial"`` or ``"z"`` (the camera's)."""
        return self.camera.depth_kind

    @property
    def fps(self) -> float:
        """Frame rate, frames per second (the camera's)."""
        return self.camera.fps


@functools.cache
def body_mesh_vertex_count() -> int:
    """Number of vertices of posetrack's body mesh (the same for every body shape).

    Markers (``marker_vertex``) and end effectors name vertices of this mesh.
    """
    from posetrack.body.mesh import build_mesh
    from posetrack.body.skeleton import default_skeleton

    return build_mesh(default_skeleton()).n_vertices


def name_problem(name: str) -> str | None:
    """Why ``name`` cannot name a sequence (it names the result files), or None."""
    if not name:
        return "is empty"
    if name in (".", "..") or any(c in name for c in "/\\\0"):
        return f"{name[:40]!r} is not a file name (a path separator, NUL, '.' or '..')"
    return None


def _coerce(
    name: str, value: ArrayLike | None, dtype: type[np.generic], shape: tuple[int | None, ...]
) -> NDArray[Any]:
    arr = np.ascontiguousarray(value, dtype=dtype)
    if arr.ndim != len(shape) or any(
        want is not None and got != want for got, want in zip(arr.shape, shape, strict=True)
    ):
        want_s = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"Sequence.{name} has shape {arr.shape}, expected {want_s}")
    return arr


def _first_bad_frame(bad: NDArray[np.bool_]) -> tuple[int, int, int]:
    """(frame, v, u) of the first True in a (F, H, W) mask that has one."""
    k, v, u = np.unravel_index(int(np.argmax(bad)), bad.shape)
    return int(k), int(v), int(u)


def _check_sequence_values(seq: Sequence) -> None:
    """ValueError when a non-depth array of ``seq`` has values no file may hold."""
    bg = seq.background_m
    if not np.isfinite(bg).all():
        raise ValueError("background has NaN or inf")
    if (bg < 0).any() or (bg > MAX_ABS_VALUE).any():
        raise ValueError(f"background has a negative depth or one beyond {MAX_ABS_VALUE:g} m")
    t = seq.frame_times_s
    if not np.isfinite(t).all() or (np.diff(t) <= 0).any():
        raise ValueError("frame_times_s must be finite and strictly increasing")
    if seq.markers_cam is not None and seq.marker_visible is not None:
        bad = seq.marker_visible & ~np.isfinite(seq.markers_cam).all(axis=-1)
        if bad.any():
            raise ValueError(
                f"visible marker with NaN or inf in frame {int(np.argwhere(bad)[0][0])}"
            )
    if seq.marker_vertex is not None and (
        (seq.marker_vertex < -1).any() or (seq.marker_vertex >= body_mesh_vertex_count()).any()
    ):
        raise ValueError("marker_vertex must be -1 or a vertex of the body mesh")
    for name in ("joints_cam", "theta", "camera_rotation", "camera_translation_m"):
        arr = getattr(seq, name)
        if arr is not None and not np.isfinite(arr).all():
            raise ValueError(f"{name} has NaN or inf")
        if arr is not None and (np.abs(arr) > MAX_ABS_VALUE).any():
            raise ValueError(f"{name} has a value beyond {MAX_ABS_VALUE:g}")
    if seq.markers_cam is not None:
        finite = np.nan_to_num(seq.markers_cam, posinf=0.0, neginf=0.0)
        if (np.abs(finite) > MAX_ABS_VALUE).any():
            raise ValueError(f"markers_cam has a coordinate beyond {MAX_ABS_VALUE:g} m")
    if seq.camera_rotation is not None and not _is_rotation(seq.camera_rotation):
        raise ValueError("camera_rotation is not a rotation matrix")


def _is_rotation(r: FloatArray) -> bool:
    return bool(np.abs(r.T @ r - np.eye(3)).max() < _ROTATION_TOL and np.linalg.det(r) > 0)


def _check_depth_block(depth_m: Float32Array, start: int) -> tuple[str, int] | None:
    """The problem of a (n, H, W) depth block, and the frame, or None."""
    bad = ~np.isfinite(depth_m)
    if bad.any():
        k, v, u = _first_bad_frame(bad)
        return f"depth has NaN or inf at pixel (u={u}, v={v})", start + k
    neg = depth_m < 0
    if neg.any():
        k, v, u = _first_bad_frame(neg)
        value = float(depth_m[k, v, u])
        return f"depth has a negative value ({value:g} m) at pixel (u={u}, v={v})", start + k
    far = depth_m > MAX_ABS_VALUE
    if far.any():
        k, v, u = _first_bad_frame(far)
        value = float(depth_m[k, v, u])
        return (
            f"depth has a value beyond {MAX_ABS_VALUE:g} m ({value:g} m) at pixel (u={u}, v={v})",
            start + k,
        )
    return None


# --------------------------------------------------------------------------- writing


def _ds_opts(**extra: Any) -> dict[str, Any]:
    return {"track_times": False, **extra}


class SequenceWriter:
    """Write a sequence file atomically, streaming the depth frames in blocks.

    Everything but the depth values comes from ``header`` (whose ``depth_m`` may be
    ``None``); the frames are written with :meth:`write_depth`.  The file appears at
    ``path`` only when the ``with`` block ends without an error and every frame has been
    written; otherwise nothing is left behind.

    Parameters
    ----------
    path : str or Path
        The sequence file to write (HDF5).
    header : Sequence
        The sequence's metadata and ground truth; its ``depth_m`` is ignored.

    Examples
    --------
    >>> with SequenceWriter("seq.h5", header) as w:  # doctest: +SKIP
    ...     for k, frame_m in enumerate(frames):
    ...         w.write_depth(k, frame_m)
    """

    def __init__(self, path: str | Path, header: Sequence) -> None:
        self.path = Path(path)
        self.header = header
        self._stack: contextlib.ExitStack | None = None
        self._depth: Any = None
        self._h5: Any = None
        self._written = np.zeros(header.n_frames, dtype=np.bool_)

    def __enter__(self) -> SequenceWriter:
        _check_sequence_values(self.header)
        stack = contextlib.ExitStack()
        try:
            tmp = stack.enter_context(atomic_path(self.path, suffix=".h5.tmp"))
            h5 = stack.enter_context(h5py.File(tmp, "w", libver=_LIBVER, track_order=False))
            self._depth = _write_header(h5, self.header)
            self._h5 = h5
        except BaseException:
            stack.close()
            raise
        self._stack = stack
        return self

    def write_depth(self, start: int, depth_m: ArrayLike) -> None:
        """Write frames ``start, start + 1, ...``.

        Parameters
        ----------
        start : int
            Index of the first frame of the block.
        depth_m : (n, H, W) or (H, W) float
            Depth, metres, in the header's depth kind; finite and not negative.
        """
        if self._stack is None:
            raise RuntimeError("SequenceWriter.write_depth outside its with block")
        block = np.asarray(depth_m, dtype=np.float32)
        if block.ndim == 2:
            block = block[None]
        n_frames = self.header.n_frames
        if block.ndim != 3 or block.shape[1:] != self.header.camera.shape:
            raise ValueError(
                f"depth block has shape {block.shape}, expected (n, {self.header.camera.height}, "
                f"{self.header.camera.width})"
            )
        stop = start + block.shape[0]
        if start < 0 or stop > n_frames:
            raise ValueError(f"frames {start}..{stop - 1} are outside 0..{n_frames - 1}")
        problem = _check_depth_block(block, start)
        if problem is not None:
            raise ValueError(f"frame {problem[1]}: {problem[0]}")
        self._depth[start:stop] = block
        self._written[start:stop] = True

    def set_provenance(self, record: Mapping[str, Any]) -> None:
        """Replace the provenance record (e.g. once the inputs have been hashed)."""
        if self._stack is None:
            raise RuntimeError("SequenceWriter.set_provenance outside its with block")
        self._h5.attrs["provenance"] = provenance_json(record)

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        stack, self._stack = self._stack, None
        if stack is None:
            return
        if exc_type is None and not self._written.all():
            first = int(np.argmin(self._written))
            err = ValueError(
                f"{int((~self._written).sum())} depth frames were not written (first: {first})"
            )
            stack.__exit__(ValueError, err, err.__traceback__)
            raise err
        stack.__exit__(exc_type, exc, tb)


def _write_header(h5: Any, seq: Sequence) -> Any:
    """Write attributes and every dataset but the depth values; return the depth dataset."""
    cam = seq.camera
    n, (h, w) = seq.n_frames, cam.shape
    a = h5.attrs
    a["kind"] = KIND
    a["schema_version"] = SCHEMA_VERSION
    a["name"] = seq.name
    a["origin"] = seq.origin
    a["depth_kind"] = cam.depth_kind
    a["depth_units"] = "m"
    a["camera_name"] = cam.name
    a["camera_frame"] = CAMERA_FRAME
    a["fx"] = float(cam.fx)
    a["fy"] = float(cam.fy)
    a["cx"] = float(cam.cx)
    a["cy"] = float(cam.cy)
    a["width"] = int(cam.width)
    a["height"] = int(cam.height)
    a["fps"] = float(cam.fps)
    shape = None if seq.body_shape is None else dataclasses.asdict(seq.body_shape)
    a["body_shape"] = json.dumps(shape, sort_keys=True)
    a["source_file"] = json.dumps(list(seq.source_files))
    if seq.joints_cam is not None:
        a["joint_names"] = json.dumps(list(JOINT_NAMES))
    if seq.theta is not None:
        a["dof_names"] = json.dumps(list(dof_names()))
    a["synth_config"] = provenance_json(seq.synth_config)
    a["provenance"] = provenance_json(seq.provenance)

    gz = {"compression": "gzip", "compression_opts": _GZIP_LEVEL, "shuffle": True}
    depth = h5.create_dataset(
        "depth",
        shape=(n, h, w),
        dtype=np.float32,
        chunks=(1, h, w),
        fillvalue=0.0,
        **_ds_opts(**gz),
    )
    h5.create_dataset("background", data=seq.background_m, chunks=(h, w), **_ds_opts(**gz))
    h5.create_dataset("frame_times_s", data=seq.frame_times_s, **_ds_opts())
    h5.create_dataset("source_frame", data=seq.source_frame, **_ds_opts())
    h5.create_dataset("source_file_index", data=seq.source_file_index, **_ds_opts())
    if seq.markers_cam is not None and seq.marker_names is not None:
        h5.create_dataset("markers", data=seq.markers_cam, **_ds_opts(**gz))
        h5.create_dataset("marker_visible", data=seq.marker_visible, **_ds_opts(**gz))
        h5.create_dataset("marker_vertex", data=seq.marker_vertex, **_ds_opts())
        h5.create_dataset(
            "marker_names",
            data=np.array(seq.marker_names, dtype=object),
            dtype=h5py.string_dtype("utf-8"),
            **_ds_opts(),
        )
    if seq.joints_cam is not None:
        h5.create_dataset("joints", data=seq.joints_cam, **_ds_opts(**gz))
    if seq.theta is not None:
        h5.create_dataset("theta", data=seq.theta, **_ds_opts(**gz))
    if seq.camera_rotation is not None:
        h5.create_dataset("camera_rotation", data=seq.camera_rotation, **_ds_opts())
        h5.create_dataset("camera_translation", data=seq.camera_translation_m, **_ds_opts())
    return depth


def write_sequence(seq: Sequence, path: str | Path) -> None:
    """Write ``seq`` (with its depth frames) to an HDF5 file, atomically.

    The same content always gives the same bytes.

    Raises
    ------
    ValueError
        ``seq.depth_m`` is ``None``, or an array holds values no sequence file may
        (NaN or negative depth, a visible marker without a position, ...).
    """
    if seq.depth_m is None:
        raise ValueError("the sequence has no depth frames loaded (read with load_depth=True)")
    with SequenceWriter(path, seq) as w:
        w.write_depth(0, seq.depth_m)


# --------------------------------------------------------------------------- reading


def one_line(exc: BaseException) -> str:
    """The message of an exception on one line (its type name when it has none)."""
    return " ".join(str(exc).split()) or type(exc).__name__


def open_failure(exc: OSError) -> str:
    """What ``h5py.File`` failing to open a file means, in one line."""
    text = one_line(exc)
    m = re.search(r"truncated file: eof = (\d+).*?stored_eof = (\d+)", text)
    if m:
        return (
            f"not a readable HDF5 file: truncated ({m.group(1)} of {m.group(2)} bytes; "
            "was it fully written or copied?)"
        )
    if "signature" in text:
        return "not a readable HDF5 file (no HDF5 signature)"
    return f"not a readable HDF5 file ({text})"


_DTYPES: dict[str, tuple[str, int]] = {
    "float32": ("f", 4),
    "float64": ("f", 8),
    "int64": ("i", 8),
    "bool": ("b", 1),
}


class SequenceReader:
    """An open sequence file: validated metadata, and depth frames read on demand.

    The constructor reads and validates everything except the depth values; the depth
    frames are validated as they are read.  Use it as a context manager.

    Parameters
    ----------
    path : str or Path
        The sequence file.

    Attributes
    ----------
    path : Path
    sequence : Sequence
        The sequence without depth frames (``depth_m`` is ``None``).

    Raises
    ------
    SequenceError
        The file is missing, not HDF5 or truncated, of another kind or schema version, or
        a dataset or attribute is missing, misshapen, of the wrong dtype or holds values
        it may not; the message names the file and what (and the frame, if there is one).

    Examples
    --------
    >>> with SequenceReader("seq.h5") as r:  # doctest: +SKIP
    ...     for start, block in r.iter_depth(64):
    ...         track(block)  # (n, H, W) float32, metres
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        problem = not_a_file(self.path, "sequence file")
        if problem:
            raise SequenceError(self.path, problem)
        try:
            self._h5: Any = h5py.File(self.path, "r")
        except OSError as exc:
            raise SequenceError(self.path, open_failure(exc)) from exc
        try:
            self.sequence = self._read_header()
        except SequenceError:
            self._h5.close()
            raise
        except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
            self._h5.close()
            raise SequenceError(self.path, f"damaged file ({one_line(exc)})") from exc

    # -- context manager
    def __enter__(self) -> SequenceReader:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Close the file."""
        self._h5.close()

    @property
    def n_frames(self) -> int:
        """Number of frames F."""
        return self.sequence.n_frames

    # -- depth
    def read_depth(self, start: int = 0, stop: int | None = None) -> Float32Array:
        """Depth frames ``start`` to ``stop − 1``, validated.

        Returns
        -------
        (n, H, W) float32
            Metres, in ``sequence.camera.depth_kind``; 0 = no return.
        """
        n = self.n_frames
        stop = n if stop is None else stop
        if not 0 <= start < stop <= n:
            raise ValueError(f"frame range {start}..{stop} is outside 0..{n}")
        try:
            block: Float32Array = np.asarray(self._h5["depth"][start:stop], dtype=np.float32)
        except (OSError, ValueError, RuntimeError, KeyError) as exc:
            if stop - start == 1:
                msg, frame = f"cannot read the depth frame ({one_line(exc)})", start
            else:
                msg, frame = (
                    f"cannot read depth frames {start}..{stop - 1} ({one_line(exc)})",
                    None,
                )
            raise SequenceError(self.path, msg, frame=frame) from exc
        problem = _check_depth_block(block, start)
        if problem is not None:
            raise SequenceError(self.path, problem[0], frame=problem[1])
        return block

    def read_frame(self, k: int) -> Float32Array:
        """Depth frame ``k``, (H, W) float32, metres, validated."""
        frame: Float32Array = self.read_depth(k, k + 1)[0]
        return frame

    def iter_depth(self, chunk: int = 64) -> Iterator[tuple[int, Float32Array]]:
        """Stream the depth frames in blocks of ``chunk`` frames.

        Yields
        ------
        start : int
            Index of the block's first frame.
        depth_m : (n, H, W) float32
            ``n <= chunk`` validated frames, metres.
        """
        if chunk < 1:
            raise ValueError(f"chunk must be >= 1, got {chunk}")
        for start in range(0, self.n_frames, chunk):
            yield start, self.read_depth(start, min(start + chunk, self.n_frames))

    # -- validation of everything else
    def _fail(self, message: str, frame: int | None = None) -> SequenceError:
        return SequenceError(self.path, message, frame=frame)

    def _attr(self, name: str) -> Any:
        if name not in self._h5.attrs:
            raise self._fail(f"missing attribute '{name}'")
        value = self._h5.attrs[name]
        if isinstance(value, np.ndarray) and value.shape == ():
            value = value[()]
        if isinstance(value, bytes):
            value = value.decode("utf-8")
        return value

    def _attr_str(self, name: str) -> str:
        value = self._attr(name)
        if not isinstance(value, str):
            raise self._fail(f"attribute '{name}' is not a string")
        return value

    def _attr_float(self, name: str) -> float:
        value = self._attr(name)
        if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.number):
            raise self._fail(f"attribute '{name}' is not a number")
        out = float(value)
        if not math.isfinite(out):
            raise self._fail(f"attribute '{name}' is not finite")
        return out

    def _attr_int(self, name: str) -> int:
        value = self._attr_float(name)
        if value != int(value):
            raise self._fail(f"attribute '{name}' is not an integer")
        return int(value)

    def _attr_json(self, name: str) -> Any:
        text = self._attr_str(name)
        try:
            return json.loads(text)
        except json.JSONDecodeError as exc:
            raise self._fail(f"attribute '{name}' is not valid JSON ({exc.msg})") from exc

    def _dataset(self, name: str, shape: tuple[tuple[str, int | None], ...], dtype: str) -> Any:
        if name not in self._h5:
            raise self._fail(f"missing dataset '{name}'")
        ds = self._h5[name]
        if not isinstance(ds, h5py.Dataset):
            raise self._fail(f"'{name}' is not a dataset")
        if len(ds.shape) != len(shape) or any(
            want is not None and got != want for got, (_, want) in zip(ds.shape, shape, strict=True)
        ):
            want_s = ", ".join(
                lbl if v is None else (f"{lbl}={v}" if lbl else str(v)) for lbl, v in shape
            )
            raise self._fail(f"dataset '{name}' has shape {ds.shape}, expected ({want_s})")
        if dtype == "str":
            ok = h5py.check_string_dtype(ds.dtype) is not None
        else:
            kind, size = _DTYPES[dtype]
            ok = ds.dtype.kind == kind and ds.dtype.itemsize == size
        if not ok:
            raise self._fail(f"dataset '{name}' has dtype {ds.dtype}, expected {dtype}")
        return ds

    def _values(
        self, name: str, shape: tuple[tuple[str, int | None], ...], dtype: str
    ) -> NDArray[Any]:
        ds = self._dataset(name, shape, dtype)
        if dtype == "str":
            return np.asarray(ds.asstr()[()], dtype=object)
        np_dtype = {"float32": np.float32, "float64": np.float64, "int64": np.int64}.get(
            dtype, np.bool_
        )
        return np.asarray(ds[()], dtype=np_dtype)

    def _finite(
        self,
        name: str,
        arr: NDArray[Any],
        *,
        per_frame: bool = True,
        max_abs: float | None = MAX_ABS_VALUE,
    ) -> None:
        bad = ~np.isfinite(arr)
        if bad.any():
            frame = int(np.argwhere(bad)[0][0]) if per_frame else None
            raise self._fail(f"{name} has NaN or inf", frame=frame)
        if max_abs is not None:
            big = np.abs(arr) > max_abs
            if big.any():
                frame = int(np.argwhere(big)[0][0]) if per_frame else None
                raise self._fail(f"{name} has a value beyond {max_abs:g}", frame=frame)

    def _read_header(self) -> Sequence:
        h5 = self._h5
        kind = h5.attrs.get("kind")
        if isinstance(kind, bytes):
            kind = kind.decode("utf-8", "replace")
        if kind != KIND:
            what = "missing" if kind is None else f"is {kind!r}"
            raise self._fail(f"not a posetrack sequence (attribute 'kind' {what})")
        ver = self._attr_int("schema_version")
        if ver != SCHEMA_VERSION:
            raise self._fail(
                f"schema_version {ver} is not supported (this posetrack reads {SCHEMA_VERSION})"
            )
        origin = self._attr_str("origin")
        if origin not in ("synthetic", "imported"):
            raise self._fail(
                f"attribute 'origin' is {origin!r}, expected 'synthetic' or 'imported'"
            )
        name = self._attr_str("name")
        problem = name_problem(name)
        if problem is not None:
            raise self._fail(f"attribute 'name' {problem}")

        depth = self._dataset("depth", (("F", None), ("H", None), ("W", None)), "float32")
        n, h, w = (int(x) for x in depth.shape)
        if n < 1 or h < 1 or w < 1:
            raise self._fail(f"dataset 'depth' has shape {depth.shape}: no frames or no pixels")
        depth_kind = self._attr_str("depth_kind")
        if depth_kind not in ("radial", "z"):
            raise self._fail(f"attribute 'depth_kind' is {depth_kind!r}, expected 'radial' or 'z'")
        width, height = self._attr_int("width"), self._attr_int("height")
        if (width, height) != (w, h):
            raise self._fail(
                f"camera attributes say {width}x{height} but the depth frames are {w}x{h}"
            )
        try:
            camera = Camera(
                width=width,
                height=height,
                fx=self._attr_float("fx"),
                fy=self._attr_float("fy"),
                cx=self._attr_float("cx"),
                cy=self._attr_float("cy"),
                fps=self._attr_float("fps"),
                depth_kind=cast(Literal["radial", "z"], depth_kind),
                name=self._attr_str("camera_name"),
            )
        except ConfigError as exc:
            raise self._fail(f"camera attributes: {exc}") from exc
        if "camera_frame" not in h5.attrs:
            raise self._fail("missing attribute 'camera_frame'")

        fh, fw = ("H", h), ("W", w)
        ff = ("F", n)
        background = self._values("background", (fh, fw), "float32")
        self._finite("background", background, per_frame=False)
        if (background < 0).any():
            raise self._fail("background has a negative depth")
        if "frame_times_s" in h5:
            times = self._values("frame_times_s", (ff,), "float64")
            self._finite("frame_times_s", times, max_abs=None)
            if (np.diff(times) <= 0).any():
                k = int(np.argmax(np.diff(times) <= 0)) + 1
                raise self._fail("frame_times_s is not strictly increasing", frame=k)
        else:
            times = np.arange(n, dtype=np.float64) / camera.fps
        source_frame = self._values("source_frame", (ff,), "int64")
        files = self._attr_json("source_file")
        if not isinstance(files, list) or not files or not all(isinstance(f, str) for f in files):
            raise self._fail("attribute 'source_file' is not a non-empty JSON list of strings")
        if "source_file_index" in h5:
            file_index = self._values("source_file_index", (ff,), "int64")
            if file_index.min() < 0 or file_index.max() >= len(files):
                raise self._fail("dataset 'source_file_index' points outside 'source_file'")
        else:
            file_index = np.zeros(n, dtype=np.int64)

        gt: dict[str, Any] = {}
        marker_sets = ("markers", "marker_visible", "marker_vertex", "marker_names")
        present = [x for x in marker_sets if x in h5]
        if present and len(present) < len(marker_sets):
            missing = next(x for x in marker_sets if x not in h5)
            raise self._fail(
                f"missing dataset '{missing}' (markers need all of {', '.join(marker_sets)})"
            )
        if present:
            markers = self._values("markers", (ff, ("M", None), ("", 3)), "float64")
            m = markers.shape[1]
            if m < 1:
                raise self._fail("dataset 'markers' holds no markers (M = 0)")
            fm = ("M", m)
            visible = self._values("marker_visible", (ff, fm), "bool")
            vertex = self._values("marker_vertex", (fm,), "int64")
            names = self._values("marker_names", (fm,), "str")
            bad = visible & ~np.isfinite(markers).all(axis=-1)
            if bad.any():
                k, j = (int(x) for x in np.argwhere(bad)[0])
                raise self._fail(f"visible marker '{names[j]}' has NaN or inf", frame=k)
            big = (np.abs(np.nan_to_num(markers, posinf=0.0, neginf=0.0)) > MAX_ABS_VALUE).any(
                axis=-1
            )
            if big.any():
                k, j = (int(x) for x in np.argwhere(big)[0])
                raise self._fail(
                    f"marker '{names[j]}' has a coordinate beyond {MAX_ABS_VALUE:g} m", frame=k
                )
            if (vertex < -1).any():
                raise self._fail("dataset 'marker_vertex' has a value below -1")
            n_vertices = body_mesh_vertex_count()
            if (vertex >= n_vertices).any():
                raise self._fail(
                    "dataset 'marker_vertex' names a vertex beyond the body mesh "
                    f"(0 to {n_vertices - 1})"
                )
            gt.update(
                markers_cam=markers,
                marker_visible=visible,
                marker_vertex=vertex,
                marker_names=tuple(str(s) for s in names),
            )
        if "joints" in h5:
            if "joint_names" in h5.attrs and self._attr_json("joint_names") != list(JOINT_NAMES):
                raise self._fail("joint_names differ from this posetrack's 20-joint model")
            joints = self._values("joints", (ff, ("", N_JOINTS), ("", 3)), "float64")
            self._finite("joints", joints)
            gt["joints_cam"] = joints
        if "theta" in h5:
            if "dof_names" in h5.attrs and self._attr_json("dof_names") != list(dof_names()):
                raise self._fail("dof_names differ from this posetrack's pose vector")
            theta = self._values("theta", (ff, ("", N_DOF)), "float64")
            self._finite("theta", theta)
            gt["theta"] = theta
        if ("camera_rotation" in h5) != ("camera_translation" in h5):
            missing = "camera_translation" if "camera_rotation" in h5 else "camera_rotation"
            raise self._fail(f"missing dataset '{missing}' (the camera transform needs both)")
        if "camera_rotation" in h5:
            rot = self._values("camera_rotation", (("", 3), ("", 3)), "float64")
            trans = self._values("camera_translation", (("", 3),), "float64")
            self._finite("camera_rotation", rot, per_frame=False)
            self._finite("camera_translation", trans, per_frame=False)
            if not _is_rotation(rot):
                raise self._fail("dataset 'camera_rotation' is not a rotation matrix")
            gt.update(camera_rotation=rot, camera_translation_m=trans)
        if origin == "synthetic":
            need = {
                "markers_cam": "markers",
                "joints_cam": "joints",
                "theta": "theta",
                "camera_rotation": "camera_rotation",
            }
            for key, ds_name in need.items():
                if key not in gt:
                    raise self._fail(
                        f"missing dataset '{ds_name}' (required in a synthetic sequence)"
                    )

        shape_json = self._attr_json("body_shape")
        body_shape: BodyShape | None = None
        if shape_json is not None:
            try:
                body_shape = BodyShape(**shape_json)
            except (TypeError, ValueError) as exc:
                raise self._fail(f"attribute 'body_shape' is not a body shape ({exc})") from exc
        synth_config = self._attr_json("synth_config")
        provenance = self._attr_json("provenance")
        for attr, value in (("synth_config", synth_config), ("provenance", provenance)):
            if not isinstance(value, dict):
                raise self._fail(f"attribute '{attr}' is not a JSON object")
        try:
            return Sequence(
                name=name,
                camera=camera,
                depth_m=None,
                background_m=background,
                frame_times_s=times,
                source_files=tuple(files),
                source_frame=source_frame,
                source_file_index=file_index,
                origin=cast(Origin, origin),
                body_shape=body_shape,
                synth_config=synth_config,
                provenance=provenance,
                **gt,
            )
        except ValueError as exc:  # pragma: no cover - the checks above come first
            raise self._fail(one_line(exc)) from exc


def iter_depth(path: str | Path, chunk: int = 64) -> Iterator[tuple[int, Float32Array]]:
    """Stream the depth frames of a sequence file in validated blocks.

    Parameters
    ----------
    path : str or Path
    chunk : int
        Frames per block.

    Yields
    ------
    start : int
        Index of the block's first frame.
    depth_m : (n, H, W) float32
        ``n <= chunk`` frames, metres.

    Raises
    ------
    SequenceError
        As :class:`SequenceReader`; a NaN, inf or negative depth names its frame.
    """
    with SequenceReader(path) as reader:
        yield from reader.iter_depth(chunk)


def read_sequence(path: str | Path, *, load_depth: bool = True, chunk: int = 64) -> Sequence:
    """Read and validate a sequence file.

    Parameters
    ----------
    path : str or Path
    load_depth : bool
        Read the depth frames too (all of them, into memory).  With ``False``,
        ``depth_m`` is ``None``; stream the frames with :class:`SequenceReader`.
    chunk : int
        Frames read (and validated) at a time.

    Raises
    ------
    SequenceError
        See :class:`SequenceReader`.
    """
    with SequenceReader(path) as reader:
        seq = reader.sequence
        if not load_depth:
            return seq
        h, w = seq.camera.shape
        depth = np.empty((seq.n_frames, h, w), dtype=np.float32)
        for start, block in reader.iter_depth(chunk):
            depth[start : start + block.shape[0]] = block
        return dataclasses.replace(seq, depth_m=depth)
