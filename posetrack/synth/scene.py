"""The static scene of ``posetrack synth``: floor, back wall and an optional box.

Frames
------
*World*: the body-model frame (:mod:`posetrack.body.skeleton`): metres, right-handed,
**Y up**; the floor is the plane ``y = floor_height_m`` (0 by default, the actor stands
on it).  The actor faces +Z in its rest pose, so a camera placed on the +Z side looking
towards −Z sees the actor's front.

*Camera*: as in :mod:`posetrack.camera` (x right, y down, z forward).  A
:class:`CameraPose` is the rigid transform world → camera, ``x_cam = R @ x_world + t``.

Scene
-----
* the **floor**: the infinite plane ``y = floor_height_m``;
* the **back wall**: the infinite plane ``z = −wall_distance_m``, facing +Z, i.e. behind
  the actor for a camera on the +Z side;
* an optional **box**: axis-aligned in the world frame, centre ``box_centre_m``, full
  edge lengths ``box_size_m`` (it stands on the floor when its centre is half its height
  above the floor, as by default).

The scene is rendered analytically per pixel (a numba kernel): each pixel's ray is
intersected with the two planes (ray–plane) and the box (slab method), and the nearest
hit at ``z >= near_m`` wins.  Since a pixel's ray has camera-frame z component 1, the
ray parameter of a hit is its camera-frame z, so the result is a z-buffer exactly like
the one of :func:`posetrack.raster.rasterize`, which can then draw the actor into
it.  Beyond ``max_range_m`` the camera gets no return (0) in the final depth image.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from posetrack.camera import Camera
from posetrack.errors import ConfigError
from posetrack.raster import DEFAULT_NEAR_M, zbuffer_to_depth

FloatArray = NDArray[np.float64]

__all__ = [
    "CameraPose",
    "SceneParams",
    "composite",
    "look_at",
    "render_background",
    "render_depth",
]

_Vec3 = tuple[float, float, float]


def _finite3(name: str, value: Sequence[float]) -> None:
    if len(value) != 3 or not all(math.isfinite(float(x)) for x in value):
        raise ConfigError(f"scene {name} must be three finite numbers, got {tuple(value)}")


@dataclass(frozen=True)
class SceneParams:
    """Geometry of the static scene (module docstring), world frame, metres.

    Attributes
    ----------
    floor : bool
        Draw the floor plane.
    floor_height_m : float
        Height of the floor, world ``y``, metres.
    wall : bool
        Draw the back wall.
    wall_distance_m : float
        The wall is the plane ``z = −wall_distance_m`` (metres behind the world origin,
        where the actor stands); must be > 0.
    box : bool
        Draw the box.
    box_centre_m : (3,) tuple of float
        Centre of the axis-aligned box, world frame, metres.
    box_size_m : (3,) tuple of float
        Full edge lengths of the box along world x, y, z, metres; each > 0.
    max_range_m : float
        Largest distance the sensor returns (in the camera's depth kind), metres; farther
        pixels, and pixels that see nothing, are 0 ("no return").
    """

    floor: bool = True
    floor_height_m: float = 0.0
    wall: bool = True
    wall_distance_m: float = 2.0
    box: bool = False
    box_centre_m: _Vec3 = (0.9, 0.35, -0.8)
    box_size_m: _Vec3 = (0.5, 0.7, 0.5)
    max_range_m: float = 10.0

    def __post_init__(self) -> None:
        if not math.isfinite(self.floor_height_m):
            raise ConfigError(f"scene floor_height_m must be finite, got {self.floor_height_m}")
        if not (math.isfinite(self.wall_distance_m) and self.wall_distance_m > 0):
            raise ConfigError(
                f"scene wall_distance_m must be positive and finite, got {self.wall_distance_m}"
            )
        _finite3("box_centre_m", self.box_centre_m)
        _finite3("box_size_m", self.box_size_m)
        if not all(float(s) > 0 for s in self.box_size_m):
            raise ConfigError(f"scene box_size_m must be positive, got {tuple(self.box_size_m)}")
        if not (self.max_range_m > 0):  # inf allowed: no range limit
            raise ConfigError(f"scene max_range_m must be positive, got {self.max_range_m}")


def look_at(
    eye_world: NDArray[np.floating] | Sequence[float],
    target_world: NDArray[np.floating] | Sequence[float],
    up_world: NDArray[np.floating] | Sequence[float] = (0.0, 1.0, 0.0),
) -> tuple[FloatArray, FloatArray]:
    """The world → camera transform of a camera at ``eye_world`` looking at a target.

    Parameters
    ----------
    eye_world : (3,) float
        Centre of projection, world frame, metres.
    target_world : (3,) float
        A point on the optical axis, world frame, metres.
    up_world : (3,) float
        World direction that appears upwards in the image (camera −y); must not be
        parallel to the viewing direction.

    Returns
    -------
    R : (3, 3) float64
        Rotation; its rows are the camera's x (right), y (down) and z (forward) axes in
        world coordinates.
    t : (3,) float64
        Translation, metres: ``x_cam = R @ x_world + t``.

    Examples
    --------
    >>> R, t = look_at((0.0, 1.0, 3.0), (0.0, 1.0, 0.0))
    >>> (R @ np.array([0.0, 1.0, 0.0]) + t).round(12).tolist()
    [0.0, 0.0, 3.0]
    """
    eye = np.asarray(eye_world, dtype=np.float64).reshape(3)
    target = np.asarray(target_world, dtype=np.float64).reshape(3)
    up = np.asarray(up_world, dtype=np.float64).reshape(3)
    if not (np.isfinite(eye).all() and np.isfinite(target).all() and np.isfinite(up).all()):
        raise ConfigError("look_at: eye, target and up must be finite")
    fwd = target - eye
    norm = float(np.linalg.norm(fwd))
    if norm == 0.0:
        raise ConfigError("look_at: the target coincides with the eye")
    fwd /= norm
    right = np.cross(fwd, up)
    rn = float(np.linalg.norm(right))
    if rn < 1e-9 * max(float(np.linalg.norm(up)), 1e-300):
        raise ConfigError("look_at: the up direction is parallel to the viewing direction")
    right /= rn
    down = np.cross(fwd, right)
    rot = np.stack([right, down, fwd])
    return rot, -rot @ eye


@dataclass(frozen=True, eq=False)
class CameraPose:
    """A rigid transform world → camera: ``x_cam = R @ x_world + t``.

    Attributes
    ----------
    R : (3, 3) float64
        Rotation (orthonormal, determinant +1); read-only copy.
    t : (3,) float64
        Translation, metres; read-only copy.
    """

    R: FloatArray
    t: FloatArray

    def __post_init__(self) -> None:
        rot = np.array(self.R, dtype=np.float64)
        trans = np.array(self.t, dtype=np.float64).reshape(-1)
        if rot.shape != (3, 3) or trans.shape != (3,):
            raise ConfigError(
                f"camera pose needs R (3, 3) and t (3,), got {rot.shape} and {trans.shape}"
            )
        if not (np.isfinite(rot).all() and np.isfinite(trans).all()):
            raise ConfigError("camera pose R and t must be finite")
        if np.abs(rot @ rot.T - np.eye(3)).max() > 1e-6 or np.linalg.det(rot) < 0:
            raise ConfigError("camera pose R is not a rotation (orthonormal, det +1)")
        rot.setflags(write=False)
        trans.setflags(write=False)
        object.__setattr__(self, "R", rot)
        object.__setattr__(self, "t", trans)

    @classmethod
    def from_look_at(
        cls,
        eye_world: NDArray[np.floating] | Sequence[float],
        target_world: NDArray[np.floating] | Sequence[float],
        up_world: NDArray[np.floating] | Sequence[float] = (0.0, 1.0, 0.0),
    ) -> CameraPose:
        """The pose of :func:`look_at`."""
        rot, trans = look_at(eye_world, target_world, up_world)
        return cls(rot, trans)

    @property
    def eye_world(self) -> FloatArray:
        """Centre of projection in the world frame, (3,) metres."""
        out: FloatArray = -self.R.T @ self.t
        return out

    def to_camera(self, points_world: NDArray[np.floating]) -> FloatArray:
        """World points (..., 3) metres → camera frame (..., 3) metres."""
        p = np.asarray(points_world, dtype=np.float64)
        out: FloatArray = p @ self.R.T + self.t
        return out

    def to_world(self, points_cam: NDArray[np.floating]) -> FloatArray:
        """Camera-frame points (..., 3) metres → world frame (..., 3) metres."""
        p = np.asarray(points_cam, dtype=np.float64)
        out: FloatArray = (p - self.t) @ self.R
        return out


@numba.njit(cache=True)
def _scene_kernel(
    rot: FloatArray,
    eye: FloatArray,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    planes: FloatArray,
    boxes: FloatArray,
    near: float,
    out: FloatArray,
) -> None:
    """Nearest hit per pixel of axis-aligned planes and boxes, in place.

    ``planes`` (P, 2): world axis index and level of planes ``x[axis] = level``;
    ``boxes`` (B, 6): centre and half sizes.  ``out`` (H, W) receives the ray parameter
    of the nearest hit at ``>= near`` (the camera-frame z), ``+inf`` if none.
    """
    height, width = out.shape
    d = np.empty(3)
    for vi in range(height):
        ry = (vi - cy) / fy
        for ui in range(width):
            rx = (ui - cx) / fx
            # world direction R.T @ (rx, ry, 1)
            for a in range(3):
                d[a] = rot[0, a] * rx + rot[1, a] * ry + rot[2, a]
            best = np.inf
            for k in range(planes.shape[0]):
                a = int(planes[k, 0])
                if d[a] != 0.0:
                    s = (planes[k, 1] - eye[a]) / d[a]
                    if near <= s < best:
                        best = s
            for k in range(boxes.shape[0]):
                s_in = -np.inf
                s_out = np.inf
                for a in range(3):
                    lo = boxes[k, a] - boxes[k, 3 + a] - eye[a]
                    hi = boxes[k, a] + boxes[k, 3 + a] - eye[a]
                    if d[a] == 0.0:
                        if lo > 0.0 or hi < 0.0:
                            s_in = np.inf  # parallel to the slab and outside it
                        continue
                    t1 = lo / d[a]
                    t2 = hi / d[a]
                    s_in = max(s_in, min(t1, t2))
                    s_out = min(s_out, max(t1, t2))
                if s_out >= max(s_in, near):
                    s = s_in if s_in >= near else s_out
                    if s < best:
                        best = s
            out[vi, ui] = best


def render_background(
    camera: Camera,
    params: SceneParams,
    camera_pose: CameraPose,
    *,
    near_m: float = DEFAULT_NEAR_M,
) -> FloatArray:
    """The static scene without the actor, as a z-buffer.

    Parameters
    ----------
    camera : Camera
    params : SceneParams
    camera_pose : CameraPose
        World → camera transform.
    near_m : float
        Surfaces nearer than this camera-frame z are not seen, metres.

    Returns
    -------
    (H, W) float64
        Camera-frame z of the nearest scene surface at each pixel centre, metres;
        ``+inf`` where the ray hits nothing (``max_range_m`` is not applied here, see
        :func:`render_depth`).
    """
    planes = []
    if params.floor:
        planes.append((1.0, params.floor_height_m))
    if params.wall:
        planes.append((2.0, -params.wall_distance_m))
    boxes = []
    if params.box:
        boxes.append((*params.box_centre_m, *(0.5 * s for s in params.box_size_m)))
    z = np.empty(camera.shape)
    _scene_kernel(
        np.ascontiguousarray(camera_pose.R),
        np.ascontiguousarray(camera_pose.eye_world),
        float(camera.fx),
        float(camera.fy),
        float(camera.cx),
        float(camera.cy),
        np.array(planes, dtype=np.float64).reshape(-1, 2),
        np.array(boxes, dtype=np.float64).reshape(-1, 6),
        float(near_m),
        z,
    )
    return z


def composite(actor_z: NDArray[np.floating], background_z: NDArray[np.floating]) -> FloatArray:
    """The actor z-buffer over the background: the nearer of the two per pixel.

    Parameters
    ----------
    actor_z, background_z : (H, W) float
        z-buffers, metres, ``+inf`` where empty.

    Returns
    -------
    (H, W) float64
        ``min(actor_z, background_z)``.  (Rendering the actor with
        ``rasterize(..., zbuf=background_z)`` gives the same and also the actor's pixels,
        ``tri >= 0``.)
    """
    a = np.asarray(actor_z, dtype=np.float64)
    b = np.asarray(background_z, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"z-buffer shapes differ: {a.shape} and {b.shape}")
    out: FloatArray = np.minimum(a, b)
    return out


def render_depth(
    camera: Camera,
    params: SceneParams,
    camera_pose: CameraPose,
    actor_z: NDArray[np.floating] | None = None,
    *,
    near_m: float = DEFAULT_NEAR_M,
) -> FloatArray:
    """The clean depth image of the scene (and actor), in the camera's depth kind.

    Parameters
    ----------
    camera : Camera
    params : SceneParams
    camera_pose : CameraPose
        World → camera transform.
    actor_z : (H, W) float, optional
        The actor's z-buffer (:func:`posetrack.raster.rasterize`), metres.
    near_m : float
        Near distance of the background, metres (camera-frame z).

    Returns
    -------
    depth_m : (H, W) float64
        Metres, ``camera.depth_kind``; 0 where nothing is seen within
        ``params.max_range_m``.
    """
    z = render_background(camera, params, camera_pose, near_m=near_m)
    if actor_z is not None:
        z = composite(actor_z, z)
    return zbuffer_to_depth(z, camera, max_range_m=params.max_range_m)
