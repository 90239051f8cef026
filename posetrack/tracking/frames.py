"""The tracker's world frame.

The tracker works in a frame ``W`` tied to the camera: ``W`` is the camera frame turned
by 180° about its x axis, so that **Y is up** (for a level camera) and the camera looks
along **−Z**.  A person facing the camera then faces +Z, which is heading 0 of the body
model (:mod:`posetrack.body.skeleton`): database poses need only their heading and
position set to be placed.  ``p_W = A @ p_cam`` and ``p_cam = A @ p_W`` with
``A = diag(1, −1, −1)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = ["CAM_TO_WORLD", "cam_to_world", "world_to_cam"]

#: ``A``: camera frame → tracker world frame (its own inverse).
CAM_TO_WORLD: FloatArray = np.diag([1.0, -1.0, -1.0])


def cam_to_world(points_cam: NDArray[np.floating]) -> FloatArray:
    """Camera-frame points (..., 3) → tracker world frame (..., 3)."""
    p = np.array(points_cam, dtype=np.float64)
    p[..., 1:] *= -1.0
    return p


def world_to_cam(points_w: NDArray[np.floating]) -> FloatArray:
    """Tracker world frame points (..., 3) → camera frame (..., 3)."""
    return cam_to_world(points_w)
