"""The depth camera: intrinsics, profiles, back-projection and projection.

Camera frame
------------
Metres, right-handed: **x right, y down, z forward** (along the optical axis), origin at
the centre of projection.  Pixel ``(u, v)`` (column, row; ``u`` right, ``v`` down, both
0-based, integer at the pixel centre) looks along ``((u − cx)/fx, (v − cy)/fy, 1)``.

Depth kinds
-----------
``z``: the distance of the point along the optical axis (what a Kinect gives).
``radial``: the distance from the centre of projection along the pixel's ray (what a
time-of-flight camera such as the SR4000 measures).  A value of 0 means "no return".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from posetrack.errors import ConfigError, ImageShapeError

FloatArray = NDArray[np.float64]
DepthKind = Literal["radial", "z"]

#: Largest image width or height, pixels.
MAX_IMAGE_SIDE = 100_000
#: Focal lengths (pixels) a camera may have, as multiples of its image width (``fx``) or
#: height (``fy``): from a field of view of about 179.9° to about 0.006°.
FOCAL_RANGE = (1e-3, 1e4)
#: Frame rates a camera may have, frames per second.
FPS_RANGE = (1e-3, 1e5)

__all__ = [
    "CAMERA_PROFILES",
    "FOCAL_RANGE",
    "FPS_RANGE",
    "MAX_IMAGE_SIDE",
    "Camera",
    "DepthKind",
    "back_project",
    "camera_profile",
    "project",
    "radial_to_z",
    "ray_directions",
    "z_to_radial",
]


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics of a depth camera.

    Attributes
    ----------
    width, height : int
        Image size in pixels.
    fx, fy : float
        Focal lengths in pixels.
    cx, cy : float
        Principal point in pixels (0-based, pixel centres at integers).
    fps : float
        Frame rate, frames per second.
    depth_kind : {"radial", "z"}
        What a depth value means (module docstring).
    name : str
        Profile name, or ``"custom"``.

    Raises
    ------
    ConfigError
        A size below 1 or above :data:`MAX_IMAGE_SIDE`; a value that is not finite; a
        focal length outside :data:`FOCAL_RANGE` times the image size (a field of view
        of about 0.006° to 179.9°); a principal point more than one image size outside
        the image; a frame rate outside :data:`FPS_RANGE`; an unknown depth kind.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    fps: float
    depth_kind: DepthKind = "z"
    name: str = "custom"

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1:
            raise ConfigError(f"camera size {self.width}x{self.height} is not positive")
        if self.width > MAX_IMAGE_SIDE or self.height > MAX_IMAGE_SIDE:
            raise ConfigError(
                f"camera size {self.width}x{self.height} is larger than {MAX_IMAGE_SIDE} pixels"
            )
        if not (self.fx > 0 and self.fy > 0):
            raise ConfigError(f"camera focal lengths must be > 0, got {self.fx}, {self.fy}")
        if not self.fps > 0:
            raise ConfigError(f"camera fps must be > 0, got {self.fps}")
        if self.depth_kind not in ("radial", "z"):
            raise ConfigError(f"depth_kind must be 'radial' or 'z', got {self.depth_kind!r}")
        for name in ("fx", "fy", "cx", "cy", "fps"):
            if not math.isfinite(getattr(self, name)):
                raise ConfigError(f"camera {name} must be finite")
        lo, hi = FOCAL_RANGE
        for name, size in (("fx", self.width), ("fy", self.height)):
            f = getattr(self, name)
            if not lo * size <= f <= hi * size:
                raise ConfigError(
                    f"camera {name} = {f:g} px is outside [{lo:g}, {hi:g}] times the image "
                    f"size ({size} px)"
                )
        for name, size in (("cx", self.width), ("cy", self.height)):
            c = getattr(self, name)
            if not -size <= c <= 2 * size:
                raise ConfigError(
                    f"camera {name} = {c:g} px is more than the image size ({size} px) "
                    "outside the image"
                )
        if not FPS_RANGE[0] <= self.fps <= FPS_RANGE[1]:
            raise ConfigError(
                f"camera fps = {self.fps:g} is outside [{FPS_RANGE[0]:g}, {FPS_RANGE[1]:g}]"
            )

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape ``(height, width)``."""
        return (self.height, self.width)

    def fov_deg(self) -> tuple[float, float]:
        """Horizontal and vertical field of view, degrees."""
        return (
            math.degrees(2 * math.atan(self.width / (2 * self.fx))),
            math.degrees(2 * math.atan(self.height / (2 * self.fy))),
        )

    def scaled(self, factor: float) -> Camera:
        """The same camera at another resolution (e.g. 0.5 for half resolution).

        The image keeps its field of view: pixel ``(u, v)`` of the scaled camera covers
        the pixels ``u / factor`` of the original.
        """
        w = max(1, round(self.width * factor))
        h = max(1, round(self.height * factor))
        sx, sy = w / self.width, h / self.height
        return replace(
            self,
            width=w,
            height=h,
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=(self.cx + 0.5) * sx - 0.5,
            cy=(self.cy + 0.5) * sy - 0.5,
        )


