"""Rendering a benchmark sequence from a motion (``posetrack synth``).

Steps per motion
----------------
1. Resample θ to the camera's frame rate (:mod:`posetrack.synth.resample`).
2. Put the actor on the floor (the lowest foot vertex of the motion's typical frame at
   ``y = 0``), turn the motion about the vertical so that its mean heading faces the
   camera plus ``heading_deg``, and centre its root path on the world origin.  The
   motion's own root path (walking, jumping, turning) is kept.
3. Place the camera (:func:`frame_window`): level (optical axis horizontal, along −Z),
   at the height and the position on the floor from which the whole mesh of every frame
   lies inside the image (less ``image_margin_px``) and the root stays between
   ``min_distance_m`` and ``max_distance_m`` from the camera; the nearest such position
   wins.  Where no position holds every frame, the longest run of frames that one
   position holds is rendered.  The rendered frames' root path is then centred on the
   world origin again, so that the scene's back wall stands behind the actor
   (:mod:`posetrack.synth.scene`).
4. Per frame: skin the actor's mesh (a body shape that differs from the tracker's
   model), rasterise it over the static background, convert to the camera's depth kind,
   apply the sensor effects (:mod:`posetrack.synth.sensor`).
5. Ground truth: the actor's marker vertices and joints in the camera frame.  A marker is
   *visible* unless a marker-based mocap system would lose it: each frame the mesh is
   rendered from a ring of virtual mocap cameras around the actor, and a marker counts
   as seen by a camera when nothing lies in front of it; it is visible when at least
   ``min_mocap_cameras`` cameras see it, and rare random dropouts remove a few more.
   The depth camera's own view does not decide visibility.

Everything random draws from one generator seeded by ``seed`` and the sequence name, so
the same inputs give the same arrays (and, through the deterministic writer, the same
bytes).
"""

from __future__ import annotations

import math
import zlib
from dataclasses import asdict, dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from posetrack.body.mesh import PART_INDEX, BodyMesh, build_mesh
from posetrack.body.skeleton import (
    BodyShape,
    Skeleton,
    default_skeleton,
    forward_kinematics,
)
from posetrack.body.skinning import skin
from posetrack.body.vertex_sets import MARKER_NAMES, marker_vertices
from posetrack.camera import Camera
from posetrack.errors import ConfigError
from posetrack.io.sequence import Sequence
from posetrack.mocap.motion import Motion
from posetrack.progress import Progress, report
from posetrack.raster import (
    DEFAULT_NEAR_M,
    _rasterize_kernel,
    rasterize,
    zbuffer_to_depth,
)
from posetrack.synth.resample import resample_theta
from posetrack.synth.scene import CameraPose, SceneParams, render_background, render_depth
from posetrack.synth.sensor import SensorParams, apply_sensor

FloatArray = NDArray[np.float64]

__all__ = [
    "MAX_HEADING_DEG",
    "MocapRing",
    "PlacedMotion",
    "Placement",
    "SynthParams",
    "frame_bounds",
    "frame_window",
    "heading_range_deg",
    "place_in_view",
    "place_motion",
    "points_in_image",
    "synthesize",
]

#: Frames skinned at a time.
_CHUNK = 64

#: The default actor differs from the tracker's model: 5 % taller, 10 % wider.
DEFAULT_ACTOR = BodyShape(height_scale=1.05, girth_scale=1.10)


#: Largest ``|heading_deg|``, degrees.
MAX_HEADING_DEG = 45.0


