"""Resampling a motion's θ to another frame rate.

Rotations are interpolated as rotations: the root orientation and every rotation-vector
group (shoulders, hips) by spherical linear interpolation of their matrices; the small
Euler groups (hinges, spine, wrists ...) and the root position linearly.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp

from posetrack.body.rotations import matrix_to_rotvec
from posetrack.body.skeleton import DOF_GROUPS, group_slice, root_angles, root_rotation

FloatArray = NDArray[np.float64]

__all__ = ["resample_theta", "resample_times"]


def resample_times(n_frames: int, fps_in: float, fps_out: float) -> FloatArray:
    """Output sample times (seconds) covering ``n_frames`` input frames at ``fps_out``."""
    if n_frames < 1:
        raise ValueError("a motion needs at least one frame")
    duration = (n_frames - 1) / fps_in
    n_out = int(np.floor(duration * fps_out + 1e-9)) + 1
    out: FloatArray = np.arange(n_out) / fps_out
    return out


def resample_theta(
    theta: NDArray[np.floating], fps_in: float, fps_out: float
) -> tuple[FloatArray, FloatArray]:
    """θ sampled at ``fps_out`` from a motion recorded at ``fps_in``.

    Parameters
    ----------
    theta : (F, N_DOF) float
    fps_in, fps_out : float
        Frames per second.

    Returns
    -------
    theta_out : (G, N_DOF) float64
    source_index : (G,) float64
        The (fractional) input frame index of every output frame.
    """
    th = np.asarray(theta, dtype=np.float64)
    f = th.shape[0]
    t_out = resample_times(f, fps_in, fps_out)
    idx = t_out * fps_in
    if f == 1:
        return th.copy(), idx
    t_in = np.arange(f, dtype=np.float64)
    out = np.empty((idx.size, th.shape[1]))
    for k in range(th.shape[1]):
        out[:, k] = np.interp(idx, t_in, th[:, k])
    # root orientation: slerp, then back to yaw/pitch/roll (yaw unwrapped to stay
    # continuous with the linear estimate)
    slerp = Slerp(t_in, Rotation.from_matrix(root_rotation(th)))
    g = slerp(idx).as_matrix()
    ypr = root_angles(g)
    lin_yaw = out[:, 3]
    ypr[:, 0] = lin_yaw + np.angle(np.exp(1j * (ypr[:, 0] - lin_yaw)))
    out[:, 3:6] = ypr
    for grp in DOF_GROUPS:
        if grp.kind != "rotvec":
            continue
        sl = group_slice(grp)
        s = Slerp(t_in, Rotation.from_rotvec(th[:, sl]))
        out[:, sl] = matrix_to_rotvec(s(idx).as_matrix())
    return out, idx