def _from_fov(
    name: str, w: int, h: int, hfov_deg: float, vfov_deg: float, fps: float, kind: DepthKind
) -> Camera:
    fx = (w / 2) / math.tan(math.radians(hfov_deg) / 2)
    fy = (h / 2) / math.tan(math.radians(vfov_deg) / 2)
    return Camera(w, h, fx, fy, (w - 1) / 2, (h - 1) / 2, fps, kind, name)


#: Built-in camera profiles.
CAMERA_PROFILES: dict[str, Camera] = {
    # MESA SwissRanger SR4000: 176x144, 43.6° x 34.6°, radial distance
    "sr4000": _from_fov("sr4000", 176, 144, 43.6, 34.6, 30.0, "radial"),
    # PMD CamCube 2.0: 204x204, about 40° x 40°, radial distance
    "camcube2": _from_fov("camcube2", 204, 204, 40.0, 40.0, 25.0, "radial"),
    # Microsoft Kinect v1 depth: 640x480, fx = fy = 580 px, z depth
    "kinect1": Camera(640, 480, 580.0, 580.0, 319.5, 239.5, 30.0, "z", "kinect1"),
}


def camera_profile(name: str) -> Camera:
    """A built-in camera by name (:data:`CAMERA_PROFILES`)."""
    try:
        return CAMERA_PROFILES[name]
    except KeyError:
        known = ", ".join(sorted(CAMERA_PROFILES))
        raise ConfigError(f"unknown camera profile {name!r} (known: {known})") from None


def ray_directions(camera: Camera, *, unit: bool = False) -> FloatArray:
    """Per-pixel ray directions ``((u − cx)/fx, (v − cy)/fy, 1)``, shape (H, W, 3).

    With ``unit=True`` the rays are normalised to length 1.
    """
    u = (np.arange(camera.width) - camera.cx) / camera.fx
    v = (np.arange(camera.height) - camera.cy) / camera.fy
    uu, vv = np.meshgrid(u, v)
    d = np.stack([uu, vv, np.ones_like(uu)], axis=-1)
    if unit:
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return d


def radial_to_z(depth_m: NDArray[np.floating], camera: Camera) -> FloatArray:
    """Radial distances (..., H, W) to z depths (0 stays 0)."""
    k = np.linalg.norm(ray_directions(camera), axis=-1)
    out: FloatArray = np.asarray(depth_m, dtype=np.float64) / k
    return out


def z_to_radial(depth_m: NDArray[np.floating], camera: Camera) -> FloatArray:
    """z depths (..., H, W) to radial distances (0 stays 0)."""
    k = np.linalg.norm(ray_directions(camera), axis=-1)
    out: FloatArray = np.asarray(depth_m, dtype=np.float64) * k
    return out


def back_project(
    depth_m: NDArray[np.floating], camera: Camera, kind: DepthKind | None = None
) -> FloatArray:
    """Per-pixel 3-D points of a depth image, camera frame.

    Parameters
    ----------
    depth_m : (H, W) or (F, H, W) float
        Depth image(s), metres; 0 where there is no return.
    camera : Camera
    kind : {"radial", "z"}, optional
        Overrides ``camera.depth_kind``.

    Returns
    -------
    (..., H, W, 3) float64
        Points in metres; pixels without a return give (0, 0, 0).
    """
    d = np.asarray(depth_m, dtype=np.float64)
    if d.shape[-2:] != camera.shape:
        raise ImageShapeError(
            f"depth image shape {d.shape[-2:]} is not the camera's {camera.shape}"
        )
    k = kind if kind is not None else camera.depth_kind
    rays = ray_directions(camera, unit=(k == "radial"))
    out: FloatArray = d[..., None] * rays
    return out


def project(points_cam: NDArray[np.floating], camera: Camera) -> tuple[FloatArray, FloatArray]:
    """Pixel coordinates and depth of camera-frame points.

    Parameters
    ----------
    points_cam : (..., 3) float
        Points, metres, camera frame (z > 0 in front of the camera).

    Returns
    -------
    uv : (..., 2) float64
        Sub-pixel coordinates ``(u, v)``.
    depth_m : (...) float64
        The depth of each point in ``camera.depth_kind``.
    """
    p = np.asarray(points_cam, dtype=np.float64)
    z = p[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = camera.fx * p[..., 0] / z + camera.cx
        v = camera.fy * p[..., 1] / z + camera.cy
    depth = np.linalg.norm(p, axis=-1) if camera.depth_kind == "radial" else z
    return np.stack([u, v], axis=-1), np.asarray(depth, dtype=np.float64)
