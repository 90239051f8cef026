"""From a motion-capture file to a :class:`~posetrack.mocap.motion.Motion` on posetrack's model."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from posetrack.body.ik import IKParams, fit_theta, measure_skeleton
from posetrack.body.skeleton import JOINT_NAMES, PARENTS
from posetrack.errors import MocapFormatError
from posetrack.mocap.motion import Motion, SourceMotion
from posetrack.mocap.readers import read_source

__all__ = ["MIN_SEGMENT_M", "MOTION_SUFFIXES", "find_motion_files", "load_motion"]

#: File endings that hold motions (an ASF holds only a skeleton).
MOTION_SUFFIXES = (".amc", ".bvh")
#: Shortest segment of the 20-joint chain a motion may have, metres (median over frames).
MIN_SEGMENT_M = 1e-3


def load_motion(
    path: str | Path,
    *,
    asf_path: str | Path | None = None,
    units_m: float | None = None,
    ik: IKParams | None = None,
) -> Motion:
    """Read a motion file and fit θ on posetrack's 20-joint chain.

    Parameters
    ----------
    path : str or Path
        An ``.amc`` (its ASF is found beside it) or a ``.bvh`` file.
    asf_path : str or Path, optional
        The ASF skeleton of an AMC, when it is not beside it under the usual name.
    units_m : float, optional
        Metres per length unit of the file, overriding the format's own.
    ik : IKParams, optional
        Parameters of the θ fit.

    Returns
    -------
    Motion

    Raises
    ------
    MocapFormatError, SkeletonMapError
        Malformed file, a skeleton that does not map onto the 20 joints, a segment of the
        20-joint chain shorter than :data:`MIN_SEGMENT_M`, or a frame the θ fit cannot
        fit (NaN: degenerate joints).
    """
    src = read_source(
        Path(path), asf_path=None if asf_path is None else Path(asf_path), units_m=units_m
    )
    _check_segments(src)
    skel = measure_skeleton(src.joints_m)
    # A valid motion fits without a floating-point warning; a degenerate one (joints that
    # coincide within a frame) gives NaN, which is reported by frame below.
    with np.errstate(all="ignore"):
        theta, err = fit_theta(src.joints_m, skel, ik)
    bad = ~(np.isfinite(theta).all(axis=1) & np.isfinite(err))
    if bad.any():
        k = int(np.argmax(bad))
        raise MocapFormatError(
            src.path,
            "posetrack's body model cannot be fitted to this frame (its joints are "
            "degenerate: coinciding or collinear hips and spine?)",
            frame=int(src.frame_numbers[k]),
        )
    return Motion(source=src, skeleton=skel, theta=theta, fit_error_m=err)


def _check_segments(src: SourceMotion) -> None:
    """Every segment of the 20-joint chain must have a length (the θ fit divides by it).

    Raises
    ------
    MocapFormatError
        A segment shorter than :data:`MIN_SEGMENT_M` (median over the frames), naming
        the skeleton file and the line of the source bone (ASF) or joint (BVH).
    """
    j = src.joints_m
    par = np.array(PARENTS[1:])
    lengths = np.median(np.linalg.norm(j[:, 1:] - j[:, par], axis=-1), axis=0)
    short = np.flatnonzero(~(lengths >= MIN_SEGMENT_M))
    if short.size == 0:
        return
    child = int(short[0]) + 1
    parent = PARENTS[child]
    line = src.joint_lines[child] if src.joint_lines else None
    where = src.skeleton_path if src.skeleton_path is not None else src.path
    raise MocapFormatError(
        where,
        f"the segment {JOINT_NAMES[parent]}-{JOINT_NAMES[child]} of posetrack's body model "
        f"is {lengths[child - 1] * 1e3:.3g} mm long in this skeleton (at least "
        f"{MIN_SEGMENT_M * 1e3:g} mm; a bone of zero length?)",
        line=line,
    )


def find_motion_files(paths: Iterable[str | Path]) -> list[Path]:
    """Expand files and folders (recursively) into a sorted list of motion files.

    Raises
    ------
    MocapFormatError
        A path that does not exist, a file that is not a motion, or a folder without any.
    """
    out: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if p.is_dir():
            found = sorted(q for q in _walk(p) if q.suffix.lower() in MOTION_SUFFIXES)
            if not found:
                raise MocapFormatError(p, "folder holds no .amc or .bvh file")
            out.extend(found)
        elif p.is_file():
            if p.suffix.lower() not in MOTION_SUFFIXES:
                raise MocapFormatError(
                    p, f"not a motion file (expected {', '.join(MOTION_SUFFIXES)})"
                )
            out.append(p)
        else:
            raise MocapFormatError(p, "no such file or folder")
    # the same file named twice counts once
    seen: set[Path] = set()
    unique = []
    for p in out:
        r = p.resolve()
        if r not in seen:
            seen.add(r)
            unique.append(p)
    return unique


def _walk(folder: Path) -> Iterator[Path]:
    for q in folder.rglob("*"):
        if q.is_file():
            yield q