@dataclass(frozen=True)
class SynthParams:
    """Settings of ``posetrack synth`` for one sequence (sensor and scene apart).

    Attributes
    ----------
    actor_height_scale, actor_girth_scale, actor_arm_length, actor_leg_length,
    actor_torso_length : float
        The actor's body shape (:class:`BodyShape` fields; default: 5 % taller and 10 %
        wider than the tracker's model).
    heading_deg : float
        The actor's mean heading relative to facing the camera, degrees, within ±45
        (positive: turned towards the actor's left).  A straight walk moves along its
        heading, so a non-zero heading also turns its path across the view.
    min_distance_m, max_distance_m : float
        The actor's root stays this far from the camera, metres: at least
        ``min_distance_m`` along the optical axis, at most ``max_distance_m`` over the
        floor (``0.5 <= min <= max <= 10``).  Frames that no camera position holds
        within these bounds (and with the whole body in view) are not rendered.
    camera_height_m : float or None
        Height of the (level) camera above the floor, metres, within [0.2, 3]; ``None``:
        the height from which the body's vertical extent fits nearest.
    image_margin_px : float
        The placement keeps every mesh vertex at least this far inside the image
        border, pixels, within [0, 20].
    start_s : float
        Skip this much of the motion, seconds.
    max_seconds : float or None
        Render at most this much of the motion, seconds (``None``: all of it).
    n_mocap_cameras : int
        Virtual mocap cameras on the ring that decides marker visibility.
    mocap_ring_radius_m, mocap_ring_height_m : float
        Radius of that ring around the actor's root, and its height above the floor.
    min_mocap_cameras : int
        A marker is visible when at least this many mocap cameras see it.
    mocap_resolution_px : int
        Image size of each virtual mocap camera (square), pixels.
    mocap_depth_tolerance_m : float
        A marker is unoccluded for a mocap camera when it lies within this of the nearest
        surface along its ray, metres.
    marker_dropout_prob : float
        Probability that a visible marker is lost anyway in a frame.
    seed : int
        Seed of all randomness (combined with the sequence name).
    """

    actor_height_scale: float = DEFAULT_ACTOR.height_scale
    actor_girth_scale: float = DEFAULT_ACTOR.girth_scale
    actor_arm_length: float = 1.0
    actor_leg_length: float = 1.0
    actor_torso_length: float = 1.0
    heading_deg: float = 0.0
    min_distance_m: float = 2.0
    max_distance_m: float = 4.5
    camera_height_m: float | None = None
    image_margin_px: float = 2.0
    start_s: float = 0.0
    max_seconds: float | None = None
    n_mocap_cameras: int = 8
    mocap_ring_radius_m: float = 4.0
    mocap_ring_height_m: float = 2.4
    min_mocap_cameras: int = 3
    mocap_resolution_px: int = 128
    mocap_depth_tolerance_m: float = 0.015
    marker_dropout_prob: float = 0.002
    seed: int = 0

    @property
    def actor(self) -> BodyShape:
        """The actor's body shape."""
        return BodyShape(
            height_scale=self.actor_height_scale,
            girth_scale=self.actor_girth_scale,
            arm_length=self.actor_arm_length,
            leg_length=self.actor_leg_length,
            torso_length=self.actor_torso_length,
        )

    def __post_init__(self) -> None:
        try:
            self.actor  # noqa: B018  (validates the shape)
        except ValueError as exc:
            raise ConfigError(f"synth actor: {exc}") from exc
        if not -MAX_HEADING_DEG <= self.heading_deg <= MAX_HEADING_DEG:
            raise ConfigError(
                f"synth heading_deg must be within ±{MAX_HEADING_DEG:g}, got {self.heading_deg}"
            )
        if not 0.5 <= self.min_distance_m <= self.max_distance_m <= 10.0:
            raise ConfigError(
                "synth needs 0.5 <= min_distance_m <= max_distance_m <= 10, got "
                f"{self.min_distance_m} and {self.max_distance_m}"
            )
        if self.camera_height_m is not None and not 0.2 <= self.camera_height_m <= 3.0:
            raise ConfigError(
                f"synth camera_height_m must be in [0.2, 3], got {self.camera_height_m}"
            )
        if not 0.0 <= self.image_margin_px <= 20.0:
            raise ConfigError(
                f"synth image_margin_px must be within [0, 20], got {self.image_margin_px}"
            )
        if self.start_s < 0 or (self.max_seconds is not None and self.max_seconds <= 0):
            raise ConfigError("synth start_s must be >= 0 and max_seconds > 0")
        if not 1 <= self.min_mocap_cameras <= self.n_mocap_cameras:
            raise ConfigError("synth min_mocap_cameras must be within [1, n_mocap_cameras]")
        if not 0.0 <= self.marker_dropout_prob <= 1.0:
            raise ConfigError("synth marker_dropout_prob must be within [0, 1]")
        if self.mocap_resolution_px < 16:
            raise ConfigError("synth mocap_resolution_px must be >= 16")


