"""The static scene: camera poses, analytic floor / wall / box, compositing, max range."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from posetrack.camera import Camera, back_project, camera_profile, ray_directions
from posetrack.errors import ConfigError
from posetrack.raster import rasterize, zbuffer_to_depth
from posetrack.synth.scene import (
    CameraPose,
    SceneParams,
    composite,
    look_at,
    render_background,
    render_depth,
)

SR4000 = camera_profile("sr4000")
KINECT = camera_profile("kinect1")
ONLY_WALL = SceneParams(floor=False, wall=True, box=False)
ONLY_FLOOR = SceneParams(floor=True, wall=False, box=False)


def _box_mesh(centre: np.ndarray, size: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    verts = centre + 0.5 * size * corners
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    return verts, faces


def _quad(corners: list[list[float]]) -> tuple[np.ndarray, np.ndarray]:
    return np.array(corners, dtype=float), np.array([[0, 1, 2], [0, 2, 3]])


# ------------------------------------------------------------------------- camera pose
def test_look_at_puts_the_target_on_the_optical_axis() -> None:
    R, t = look_at((0.0, 1.0, 3.0), (0.0, 1.0, 0.0))
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R @ np.array([0.0, 1.0, 0.0]) + t, [0, 0, 3], atol=1e-12)
    # world up is image up (camera -y); world +X is image right; world -Z is forward
    np.testing.assert_allclose(R @ np.array([0.0, 1.0, 0.0]), [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(R @ np.array([1.0, 0.0, 0.0]), [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(R @ np.array([0.0, 0.0, -1.0]), [0, 0, 1], atol=1e-12)


def test_look_at_oblique_and_round_trip() -> None:
    eye = np.array([1.5, 2.2, 3.1])
    target = np.array([-0.3, 0.8, -0.5])
    pose = CameraPose.from_look_at(eye, target)
    np.testing.assert_allclose(pose.eye_world, eye, atol=1e-12)
    tc = pose.to_camera(target)
    assert tc[0] == pytest.approx(0.0, abs=1e-12) and tc[1] == pytest.approx(0.0, abs=1e-12)
    assert tc[2] == pytest.approx(np.linalg.norm(target - eye))
    # the image's x axis is horizontal in the world (no roll)
    assert pose.R[0, 1] == pytest.approx(0.0, abs=1e-12)
    pts = np.random.default_rng(1).normal(size=(5, 7, 3))
    np.testing.assert_allclose(pose.to_world(pose.to_camera(pts)), pts, atol=1e-12)
    # a point above the target appears above it in the image
    assert pose.to_camera(target + np.array([0.0, 0.1, 0.0]))[1] < 0


def test_look_at_and_pose_validation() -> None:
    with pytest.raises(ConfigError, match="parallel"):
        look_at((0.0, 3.0, 0.0), (0.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match="coincides"):
        look_at((1.0, 1.0, 1.0), (1.0, 1.0, 1.0))
    with pytest.raises(ConfigError, match="rotation"):
        CameraPose(np.diag([1.0, 1.0, -1.0]), np.zeros(3))
    with pytest.raises(ConfigError, match="rotation"):
        CameraPose(2 * np.eye(3), np.zeros(3))
    with pytest.raises(ConfigError, match=r"\(3, 3\)"):
        CameraPose(np.eye(2), np.zeros(3))
    pose = CameraPose(np.eye(3), np.zeros(3))
    with pytest.raises(ValueError, match="read-only"):
        pose.R[0, 0] = 2.0


def test_scene_params_validation() -> None:
    SceneParams()
    for bad in (
        {"wall_distance_m": 0.0},
        {"wall_distance_m": float("nan")},
        {"floor_height_m": float("inf")},
        {"box_size_m": (0.5, 0.0, 0.5)},
        {"box_centre_m": (0.0, float("nan"), 0.0)},
        {"max_range_m": 0.0},
    ):
        with pytest.raises(ConfigError):
            SceneParams(**bad)  # type: ignore[arg-type]
    with pytest.raises(dataclasses.FrozenInstanceError):
        SceneParams().wall = False  # type: ignore[misc]


# ------------------------------------------------------------------------- background
def test_wall_seen_head_on_reads_its_distance() -> None:
    pose = CameraPose.from_look_at((0.3, 1.2, 3.0), (0.3, 1.2, 0.0))
    z = render_background(SR4000, SceneParams(floor=False, wall_distance_m=2.0), pose)
    assert np.abs(z - 5.0).max() < 1e-12
    d = render_depth(SR4000, SceneParams(floor=False, wall_distance_m=2.0), pose)
    np.testing.assert_allclose(d, 5.0 * np.linalg.norm(ray_directions(SR4000), axis=-1))


def test_floor_seen_by_a_level_camera() -> None:
    h = 1.1
    pose = CameraPose.from_look_at((0.0, h, 3.0), (0.0, h, 0.0))
    z = render_background(KINECT, ONLY_FLOOR, pose)
    slope = (np.arange(KINECT.height) - KINECT.cy) / KINECT.fy  # per row
    expected = np.where(slope > 0, h / np.where(slope > 0, slope, 1.0), np.inf)
    np.testing.assert_allclose(z, np.broadcast_to(expected[:, None], z.shape), rtol=1e-12)
    assert np.isinf(z[: int(KINECT.cy)]).all()  # above the horizon: nothing


@pytest.mark.parametrize("with_box", [False, True])
def test_every_scene_pixel_lies_on_a_scene_surface(with_box: bool) -> None:
    params = SceneParams(box=with_box, box_centre_m=(0.4, 0.35, -0.5), wall_distance_m=2.5)
    pose = CameraPose.from_look_at((1.0, 1.6, 3.2), (0.0, 0.5, 0.0))
    z = render_background(SR4000, params, pose)
    assert np.isfinite(z).all()
    pts = pose.to_world(back_project(z, SR4000, kind="z"))
    on_floor = np.abs(pts[..., 1] - params.floor_height_m) < 1e-9
    on_wall = np.abs(pts[..., 2] + params.wall_distance_m) < 1e-9
    c = np.array(params.box_centre_m)
    half = 0.5 * np.array(params.box_size_m)
    rel = np.abs(pts - c) - half
    on_box = (rel.max(axis=-1) < 1e-9) & (np.abs(rel).min(axis=-1) < 1e-9)
    assert np.all(on_floor | on_wall | on_box)
    assert on_floor.any() and on_wall.any()
    assert (on_box & ~on_floor).any() == with_box  # the box stands on the floor
    # nothing is floating in front of the wall or below the floor
    assert np.all(pts[..., 1] >= -1e-9) and np.all(pts[..., 2] >= -params.wall_distance_m - 1e-9)


def test_box_front_face_covers_the_predicted_extent() -> None:
    # a box of 0.6 x 0.6 x 0.6 m whose front face is 2.5 m in front of the camera
    params = SceneParams(
        floor=False, wall=False, box=True, box_centre_m=(0.0, 1.0, -0.3), box_size_m=(0.6,) * 3
    )
    pose = CameraPose.from_look_at((0.0, 1.0, 2.5), (0.0, 1.0, 0.0))
    z = render_background(SR4000, params, pose)
    covered = np.isfinite(z)
    assert np.abs(z[covered] - 2.5).max() < 1e-12
    u, v = np.meshgrid(np.arange(SR4000.width), np.arange(SR4000.height))
    au = SR4000.fx * 0.3 / 2.5
    av = SR4000.fy * 0.3 / 2.5
    du, dv = np.abs(u - SR4000.cx), np.abs(v - SR4000.cy)
    assert not np.any(covered & ((du > au + 1) | (dv > av + 1)))
    assert np.all(covered[(du <= au - 1) & (dv <= av - 1)])
    assert abs(covered.sum() - 4 * au * av) <= 2 * (2 * au + 2 * av) + 4


def test_analytic_scene_equals_the_rasterised_scene() -> None:
    params = SceneParams(box=True, box_centre_m=(0.5, 0.3, -0.6), box_size_m=(0.5, 0.6, 0.4))
    pose = CameraPose.from_look_at((-0.8, 1.5, 3.0), (0.0, 0.8, 0.0))
    cam = SR4000
    analytic = render_background(cam, params, pose)
    big = 60.0
    floor_v, floor_f = _quad([[-big, 0, -big], [big, 0, -big], [big, 0, big], [-big, 0, big]])
    w = -params.wall_distance_m
    wall_v, wall_f = _quad([[-big, -1, w], [big, -1, w], [big, big, w], [-big, big, w]])
    box_v, box_f = _box_mesh(np.array(params.box_centre_m), np.array(params.box_size_m))
    verts = np.concatenate([floor_v, wall_v, box_v])
    faces = np.concatenate([floor_f, wall_f + 4, box_f + 8])
    raster, _ = rasterize(pose.to_camera(verts), faces, cam)
    both = np.isfinite(analytic) & np.isfinite(raster)
    assert np.array_equal(np.isfinite(analytic), np.isfinite(raster))
    close = np.isclose(analytic, raster, rtol=1e-9, atol=0)
    # they may differ only on the box's outline (which surface a boundary pixel sees)
    assert np.count_nonzero(both & ~close) <= 2 * (cam.width + cam.height) // 10
    assert close[both].mean() > 0.99


def test_background_is_below_the_near_distance_nowhere() -> None:
    # camera almost on the floor, looking down at it
    pose = CameraPose.from_look_at((0.0, 0.02, 1.0), (0.0, 0.0, 0.0))
    z = render_background(SR4000, ONLY_FLOOR, pose, near_m=0.05)
    fin = np.isfinite(z)
    assert fin.any()
    assert z[fin].min() >= 0.05
    assert (~fin).any()  # the floor nearer than 5 cm is not seen


# ------------------------------------------------------------------------ composition
def test_composite_and_render_depth_with_an_actor() -> None:
    cam = SR4000
    params = SceneParams(floor=False, wall_distance_m=1.0)
    pose = CameraPose.from_look_at((0.0, 1.0, 2.0), (0.0, 1.0, 0.0))
    bg = render_background(cam, params, pose)
    square = np.array([[-0.3, 0.7, 0.0], [0.3, 0.7, 0.0], [0.3, 1.3, 0.0], [-0.3, 1.3, 0.0]])
    actor, _ = rasterize(pose.to_camera(square), np.array([[0, 1, 2], [0, 2, 3]]), cam)
    z = composite(actor, bg)
    assert set(np.unique(np.round(z, 9))) == {2.0, 3.0}
    np.testing.assert_array_equal(
        z, rasterize(pose.to_camera(square), np.array([[0, 1, 2], [0, 2, 3]]), cam, zbuf=bg)[0]
    )
    d = render_depth(cam, params, pose, actor)
    np.testing.assert_allclose(d, zbuffer_to_depth(z, cam))
    with pytest.raises(ValueError, match="shapes"):
        composite(actor, bg[:-1])


def test_max_range_gives_no_return() -> None:
    pose = CameraPose.from_look_at((0.0, 1.0, 3.0), (0.0, 1.0, 0.0))
    # wall 5 m away along the axis; radial distance grows to the corners
    radial = 5.0 * np.linalg.norm(ray_directions(SR4000), axis=-1)
    d = render_depth(SR4000, dataclasses.replace(ONLY_WALL, max_range_m=5.3), pose)
    np.testing.assert_array_equal(d == 0, radial > 5.3)
    assert (d == 0).any() and (d > 0).any()
    far = render_depth(SR4000, dataclasses.replace(ONLY_WALL, wall_distance_m=12.0), pose)
    assert np.all(far == 0)  # beyond the default 10 m
    # a z-depth camera compares z with the range
    kin = Camera(64, 48, 58.0, 58.0, 31.5, 23.5, 30.0, "z")
    dz = render_depth(kin, dataclasses.replace(ONLY_WALL, max_range_m=5.0 + 1e-9), pose)
    assert np.all(np.abs(dz - 5.0) < 1e-9)
    # nothing at all: no return everywhere
    up = CameraPose.from_look_at((0.0, 1.0, 3.0), (0.0, 1.0, 10.0))
    assert np.all(render_depth(SR4000, ONLY_FLOOR, up)[: int(SR4000.cy)] == 0)
