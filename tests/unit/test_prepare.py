"""Preparation of a depth frame: foreground, contours, median, cloud (SPEC "Preparation")."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from scipy import ndimage

from posetrack.camera import Camera, camera_profile, radial_to_z, z_to_radial
from posetrack.errors import ConfigError
from posetrack.mocap.procedural import ProceduralParams
from posetrack.synth.scene import SceneParams
from posetrack.synth.sensor import SensorParams, sensor_profile
from posetrack.synth.suites import procedural_as_motion
from posetrack.synth.synthesize import SynthParams, synthesize
from posetrack.tracking import prepare as P
from posetrack.tracking.frames import cam_to_world
from posetrack.tracking.prepare import Contour, PreparedFrame, PrepParams, Resolution, prepare

RAW = PrepParams(contour="none", median=False)
ERODE = PrepParams(contour="erode", median=False)


def _cam(w: int, h: int, kind: str = "z") -> Camera:
    return Camera(w, h, 10.0, 10.0, (w - 1) / 2, (h - 1) / 2, 30.0, kind)  # type: ignore[arg-type]


# --- parameters -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs",
    [
        {"margin_m": -0.1},
        {"margin_m": float("nan")},
        {"max_range_m": 0.0},
        {"erosion_connectivity": 6},
        {"contour": "erosion"},
        {"median": "yes"},
        {"resolution": "quarter"},
        {"half_min_pixels": 0},
        {"half_min_pixels": 5},
        {"cloud_scale": 0.0},
        {"cloud_scale": float("inf")},
    ],
)
def test_bad_params_raise_config_error(kwargs: dict[str, object]) -> None:
    with pytest.raises(ConfigError):
        PrepParams(**kwargs)  # type: ignore[arg-type]


def test_default_params() -> None:
    p = PrepParams()
    assert (p.margin_m, p.contour, p.erosion_connectivity, p.median, p.resolution) == (
        0.10,
        "mixed",
        8,
        True,
        "full",
    )
    assert p.cloud_scale == 1.0


# --- foreground -------------------------------------------------------------------------


def test_foreground_margin_holes_and_missing_background() -> None:
    # background 2.5 m, margin 0.25 m (both exact in binary): foreground iff d < 2.25
    cam = _cam(4, 3)
    bg = np.array(
        [
            [2.5, 2.5, 2.5, 2.5],
            [2.5, 2.5, 2.5, 2.5],
            [0.0, 0.0, 0.0, np.nan],
        ]
    )
    d = np.array(
        [
            [2.25, 2.2, 2.5, 2.4],  # exactly at the margin: not foreground
            [0.0, np.nan, np.inf, -1.0],  # no return is never foreground
            [4.0, 7.0, 0.0, 3.0],  # no background: d < max_range (6 m)
        ]
    )
    out = prepare(d, bg, cam, dataclasses.replace(RAW, margin_m=0.25))
    expected = np.array(
        [
            [False, True, False, False],
            [False, False, False, False],
            [True, False, False, True],
        ]
    )
    np.testing.assert_array_equal(out.mask, expected)
    assert out.n_points == 3


def test_default_margin_exact_value_is_not_foreground() -> None:
    cam = _cam(2, 1)
    bg = np.full((1, 2), 3.0)
    d = np.array([[3.0 - 0.1, 3.0 - 0.1 - 1e-9]])
    out = prepare(d, bg, cam, RAW)
    assert out.mask.tolist() == [[False, True]]


# --- contour deletion -------------------------------------------------------------------


def _block_minus_corner() -> tuple[np.ndarray, np.ndarray]:
    """A 7×7 frame: a 5×5 foreground block (rows/cols 1–5) without its corner (5, 5)."""
    bg = np.full((7, 7), 3.0)
    d = bg.copy()
    d[1:6, 1:6] = 2.0
    d[5, 5] = 3.0
    return d, bg


def test_erosion_8_neighbourhood_by_hand() -> None:
    d, bg = _block_minus_corner()
    out = prepare(d, bg, _cam(7, 7), ERODE)
    expected = np.zeros((7, 7), dtype=bool)
    expected[2:5, 2:5] = True
    expected[4, 4] = False  # its diagonal neighbour (5, 5) is background
    np.testing.assert_array_equal(out.mask, expected)


def test_erosion_4_neighbourhood_by_hand() -> None:
    d, bg = _block_minus_corner()
    out = prepare(d, bg, _cam(7, 7), dataclasses.replace(ERODE, erosion_connectivity=4))
    expected = np.zeros((7, 7), dtype=bool)
    expected[2:5, 2:5] = True  # (4, 4) has only a diagonal background neighbour
    np.testing.assert_array_equal(out.mask, expected)


def test_erosion_off_keeps_the_contour() -> None:
    d, bg = _block_minus_corner()
    out = prepare(d, bg, _cam(7, 7), RAW)
    np.testing.assert_array_equal(out.mask, d < 2.5)


def test_erosion_ignores_the_image_border_and_holes_by_default() -> None:
    cam = _cam(5, 4)
    bg = np.full((4, 5), 3.0)
    d = np.full((4, 5), 2.0)
    full = prepare(d, bg, cam, ERODE)
    assert full.mask.all()  # the border is not a depth edge
    d[0, 4] = 0.0  # a hole in the corner
    out = prepare(d, bg, cam, ERODE)
    expected = np.ones((4, 5), dtype=bool)
    expected[0, 4] = False  # only the hole itself: a hole is not a depth edge
    np.testing.assert_array_equal(out.mask, expected)
    out = prepare(d, bg, cam, dataclasses.replace(ERODE, erode_at_holes=True))
    expected[0:2, 3:5] = False  # the hole and its 3 in-image neighbours
    np.testing.assert_array_equal(out.mask, expected)
    d[3, 0] = 3.0  # a background pixel in the other corner: a real contour
    out = prepare(d, bg, cam, ERODE)
    expected = np.ones((4, 5), dtype=bool)
    expected[0, 4] = False
    expected[2:4, 0:2] = False  # the background pixel and its 3 in-image neighbours
    np.testing.assert_array_equal(out.mask, expected)


# --- median -----------------------------------------------------------------------------


def test_median_of_a_window_with_an_outlier() -> None:
    cam = _cam(3, 3)
    bg = np.full((3, 3), 8.0)
    d = np.array(
        [
            [2.00, 2.10, 2.05],
            [1.95, 5.00, 2.02],  # the centre is an outlier
            [1.98, 2.03, 2.01],
        ]
    )
    out = prepare(d, bg, cam, PrepParams(contour="none"))
    z = out.points_cam[..., 2]
    # centre: sorted 1.95 1.98 2.00 2.01 [2.02] 2.03 2.05 2.10 5.00
    assert z[1, 1] == pytest.approx(2.02, abs=1e-12)
    # corner (0, 0): {2.00, 2.10, 1.95, 5.00}, even count: mean of 2.00 and 2.10
    assert z[0, 0] == pytest.approx(2.05, abs=1e-12)
    # edge (0, 1): {2.00, 2.10, 2.05, 1.95, 5.00, 2.02} → mean of 2.02 and 2.05
    assert z[0, 1] == pytest.approx(2.035, abs=1e-12)


def test_median_ignores_background_and_holes() -> None:
    cam = _cam(3, 3)
    bg = np.full((3, 3), 3.0)
    d = np.array(
        [
            [2.0, 3.0, 0.0],  # background, hole
            [2.2, 2.1, np.nan],  # NaN = hole
            [3.0, 2.4, 2.3],  # background
        ]
    )
    out = prepare(d, bg, cam, PrepParams(contour="none"))
    # centre window's foreground: 2.0, 2.2, 2.1, 2.4, 2.3 → 2.2
    assert out.points_cam[1, 1, 2] == pytest.approx(2.2, abs=1e-12)
    # (2, 2): 2.1, 2.4, 2.3 → 2.3 (the NaN and the background 3.0 are left out)
    assert out.points_cam[2, 2, 2] == pytest.approx(2.3, abs=1e-12)
    np.testing.assert_array_equal(out.points_cam[~out.mask], 0.0)


def test_median_matches_numpy_on_random_windows() -> None:
    rng = np.random.default_rng(3)
    cam = _cam(12, 9)
    bg = np.full((9, 12), 4.0)
    d = rng.uniform(1.5, 3.5, size=(9, 12))
    d[rng.random(d.shape) < 0.2] = 0.0
    out = prepare(d, bg, cam, PrepParams(contour="none"))
    fg = d > 0
    for v in range(9):
        for u in range(12):
            if fg[v, u]:
                win = d[max(v - 1, 0) : v + 2, max(u - 1, 0) : u + 2]
                ref = np.median(win[win > 0])
                assert out.points_cam[v, u, 2] == pytest.approx(ref, abs=1e-12)


def test_the_median_network_selects_the_median_of_every_binary_input() -> None:
    # the 0-1 principle: a comparator network selects the median of every input iff it
    # does for all 2^9 inputs of 0s and 1s
    for bits in itertools.product([0.0, 1.0], repeat=9):
        p = list(bits)
        for a, b in P.MEDIAN9_NETWORK:
            p[a], p[b] = min(p[a], p[b]), max(p[a], p[b])
        assert p[4] == sorted(bits)[4]
        assert P._median_of_9(np.array(bits)) == sorted(bits)[4]


def test_the_median_of_full_windows_is_numpys_on_ties_and_spread_values() -> None:
    rng = np.random.default_rng(8)
    for values in (rng.uniform(1.0, 4.0, (30, 40)), rng.integers(0, 3, (30, 40)) + 2.0):
        mask = np.ones(values.shape, dtype=bool)
        mask[rng.random(values.shape) < 0.1] = False  # some windows not full
        got = P._median3(values, mask)
        for v in range(30):
            for u in range(40):
                if mask[v, u]:
                    win = values[max(v - 1, 0) : v + 2, max(u - 1, 0) : u + 2]
                    ok = mask[max(v - 1, 0) : v + 2, max(u - 1, 0) : u + 2]
                    assert got[v, u] == np.median(win[ok])
                else:
                    assert got[v, u] == 0.0


# --- back-projection --------------------------------------------------------------------


def test_plane_as_z_and_as_radial_depth_give_the_same_cloud_in_w() -> None:
    cam_z = dataclasses.replace(camera_profile("sr4000"), depth_kind="z")
    cam_r = dataclasses.replace(cam_z, depth_kind="radial")
    z = np.full(cam_z.shape, 2.0)
    r = z_to_radial(z, cam_r)
    bg = np.zeros(cam_z.shape)  # no background: everything within range is foreground
    whole = PrepParams(point_budget=0)  # every pixel of the plane, no reduction
    a = prepare(z, bg, cam_z, whole)
    b = prepare(r, bg, cam_r, whole)
    assert a.n_points == b.n_points == cam_z.width * cam_z.height
    np.testing.assert_allclose(a.cloud_w, b.cloud_w, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.cloud_w[:, 2], -2.0, rtol=0, atol=1e-9)
    # W: x right, y up, camera looking along −Z
    above = b.points_cam[0, int(cam_r.cx)]  # top row, centre column
    k = int(np.flatnonzero(b.pixel_index == int(cam_r.cx))[0])
    assert above[1] < 0 and b.cloud_w[k, 1] > 0
    right = int(np.flatnonzero(b.pixel_index == cam_r.width - 1)[0])
    assert b.cloud_w[right, 0] > 0
    # the same as the camera's own back-projection
    ref = cam_to_world(a.points_cam.reshape(-1, 3))
    np.testing.assert_allclose(a.cloud_w, ref, rtol=0, atol=1e-12)


def test_cloud_order_pixel_index_and_centroid() -> None:
    rng = np.random.default_rng(1)
    cam = _cam(8, 6)
    bg = np.full((6, 8), 4.0)
    d = rng.uniform(2.0, 3.0, size=(6, 8))
    d[rng.random(d.shape) < 0.3] = 4.0
    out = prepare(d, bg, cam, RAW)
    assert out.pixel_index.dtype == np.int64
    assert np.all(np.diff(out.pixel_index) > 0)  # row-major order
    np.testing.assert_array_equal(out.pixel_index, np.flatnonzero(out.mask))
    np.testing.assert_allclose(
        out.cloud_w, cam_to_world(out.points_cam.reshape(-1, 3)[out.pixel_index]), atol=0
    )
    np.testing.assert_allclose(out.centroid_w, out.cloud_w.mean(axis=0), atol=1e-12)


def test_cloud_scale_about_the_centroid() -> None:
    cam = _cam(9, 9)
    bg = np.full((9, 9), 4.0)
    d = np.linspace(2.0, 2.8, 81).reshape(9, 9)
    a = prepare(d, bg, cam, RAW)
    b = prepare(d, bg, cam, dataclasses.replace(RAW, cloud_scale=1.1))
    np.testing.assert_allclose(b.centroid_w, a.centroid_w, atol=1e-12)
    np.testing.assert_allclose(
        b.cloud_w - b.centroid_w, 1.1 * (a.cloud_w - a.centroid_w), atol=1e-12
    )
    np.testing.assert_array_equal(b.points_cam, a.points_cam)  # measured, unscaled


# --- half resolution --------------------------------------------------------------------


def test_half_resolution_plane() -> None:
    cam = camera_profile("sr4000")  # radial
    z = np.full(cam.shape, 2.0)
    r = z_to_radial(z, cam)
    bg = np.full(cam.shape, 4.0)
    full = prepare(r, bg, cam, PrepParams(point_budget=0))
    half = prepare(r, bg, cam, PrepParams(resolution="half", point_budget=0))
    assert half.mask.shape == (72, 88) and half.points_cam.shape == (72, 88, 3)
    assert half.camera == cam.scaled(0.5)
    assert half.camera.fx == pytest.approx(cam.fx / 2)
    assert half.camera.cx == pytest.approx((cam.cx + 0.5) / 2 - 0.5)
    assert half.n_points == 72 * 88
    np.testing.assert_allclose(half.cloud_w[:, 2], -2.0, rtol=0, atol=1e-9)
    # each half pixel's x, y is the mean of its 2×2 block's (the block's centre ray)
    blocks = full.points_cam.reshape(72, 2, 88, 2, 3).mean(axis=(1, 3))
    np.testing.assert_allclose(half.points_cam, blocks, rtol=0, atol=1e-9)


def test_half_resolution_block_rule_by_hand() -> None:
    cam = _cam(4, 4)
    bg = np.full((4, 4), 5.0)
    d = np.array(
        [
            [2.0, 2.4, 3.0, 0.0],  # block (0, 0): 4 values → 2nd smallest, 2.2
            [2.2, 2.6, 0.0, 5.0],  # block (0, 1): one value → below half_min_pixels
            [2.5, 5.0, 2.9, 2.7],  # block (1, 0): 2.5 and 2.3 → the smaller
            [0.0, 2.3, 2.8, 2.6],  # block (1, 1): 2.9 2.7 2.8 2.6 → 2.7
        ]
    )
    out = prepare(d, bg, cam, dataclasses.replace(RAW, resolution="half"))
    assert out.mask.tolist() == [[True, False], [True, True]]
    z = out.points_cam[..., 2]
    assert z[0, 0] == 2.2 and z[1, 0] == 2.3 and z[1, 1] == 2.7
    one = prepare(d, bg, cam, dataclasses.replace(RAW, resolution="half", half_min_pixels=1))
    assert one.mask.all() and one.points_cam[0, 1, 2] == 3.0


def test_half_resolution_of_an_odd_image_drops_the_last_row_and_column() -> None:
    cam = _cam(5, 7)
    out = prepare(np.full((7, 5), 2.0), np.zeros((7, 5)), cam, PrepParams(resolution="half"))
    assert out.camera.shape == (3, 2) and out.mask.shape == (3, 2)
    assert out.camera == dataclasses.replace(cam, width=4, height=6).scaled(0.5)


def test_a_point_budget_reduces_by_the_smallest_block_that_fits() -> None:
    cam = camera_profile("kinect1")  # 640 x 480
    z = np.full(cam.shape, 2.0)
    d = z_to_radial(z, cam) if cam.depth_kind == "radial" else z
    bg = np.full(cam.shape, 4.0)
    n_full = cam.width * cam.height
    # 307,200 points: 8×8 blocks give 4,800 points, 7×7 blocks 6,164 (over 6,000)
    out = prepare(d, bg, cam, PrepParams(point_budget=6000))
    assert out.mask.shape == (60, 80) and out.n_points == 4800 <= 6000
    assert out.camera == cam.scaled(1 / 8)
    assert (n_full // 49) > 6000  # so 7 would not do
    np.testing.assert_allclose(out.cloud_w[:, 2], -2.0, rtol=0, atol=1e-9)
    # each reduced pixel's ray is its block's centre ray
    full = prepare(d, bg, cam, PrepParams(point_budget=0))
    blocks = full.points_cam.reshape(60, 8, 80, 8, 3).mean(axis=(1, 3))
    np.testing.assert_allclose(out.points_cam, blocks, rtol=0, atol=1e-9)
    # a cloud within the budget is left as it is, bit for bit
    small = prepare(d, bg, cam, PrepParams(point_budget=n_full))
    np.testing.assert_array_equal(small.cloud_w, full.cloud_w)
    assert small.camera == cam


def test_a_budget_of_two_by_two_blocks_is_half_resolution_exactly(
    wave_pair: tuple[Camera, np.ndarray, np.ndarray, np.ndarray],
) -> None:
    cam, _, noisy, bg = wave_pair
    for k in (0, len(noisy) // 2):
        n = prepare(noisy[k], bg, cam).n_points
        budget = prepare(noisy[k], bg, cam, PrepParams(point_budget=n // 4 + 1))
        half = prepare(noisy[k], bg, cam, PrepParams(resolution="half"))
        assert budget.camera == half.camera
        np.testing.assert_array_equal(budget.mask, half.mask)
        np.testing.assert_array_equal(budget.cloud_w, half.cloud_w)


def test_a_larger_block_keeps_half_of_its_pixels_rule() -> None:
    cam = _cam(3, 3)
    bg = np.full((3, 3), 5.0)
    d = np.full((3, 3), 5.0)
    d.flat[[0, 1, 2, 4, 8]] = [2.0, 2.6, 2.2, 2.4, 3.0]  # 5 of 9: foreground (needs 5)
    out = prepare(d, bg, cam, dataclasses.replace(RAW, point_budget=1))
    assert out.mask.tolist() == [[True]] and out.points_cam[0, 0, 2] == 2.4  # lower median
    # 5 points again (so 3×3 blocks), but one in the 4th column, which no block covers:
    # 4 of 9 is below the share of half_min_pixels (2 of 4)
    cam4 = _cam(4, 3)
    d4 = np.full((3, 4), 5.0)
    d4[0, :3], d4[1, 1], d4[0, 3] = (2.0, 2.6, 2.2), 2.4, 2.1
    out = prepare(d4, np.full((3, 4), 5.0), cam4, dataclasses.replace(RAW, point_budget=1))
    assert out.mask.shape == (1, 1) and out.n_points == 0


def _whole_image_prepare(
    d: np.ndarray, bg: np.ndarray, cam: Camera, prm: PrepParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Steps 2-7 on the whole image (what prepare does on the foreground's window)."""
    fg = P._foreground(d, bg, prm.margin_m, prm.max_range_m)
    mask = P._contour(d, fg, prm, bg, cam)
    z = P._to_z(d, mask, cam.depth_kind == "radial", cam.fx, cam.fy, cam.cx, cam.cy)
    if prm.median:
        z = P._median3(z, mask)
    out = cam
    s = P.reduction_factor(int(mask.sum()), prm.resolution, prm.point_budget)
    if s > 1:
        out = P._reduced_camera(cam, s)
        z, mask = P._reduce(z, mask, s, -(-prm.half_min_pixels * s * s // 4))
    return P._cloud(z, mask, out.fx, out.fy, out.cx, out.cy, prm.cloud_scale)


@pytest.mark.parametrize("contour", ["mixed", "erode", "none"])
@pytest.mark.parametrize(("resolution", "budget"), [("full", 0), ("half", 0), ("full", 300)])
def test_the_foreground_window_gives_the_whole_images_values(
    wave_pair: tuple[Camera, np.ndarray, np.ndarray, np.ndarray],
    contour: Contour,
    resolution: Resolution,
    budget: int,
) -> None:
    cam, _, noisy, bg = wave_pair
    prm = PrepParams(contour=contour, resolution=resolution, point_budget=budget)
    # a person in the middle, and one cut by the image's top and left border
    shifted = np.roll(noisy[5], (-60, -70), axis=(0, 1))
    edge = np.where(np.arange(cam.height)[:, None] < 80, shifted, bg)
    for d in (noisy[0], noisy[len(noisy) // 2], edge.astype(np.float64)):
        got = prepare(d, bg, cam, prm)
        pts, cloud, index, centroid = _whole_image_prepare(
            np.asarray(d, dtype=np.float64), bg.astype(np.float64), cam, prm
        )
        assert got.n_points > 0
        np.testing.assert_array_equal(got.points_cam, pts)
        np.testing.assert_array_equal(got.cloud_w, cloud)
        np.testing.assert_array_equal(got.pixel_index, index)
        np.testing.assert_array_equal(got.centroid_w, centroid)


@pytest.mark.parametrize("contour", ["mixed", "erode"])
def test_float32_and_float64_images_give_the_same_frame(
    wave_pair: tuple[Camera, np.ndarray, np.ndarray, np.ndarray], contour: Contour
) -> None:
    # the foreground test reads float32 images as they are; the values are the same
    cam, _, noisy, bg = wave_pair
    prm = PrepParams(contour=contour)
    d32 = noisy[len(noisy) // 2].astype(np.float32)
    d32[10:12, 20:40] = np.nan  # no return, in both precisions
    d32[40, 50] = -1.0
    b32 = bg.astype(np.float32)
    ref = prepare(d32.astype(np.float64), b32.astype(np.float64), cam, prm)
    assert ref.n_points > 500
    for d, b in ((d32, b32), (d32, b32.astype(np.float64)), (d32.astype(np.float64), b32)):
        got = prepare(d, b, cam, prm)
        np.testing.assert_array_equal(got.mask, ref.mask)
        np.testing.assert_array_equal(got.cloud_w, ref.cloud_w)
        np.testing.assert_array_equal(got.pixel_index, ref.pixel_index)
    # an integer image is read as float64
    whole = prepare(np.full(cam.shape, 2, dtype=np.int64), b32, cam, prm)
    assert whole.n_points > 0


# --- bad frames -------------------------------------------------------------------------


@pytest.mark.parametrize("resolution", ["full", "half"])
@pytest.mark.parametrize("kind", ["nan", "inf", "empty", "background"])
def test_bad_frames_give_an_empty_cloud(kind: str, resolution: Resolution) -> None:
    cam = camera_profile("sr4000")
    bg = np.full(cam.shape, 3.0, dtype=np.float32)
    d = {
        "nan": np.full(cam.shape, np.nan, dtype=np.float32),
        "inf": np.full(cam.shape, np.inf, dtype=np.float32),
        "empty": np.zeros(cam.shape, dtype=np.float32),
        "background": bg.copy(),
    }[kind]
    out = prepare(d, bg, cam, PrepParams(resolution=resolution))
    assert isinstance(out, PreparedFrame)
    assert out.n_points == 0
    assert out.cloud_w.shape == (0, 3) and out.pixel_index.shape == (0,)
    assert not out.mask.any() and np.isnan(out.centroid_w).all()


def test_nan_pixels_inside_a_person_are_holes() -> None:
    cam = _cam(7, 7)
    bg = np.full((7, 7), 3.0)
    d = np.full((7, 7), 2.0)
    d[3, 3] = np.nan
    out = prepare(d, bg, cam)
    assert out.n_points == 49 - 1 and np.isfinite(out.cloud_w).all()
    out = prepare(d, bg, cam, PrepParams(contour="erode"))
    assert out.n_points == 49 - 1
    out = prepare(d, bg, cam, PrepParams(contour="erode", erode_at_holes=True))
    assert out.n_points == 49 - 9 and np.isfinite(out.cloud_w).all()


def test_wrong_shapes_raise_value_error() -> None:
    cam = _cam(4, 3)
    with pytest.raises(ValueError, match="depth"):
        prepare(np.zeros((4, 3)), np.zeros((3, 4)), cam)
    with pytest.raises(ValueError, match="background"):
        prepare(np.zeros((3, 4)), np.zeros((4, 3)), cam)


# --- rendered sequences -----------------------------------------------------------------


@pytest.fixture(scope="module")
def wave_pair() -> tuple[Camera, np.ndarray, np.ndarray, np.ndarray]:
    """The same 1 s wave at the SR4000, clean and with the SR4000 sensor effects."""
    cam = camera_profile("sr4000")
    motion = procedural_as_motion("wave", ProceduralParams(seconds=1.0))
    sp = SynthParams(max_seconds=1.0)
    clean = synthesize(motion, cam, sp, SensorParams().clean(), SceneParams(), name="wave")
    noisy = synthesize(motion, cam, sp, sensor_profile("sr4000"), SceneParams(), name="wave")
    assert clean.depth_m is not None and noisy.depth_m is not None
    np.testing.assert_array_equal(clean.background_m, noisy.background_m)
    return cam, clean.depth_m, noisy.depth_m, clean.background_m


def test_rendered_clean_mask_is_the_person_minus_its_contour(
    wave_pair: tuple[Camera, np.ndarray, np.ndarray, np.ndarray],
) -> None:
    cam, clean, _, bg = wave_pair
    for k in range(0, clean.shape[0], 5):
        d = clean[k].astype(np.float64)
        person = (d > 0) & (d < bg - 0.1)
        contourless = ndimage.binary_erosion(person, np.ones((3, 3)), border_value=1)
        out = prepare(clean[k], bg, cam, PrepParams(contour="erode"))
        assert person.sum() > 1500
        np.testing.assert_array_equal(out.mask, contourless)
        # the clean person is smooth: the median changes z by millimetres only
        zc = radial_to_z(d, cam)
        dz = np.abs(out.points_cam[..., 2] - zc)[out.mask]
        assert np.percentile(dz, 99) < 0.02


def test_rendered_clean_mask_of_the_mixed_filter_is_the_person(
    wave_pair: tuple[Camera, np.ndarray, np.ndarray, np.ndarray],
) -> None:
    """Without mixed pixels the filter keeps the person, its contour too (all but 1 pixel
    in 6 frames); the median at the contour moves z by up to 3.5 cm (99th percentile)."""
    cam, clean, _, bg = wave_pair
    for k in range(0, clean.shape[0], 5):
        d = clean[k].astype(np.float64)
        person = (d > 0) & (d < bg - 0.1)
        out = prepare(clean[k], bg, cam)
        assert not (out.mask & ~person).any()
        assert out.mask.sum() >= person.sum() - 2
        dz = np.abs(out.points_cam[..., 2] - radial_to_z(d, cam))[out.mask]
        assert np.percentile(dz, 99) < 0.04


@pytest.mark.parametrize("contour", ["erode", "mixed"])
def test_rendered_noisy_few_mixed_pixels_survive(
    wave_pair: tuple[Camera, np.ndarray, np.ndarray, np.ndarray], contour: Contour
) -> None:
    """Mixed pixels: measured more than 15 cm from the clean surface at their pixel.

    Of the mixed pixels that pass the foreground test, about 5 % survive the erosion and
    1.0 % the median too (0.45 % of the cloud), while the mask covers only 75 % of the
    clean person.  The mixed-pixel filter lets 2.1 % through and the median hardly
    changes that (2.1 %, 0.8 % of the cloud: pixels just outside the person that took
    its depth, one pixel too wide a silhouette), and the mask covers 86 % of the person.
    Keeping the small pieces well in front of the background (``speck_keep_gap_m``
    0.5 m, the default) lets 4.5 % through, 3.9 % after the median (1.5 % of the
    cloud): some specks of mixed pixels float as far from the wall as a hand would.
    """
    cam, clean, noisy, bg = wave_pair
    n_mixed = n_surviving = n_cloud = 0
    n_surviving_raw = 0
    coverage = []
    for k in range(clean.shape[0]):
        c = clean[k].astype(np.float64)
        n = noisy[k].astype(np.float64)
        zc = radial_to_z(c, cam)
        mixed = (np.abs(n - c) > 0.15) & (n > 0) & (n < bg - 0.1)
        out = prepare(noisy[k], bg, cam, PrepParams(contour=contour))
        raw = prepare(noisy[k], bg, cam, PrepParams(contour=contour, median=False))
        bad = out.mask & (np.abs(out.points_cam[..., 2] - zc) > 0.15)
        bad_raw = raw.mask & (np.abs(raw.points_cam[..., 2] - zc) > 0.15)
        n_mixed += int(mixed.sum())
        n_surviving += int(bad.sum())
        n_surviving_raw += int(bad_raw.sum())
        n_cloud += out.n_points
        person = (c > 0) & (c < bg - 0.1)
        coverage.append((out.mask & person).sum() / person.sum())
    assert n_mixed > 3000  # the sensor made plenty of them
    if contour == "erode":
        assert n_surviving_raw < 0.08 * n_mixed  # erosion removes most
        assert n_surviving < 0.015 * n_mixed  # the median most of the rest
        assert n_surviving < 0.006 * n_cloud
        assert 0.7 < min(coverage) < 0.8
    else:
        assert n_surviving_raw < 0.05 * n_mixed
        assert n_surviving < 0.045 * n_mixed
        assert n_surviving < 0.02 * n_cloud
        assert min(coverage) > 0.84


def test_a_depth_image_of_another_shape_is_a_posetrack_error() -> None:
    """Issue 10: ``prepare`` and ``back_project`` raise the project's error class (also a
    ValueError), which the command line turns into one line."""
    from posetrack.camera import back_project
    from posetrack.errors import ImageShapeError, PosetrackError

    cam = Camera(8, 6, 10.0, 10.0, 4.0, 3.0, 30.0, "z")
    bad = np.full((5, 8), 2.0)
    with pytest.raises(ImageShapeError, match=r"depth image shape \(5, 8\)") as ei:
        prepare(bad, np.full((6, 8), 3.0), cam)
    assert isinstance(ei.value, PosetrackError) and isinstance(ei.value, ValueError)
    with pytest.raises(ImageShapeError, match="background shape"):
        prepare(np.full((6, 8), 2.0), bad, cam)
    with pytest.raises(ImageShapeError):
        back_project(bad, cam)
