"""Read a motion-capture file into posetrack's 20 joints (:class:`SourceMotion`).

:func:`read_source` dispatches on the file suffix:

``.amc``
    ASF/AMC.  The skeleton is ``asf_path`` if given; else ``<subject>.asf`` in the AMC's
    folder, where ``subject`` is the part of the AMC's stem before the first ``_``
    (``01_01.amc`` -> ``01.asf``); else the only ``.asf`` in that folder.  The AMC's
    ``#!OML:ASF`` header line is not used (it names a path on the capture machine).
    Flavour ``cmu-asf``; 120 frames per second (CMU's capture rate; AMC files do not
    record it).
``.bvh``
    The flavour is recognised from the joint names
    (:func:`posetrack.mocap.jointmaps.detect_bvh_flavour`); frames per second =
    ``1 / Frame Time``.  For the flavours whose converter adds a T-pose as frame 1
    (``bvh-cmu-motionbuilder``, ``bvh-daz``) frame 1 is dropped when it looks like one
    (:func:`posetrack.mocap.bvh.is_tpose_frame`), and ``frame_numbers`` then start at 2.
``.asf``
    Refused: an ASF holds no motion.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from posetrack.errors import MocapFormatError
from posetrack.mocap.amc import AsfPose, asf_forward_kinematics, asf_rest_pose, read_amc
from posetrack.mocap.asf import read_asf
from posetrack.mocap.bvh import (
    BvhPose,
    bvh_forward_kinematics,
    bvh_rest_pose,
    is_tpose_frame,
    read_bvh,
)
from posetrack.mocap.jointmaps import (
    FLAVOURS,
    SourcePoint,
    check_asf_bones,
    check_bvh_joints,
    detect_bvh_flavour,
)
from posetrack.mocap.motion import SourceMotion

__all__ = ["AMC_FPS", "MAX_POSITION_M", "find_asf", "read_source"]

#: Frame rate of AMC files (CMU's Vicon system records at 120 Hz).
AMC_FPS = 120.0
#: Largest distance of a joint from the origin of the recording, metres.
MAX_POSITION_M = 1e4


def find_asf(amc_path: str | Path) -> Path:
    """The ASF skeleton that goes with an AMC file.

    Parameters
    ----------
    amc_path : str or Path
        The AMC file.

    Returns
    -------
    Path
        ``<subject>.asf`` next to the AMC (``subject`` = the stem before the first
        ``_``) if it exists, else the only ``.asf`` in the AMC's folder.

    Raises
    ------
    MocapFormatError
        No ASF found, or several and none named after the subject.
    """
    p = Path(amc_path)
    folder = p.parent
    subject = p.stem.split("_", 1)[0]
    cand = folder / f"{subject}.asf"
    if cand.is_file():
        return cand
    asfs = sorted(q for q in folder.glob("*") if q.suffix.lower() == ".asf" and q.is_file())
    if len(asfs) == 1:
        return asfs[0]
    if not asfs:
        raise MocapFormatError(
            p, f"no ASF skeleton for this AMC: neither {cand.name} nor any .asf in {folder}"
        )
    raise MocapFormatError(
        p,
        f"no {cand.name} and {len(asfs)} other ASF files in {folder} "
        f"({', '.join(q.name for q in asfs)}); give asf_path",
    )


def _check_positions(
    path: Path,
    joints_m: NDArray[np.float64],
    frame_numbers: NDArray[np.int64],
    frame_lines: tuple[int, ...],
) -> None:
    """The 20 joints of every frame must be finite and within :data:`MAX_POSITION_M`.

    The readers take any finite channel value; a huge translation (or one that the
    units make huge) would overflow the θ fit, so it is refused here, naming the frame.
    """
    ok = np.isfinite(joints_m).all(axis=(1, 2)) & (
        np.abs(np.nan_to_num(joints_m)).max(axis=(1, 2), initial=0.0) <= MAX_POSITION_M
    )
    if ok.all():
        return
    k = int(np.argmin(ok))
    raise MocapFormatError(
        path,
        f"the joints of this frame lie beyond {MAX_POSITION_M:g} m of the origin (or are not "
        "finite): a translation too large for its units?",
        line=frame_lines[k] if k < len(frame_lines) else None,
        frame=int(frame_numbers[k]),
    )


def _check_units(path: Path, units_m: float | None) -> None:
    if units_m is not None and not (math.isfinite(units_m) and units_m > 0):
        raise MocapFormatError(path, f"units_m must be a positive number, got {units_m}")


def _read_amc_source(path: Path, asf_path: Path | None, units_m: float | None) -> SourceMotion:
    asf = Path(asf_path) if asf_path is not None else find_asf(path)
    skeleton = read_asf(asf, units_m=units_m)
    jmap = FLAVOURS["cmu-asf"]
    check_asf_bones(jmap, skeleton.bone_names, asf, {b.name: b.line for b in skeleton.bones})
    motion = read_amc(path, skeleton)
    with np.errstate(all="ignore"):  # huge values overflow; checked below
        pose = asf_forward_kinematics(skeleton, motion.values, degrees=motion.degrees)
    rest = asf_rest_pose(skeleton)

    def lookup(ps: AsfPose, p: SourcePoint) -> NDArray[np.float64]:
        return ps.end(p.name) if p.kind == "end" else ps.start(p.name)

    with np.errstate(all="ignore"):
        joints = jmap.apply(lambda p: lookup(pose, p))
    _check_positions(path, joints, motion.frame_numbers, motion.frame_lines)
    rest_joints = jmap.apply(lambda p: lookup(rest, p))[0]
    bone_lines = {b.name: b.line for b in skeleton.bones}
    return SourceMotion(
        path=path,
        skeleton_path=asf,
        flavour=jmap.flavour,
        joints_m=joints,
        rest_joints_m=rest_joints,
        frame_numbers=motion.frame_numbers,
        fps=AMC_FPS,
        joint_lines=tuple(bone_lines.get(pts[-1].name) for pts in jmap.points),
    )


def _read_bvh_source(path: Path, units_m: float | None) -> SourceMotion:
    bvh = read_bvh(path)
    names = bvh.joint_names
    jmap = detect_bvh_flavour(names, path)
    n_end: dict[str, int] = {}
    for e in bvh.end_sites:
        nm = names[e.parent]
        n_end[nm] = n_end.get(nm, 0) + 1
    check_bvh_joints(jmap, names, n_end, path, {j.name: j.line for j in bvh.joints})
    scale = units_m if units_m is not None else jmap.units_m
    assert scale is not None  # every BVH flavour has its unit
    start = 1 if jmap.leading_tpose and bvh.n_frames > 1 and is_tpose_frame(bvh, 0) else 0
    with np.errstate(all="ignore"):  # huge values overflow; checked below
        pose = bvh_forward_kinematics(bvh, scale, frames=slice(start, None))
    rest = bvh_rest_pose(bvh, scale)

    def lookup(ps: BvhPose, p: SourcePoint) -> NDArray[np.float64]:
        return ps.end_site(p.name) if p.kind == "end" else ps.joint(p.name)

    with np.errstate(all="ignore"):
        joints = jmap.apply(lambda p: lookup(pose, p))
    numbers = np.arange(start + 1, bvh.n_frames + 1, dtype=np.int64)
    _check_positions(path, joints, numbers, bvh.frame_lines[start:])
    rest_joints = jmap.apply(lambda p: lookup(rest, p))[0]
    joint_lines = {j.name: j.line for j in bvh.joints}
    return SourceMotion(
        path=path,
        skeleton_path=None,
        flavour=jmap.flavour,
        joints_m=joints,
        rest_joints_m=rest_joints,
        frame_numbers=numbers,
        fps=1.0 / bvh.frame_time,
        joint_lines=tuple(joint_lines.get(pts[-1].name) for pts in jmap.points),
    )


def read_source(
    path: str | Path,
    *,
    asf_path: Path | None = None,
    units_m: float | None = None,
) -> SourceMotion:
    """Read a motion file (AMC with its ASF, or BVH) into posetrack's 20 joints.

    Parameters
    ----------
    path : str or Path
        An ``.amc`` or ``.bvh`` file.
    asf_path : Path, optional
        The ASF of an AMC (default: found next to it, see :func:`find_asf`).
    units_m : float, optional
        Metres per file length unit, overriding the flavour's (ASF ``:units``; ASF units
        0.056444 m for ``bvh-cmu-motionbuilder``; 0.01 for the other BVH flavours).

    Returns
    -------
    SourceMotion
        Joints in metres, Y up, the recording's world frame; ``rest_joints_m`` in the
        source skeleton's zero pose with its root at the origin.

    Raises
    ------
    MocapFormatError
        Unknown suffix, an ``.asf`` given alone, a missing ASF, a malformed file, or a
        frame whose joints lie beyond :data:`MAX_POSITION_M` (the message names file,
        line and frame).
    SkeletonMapError
        The skeleton's joints do not fit a known flavour (unknown or missing joints).
    """
    p = Path(path)
    _check_units(p, units_m)
    suffix = p.suffix.lower()
    if suffix == ".amc":
        return _read_amc_source(p, asf_path, units_m)
    if suffix == ".bvh":
        return _read_bvh_source(p, units_m)
    if suffix == ".asf":
        raise MocapFormatError(p, "an ASF holds no motion; read its AMC file (with asf_path)")
    raise MocapFormatError(
        p, f"unknown motion file type {p.suffix or '(no suffix)'!r}; expected .amc or .bvh"
    )
