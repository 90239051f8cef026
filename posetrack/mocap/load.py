"""From a motion-capture file to a :class:`~posetrack.mocap.motion.Motion` on posetrack's model."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path

from posetrack.body.ik import IKParams, fit_theta, measure_skeleton
from posetrack.errors import MocapFormatError
from posetrack.mocap.motion import Motion
from posetrack.mocap.readers import read_source

__all__ = ["MOTION_SUFFIXES", "find_motion_files", "load_motion"]

#: File endings that hold motions (an ASF holds only a skeleton).
MOTION_SUFFIXES = (".amc", ".bvh")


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
        Malformed file, or a skeleton that does not map onto the 20 joints.
    """
    src = read_source(
        Path(path), asf_path=None if asf_path is None else Path(asf_path), units_m=units_m
    )
    skel = measure_skeleton(src.joints_m)
    theta, err = fit_theta(src.joints_m, skel, ik)
    return Motion(source=src, skeleton=skel, theta=theta, fit_error_m=err)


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
