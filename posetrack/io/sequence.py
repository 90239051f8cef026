"""Benchmark sequences: depth frames, background, camera and ground truth in one HDF5 file.

A sequence is what the tracker runs on and what the evaluation compares against: the
depth frames of one recording (synthetic, ``posetrack synth``; or real, ``posetrack
import``), the scene without the actor, the camera, and, when known, the ground truth
(markers, joints, pose θ).  The file layout is :data:`SEQUENCE_LAYOUT`, documented in
``datasets/FORMAT.md`` ("Benchmark sequence").

The layout is checked once, by :func:`posetrack.io.schema.validate` (a file) and
:func:`posetrack.io.schema.coerce` (a :class:`Sequence` being constructed); the values
(ranges, NaN, vertex indices, a rotation) by :func:`_check_values`, for the reader and
the writer alike.  Reading validates the whole file except the depth values in
:class:`SequenceReader`'s constructor; the depth frames are validated (finite, not
negative) block by block as they are read, so a long sequence can be streamed without
loading it (:meth:`SequenceReader.iter_depth`, :func:`iter_depth`).  Every failure is a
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
from posetrack.io.schema import (
    CheckedFile,
    Dim,
    Fail,
    Layout,
    attribute,
    coerce,
    damaged_as,
    dataset,
    file_error,
    first_bad_value,
    first_true,
    missing_partner,
    one_line,
    open_h5,
    validate,
    value_error,
)
from posetrack.provenance import provenance_json

__all__ = [
    "CAMERA_FRAME",
    "GROUND_TRUTH",
    "KIND",
    "MAX_ABS_VALUE",
    "SCHEMA_VERSION",
    "SEQUENCE_LAYOUT",
    "Origin",
    "Sequence",
    "SequenceReader",
    "SequenceWriter",
    "body_mesh_vertex_count",
    "body_shape_from_json",
    "iter_depth",
    "name_problem",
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
#: The ``condition`` of the datasets a synthetic sequence must hold (with their partners).
GROUND_TRUTH = "ground truth"
_ORIGINS = ("synthetic", "imported")

#: The sequence file, as data (``datasets/FORMAT.md``, "Benchmark sequence").
SEQUENCE_LAYOUT = Layout(
    kind=KIND,
    title="posetrack sequence",
    schema_version=SCHEMA_VERSION,
    dims=(
        Dim("F", "frames"),
        Dim("H", "pixel rows"),
        Dim("W", "pixel columns"),
        Dim("M", "markers"),
    ),
    fields=(
        attribute("kind", "str"),
        attribute("schema_version", "int"),
        attribute("name", "str"),
        attribute("origin", "str"),
        attribute("depth_kind", "str"),
        attribute("depth_units", "str", read=False, unit="m"),
        attribute("fx", "float", unit="px"),
        attribute("fy", "float", unit="px"),
        attribute("cx", "float", unit="px"),
        attribute("cy", "float", unit="px"),
        attribute("width", "int", unit="px"),
        attribute("height", "int", unit="px"),
        attribute("fps", "float", unit="1/s"),
        attribute("camera_name", "str"),
        attribute("camera_frame", "str"),
        attribute("body_shape", "JSON object or null"),
        attribute("source_file", "JSON list of str"),
        attribute("synth_config", "JSON object"),
        attribute("provenance", "JSON object"),
        attribute("joint_names", "JSON list", required=False, condition="with `joints`"),
        attribute("dof_names", "JSON list", required=False, condition="with `theta`"),
        # the first dataset fixes F, H and W
        dataset("depth", ("F", "H", "W"), "float32", unit="m"),
        dataset("background", ("H", "W"), "float32", unit="m"),
        dataset(
            "frame_times_s", ("F",), "float64", unit="s",
            condition="written always; readers fall back to `k / fps`",
        ),
        dataset("source_frame", ("F",), "int64"),
        dataset(
            "source_file_index", ("F",), "int64", condition="written always; absent = all 0"
        ),
        dataset("markers", ("F", "M", 3), "float64", condition=GROUND_TRUTH, unit="m"),
        dataset("marker_visible", ("F", "M"), "bool", together_with="markers"),
        dataset("marker_vertex", ("M",), "int64", together_with="markers"),
        dataset("marker_names", ("M",), "str", together_with="markers"),
        dataset("joints", ("F", N_JOINTS, 3), "float64", condition=GROUND_TRUTH, unit="m"),
        dataset("theta", ("F", N_DOF), "float64", condition=GROUND_TRUTH, unit="m, rad"),
        dataset("camera_rotation", (3, 3), "float64", condition=GROUND_TRUTH),
        dataset("camera_translation", (3,), "float64", together_with="camera_rotation", unit="m"),
    ),
)  # fmt: skip
#: The :class:`Sequence` attribute that holds each dataset.
_ARRAYS = {
    "depth": "depth_m",
    "background": "background_m",
    "frame_times_s": "frame_times_s",
    "source_frame": "source_frame",
    "source_file_index": "source_file_index",
    "markers": "markers_cam",
    "marker_visible": "marker_visible",
    "marker_vertex": "marker_vertex",
    "marker_names": "marker_names",
    "joints": "joints_cam",
    "theta": "theta",
    "camera_rotation": "camera_rotation",
    "camera_translation": "camera_translation_m",
}
# the datasets a synthetic sequence must hold: the ground truth and their partners
_GT = {f.name for f in SEQUENCE_LAYOUT.datasets if f.condition == GROUND_TRUTH}
_GROUND_TRUTH = tuple(
    f.name for f in SEQUENCE_LAYOUT.datasets if f.name in _GT or f.together_with in _GT
)

# HDF5 format bounds: fixed, so that the bytes do not depend on library defaults
_LIBVER = ("v110", "v110")
_GZIP_LEVEL = 4
_ROTATION_TOL = 1e-6
#: Largest magnitude of a depth, background, marker, joint or camera-translation value
#: (metres) or of a θ value a sequence file may hold.
MAX_ABS_VALUE = 1e3


@dataclass(frozen=True, eq=False)
class Sequence:
    """One benchmark sequence: depth frames, background, camera and ground truth.

    Arrays are converted to the dtypes of :data:`SEQUENCE_LAYOUT` on construction and
    their shapes checked against it, with the datasets that go together and the ground
    truth a synthetic sequence needs (``ValueError`` on a mismatch, which is a programming
    error, not bad input).  Their values (NaN, ranges, the source indices) are checked
    when the sequence is written, as when it is read.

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
        if not isinstance(self.name, str) or name_problem(self.name) is not None:
            raise ValueError(
                f"Sequence.name must be a non-empty string that is a file name, got {self.name!r}"
            )
        if self.origin not in _ORIGINS:
            raise ValueError(
                f"Sequence.origin must be 'synthetic' or 'imported', got {self.origin!r}"
            )
        put = object.__setattr__
        h, w = self.camera.shape
        dims = {"H": h, "W": w}
        lay = SEQUENCE_LAYOUT
        given = {ds: getattr(self, a) for ds, a in _ARRAYS.items() if getattr(self, a) is not None}
        for ds in sorted(given, key=lambda d: d != "frame_times_s"):  # F: the frame times
            a = _ARRAYS[ds]
            put(self, a, coerce(lay.field(ds), given[ds], dims, lay, value_error, f"Sequence.{a}"))
        pair = missing_partner(given, SEQUENCE_LAYOUT)
        if pair is not None:
            raise ValueError(
                f"Sequence.{_ARRAYS[pair[0]]} and Sequence.{_ARRAYS[pair[1]]} go together"
            )
        missing = [_ARRAYS[ds] for ds in _GROUND_TRUTH if ds not in given]
        if self.origin == "synthetic" and missing:
            raise ValueError(
                "a synthetic sequence needs all ground truth; missing " + ", ".join(missing)
            )
        files = tuple(str(f) for f in self.source_files)
        if not files:
            raise ValueError("Sequence.source_files needs at least one entry")
        put(self, "source_files", files)
        if self.source_file_index is None:
            put(self, "source_file_index", np.zeros(self.n_frames, dtype=np.int64))
        if self.marker_names is not None:
            put(self, "marker_names", tuple(str(s) for s in self.marker_names))
        put(self, "synth_config", dict(self.synth_config))
        put(self, "provenance", dict(self.provenance))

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


