"""``posetrack synth`` placement: the whole body in the image, the root 2–4.5 m away.

The micro-cases move a rigid box (0.5 m wide, 1.8 m high, 0.3 m deep) in front of the
Kinect v1 (640x480, f = 580 px, principal point at the centre), where the placement's
answer follows by hand: the half image spans ``tan = 240 / 580`` vertically, so a
level camera at the box's mid height (0.9 m) sees the whole box when its front face is
at least ``0.9 * 580 / 240 = 2.175`` m away, i.e. the root (box centre) at
``2.325`` m; the root may then travel ``4.5 − 2.325 = 2.175`` m towards the camera.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from posetrack.body.mesh import build_mesh
from posetrack.body.skeleton import N_DOF, default_skeleton
from posetrack.body.skinning import skin
from posetrack.camera import Camera, camera_profile, project
from posetrack.errors import ConfigError
from posetrack.mocap.load import load_motion
from posetrack.synth.scene import SceneParams
from posetrack.synth.sensor import SensorParams
from posetrack.synth.suites import SUITES, procedural_as_motion
from posetrack.synth.synthesize import (
    SynthParams,
    frame_bounds,
    frame_window,
    heading_range_deg,
    place_in_view,
    points_in_image,
    synthesize,
)

KINECT = camera_profile("kinect1")


def _box_path(z_m: np.ndarray, x_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (F, 8, 3) and roots (F, 3) of the box moving along ``z_m``."""
    corners = np.array(
        [[x, y, z] for x in (-0.25, 0.25) for y in (0.0, 1.8) for z in (-0.15, 0.15)]
    )
    root = np.stack([np.full_like(z_m, x_m), np.full_like(z_m, 0.9), z_m], axis=-1)
    verts = corners[None] + root[:, None] * np.array([1.0, 0.0, 1.0])
    return verts, root


def _in_image_by_hand(points_cam: np.ndarray, cam: Camera) -> np.ndarray:
    uv, _ = project(points_cam, cam)
    return (
        (points_cam[..., 2] > 0)
        & (uv[..., 0] >= -0.5)
        & (uv[..., 0] <= cam.width - 0.5)
        & (uv[..., 1] >= -0.5)
        & (uv[..., 1] <= cam.height - 0.5)
    )


def test_straight_line_towards_the_camera_keeps_what_fits() -> None:
    # 5 m towards the camera in 100 steps of 5 cm: 2.175 m of it fit, i.e. 44 frames
    z = np.linspace(-2.5, 2.5, 101)
    verts, root = _box_path(z)
    params = SynthParams(image_margin_px=0.0)
    place = frame_window(frame_bounds(verts, KINECT), root, KINECT, params)
    assert place.n_frames == 44
    assert place.frames == slice(0, 44)  # the earliest of the equally long runs
    e, h, s = place.eye_m
    assert h == pytest.approx(0.9, abs=1e-9)
    assert e == pytest.approx(0.0, abs=1e-6)
    assert s == pytest.approx(z[43] + 0.15 + 0.9 * 580 / 240, abs=1e-9)
    assert place.root_distance_m[0] == pytest.approx(2.325, abs=1e-9)
    assert place.root_distance_m[1] == pytest.approx(2.325 + 43 * 0.05, abs=1e-6)
    # every kept frame whole in the image; the next one, 5 cm nearer, loses its feet
    cam_pts = verts * np.array([1.0, -1.0, -1.0]) + np.array([-e, h, s])
    assert _in_image_by_hand(cam_pts[place.frames], KINECT).all()
    assert not _in_image_by_hand(cam_pts[44], KINECT).all()


def test_a_short_line_is_kept_whole_and_the_camera_moves_sideways() -> None:
    # 2 m, 1 m to the side of the world origin: all of it, camera in front of it
    z = np.linspace(-1.0, 1.0, 41)
    verts, root = _box_path(z, x_m=1.0)
    place = frame_window(
        frame_bounds(verts, KINECT), root, KINECT, SynthParams(image_margin_px=0.0)
    )
    assert place.n_frames == 41
    assert place.eye_m[0] == pytest.approx(1.0, abs=1e-6)
    assert place.root_distance_m == pytest.approx((2.325, 4.325), abs=1e-6)


