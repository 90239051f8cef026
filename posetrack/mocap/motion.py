"""Motions: what the motion-capture readers produce.

A reader turns a file into a :class:`SourceMotion`: the 20 posetrack joint positions per
frame, in metres, Y up, in the recording's own world frame, read straight from the source
skeleton through a named joint map.  :func:`posetrack.mocap.load_motion` then fits the
pose vector θ (:mod:`posetrack.body.skeleton`) to those positions and returns a
:class:`Motion`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from posetrack.body.skeleton import Skeleton

__all__ = ["Motion", "SourceMotion"]


@dataclass(frozen=True)
class SourceMotion:
    """Joint positions read from one motion-capture recording.

    Attributes
    ----------
    path : Path
        The motion file (the AMC of an ASF/AMC pair, or the BVH).
    skeleton_path : Path or None
        The ASF that goes with an AMC; ``None`` for BVH.
    flavour : str
        The joint map used: ``"cmu-asf"``, ``"bvh-cmu-motionbuilder"``, ``"bvh-asf-names"``
        or ``"bvh-daz"``.
    joints_m : (F, 20, 3) float64
        posetrack's 20 joints (``JOINT_NAMES`` order), metres, Y up, source world frame.
    rest_joints_m : (20, 3) float64
        The same joints in the source skeleton's rest pose (all angles zero), root at the
        origin.
    frame_numbers : (F,) int64
        Each frame's number as the file counts it (AMC: the frame label; BVH: 1-based
        index of the frame line, so a dropped leading T-pose makes the first number 2).
    fps : float
        Frames per second of the recording.
    joint_lines : tuple of (int or None), length 20, or empty
        Per posetrack joint, the 1-based line of the source bone (ASF ``name`` field) or
        joint (BVH ``JOINT``) it comes from, in :attr:`skeleton_path` (ASF) or
        :attr:`path` (BVH), for error messages; ``None`` where there is none (the ASF
        root), empty when unknown.
    """

    path: Path
    skeleton_path: Path | None
    flavour: str
    joints_m: NDArray[np.float64]
    rest_joints_m: NDArray[np.float64]
    frame_numbers: NDArray[np.int64]
    fps: float
    joint_lines: tuple[int | None, ...] = ()

    @property
    def n_frames(self) -> int:
        return int(self.joints_m.shape[0])


@dataclass(frozen=True)
class Motion:
    """A motion on posetrack's body model.

    Attributes
    ----------
    source : SourceMotion
        What the reader read.
    skeleton : Skeleton
        The performer's bone lengths, measured from the source (median over frames).
    theta : (F, N_DOF) float64
        The pose vector per frame, fitted so that ``forward_kinematics(theta, skeleton)``
        reproduces ``source.joints_m``.
    fit_error_m : (F,) float64
        Per frame, the largest distance between a fitted and a source joint, metres.
    """

    source: SourceMotion
    skeleton: Skeleton
    theta: NDArray[np.float64]
    fit_error_m: NDArray[np.float64]

    @property
    def joints_m(self) -> NDArray[np.float64]:
        """The source joint positions (F, 20, 3), metres."""
        return self.source.joints_m

    @property
    def n_frames(self) -> int:
        return int(self.theta.shape[0])

    @property
    def name(self) -> str:
        return self.source.path.stem