def body_shape_from_json(doc: Mapping[str, Any], fail: Fail) -> BodyShape:
    """The body shape of a ``body_shape`` attribute (a JSON object), through ``fail``."""
    try:
        return BodyShape(**doc)
    except (TypeError, ValueError) as exc:
        raise fail(f"attribute 'body_shape' is not a body shape ({one_line(exc)})") from exc


# --------------------------------------------------------------------------- values


def _check_values(seq: Sequence, fail: Fail) -> None:
    """Refuse, through ``fail``, a non-depth value of ``seq`` that no file may hold.

    The reader and the writer both call it (with a :class:`SequenceError` and a
    ``ValueError``): the background, frame times and source indices, the markers, the
    joints, θ and the camera transform.
    """
    _check_finite("background", seq.background_m, fail, per_frame=False)
    if (seq.background_m < 0).any():
        raise fail("background has a negative depth")
    _check_finite("frame_times_s", seq.frame_times_s, fail, max_abs=None)
    step = first_true(np.diff(seq.frame_times_s) <= 0)
    if step is not None:
        raise fail("frame_times_s is not strictly increasing", frame=step[0] + 1)
    idx = seq.source_file_index
    if idx is not None and (idx.min() < 0 or idx.max() >= len(seq.source_files)):
        raise fail("dataset 'source_file_index' points outside 'source_file'")
    if seq.markers_cam is not None:
        _check_markers(seq, fail)
    if seq.joints_cam is not None:
        _check_finite("joints", seq.joints_cam, fail)
    if seq.theta is not None:
        _check_finite("theta", seq.theta, fail)
    if seq.camera_rotation is not None and seq.camera_translation_m is not None:
        _check_finite("camera_rotation", seq.camera_rotation, fail, per_frame=False)
        _check_finite("camera_translation", seq.camera_translation_m, fail, per_frame=False)
        if not _is_rotation(seq.camera_rotation):
            raise fail("dataset 'camera_rotation' is not a rotation matrix")