def test_fixed_camera_height_and_image_margin() -> None:
    z = np.linspace(-2.5, 2.5, 101)
    verts, root = _box_path(z)
    # a camera at 1.5 m must stand back until the feet are in view: 1.5 * 580 / 240 =
    # 3.625 m from the front face, so the root may travel 4.5 - 3.775 = 0.725 m
    high = SynthParams(camera_height_m=1.5, image_margin_px=0.0)
    place = frame_window(frame_bounds(verts, KINECT), root, KINECT, high)
    assert place.n_frames == 15
    assert place.eye_m[1] == 1.5
    # a margin of 10 px: tan = 230 / 580, the front face 0.9 * 580 / 230 m away
    prm = SynthParams(image_margin_px=10.0)
    place = frame_window(frame_bounds(verts, KINECT, margin_px=10.0), root, KINECT, prm)
    assert place.n_frames == math.floor((4.5 - 0.15 - 0.9 * 580 / 230) / 0.05) + 1  # 42


def test_nothing_fits() -> None:
    verts, root = _box_path(np.zeros(3))
    with pytest.raises(ConfigError, match="no frame of the motion fits"):
        frame_window(
            frame_bounds(verts * 3.0, KINECT),
            root,
            KINECT,
            SynthParams(min_distance_m=0.5, max_distance_m=2.0),
        )


def test_points_in_image_border() -> None:
    cam = Camera(8, 6, 10.0, 11.0, 3.5, 2.5, 30.0, "radial", "tiny")
    # at z = 3 the image spans x in [-1.2, 1.2] (u = 10 x / 3 + 3.5 in [-0.5, 7.5])
    pts = np.array([[1.19, 0.0, 3.0], [1.21, 0.0, 3.0], [0.0, 0.0, -3.0], [0.0, 0.8, 3.0]])
    assert points_in_image(pts, cam).tolist() == [True, False, False, True]
    # 2 px inside: x <= (7.5 - 2 - 3.5) * 3 / 10 = 0.6
    assert points_in_image(
        np.array([[0.59, 0, 3.0], [0.61, 0, 3.0]]), cam, margin_px=2
    ).tolist() == [
        True,
        False,
    ]


def test_heading_range_unwraps_a_full_turn() -> None:
    th = np.zeros((5, N_DOF))
    th[:, 3] = np.radians([370.0, 460.0, 550.0, 640.0, 730.0])  # one full turn from 10°
    lo, hi = heading_range_deg(th)
    assert (lo, hi) == pytest.approx((10.0, 370.0))
    th[:, 3] = np.radians([-170.0, 170.0, 100.0, 0.0, -10.0])  # 200° on, through ±180
    assert heading_range_deg(th) == pytest.approx((-370.0, -170.0))


@pytest.mark.parametrize(
    "kw",
    [
        {"min_distance_m": 3.0, "max_distance_m": 2.5},
        {"max_distance_m": 12.0},
        {"camera_height_m": 0.1},
        {"image_margin_px": -1.0},
        {"heading_deg": 50.0},
    ],
)
def test_params_are_validated(kw: dict[str, float]) -> None:
    with pytest.raises(ConfigError):
        SynthParams(**kw)  # type: ignore[arg-type]


