"""Exporting a tracking result's motion: BVH for animation tools, a CSV table for analysis.

``posetrack export`` (:func:`export_result`) writes one file per result, atomically.

Frames
------
A result (:mod:`posetrack.io.result`) stores its joints in the sequence's **camera
frame** (metres; x right, y down, z forward along the optical axis,
:mod:`posetrack.camera`) and θ in the tracker's world frame ``W``, the camera frame
turned 180° about x (:mod:`posetrack.tracking.frames`).

* The **CSV** keeps the camera frame, as the result stores it: metres, x right, y down,
  z forward.
* The **BVH** is in ``W``: **Y up**, ``p_bvh = diag(1, −1, −1) · p_cam / unit``, that is
  X = the camera's x (right in the image), Y = −y (up), Z = −z (towards the camera): a
  right-handed frame in which a person facing the camera faces +Z (posetrack's heading
  0).  "Up" is the camera's up; it is the vertical only for a level camera.  Lengths in
  centimetres (``units="cm"``, the default, what most BVH tools expect) or metres.

The BVH skeleton
----------------
posetrack's 20-joint chain, written by :func:`posetrack.mocap.bvh_write.bvh_text`
(pivot joints where one joint starts several rotating segments; read back through the
``bvh-posetrack`` joint map).  Rotations are θ's.  The bone lengths and the root
position are taken from the result's *joints*, not from the database: the tracker may
scale the point cloud to the body model (``extra/cloud_scale`` ``s``) and reports joints
``c + (FK(θ) − c) / s`` (``c`` the cloud's centroid), so θ's root translation and the
database's bone lengths are those of the scaled cloud.  A uniform scale leaves every
rotation as it is, so the chain with the measured bone lengths (the median over frames
of ``|p_j − p_parent(j)|``), its root at the reported pelvis and θ's rotations
reproduces the reported joints; :func:`bvh_motion` checks that it does, within
:attr:`ExportParams.max_joint_error_m` in every frame, and refuses a result whose joints
are not the forward kinematics of its θ.

Untracked frames
----------------
The tracker keeps the last tracked pose in a frame without a usable person (and gives
the frames before the first tracked one the first tracked pose); those poses are written
as the result stores them, and the CSV's ``tracked`` column says which frames they are.
Where a result holds no pose for an untracked frame (NaN, which the format allows), the
BVH holds the last frame before it that has one (the first that has one, for leading
frames); the CSV leaves its x, y, z empty.

The CSV
-------
A tidy long table, one row per frame and joint (frames in order, joints in
:data:`~posetrack.body.skeleton.JOINT_NAMES` order), columns
``frame,time_s,joint,x,y,z,tracked``: ``frame`` the 0-based frame of the result (and of
its sequence), ``time_s = frame / fps``, x, y, z in metres written with the shortest
digits that read back to the same float64 (Python's ``repr``), ``tracked`` ``true`` or
``false``.  Comment lines starting with ``#`` come first: the coordinate frame, the
source result file and its SHA-256, the sequence and frame rate, the posetrack version
and the command that made the file.  ``pandas.read_csv(path, comment="#")`` reads it.

The frame rate is the tracked sequence's (found again by
:func:`~posetrack.io.result.locate_sequence`, as ``posetrack render`` finds it; a result
does not record it), unless :attr:`ExportParams.fps` gives it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from posetrack.body.skeleton import (
    JOINT_NAMES,
    N_DOF,
    N_JOINTS,
    PARENTS,
    Skeleton,
    forward_kinematics,
)
from posetrack.camera import FPS_RANGE
from posetrack.errors import ConfigError, OutputError, ResultError
from posetrack.io.atomic import write_text_atomic
from posetrack.io.result import TrackResult, locate_sequence, read_result
from posetrack.io.sequence import read_sequence
from posetrack.mocap.bvh_write import bvh_text
from posetrack.provenance import file_sha256
from posetrack.tracking.frames import cam_to_world, world_to_cam

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
ExportFormat = Literal["bvh", "csv"]
Units = Literal["m", "cm"]

__all__ = [
    "CSV_COLUMNS",
    "EXPORT_FORMATS",
    "UNITS_M",
    "BvhMotion",
    "ExportParams",
    "ExportSummary",
    "bvh_motion",
    "export_format",
    "export_result",
    "hold_missing_poses",
    "joints_csv_text",
    "result_bvh_text",
]

#: The formats, and the file suffix of each.
EXPORT_FORMATS: dict[str, str] = {"bvh": ".bvh", "csv": ".csv"}
#: Metres per length unit of the BVH file.
UNITS_M: dict[str, float] = {"m": 1.0, "cm": 0.01}
#: The CSV's columns, in order.
CSV_COLUMNS = ("frame", "time_s", "joint", "x", "y", "z", "tracked")

#: The CSV's frame, in words (its first comment line after the title).
CSV_FRAME = (
    "camera frame of the sequence, as the result stores it: x right, y down, "
    "z forward (along the optical axis); metres"
)


@dataclass(frozen=True)
class ExportParams:
    """Parameters of ``posetrack export``.

    Attributes
    ----------
    format : {"bvh", "csv"} or None
        The output format; ``None``: from the output file's suffix (``.bvh``, ``.csv``).
    units : {"m", "cm"} or None
        Length unit of a BVH file; ``None``: centimetres.  The CSV is always in metres
        (``"m"`` is accepted for it, ``"cm"`` is not).
    fps : float or None
        Frame rate, frames per second; ``None``: the tracked sequence's.
    max_joint_error_m : float
        Largest distance, metres, that a joint of the BVH chain may lie from the
        result's joint in any frame (the check of :func:`bvh_motion`).
    """

    format: ExportFormat | None = None
    units: Units | None = None
    fps: float | None = None
    max_joint_error_m: float = 1e-3

    def __post_init__(self) -> None:
        if self.format is not None and self.format not in EXPORT_FORMATS:
            raise ConfigError(
                f"export format {self.format!r} is not one of {', '.join(EXPORT_FORMATS)}"
            )
        if self.units is not None and self.units not in UNITS_M:
            raise ConfigError(f"export units {self.units!r} are not one of {', '.join(UNITS_M)}")
        if self.format == "csv" and self.units == "cm":
            raise ConfigError("units 'cm' do not apply: the CSV is always in metres")
        if self.fps is not None and not FPS_RANGE[0] <= self.fps <= FPS_RANGE[1]:
            raise ConfigError(
                f"export fps = {self.fps:g} is outside [{FPS_RANGE[0]:g}, {FPS_RANGE[1]:g}]"
            )
        if not (math.isfinite(self.max_joint_error_m) and self.max_joint_error_m > 0):
            raise ConfigError(
                f"export max_joint_error_m = {self.max_joint_error_m} must be a positive number"
            )


@dataclass(frozen=True)
class ExportSummary:
    """What :func:`export_result` wrote.

    Attributes
    ----------
    path : Path
        The output file.
    format : {"bvh", "csv"}
    n_frames, n_tracked : int
        Frames written, and how many of them were tracked.
    fps : float
        Frame rate of the motion.
    units : {"m", "cm"}
        Length unit of the file.
    max_joint_error_m : float or None
        BVH: the largest distance between a joint of the written chain and the result's
        joint, metres, over all frames (before rounding to the file's digits); ``None``
        for CSV.
    """

    path: Path
    format: ExportFormat
    n_frames: int
    n_tracked: int
    fps: float
    units: Units
    max_joint_error_m: float | None = None


@dataclass(frozen=True, eq=False)
class BvhMotion:
    """posetrack's chain fitted to a result's joints (:func:`bvh_motion`).

    Attributes
    ----------
    theta_w : (F, N_DOF) float64
        Poses in the tracker's world frame ``W``: θ's rotations, root translation at
        the reported pelvis (metres).
    skeleton : Skeleton
        Bone lengths measured from the joints, metres.
    error_m : (F,) float64
        Per frame, the largest distance between a joint of the chain and the reported
        joint, metres.
    """

    theta_w: FloatArray
    skeleton: Skeleton
    error_m: FloatArray


def hold_missing_poses(
    theta: NDArray[np.floating], joints_cam: NDArray[np.floating]
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Fill the frames without a pose with the last one before them that has one.

    A frame has a pose when its θ and its joints are all finite.  Frames before the
    first frame with a pose take that first pose.

    Parameters
    ----------
    theta : (F, N_DOF) float
        Poses, tracker world frame.
    joints_cam : (F, 20, 3) float
        Joints, metres, camera frame.

    Returns
    -------
    theta : (F, N_DOF) float64
    joints_cam : (F, 20, 3) float64
        Copies, filled.
    had_pose : (F,) bool
        Which frames had a pose of their own.

    Raises
    ------
    ValueError
        No frame has a pose.

    Examples
    --------
    >>> th = np.zeros((3, N_DOF)); th[0] = np.nan; th[2, 0] = 1.0
    >>> j = np.zeros((3, N_JOINTS, 3))
    >>> filled, _, had = hold_missing_poses(th, j)
    >>> had.tolist(), filled[:, 0].tolist()
    ([False, True, True], [0.0, 0.0, 1.0])
    """
    th = np.array(theta, dtype=np.float64)
    jc = np.array(joints_cam, dtype=np.float64)
    had: BoolArray = np.asarray(np.isfinite(th).all(axis=1) & np.isfinite(jc).all(axis=(1, 2)))
    if not had.any():
        raise ValueError("no frame has a pose")
    # index of the frame each frame takes its pose from
    src = np.where(had, np.arange(had.size), -1)
    src = np.maximum.accumulate(src)
    src[src < 0] = int(np.flatnonzero(had)[0])
    return th[src], jc[src], had


def bvh_motion(theta: NDArray[np.floating], joints_cam: NDArray[np.floating]) -> BvhMotion:
    """posetrack's chain with θ's rotations that reproduces a result's joints.

    Parameters
    ----------
    theta : (F, N_DOF) float
        Poses, tracker world frame (finite).
    joints_cam : (F, 20, 3) float
        The reported joints, metres, camera frame (finite).

    Returns
    -------
    BvhMotion
        Bone lengths are the median over frames of the distance between each joint and
        its parent; the root translation is the reported pelvis in frame ``W``; the
        module docstring says why this reproduces the joints of a tracked result.

    Raises
    ------
    ValueError
        A bone of length 0 in the joints.

    Examples
    --------
    The chain of a pose, scaled by a half about a point, is the chain of the same
    rotations with half the bone lengths:

    >>> from posetrack.body.skeleton import default_skeleton
    >>> th = np.zeros((1, N_DOF)); th[0, 4] = 0.3
    >>> sk = default_skeleton()
    >>> j_w, _ = forward_kinematics(th, sk)
    >>> m = bvh_motion(th, world_to_cam(0.5 * j_w + 1.0))
    >>> bool(np.allclose(m.skeleton.bone_lengths_m, 0.5 * sk.bone_lengths_m))
    True
    >>> bool(m.error_m.max() < 1e-12)
    True
    """
    th = np.asarray(theta, dtype=np.float64)
    joints_w = cam_to_world(joints_cam)
    parents = np.array(PARENTS[1:])
    bones = np.linalg.norm(joints_w[:, 1:] - joints_w[:, parents], axis=2)  # (F, 19)
    lengths = np.concatenate([[0.0], np.median(bones, axis=0)])
    if not np.all(lengths[1:] > 0):
        j = int(np.flatnonzero(lengths[1:] <= 0)[0]) + 1
        raise ValueError(f"the bone that ends at {JOINT_NAMES[j]} has length 0")
    theta_w = th.copy()
    theta_w[:, 0:3] = joints_w[:, 0]
    skeleton = Skeleton(lengths)
    fk_w, _ = forward_kinematics(theta_w, skeleton)
    error = np.linalg.norm(fk_w - joints_w, axis=2).max(axis=1)
    return BvhMotion(theta_w=theta_w, skeleton=skeleton, error_m=error)


def result_bvh_text(motion: BvhMotion, fps: float, *, units: Units = "cm") -> str:
    """The BVH text of a fitted motion (:func:`bvh_motion`), frame ``W``, Y up.

    Parameters
    ----------
    motion : BvhMotion
    fps : float
        Frame rate.
    units : {"m", "cm"}
        Length unit of the file.

    Returns
    -------
    str
    """
    return bvh_text(motion.theta_w, motion.skeleton, fps, units_m=UNITS_M[units])


def _number(v: float) -> str:
    return "" if math.isnan(v) else repr(v)


def joints_csv_text(
    joints_cam: NDArray[np.floating],
    tracked: NDArray[np.bool_],
    fps: float,
    *,
    comments: SequenceABC[str] = (),
) -> str:
    """The CSV table of a result's joints (module docstring, "The CSV").

    Parameters
    ----------
    joints_cam : (F, 20, 3) float
        Joints, metres, camera frame; NaN is written as an empty field.
    tracked : (F,) bool
    fps : float
        Frame rate (``time_s = frame / fps``).
    comments : sequence of str
        Lines written first, each after ``"# "``.

    Returns
    -------
    str

    Examples
    --------
    >>> j = np.zeros((2, N_JOINTS, 3)); j[1, 0] = (0.1, -0.25, np.nan)
    >>> lines = joints_csv_text(j, np.array([True, False]), 30.0, comments=["hi"]).splitlines()
    >>> lines[:3]
    ['# hi', 'frame,time_s,joint,x,y,z,tracked', '0,0.0,pelvis,0.0,0.0,0.0,true']
    >>> lines[22], len(lines)
    ('1,0.03333333333333333,pelvis,0.1,-0.25,,false', 42)
    """
    jc = np.asarray(joints_cam, dtype=np.float64)
    tr = np.asarray(tracked, dtype=bool)
    lines = [f"# {c}" for c in comments]
    lines.append(",".join(CSV_COLUMNS))
    for k in range(jc.shape[0]):
        head = f"{k},{k / fps!r},"
        flag = "true" if tr[k] else "false"
        for j, name in enumerate(JOINT_NAMES):
            x, y, z = (float(v) for v in jc[k, j])
            lines.append(f"{head}{name},{_number(x)},{_number(y)},{_number(z)},{flag}")
    return "\n".join(lines) + "\n"


def export_format(out_path: str | Path, format: ExportFormat | None = None) -> ExportFormat:
    """The format to write: ``format`` if given, else the one of the file's suffix.

    Raises
    ------
    OutputError
        No format is given and the suffix is neither ``.bvh`` nor ``.csv``.

    Examples
    --------
    >>> export_format("walk.BVH"), export_format("walk.txt", "csv")
    ('bvh', 'csv')
    """
    if format is not None:
        return format
    suffix = Path(out_path).suffix.lower()
    if suffix == ".bvh":
        return "bvh"
    if suffix == ".csv":
        return "csv"
    raise OutputError(
        out_path,
        f"unknown export format {suffix or '(no suffix)'!r}: name a .bvh or .csv file, or "
        "give the format (--format bvh or csv)",
    )


def _sequence_fps(
    result_path: Path, res: TrackResult, search_dirs: SequenceABC[str | Path]
) -> float:
    """The frame rate of the sequence a result was tracked on (its file's camera)."""
    hint = "give the frame rate instead (--fps)"
    try:
        loc = locate_sequence(result_path, res, search_dirs=search_dirs)
    except ResultError as exc:
        raise ResultError(
            result_path, f"{exc.reason}; its frame rate is recorded there: {hint}"
        ) from None
    if loc.changed:
        raise ResultError(result_path, f"{loc.change()}; {hint}")
    seq = read_sequence(loc.path, load_depth=False)
    if seq.n_frames != res.n_frames:
        raise ResultError(
            result_path,
            f"it has {res.n_frames} frames but its sequence {loc.path} has {seq.n_frames}; {hint}",
        )
    return float(seq.fps)


def _csv_comments(
    result_path: Path, res: TrackResult, fps: float, fps_from: str, command: str | None
) -> list[str]:
    from posetrack import __version__

    lines = [
        "posetrack export: joint positions of a tracking result, one row per frame and joint",
        f"coordinate frame: {CSV_FRAME}",
        f"source: {result_path} (sha256 {file_sha256(result_path)})",
        f"sequence: {res.sequence_name} ({res.sequence_file}); mode {res.mode}, "
        f"resolution {res.resolution}",
        f"fps: {fps!r} ({fps_from}); time_s = frame / fps",
        "tracked: false where the frame had no usable person (the tracker kept the previous "
        "pose; x, y, z are empty where the result holds none)",
        f"posetrack version: {__version__}",
    ]
    if command is not None:
        lines.append(f"regenerate: {command}")
    return lines


def export_result(
    result_path: str | Path,
    out_path: str | Path,
    params: ExportParams | None = None,
    *,
    search_dirs: SequenceABC[str | Path] = (),
    command: str | None = None,
) -> ExportSummary:
    """Write a tracking result's motion as BVH or CSV, atomically (module docstring).

    Parameters
    ----------
    result_path : str or Path
        A result file (``posetrack track``); read and validated by
        :func:`~posetrack.io.result.read_result`.
    out_path : str or Path
        The file to write (replaced if it exists).
    params : ExportParams, optional
        Default :class:`ExportParams` ().
    search_dirs : paths
        Folders to look for the tracked sequence in first (for its frame rate).
    command : str, optional
        The command line, recorded in the CSV's comments.

    Returns
    -------
    ExportSummary

    Raises
    ------
    ResultError
        The result file is missing or bad; its sequence (for the frame rate) cannot be
        found, changed since it was tracked, or has another number of frames; no frame
        has a pose; or (BVH) its joints are not the forward kinematics of its θ.
    OutputError
        Unknown format, or the output cannot be written.
    ConfigError
        Bad parameters.
    """
    prm = params if params is not None else ExportParams()
    rp, op = Path(result_path), Path(out_path)
    fmt = export_format(op, prm.format)
    if fmt == "csv" and prm.units == "cm":
        raise ConfigError("units 'cm' do not apply: the CSV is always in metres")
    res = read_result(rp)
    if prm.fps is not None:
        fps, fps_from = float(prm.fps), "given"
    else:
        fps, fps_from = _sequence_fps(rp, res, search_dirs), "the tracked sequence's"
    if fmt == "csv":
        text = joints_csv_text(
            res.joints_cam,
            res.tracked,
            fps,
            comments=_csv_comments(rp, res, fps, fps_from, command),
        )
        write_text_atomic(op, text)
        return ExportSummary(op, "csv", res.n_frames, res.n_tracked, fps, "m")
    units: Units = prm.units if prm.units is not None else "cm"
    motion = _fitted_motion(rp, res, prm.max_joint_error_m)
    write_text_atomic(op, result_bvh_text(motion, fps, units=units))
    return ExportSummary(
        op, "bvh", res.n_frames, res.n_tracked, fps, units, float(motion.error_m.max())
    )


def _fitted_motion(rp: Path, res: TrackResult, max_error_m: float) -> BvhMotion:
    """:func:`bvh_motion` of a result, its failures as :class:`ResultError`."""
    if res.theta.shape[1] != N_DOF or res.joints_cam.shape[1] != N_JOINTS:
        raise AssertionError("read_result checks the shapes")
    try:
        theta, joints, _ = hold_missing_poses(res.theta, res.joints_cam)
    except ValueError:
        raise ResultError(rp, "no frame holds a pose (θ and joints): nothing to export") from None
    try:
        motion = bvh_motion(theta, joints)
    except ValueError as exc:
        raise ResultError(rp, f"its joints cannot be a skeleton: {exc}") from None
    k = int(np.argmax(motion.error_m))
    if motion.error_m[k] > max_error_m:
        fk_w, _ = forward_kinematics(motion.theta_w[k : k + 1], motion.skeleton)
        off = np.linalg.norm(world_to_cam(fk_w[0]) - joints[k], axis=1)
        j = int(np.argmax(off))
        raise ResultError(
            rp,
            f"its joints are not the forward kinematics of its θ: {JOINT_NAMES[j]} is "
            f"{1000 * off[j]:.1f} mm from the chain's (at most {1000 * max_error_m:g} mm): "
            "it cannot be written as BVH (the CSV needs no θ)",
            frame=k,
        )
    return motion