def _check_finite(
    name: str,
    arr: NDArray[Any],
    fail: Fail,
    *,
    per_frame: bool = True,
    max_abs: float | None = MAX_ABS_VALUE,
) -> None:
    bad = first_bad_value(arr, max_abs=max_abs)
    if bad is None:
        return
    frame = bad.index[0] if per_frame else None
    if bad.what == "non-finite":
        raise fail(f"{name} has NaN or inf", frame=frame)
    raise fail(f"{name} has a value beyond {max_abs:g}", frame=frame)


def _check_markers(seq: Sequence, fail: Fail) -> None:
    """Visible markers finite, coordinates within range, vertices of the body mesh."""
    markers, visible = seq.markers_cam, seq.marker_visible
    vertex, names = seq.marker_vertex, seq.marker_names
    assert markers is not None and visible is not None
    assert vertex is not None and names is not None
    at = first_true(visible & ~np.isfinite(markers).all(axis=-1))
    if at is not None:
        raise fail(f"visible marker '{names[at[1]]}' has NaN or inf", frame=at[0])
    finite = np.nan_to_num(markers, nan=0.0, posinf=0.0, neginf=0.0)  # not visible: any
    at = first_true((np.abs(finite) > MAX_ABS_VALUE).any(axis=-1))
    if at is not None:
        raise fail(
            f"marker '{names[at[1]]}' has a coordinate beyond {MAX_ABS_VALUE:g} m", frame=at[0]
        )
    if (vertex < -1).any():
        raise fail("dataset 'marker_vertex' has a value below -1")
    n_vertices = body_mesh_vertex_count()
    if (vertex >= n_vertices).any():
        raise fail(
            f"dataset 'marker_vertex' names a vertex beyond the body mesh (0 to {n_vertices - 1})"
        )


def _is_rotation(r: FloatArray) -> bool:
    return bool(np.abs(r.T @ r - np.eye(3)).max() < _ROTATION_TOL and np.linalg.det(r) > 0)