def test_procedural_walk_across_the_sr4000_keeps_its_frames_whole() -> None:
    # 2 s of walking (about 2 m) at 45° to the SR4000: at least 58 of the 60 frames
    cam = camera_profile("sr4000")
    prm = SynthParams(heading_deg=45.0, max_seconds=2.0)
    seq = synthesize(
        procedural_as_motion("walk"), cam, prm, SensorParams().clean(), SceneParams(), name="w"
    )
    place = seq.synth_config["placement"]
    assert place["frames_available"] == 60 and seq.frame_times_s.shape[0] >= 58
    assert place["body_in_image_share"] == 1.0
    # checked independently: the actor's whole mesh, skinned again, in every frame
    actor = default_skeleton(prm.actor)
    verts = skin(seq.theta, actor, build_mesh(actor))
    assert seq.camera_rotation is not None and seq.camera_translation_m is not None
    vc = verts @ seq.camera_rotation.T + seq.camera_translation_m
    assert _in_image_by_hand(vc, cam).all()
    # level camera, root 2-4.5 m away over the floor
    np.testing.assert_allclose(seq.camera_rotation[2], [0.0, 0.0, -1.0], atol=1e-12)
    root_cam = seq.joints_cam[:, 0]  # type: ignore[index]
    dist = np.hypot(root_cam[:, 0], root_cam[:, 2])
    assert dist.min() >= 2.0 and dist.max() <= 4.5 + 1e-9
    # the rendered path is centred on the world origin (the wall 2 m behind it)
    np.testing.assert_allclose(seq.theta[:, [0, 2]].mean(axis=0), 0.0, atol=1e-9)  # type: ignore[index]


@pytest.fixture(scope="module")
def standard() -> dict[str, object]:
    return {e.name: e for e in SUITES["standard"]}


@pytest.mark.realdata
def test_heldout_walk_at_the_sr4000_is_whole_in_view(
    cmu_dir: Path, standard: dict[str, object]
) -> None:
    entry = standard["walk_sr4000"]
    cam = camera_profile(entry.camera)  # type: ignore[attr-defined]
    seq = synthesize(
        load_motion(cmu_dir / entry.motion),  # type: ignore[attr-defined]
        cam,
        entry.params,  # type: ignore[attr-defined]
        SensorParams().clean(),
        SceneParams(),
        name=entry.name,  # type: ignore[attr-defined]
    )
    place = seq.synth_config["placement"]
    f = seq.frame_times_s.shape[0]
    assert f >= 0.9 * place["frames_available"] and f >= 60
    assert seq.markers_cam is not None
    markers_in = _in_image_by_hand(seq.markers_cam, cam).all(axis=1)
    assert markers_in.mean() >= 0.98
    root_cam = seq.joints_cam[:, 0]  # type: ignore[index]
    dist = np.hypot(root_cam[:, 0], root_cam[:, 2])
    assert dist.min() >= 2.0 and dist.max() <= 4.5 + 1e-9


@pytest.mark.realdata
def test_turn_sweeps_a_full_turn(cmu_dir: Path, standard: dict[str, object]) -> None:
    entry = standard["turn_sr4000"]
    prm = entry.params  # type: ignore[attr-defined]
    actor = default_skeleton(prm.actor)
    placed = place_in_view(
        load_motion(cmu_dir / entry.motion),  # type: ignore[attr-defined]
        camera_profile(entry.camera),  # type: ignore[attr-defined]
        prm,
        actor,
        build_mesh(actor),
    )
    lo, hi = heading_range_deg(placed.theta)
    assert hi - lo >= 360.0  # measured 471°
    assert placed.placement.n_frames == placed.frames_available


@pytest.mark.realdata
def test_heldout_sr4000_windows_are_kept_whole(cmu_dir: Path, standard: dict[str, object]) -> None:
    # the SR4000 windows of SUITES.md: each fits whole (placement only, no rendering)
    for name in ("kick_sr4000", "run_sr4000", "jumps_sr4000"):
        entry = standard[name]
        prm = entry.params  # type: ignore[attr-defined]
        actor = default_skeleton(prm.actor)
        placed = place_in_view(
            load_motion(cmu_dir / entry.motion),  # type: ignore[attr-defined]
            camera_profile(entry.camera),  # type: ignore[attr-defined]
            prm,
            actor,
            build_mesh(actor),
        )
        assert placed.placement.n_frames == placed.frames_available, name
        assert placed.placement.root_distance_m[1] <= 4.5
