"""Rendering a benchmark sequence from a motion (``posetrack synth``).

Steps per motion
----------------
1. Resample θ to the camera's frame rate (:mod:`posetrack.synth.resample`).
2. Put the actor on the floor (the lowest foot vertex of the motion's typical frame at
   ``y = 0``), turn the motion about the vertical so that its mean heading faces the
   camera plus ``heading_deg``, and centre its root path on the world origin.  The
   motion's own root path (walking, jumping, turning) is kept.
3. Place the camera on the +Z side at ``distance_m`` from the origin, ``camera_height_m``
   above the floor, looking at the actor's mid height; the scene's back wall stands
   behind the actor (:mod:`posetrack.synth.scene`).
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
from posetrack.synth.raster import (
    DEFAULT_NEAR_M,
    _rasterize_kernel,
    rasterize,
    zbuffer_to_depth,
)
from posetrack.synth.resample import resample_theta
from posetrack.synth.scene import CameraPose, SceneParams, render_background, render_depth
from posetrack.synth.sensor import SensorParams, apply_sensor

FloatArray = NDArray[np.float64]

__all__ = ["MocapRing", "SynthParams", "frame_window", "place_motion", "synthesize"]

#: The default actor differs from the tracker's model: 5 % taller, 10 % wider.
DEFAULT_ACTOR = BodyShape(height_scale=1.05, girth_scale=1.10)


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
        The actor's heading relative to facing the camera, degrees, within ±45.
    distance_m : float
        Camera distance from the centre of the actor's root path, metres, within [2, 4].
    min_distance_m, max_distance_m : float
        Frames whose root is nearer or farther than these (along the camera's horizontal
        axis) are cut; the longest run of frames in between is rendered.
    camera_height_m : float
        Height of the camera above the floor, metres.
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
    distance_m: float = 3.2
    min_distance_m: float = 2.0
    max_distance_m: float = 4.0
    camera_height_m: float = 1.0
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
        if not -45.0 <= self.heading_deg <= 45.0:
            raise ConfigError(f"synth heading_deg must be within ±45, got {self.heading_deg}")
        if not 2.0 <= self.distance_m <= 4.0:
            raise ConfigError(f"synth distance_m must be within [2, 4], got {self.distance_m}")
        if not self.min_distance_m <= self.distance_m <= self.max_distance_m:
            raise ConfigError("synth needs min_distance_m <= distance_m <= max_distance_m")
        if not 0.2 <= self.camera_height_m <= 3.0:
            raise ConfigError(
                f"synth camera_height_m must be in [0.2, 3], got {self.camera_height_m}"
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


def _longest_run(ok: NDArray[np.bool_]) -> tuple[int, int]:
    """Start and end (exclusive) of the longest run of True."""
    best = (0, 0)
    start = -1
    for k, flag in enumerate([*ok.tolist(), False]):
        if flag and start < 0:
            start = k
        elif not flag and start >= 0:
            if k - start > best[1] - best[0]:
                best = (start, k)
            start = -1
    return best


def frame_window(
    root_m: FloatArray, camera: Camera, params: SynthParams, *, height_m: float = 1.75
) -> tuple[slice, float]:
    """Frames to render and the camera distance that keeps the most of them in range.

    The actor's root must stay between ``min_distance_m`` and ``max_distance_m`` from the
    camera (along its horizontal axis) and inside the horizontal field of view with a
    margin of 0.3 m; and, where the range allows it (leaving at least 1 m of it), far
    enough for a body of ``height_m`` to fit the vertical field of view.  The camera is slid
    along its axis (from ``distance_m`` towards
    either end of the allowed range) to keep the longest run of frames; among equally
    long runs the distance closest to ``distance_m`` wins.

    Parameters
    ----------
    root_m : (F, 3) float
        Root positions of the placed motion, world frame (camera on the +Z side).
    camera : Camera
    params : SynthParams
    height_m : float
        The actor's standing height, metres.

    Returns
    -------
    frames : slice
    distance_m : float
    """
    tan_h = (camera.width / 2) / camera.fx
    tan_v = (camera.height / 2) / camera.fy
    hi = params.max_distance_m
    full_view = (0.5 * height_m) / tan_v
    lo = max(params.min_distance_m, min(full_view, hi - 1.0))
    best: tuple[int, float, slice] | None = None
    for d in np.linspace(lo, hi, 41):
        dist = d - root_m[:, 2]
        ok = (dist >= lo) & (dist <= hi) & (np.abs(root_m[:, 0]) <= dist * tan_h - 0.3)
        a, b = _longest_run(ok)
        key = (b - a, -abs(d - params.distance_m))
        if best is None or key > (best[0], -abs(best[1] - params.distance_m)):
            best = (b - a, float(d), slice(a, b))
    assert best is not None
    if best[0] == 0:
        raise ConfigError(
            f"no frame of the motion stays within {lo}-{hi} m of the camera and in its view"
        )
    return best[2], best[1]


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
    actor = default_skeleton(params.actor)
    mesh = build_mesh(actor)
    theta = place_motion(theta, actor, mesh, params.heading_deg)
    rest = actor.rest_joints()
    stature = float(rest[:, 1].max() - rest[:, 1].min())
    keep, distance = frame_window(theta[:, 0:3], camera, params, height_m=stature)
    theta, src_idx = theta[keep], src_idx[keep]
    f = theta.shape[0]
    eye = np.array([0.0, params.camera_height_m, distance])
    target = np.array([0.0, 0.9 * params.actor.height_scale, 0.0])
    pose = CameraPose.from_look_at(eye, target)
    bg_z = render_background(camera, scene, pose)
    background = render_depth(camera, scene, pose).astype(np.float32)
    markers_v = marker_vertices(mesh)
    faces = mesh.faces
    ring = MocapRing.from_params(params, floor_to_root_m=float(np.median(theta[:, 1])))
    depth = np.empty((f, camera.height, camera.width), dtype=np.float32)
    markers = np.empty((f, len(markers_v), 3))
    visible = np.empty((f, len(markers_v)), dtype=bool)
    joints_w, _ = forward_kinematics(theta, actor)
    chunk = 64
    for s in range(0, f, chunk):
        e = min(f, s + chunk)
        verts_w = skin(theta[s:e], actor, mesh)
        for k in range(e - s):
            vw = verts_w[k]
            vc = pose.to_camera(vw)
            # the actor drawn into the background's z-buffer: the composite
            z, _ = rasterize(vc, faces, camera, zbuf=bg_z)
            clean = zbuffer_to_depth(z, camera, max_range_m=scene.max_range_m)
            depth[s + k] = apply_sensor(clean, camera, sensor, rng)
            markers[s + k] = vc[markers_v]
            visible[s + k] = ring.visible(vw, faces, markers_v, joints_w[s + k, 0])
        report(progress, f"rendering {name}", e, f)
    visible &= rng.random(visible.shape) >= params.marker_dropout_prob
    joints_cam = pose.to_camera(joints_w)
    src_frames = motion.source.frame_numbers[
        np.clip(np.rint(src_idx).astype(np.int64), 0, motion.n_frames - 1)
    ]
    config = {
        "synth": asdict(params),
        "placement": {
            "camera_distance_m": distance,
            "first_resampled_frame": first + keep.start,
            "frames": f,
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