def _check_depth_block(depth_m: Float32Array, start: int) -> tuple[str, int] | None:
    """The problem of a (n, H, W) depth block, and the frame, or None."""
    bad = first_bad_value(depth_m, max_abs=None)
    if bad is not None:
        k, v, u = bad.index
        return f"depth has NaN or inf at pixel (u={u}, v={v})", start + k
    at = first_true(depth_m < 0)
    if at is not None:
        k, v, u = at
        value = float(depth_m[k, v, u])
        return f"depth has a negative value ({value:g} m) at pixel (u={u}, v={v})", start + k
    at = first_true(depth_m > MAX_ABS_VALUE)
    if at is not None:
        k, v, u = at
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
        _check_values(self.header, value_error)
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
        self._fail = file_error(SequenceError, self.path)
        self._h5: h5py.File = open_h5(self.path, "sequence file", SequenceError)
        try:
            with damaged_as(SequenceError, self.path):
                self.sequence = self._read_header()
        except BaseException:
            self._h5.close()
            raise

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
    def _read_header(self) -> Sequence:
        chk = validate(self._h5, SEQUENCE_LAYOUT, self._fail, lazy=("depth",))
        origin = chk.text("origin")
        if origin not in _ORIGINS:
            raise self._fail(
                f"attribute 'origin' is {origin!r}, expected 'synthetic' or 'imported'"
            )
        name = chk.text("name")
        problem = name_problem(name)
        if problem is not None:
            raise self._fail(f"attribute 'name' {problem}")
        missing = next((ds for ds in _GROUND_TRUTH if not chk.has(ds)), None)
        if origin == "synthetic" and missing is not None:
            raise self._fail(f"missing dataset '{missing}' (required in a synthetic sequence)")
        camera = self._camera(chk)
        files = chk.json("source_file")
        if not isinstance(files, list) or not files or not all(isinstance(f, str) for f in files):
            raise self._fail("attribute 'source_file' is not a non-empty JSON list of strings")
        for ds, attr, want, what in (
            ("joints", "joint_names", list(JOINT_NAMES), "20-joint model"),
            ("theta", "dof_names", list(dof_names()), "pose vector"),
        ):
            if chk.has(ds) and chk.has(attr) and chk.json(attr) != want:
                raise self._fail(f"{attr} differ from this posetrack's {what}")
        times = chk.get_array("frame_times_s")
        shape = chk.json("body_shape")  # a JSON object or null
        body_shape = body_shape_from_json(shape, self._fail) if isinstance(shape, dict) else None
        names = chk.get_array("marker_names")
        try:
            seq = Sequence(
                name=name,
                camera=camera,
                depth_m=None,
                background_m=chk.array("background"),
                frame_times_s=(
                    np.arange(chk.dims["F"], dtype=np.float64) / camera.fps
                    if times is None
                    else times
                ),
                source_files=tuple(files),
                source_frame=chk.array("source_frame"),
                source_file_index=chk.get_array("source_file_index"),
                origin=cast(Origin, origin),
                body_shape=body_shape,
                synth_config=chk.json_object("synth_config"),
                provenance=chk.json_object("provenance"),
                markers_cam=chk.get_array("markers"),
                marker_visible=chk.get_array("marker_visible"),
                marker_vertex=chk.get_array("marker_vertex"),
                marker_names=None if names is None else tuple(str(s) for s in names),
                joints_cam=chk.get_array("joints"),
                theta=chk.get_array("theta"),
                camera_rotation=chk.get_array("camera_rotation"),
                camera_translation_m=chk.get_array("camera_translation"),
            )
        except ValueError as exc:  # pragma: no cover - validate() checked the same layout
            raise self._fail(one_line(exc)) from exc
        _check_values(seq, self._fail)
        return seq

    def _camera(self, chk: CheckedFile) -> Camera:
        """The camera of the attributes, of the size of the depth frames."""
        depth_kind = chk.text("depth_kind")
        if depth_kind not in ("radial", "z"):
            raise self._fail(f"attribute 'depth_kind' is {depth_kind!r}, expected 'radial' or 'z'")
        width, height = chk.integer("width"), chk.integer("height")
        w, h = chk.dims["W"], chk.dims["H"]
        if (width, height) != (w, h):
            raise self._fail(
                f"camera attributes say {width}x{height} but the depth frames are {w}x{h}"
            )
        try:
            return Camera(
                width=width,
                height=height,
                fx=chk.number("fx"),
                fy=chk.number("fy"),
                cx=chk.number("cx"),
                cy=chk.number("cy"),
                fps=chk.number("fps"),
                depth_kind=cast(Literal["radial", "z"], depth_kind),
                name=chk.text("camera_name"),
            )
        except ConfigError as exc:
            raise self._fail(f"camera attributes: {exc}") from exc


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
