"""Rotation helpers, vectorised over leading axes.

All matrices act on column vectors: ``x_world = R @ x_local``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = [
    "axis_angle_matrix",
    "matrix_to_rotvec",
    "rotvec_to_matrix",
    "rotx",
    "roty",
    "rotz",
    "shortest_arc",
]


def axis_angle_matrix(axis: NDArray[np.float64], angle_rad: NDArray[np.float64]) -> FloatArray:
    """Rotation matrices about a fixed unit axis.

    Parameters
    ----------
    axis : (3,) float
        Unit rotation axis.
    angle_rad : (...) float
        Angles in radians.

    Returns
    -------
    (..., 3, 3) float64
    """
    a = np.asarray(axis, dtype=np.float64)
    ang = np.asarray(angle_rad, dtype=np.float64)
    c = np.cos(ang)[..., None, None]
    s = np.sin(ang)[..., None, None]
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]], dtype=np.float64)
    outer = np.outer(a, a)
    eye = np.eye(3)
    out: FloatArray = c * eye + s * k + (1.0 - c) * outer
    return out


def rotx(angle_rad: NDArray[np.float64] | float) -> FloatArray:
    """Rotation about +X, shape ``(..., 3, 3)``."""
    return axis_angle_matrix(np.array([1.0, 0.0, 0.0]), np.asarray(angle_rad, dtype=np.float64))


def roty(angle_rad: NDArray[np.float64] | float) -> FloatArray:
    """Rotation about +Y, shape ``(..., 3, 3)``."""
    return axis_angle_matrix(np.array([0.0, 1.0, 0.0]), np.asarray(angle_rad, dtype=np.float64))


def rotz(angle_rad: NDArray[np.float64] | float) -> FloatArray:
    """Rotation about +Z, shape ``(..., 3, 3)``."""
    return axis_angle_matrix(np.array([0.0, 0.0, 1.0]), np.asarray(angle_rad, dtype=np.float64))


def rotvec_to_matrix(rotvec: NDArray[np.float64]) -> FloatArray:
    """Rodrigues' formula: rotation vectors (axis times angle, radians) to matrices.

    Parameters
    ----------
    rotvec : (..., 3) float

    Returns
    -------
    (..., 3, 3) float64
        Exact near zero angle (series expansion below 1e-8 rad).
    """
    v = np.asarray(rotvec, dtype=np.float64)
    theta = np.linalg.norm(v, axis=-1)
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    # sin(t)/t and (1-cos t)/t^2 with their series where t is tiny
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    zero = np.zeros_like(x)
    k = np.stack(
        [
            np.stack([zero, -z, y], axis=-1),
            np.stack([z, zero, -x], axis=-1),
            np.stack([-y, x, zero], axis=-1),
        ],
        axis=-2,
    )
    eye = np.broadcast_to(np.eye(3), k.shape)
    out: FloatArray = eye + a[..., None, None] * k + b[..., None, None] * (k @ k)
    return out


def matrix_to_rotvec(r: NDArray[np.float64]) -> FloatArray:
    """Inverse of :func:`rotvec_to_matrix` (angles in [0, pi]).

    Parameters
    ----------
    r : (..., 3, 3) float
        Rotation matrices.

    Returns
    -------
    (..., 3) float64
    """
    m = np.asarray(r, dtype=np.float64)
    tr = np.clip((np.trace(m, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(tr)
    w = np.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]],
        axis=-1,
    )
    s = np.sin(angle)
    small = angle < 1e-6
    near_pi = angle > np.pi - 1e-4
    scale = np.where(small, 0.5 + angle**2 / 12.0, angle / (2.0 * np.where(small, 1.0, s) + 1e-300))
    out: FloatArray = w * scale[..., None]
    if np.any(near_pi):
        # Axis from the symmetric part: R + I = 2 a a^T at angle pi.
        sym = (m[near_pi] + np.eye(3)) / 2.0
        diag = np.diagonal(sym, axis1=-2, axis2=-1)
        col = np.argmax(diag, axis=-1)
        axis = np.take_along_axis(sym, col[:, None, None].repeat(3, axis=1), axis=2)[..., 0]
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        # keep the sign that agrees with the antisymmetric part where it is informative
        sign = np.where(np.sum(axis * w[near_pi], axis=-1) < 0, -1.0, 1.0)
        out[near_pi] = axis * (sign * angle[near_pi])[:, None]
    return out


def shortest_arc(a: NDArray[np.float64], b: NDArray[np.float64]) -> FloatArray:
    """Rotation vectors of the smallest rotations taking directions ``a`` onto ``b``.

    Parameters
    ----------
    a, b : (..., 3) float
        Directions (need not be unit length, must be non-zero).

    Returns
    -------
    (..., 3) float64
        Rotation vectors; for opposite directions an arbitrary perpendicular axis is used.
    """
    ua = a / np.linalg.norm(a, axis=-1, keepdims=True)
    ub = b / np.linalg.norm(b, axis=-1, keepdims=True)
    cross = np.cross(ua, ub)
    sin = np.linalg.norm(cross, axis=-1)
    cos = np.sum(ua * ub, axis=-1)
    angle = np.arctan2(sin, cos)
    axis = np.where(sin[..., None] > 1e-9, cross / np.maximum(sin, 1e-300)[..., None], 0.0)
    # opposite directions: any axis perpendicular to a
    opposite = (sin <= 1e-9) & (cos < 0)
    if np.any(opposite):
        ref = np.where(
            np.abs(ua[..., :1]) < 0.9, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
        )
        perp = np.cross(ua, ref)
        perp /= np.linalg.norm(perp, axis=-1, keepdims=True)
        axis = np.where(opposite[..., None], perp, axis)
    out: FloatArray = axis * angle[..., None]
    return out