def _circular_mean(angles: FloatArray) -> float:
    return float(np.angle(np.mean(np.exp(1j * angles))))


def place_motion(
    theta: NDArray[np.floating],
    skeleton: Skeleton,
    mesh: BodyMesh,
    heading_deg: float,
) -> FloatArray:
    """Put a motion on the floor, facing +Z (plus ``heading_deg``), centred on the origin.

    Parameters
    ----------
    theta : (F, N_DOF) float
        The motion, in its recording's world frame (Y up).
    skeleton, mesh : Skeleton, BodyMesh
        The actor.
    heading_deg : float
        Extra heading, degrees (positive turns the actor towards its left, about +Y).

    Returns
    -------
    (F, N_DOF) float64
        The placed motion: its lowest foot vertex (median over frames of the per-frame
        minimum) at ``y = 0``, its mean heading ``heading_deg`` (0 = facing +Z, towards a
        camera on the +Z side), the mean of its root path over the floor at x = z = 0.
    """
    th = np.array(theta, dtype=np.float64)
    turn = math.radians(heading_deg) - _circular_mean(th[:, 3])
    c, s = math.cos(turn), math.sin(turn)
    x, z = th[:, 0].copy(), th[:, 2].copy()
    th[:, 0] = c * x + s * z
    th[:, 2] = -s * x + c * z
    th[:, 3] += turn
    th[:, 0] -= th[:, 0].mean()
    th[:, 2] -= th[:, 2].mean()
    # floor: the soles (foot parts) touch y = 0 in the typical frame
    feet = np.flatnonzero(
        np.isin(mesh.part_of_vertex, [PART_INDEX["left_foot"], PART_INDEX["right_foot"]])
    )
    step = max(1, th.shape[0] // 200)
    low = skin(th[::step], skeleton, mesh, vertex_ids=feet)[..., 1].min(axis=1)
    th[:, 1] -= float(np.median(low))
    return th


# ---------------------------------------------------------------------------------------
# camera placement
#
# The camera is level and looks along −Z from (e, h, s) (world frame: X right in the
# image, Y up).  A world point (X, Y, Z) is then at camera x = X − e, y = h − Y,
# z = s − Z, and it lies inside the image (inset by the margin) when
#     −left·z <= x <= right·z   and   −up·z <= y <= down·z,
# with ``left`` ... ``down`` the tangents of the inset image borders (_view_tangents).
# Each inequality is linear in (e, h, s), so a set of frames fits the view exactly when
#     e <= P + left·s,   e >= Q − right·s,   s >= U − h/up,   s >= D + h/down,
# with P = min(X − left·Z), Q = max(X + right·Z), U = max(Z + Y/up), D = max(Z − Y/down)
# over all its vertices (frame_bounds: these four per frame; a window takes min / max).
# The nearest camera is the smallest s that satisfies them together with the distance
# bounds of the root; the best height makes the two vertical bounds equal.  Among the
# positions e left at that s the one with the smallest largest root distance wins.  A
# sub-window of a window that fits practically always fits too (its camera may step
# nearer, and sideways by at most ``left`` or ``right`` times that step), so the longest
# window is found by two pointers.


def _view_tangents(camera: Camera, margin_px: float) -> tuple[float, float, float, float]:
    """Tangents of the image borders inset by ``margin_px``: left, right, up, down."""
    left = (camera.cx - (-0.5 + margin_px)) / camera.fx
    right = ((camera.width - 0.5 - margin_px) - camera.cx) / camera.fx
    up = (camera.cy - (-0.5 + margin_px)) / camera.fy
    down = ((camera.height - 0.5 - margin_px) - camera.cy) / camera.fy
    if min(left, right, up, down) <= 0:
        raise ConfigError(
            f"synth image_margin_px = {margin_px} leaves no image of camera {camera.name!r}"
        )
    return left, right, up, down


def points_in_image(
    points_cam: NDArray[np.floating], camera: Camera, *, margin_px: float = 0.0
) -> NDArray[np.bool_]:
    """Which camera-frame points project inside the image.

    Parameters
    ----------
    points_cam : (..., 3) float
        Points, metres, camera frame.
    camera : Camera
    margin_px : float
        Required distance from the image border, pixels (0: anywhere on the image, whose
        border runs half a pixel outside the outer pixel centres).

    Returns
    -------
    (...) bool
        True where the point is in front of the camera and inside the (inset) image.

    Examples
    --------
    >>> from posetrack.camera import camera_profile
    >>> cam = camera_profile("sr4000")
    >>> points_in_image(np.array([[0.0, 0.0, 3.0], [2.0, 0.0, 3.0]]), cam).tolist()
    [True, False]
    """
    p = np.asarray(points_cam, dtype=np.float64)
    z = p[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = camera.fx * p[..., 0] / z + camera.cx
        v = camera.fy * p[..., 1] / z + camera.cy
    lo = -0.5 + margin_px
    out: NDArray[np.bool_] = (
        (z > 0)
        & (u >= lo)
        & (u <= camera.width - 0.5 - margin_px)
        & (v >= lo)
        & (v <= camera.height - 0.5 - margin_px)
    )
    return out


def frame_bounds(
    vertices_m: NDArray[np.floating], camera: Camera, *, margin_px: float = 0.0
) -> FloatArray:
    """Per frame, the four numbers that decide where a level camera sees all vertices.

    Parameters
    ----------
    vertices_m : (F, V, 3) float
        The posed mesh of each frame, world frame (Y up), metres.
    camera : Camera
    margin_px : float
        Inset of the image border, pixels.

    Returns
    -------
    (F, 4) float64
        ``P, Q, U, D`` of each frame, metres (see the comment block above): a level
        camera at ``(e, h, s)`` looking along −Z sees every vertex of the frame inside
        the inset image when ``e <= P + left·s``, ``e >= Q − right·s``,
        ``s >= U − h/up`` and ``s >= D + h/down``.
    """
    v = np.asarray(vertices_m, dtype=np.float64)
    left, right, up, down = _view_tangents(camera, margin_px)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    out: FloatArray = np.stack(
        [
            (x - left * z).min(axis=-1),
            (x + right * z).max(axis=-1),
            (z + y / up).max(axis=-1),
            (z - y / down).max(axis=-1),
        ],
        axis=-1,
    )
    return out


@dataclass(frozen=True)
class Placement:
    """Where the camera stands and which frames it renders (:func:`frame_window`).

    Attributes
    ----------
    frames : slice
        The rendered frames (a run of the placed motion's frames).
    eye_m : (3,) tuple of float
        The camera's centre of projection, world frame of the placed motion, metres; the
        camera is level and looks along −Z.
    root_distance_m : (2,) tuple of float
        Smallest and largest distance over the floor from the camera to the root over the
        rendered frames, metres.
    """

    frames: slice
    eye_m: tuple[float, float, float]
    root_distance_m: tuple[float, float]

    @property
    def n_frames(self) -> int:
        """Number of rendered frames."""
        return int(self.frames.stop - self.frames.start)


def _golden_min(f: Any, lo: float, hi: float, *, iterations: int = 60) -> float:
    """Minimiser of a convex function of one variable on [lo, hi] (golden section)."""
    g = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo, hi
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iterations):
        if b - a < 1e-7:
            break
        if fc <= fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = f(d)
    return 0.5 * (a + b)


def _place_window(
    bounds: FloatArray,
    root_m: FloatArray,
    tangents: tuple[float, float, float, float],
    params: SynthParams,
) -> tuple[float, float, float, float] | None:
    """Nearest camera ``(e, h, s)`` and its largest root distance for a set of frames,
    or ``None`` when the root leaves ``max_distance_m`` from there."""
    left, right, up, down = tangents
    p = float(bounds[:, 0].min())
    q = float(bounds[:, 1].max())
    u = float(bounds[:, 2].max())
    dd = float(bounds[:, 3].max())
    if params.camera_height_m is None:
        h = min(3.0, max(0.2, (u - dd) / (1.0 / up + 1.0 / down)))
    else:
        h = params.camera_height_m
    s = max(
        (q - p) / (left + right),
        u - h / up,
        dd + h / down,
        float(root_m[:, 2].max()) + params.min_distance_m,
    )
    e_lo, e_hi = q - right * s, p + left * s
    dx = root_m[:, 0]
    dz = s - root_m[:, 2]

    def far(e: float) -> float:
        return float(np.sqrt(((dx - e) ** 2 + dz**2).max()))

    e = _golden_min(far, e_lo, max(e_lo, e_hi))
    worst = far(e)
    if worst > params.max_distance_m:
        return None
    return e, h, s, worst


def frame_window(
    bounds: NDArray[np.floating],
    root_m: NDArray[np.floating],
    camera: Camera,
    params: SynthParams,
) -> Placement:
    """The camera position and the frames it renders (comment block above).

    The longest run of frames that one level camera sees whole (every vertex inside the
    image less ``params.image_margin_px``), with the root between ``min_distance_m``
    (along the optical axis) and ``max_distance_m`` (over the floor) from the camera;
    the earliest such run when several are equally long.  The camera stands as near as
    that allows; sideways, where its largest root distance is smallest; at
    ``camera_height_m``, or where the body's vertical extent fits nearest.

    Parameters
    ----------
    bounds : (F, 4) float
        :func:`frame_bounds` of the placed motion (with ``params.image_margin_px``).
    root_m : (F, 3) float
        Root positions of the placed motion, world frame, metres.
    camera : Camera
    params : SynthParams

    Returns
    -------
    Placement

    Raises
    ------
    ConfigError
        When not even one frame fits.
    """
    bnd = np.asarray(bounds, dtype=np.float64)
    root = np.asarray(root_m, dtype=np.float64)
    tangents = _view_tangents(camera, params.image_margin_px)
    n = bnd.shape[0]
    best = (0, 0)
    b = 0
    for a in range(n):
        b = max(b, a)
        while b < n and _place_window(bnd[a : b + 1], root[a : b + 1], tangents, params):
            b += 1
        if b - a > best[1] - best[0]:
            best = (a, b)
        if b == n:
            break
    a, b = best
    fit = _place_window(bnd[a:b], root[a:b], tangents, params) if b > a else None
    if fit is None:
        raise ConfigError(
            f"no frame of the motion fits the view of camera {camera.name!r} within "
            f"{params.min_distance_m}-{params.max_distance_m} m"
        )
    e, h, s, worst = fit
    near = float(np.hypot(root[a:b, 0] - e, s - root[a:b, 2]).min())
    return Placement(slice(a, b), (e, h, s), (near, worst))


def heading_range_deg(theta: NDArray[np.floating]) -> tuple[float, float]:
    """Smallest and largest heading of a motion, unwrapped, degrees.

    Parameters
    ----------
    theta : (F, N_DOF) float
        The placed motion (heading 0 faces +Z, i.e. a camera on the +Z side).

    Returns
    -------
    (float, float)
        Minimum and maximum of the root yaw unwrapped over the frames (so a full turn
        spans 360°), offset by a whole number of turns so that the first frame lies in
        (−180°, 180°].
    """
    yaw = np.unwrap(np.asarray(theta, dtype=np.float64)[:, 3])
    yaw -= 2 * np.pi * np.round((yaw[0] - np.angle(np.exp(1j * yaw[0]))) / (2 * np.pi))
    deg = np.degrees(yaw)
    return float(deg.min()), float(deg.max())


@numba.njit(cache=True)
def _ring_seen(
    verts: FloatArray,
    faces: NDArray[np.int64],
    markers: NDArray[np.int64],
    centre: FloatArray,
    rotations: FloatArray,
    offsets: FloatArray,
    f: float,
    c: float,
    n: int,
    tol: float,
) -> NDArray[np.int64]:
    """How many ring cameras see each marker (see :meth:`MocapRing.visible`)."""
    nv = verts.shape[0]
    seen = np.zeros(markers.shape[0], dtype=np.int64)
    vc = np.empty((nv, 3))
    zbuf = np.empty((n, n))
    tri = np.empty((n, n), dtype=np.int32)
    for k in range(rotations.shape[0]):
        r = rotations[k]
        ex = centre[0] + offsets[k, 0]
        ey = centre[1] + offsets[k, 1]
        ez = centre[2] + offsets[k, 2]
        for i in range(nv):
            dx = verts[i, 0] - ex
            dy = verts[i, 1] - ey
            dz = verts[i, 2] - ez
            for a in range(3):
                vc[i, a] = r[a, 0] * dx + r[a, 1] * dy + r[a, 2] * dz
        zbuf[:, :] = np.inf
        tri[:, :] = -1
        _rasterize_kernel(vc, faces, f, f, c, c, DEFAULT_NEAR_M, zbuf, tri)
        for m in range(markers.shape[0]):
            x, y, z = vc[markers[m], 0], vc[markers[m], 1], vc[markers[m], 2]
            if z <= 0.0:
                continue
            u = int(np.rint(f * x / z + c))
            v = int(np.rint(f * y / z + c))
            if u < 0 or u >= n or v < 0 or v >= n:
                continue
            # seen when the farthest surface within one pixel of the marker's projection
            # is not in front of it: tolerant to the z-buffer's sampling on slanted
            # surfaces, while a real occluder covers the whole neighbourhood
            far = -np.inf
            for dv in range(-1, 2):
                for du in range(-1, 2):
                    uu, vv = u + du, v + dv
                    zz = np.inf if (uu < 0 or uu >= n or vv < 0 or vv >= n) else zbuf[vv, uu]
                    far = max(far, zz)
            if z <= far + tol:
                seen[m] += 1
    return seen


@dataclass(frozen=True, eq=False)
class MocapRing:
    """The ring of virtual mocap cameras that decides marker visibility.

    The ring moves with the actor's root (its cameras keep their directions), so the
    rotations are fixed and only the translations change per frame.

    Attributes
    ----------
    camera : Camera
        Intrinsics shared by the ring's cameras (a wide, about 70°, square view).
    rotations : (K, 3, 3) float64
        World → camera rotation of each ring camera.
    offsets_m : (K, 3) float64
        Position of each ring camera relative to the point it looks at, metres.
    min_cameras : int
        A marker is visible when at least this many cameras see it.
    depth_tolerance_m : float
        Allowed depth difference to the nearest surface, metres.
    """

    camera: Camera
    rotations: FloatArray
    offsets_m: FloatArray
    min_cameras: int
    depth_tolerance_m: float

    @classmethod
    def from_params(cls, params: SynthParams, *, floor_to_root_m: float = 1.0) -> MocapRing:
        """The ring of ``params`` around a root ``floor_to_root_m`` above the floor."""
        n = params.mocap_resolution_px
        f = (n / 2) / math.tan(math.radians(35.0))
        cam = Camera(n, n, f, f, (n - 1) / 2, (n - 1) / 2, 120.0, "z", "mocap")
        rots, offs = [], []
        for k in range(params.n_mocap_cameras):
            a = 2 * math.pi * k / params.n_mocap_cameras
            off = np.array(
                [
                    params.mocap_ring_radius_m * math.sin(a),
                    params.mocap_ring_height_m - floor_to_root_m,
                    params.mocap_ring_radius_m * math.cos(a),
                ]
            )
            rots.append(CameraPose.from_look_at(off, np.zeros(3)).R)
            offs.append(off)
        return cls(
            cam,
            np.array(rots),
            np.array(offs),
            params.min_mocap_cameras,
            params.mocap_depth_tolerance_m,
        )

    def visible(
        self,
        vertices_world: NDArray[np.floating],
        faces: NDArray[np.integer],
        marker_ids: NDArray[np.integer],
        centre_world: NDArray[np.floating],
    ) -> NDArray[np.bool_]:
        """Which markers the ring sees in one frame.

        Parameters
        ----------
        vertices_world : (V, 3) float
            The posed mesh, world frame, metres.
        faces : (T, 3) int
        marker_ids : (M,) int
            Marker vertices.
        centre_world : (3,) float
            What the ring looks at (the actor's root), metres.

        Returns
        -------
        (M,) bool
            True where at least ``min_cameras`` cameras see the marker.
        """
        cam = self.camera
        seen = _ring_seen(
            np.ascontiguousarray(vertices_world, dtype=np.float64),
            np.ascontiguousarray(faces, dtype=np.int64),
            np.ascontiguousarray(marker_ids, dtype=np.int64),
            np.asarray(centre_world, dtype=np.float64),
            self.rotations,
            self.offsets_m,
            float(cam.fx),
            float(cam.cx),
            int(cam.width),
            float(self.depth_tolerance_m),
        )
        out: NDArray[np.bool_] = seen >= self.min_cameras
        return out


@dataclass(frozen=True, eq=False)
class PlacedMotion:
    """A motion placed in front of the camera, cut to the frames that are rendered.

    Attributes
    ----------
    theta : (F, N_DOF) float64
        The rendered frames' poses, world frame: on the floor, turned, their root path
        centred on the origin.
    source_index : (F,) float64
        Frame index into the source motion of each rendered frame (fractional where
        resampled).
    camera_pose : CameraPose
        World → camera transform of the level camera.
    placement : Placement
        What :func:`frame_window` chose (its ``eye_m`` before the re-centring).
    frames_available : int
        Frames of the motion after ``start_s`` and ``max_seconds``, before the placement.
    first_frame : int
        Index of the first rendered frame in the resampled motion.
    """

    theta: FloatArray
    source_index: FloatArray
    camera_pose: CameraPose
    placement: Placement
    frames_available: int
    first_frame: int


def place_in_view(
    motion: Motion, camera: Camera, params: SynthParams, skeleton: Skeleton, mesh: BodyMesh
) -> PlacedMotion:
    """Steps 1 to 3 of the module docstring: resample, cut, place, choose the frames.

    Parameters
    ----------
    motion : Motion
    camera : Camera
        Its ``fps`` sets the frame rate.
    params : SynthParams
    skeleton, mesh : Skeleton, BodyMesh
        The actor.

    Returns
    -------
    PlacedMotion

    Raises
    ------
    ConfigError
        When ``start_s`` leaves no frames or no frame fits the view.
    """
    theta, src_idx = resample_theta(motion.theta, motion.source.fps, camera.fps)
    first = round(params.start_s * camera.fps)
    last = (
        theta.shape[0]
        if params.max_seconds is None
        else first + round(params.max_seconds * camera.fps)
    )
    theta, src_idx = theta[first:last], src_idx[first:last]
    if theta.shape[0] < 1:
        raise ConfigError(
            f"{motion.source.path}: synth start_s = {params.start_s} leaves no frames"
        )
    available = int(theta.shape[0])
    theta = place_motion(theta, skeleton, mesh, params.heading_deg)
    bounds = np.concatenate(
        [
            frame_bounds(
                skin(theta[s : s + _CHUNK], skeleton, mesh),
                camera,
                margin_px=params.image_margin_px,
            )
            for s in range(0, available, _CHUNK)
        ]
    )
    place = frame_window(bounds, theta[:, 0:3], camera, params)
    keep = place.frames
    theta, src_idx = theta[keep], src_idx[keep]
    # the rendered part of the path centred on the origin: the wall stands behind it
    centre = np.array([theta[:, 0].mean(), 0.0, theta[:, 2].mean()])
    theta[:, 0:3] -= centre
    eye = np.array(place.eye_m) - centre
    pose = CameraPose.from_look_at(eye, eye - np.array([0.0, 0.0, 1.0]))
    return PlacedMotion(theta, src_idx, pose, place, available, first + keep.start)


def synthesize(
    motion: Motion,
    camera: Camera,
    params: SynthParams,
    sensor: SensorParams,
    scene: SceneParams,
    *,
    name: str,
    progress: Progress | None = None,
    provenance: dict[str, Any] | None = None,
) -> Sequence:
    """Render one benchmark sequence (module docstring).

    Parameters
    ----------
    motion : Motion
        The source motion.
    camera : Camera
        The depth camera (its ``fps`` sets the frame rate, its ``depth_kind`` the kind).
    params : SynthParams
    sensor : SensorParams
    scene : SceneParams
    name : str
        Sequence name (also seeds the randomness together with ``params.seed``).
    progress : Progress, optional
        Stage ``"rendering <name>"`` over frames.
    provenance : dict, optional
        Stored with the sequence.

    Returns
    -------
    Sequence
    """
    rng = np.random.default_rng([params.seed, zlib.crc32(name.encode("utf-8"))])
    actor = default_skeleton(params.actor)
    mesh = build_mesh(actor)
    placed = place_in_view(motion, camera, params, actor, mesh)
    theta, src_idx, pose = placed.theta, placed.source_index, placed.camera_pose
    f = theta.shape[0]
    bg_z = render_background(camera, scene, pose)
    background = render_depth(camera, scene, pose).astype(np.float32)
    markers_v = marker_vertices(mesh)
    faces = mesh.faces
    ring = MocapRing.from_params(params, floor_to_root_m=float(np.median(theta[:, 1])))
    depth = np.empty((f, camera.height, camera.width), dtype=np.float32)
    markers = np.empty((f, len(markers_v), 3))
    visible = np.empty((f, len(markers_v)), dtype=bool)
    body_in = np.empty(f, dtype=bool)
    back_z = np.inf
    joints_w, _ = forward_kinematics(theta, actor)
    for s in range(0, f, _CHUNK):
        e = min(f, s + _CHUNK)
        verts_w = skin(theta[s:e], actor, mesh)
        back_z = min(back_z, float(verts_w[..., 2].min()))
        for k in range(e - s):
            vw = verts_w[k]
            vc = pose.to_camera(vw)
            # the actor drawn into the background's z-buffer: the composite
            z, _ = rasterize(vc, faces, camera, zbuf=bg_z)
            clean = zbuffer_to_depth(z, camera, max_range_m=scene.max_range_m)
            depth[s + k] = apply_sensor(clean, camera, sensor, rng)
            markers[s + k] = vc[markers_v]
            body_in[s + k] = points_in_image(vc, camera).all()
            visible[s + k] = ring.visible(vw, faces, markers_v, joints_w[s + k, 0])
        report(progress, f"rendering {name}", e, f)
    if scene.wall and back_z <= -scene.wall_distance_m:
        raise ConfigError(
            f"{name}: the actor reaches {-back_z:.2f} m behind the centre of its path, into "
            f"the back wall (scene wall_distance_m = {scene.wall_distance_m})"
        )
    visible &= rng.random(visible.shape) >= params.marker_dropout_prob
    joints_cam = pose.to_camera(joints_w)
    src_frames = motion.source.frame_numbers[
        np.clip(np.rint(src_idx).astype(np.int64), 0, motion.n_frames - 1)
    ]
    eye = pose.eye_world
    config = {
        "synth": asdict(params),
        "placement": {
            "camera_eye_m": [float(x) for x in eye],
            "camera_height_m": float(eye[1]),
            "camera_pitch_deg": 0.0,
            "root_distance_m": list(placed.placement.root_distance_m),
            "frames_available": placed.frames_available,
            "first_resampled_frame": placed.first_frame,
            "frames": f,
            "kept_share": f / placed.frames_available,
            "body_in_image_share": float(body_in.mean()),
            "markers_in_image_share": float(points_in_image(markers, camera).all(axis=1).mean()),
            "heading_range_deg": list(heading_range_deg(theta)),
        },
        "sensor": asdict(sensor),
        "scene": asdict(scene),
        "camera": asdict(camera),
    }
    return Sequence(
        name=name,
        camera=camera,
        depth_m=depth,
        background_m=background,
        frame_times_s=np.arange(f) / camera.fps,
        source_files=(str(motion.source.path),),
        source_frame=src_frames,
        origin="synthetic",
        body_shape=params.actor,
        synth_config=config,
        provenance=provenance or {},
        markers_cam=markers,
        marker_visible=visible,
        marker_vertex=markers_v.astype(np.int64),
        marker_names=tuple(MARKER_NAMES),
        joints_cam=joints_cam,
        theta=theta,
        camera_rotation=pose.R,
        camera_translation_m=pose.t,
    )
