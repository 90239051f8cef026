"""Pose normalisation and the pose distance of the database (paper §2, SPEC "Pose database").

Normalised frame: the root (pelvis) at the origin and the body's heading removed, so
that the pelvis faces **+Z** (Y up, left = +X).  Only the heading (the root's yaw, i.e.
its forward axis projected on the horizontal plane) is removed; tilt and roll stay.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from posetrack.body.skeleton import N_DOF

FloatArray = NDArray[np.float64]

__all__ = ["heading_rad", "normalize_theta", "pose_distance"]


def normalize_theta(theta: NDArray[np.floating]) -> FloatArray:
    """θ with the root at the origin and the heading (root yaw) set to zero.

    Parameters
    ----------
    theta : (F, N_DOF) or (N_DOF,) float

    Returns
    -------
    Same shape as ``theta``, float64 (a copy).
    """
    t = np.array(theta, dtype=np.float64)
    if t.shape[-1] != N_DOF:
        raise ValueError(f"theta must end in {N_DOF} values, got shape {t.shape}")
    t[..., 0:3] = 0.0
    t[..., 3] = 0.0
    return t


def heading_rad(theta: NDArray[np.floating]) -> FloatArray:
    """The heading of each pose: the root yaw wrapped to (-pi, pi], radians."""
    t = np.asarray(theta, dtype=np.float64)
    out: FloatArray = np.angle(np.exp(1j * t[..., 3]))
    return out


def pose_distance(joints_a: NDArray[np.floating], joints_b: NDArray[np.floating]) -> FloatArray:
    """Mean joint distance ``d_P = (1/J) Σ_j ||P_a[j] − P_b[j]||`` (metres).

    Parameters
    ----------
    joints_a, joints_b : (..., J, 3) float
        Broadcastable joint arrays.

    Returns
    -------
    (...) float64
    """
    a = np.asarray(joints_a, dtype=np.float64)
    b = np.asarray(joints_b, dtype=np.float64)
    out: FloatArray = np.linalg.norm(a - b, axis=-1).mean(axis=-1)
    return out
