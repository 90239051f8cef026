"""How well a pose database covers a motion: the distance of each frame to its nearest pose.

Each frame of the motion is read and fitted like a database input
(:func:`posetrack.mocap.load.load_motion`), normalised (:func:`normalize_theta`: root at
the origin, heading removed), posed on the database's body model, and compared with every
database pose by the database's own distance, the mean joint distance ``d_P`` (metres).
The search is exhaustive and exact (:func:`posetrack.database.sampling.nearest_poses`);
the frame's mirror image is not searched (the database holds the mirrors when it was
built with them).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from posetrack.body.ik import IKParams
from posetrack.body.skeleton import forward_kinematics
from posetrack.database.normalize import normalize_theta
from posetrack.database.sampling import nearest_poses
from posetrack.database.store import PoseDatabase
from posetrack.errors import MocapFormatError
from posetrack.mocap.load import find_motion_files, load_motion
from posetrack.progress import Progress, report

FloatArray = NDArray[np.float64]

__all__ = ["MotionCoverage", "coverage_of_joints", "motion_coverage"]


@dataclass(frozen=True)
class MotionCoverage:
    """The distance of every frame of one motion to its nearest database pose.

    Attributes
    ----------
    path : Path
        The motion file.
    distance_m : (F,) float64
        Per frame, the mean joint distance to the nearest database pose, metres.
    nearest : (F,) int64
        Index of that database pose.
    nearest_mirrored : (F,) bool
        Whether that pose is a mirrored pose.
    threshold_m : float
        The database's sampling threshold, metres.
    """

    path: Path
    distance_m: FloatArray
    nearest: NDArray[np.int64]
    nearest_mirrored: NDArray[np.bool_]
    threshold_m: float

    @property
    def n_frames(self) -> int:
        """Number of frames F."""
        return int(self.distance_m.shape[0])

    def summary(self) -> dict[str, float | int | str]:
        """The distribution of :attr:`distance_m` in millimetres.

        Returns
        -------
        dict
            ``file``, ``frames``, ``mean_mm``, ``median_mm``, ``p90_mm``, ``p95_mm``,
            ``max_mm``, ``within_threshold`` (share of frames with a distance below
            ``threshold_m``, 0..1), ``threshold_mm`` and ``nearest_mirrored`` (share of
            frames whose nearest pose is a mirrored one, 0..1).  Percentiles interpolate
            linearly between frames (NumPy's default).
        """
        d_mm = self.distance_m * 1e3
        return {
            "file": str(self.path),
            "frames": self.n_frames,
            "mean_mm": float(d_mm.mean()),
            "median_mm": float(np.median(d_mm)),
            "p90_mm": float(np.percentile(d_mm, 90)),
            "p95_mm": float(np.percentile(d_mm, 95)),
            "max_mm": float(d_mm.max()),
            "threshold_mm": float(self.threshold_m * 1e3),
            "within_threshold": float(np.mean(self.distance_m < self.threshold_m)),
            "nearest_mirrored": float(np.mean(self.nearest_mirrored)),
        }


def coverage_of_joints(
    db: PoseDatabase, joints_norm_m: NDArray[np.floating], path: str | Path
) -> MotionCoverage:
    """Coverage of poses given as normalised joint positions.

    Parameters
    ----------
    db : PoseDatabase
    joints_norm_m : (F, 20, 3) float
        Joint positions of the database's body model posed by normalised θ, metres
        (pelvis at the origin, heading removed), ``F >= 1``.
    path : str or Path
        The name the result carries.

    Returns
    -------
    MotionCoverage
    """
    j = np.asarray(joints_norm_m, dtype=np.float64)
    if j.ndim != 3 or j.shape[0] == 0:
        raise ValueError(f"joints must be (F, 20, 3) with F >= 1, got shape {j.shape}")
    dist, idx = nearest_poses(j, db.joints_m)
    return MotionCoverage(
        path=Path(path),
        distance_m=dist,
        nearest=idx,
        nearest_mirrored=db.mirrored[idx],
        threshold_m=float(db.threshold_m),
    )


def motion_coverage(
    db: PoseDatabase,
    paths: Iterable[str | Path],
    *,
    ik: IKParams | None = None,
    progress: Progress | None = None,
) -> list[MotionCoverage]:
    """Coverage of every frame of every motion by the database (one result per file).

    Parameters
    ----------
    db : PoseDatabase
    paths : iterable of paths
        Motion files or folders (``.amc`` with its ASF beside it, ``.bvh``), expanded by
        :func:`posetrack.mocap.load.find_motion_files`.
    ik : IKParams, optional
        Parameters of the θ fit (use the database's, for the same poses it was built on).
    progress : Progress, optional
        Stage ``"coverage"`` per file.

    Returns
    -------
    list of MotionCoverage
        In the order of the files.

    Raises
    ------
    MocapFormatError, SkeletonMapError
        A missing path or a malformed motion file (one line naming the file).
    """
    files = find_motion_files(paths)
    model = db.skeleton
    out: list[MotionCoverage] = []
    for i, f in enumerate(files):
        report(progress, "coverage", i, len(files))
        m = load_motion(f, ik=ik)
        if m.n_frames == 0:
            raise MocapFormatError(f, "no frames")
        joints, _ = forward_kinematics(normalize_theta(m.theta), model)
        out.append(coverage_of_joints(db, joints, f))
    report(progress, "coverage", len(files), len(files))
    return out
