"""Sensor effects: mixed pixels at edges only, noise law, bias, dropouts, quantisation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from posetrack.camera import CAMERA_PROFILES, camera_profile
from posetrack.errors import ConfigError
from posetrack.raster import rasterize, zbuffer_to_depth
from posetrack.synth.sensor import SENSOR_PROFILES, SensorParams, apply_sensor, sensor_profile

SR4000 = camera_profile("sr4000")
KINECT = camera_profile("kinect1")
CLEAN = SensorParams.clean()


def _square_before_wall(camera_name: str = "sr4000") -> np.ndarray:
    """Clean depth of a 0.8 m square at 2 m in front of a wall at 3 m (camera's kind)."""
    cam = camera_profile(camera_name)
    wall = np.full(cam.shape, 3.0)
    sq = np.array([[-0.4, -0.4, 2.0], [0.4, -0.4, 2.0], [0.4, 0.4, 2.0], [-0.4, 0.4, 2.0]])
    z, _ = rasterize(sq, np.array([[0, 1, 2], [0, 2, 3]]), cam, zbuf=wall)
    return zbuffer_to_depth(z, cam)


def _dilate(mask: np.ndarray) -> np.ndarray:
    """Pixels within one pixel (8-neighbourhood) of the mask."""
    p = np.pad(mask, 1)
    h, w = mask.shape
    out = np.zeros_like(mask)
    for dv in range(3):
        for du in range(3):
            out |= p[dv : dv + h, du : du + w]
    return out


def _local(depth: np.ndarray, fn: str) -> np.ndarray:
    """3x3 min or max of the valid pixels."""
    fill = np.inf if fn == "min" else -np.inf
    p = np.pad(np.where(depth > 0, depth, fill), 1, constant_values=fill)
    h, w = depth.shape
    stack = np.stack([p[dv : dv + h, du : du + w] for dv in range(3) for du in range(3)])
    out: np.ndarray = stack.min(axis=0) if fn == "min" else stack.max(axis=0)
    return out


def test_mixed_pixels_appear_only_at_edges_and_lie_between_the_surfaces() -> None:
    clean = _square_before_wall()
    params = dataclasses.replace(CLEAN.only("mixed_pixels"), mixed_prob=1.0)
    out = apply_sensor(clean, SR4000, params, np.random.default_rng(3))
    changed = out != clean.astype(np.float32)
    # discontinuities: horizontal or vertical neighbours more than 0.1 m apart
    jump = np.zeros(clean.shape, dtype=bool)
    dh = np.abs(np.diff(clean, axis=1)) > 0.1
    dv = np.abs(np.diff(clean, axis=0)) > 0.1
    jump[:, :-1] |= dh
    jump[:, 1:] |= dh
    jump[:-1, :] |= dv
    jump[1:, :] |= dv
    assert jump.sum() > 100
    near_edge = _dilate(jump)
    assert changed.any()
    assert np.all(near_edge[changed])  # within 1 pixel of a discontinuity
    assert not np.any(changed & ~near_edge)  # nothing away from the edges changes
    fg, bg = _local(clean, "min"), _local(clean, "max")
    assert np.all(out[changed] > fg[changed].astype(np.float32))
    assert np.all(out[changed] < bg[changed].astype(np.float32))
    # with p = 1 every pixel on either side of the edge is mixed
    assert np.all(changed[jump])
    # the mixing weight is uniform: the mean weight is about 1/2
    t = (bg[changed] - out[changed]) / (bg[changed] - fg[changed])
    assert abs(t.mean() - 0.5) < 4 * np.sqrt(1 / 12 / t.size)


def test_mixed_pixel_probability_and_no_mixing_with_no_return() -> None:
    clean = _square_before_wall()
    params = dataclasses.replace(CLEAN.only("mixed_pixels"), mixed_prob=0.3)
    out = apply_sensor(clean, SR4000, params, 5)
    edge = _local(clean, "max") - _local(clean, "min") > 0.1
    rate = np.count_nonzero(out[edge] != clean[edge].astype(np.float32)) / edge.sum()
    assert abs(rate - 0.3) < 4 * np.sqrt(0.3 * 0.7 / edge.sum())
    # a square in front of nothing (no return) has no mixed pixels
    alone = np.where(clean < 2.5, clean, 0.0)
    out = apply_sensor(alone, SR4000, params.only("mixed_pixels"), 5)
    np.testing.assert_array_equal(out, alone.astype(np.float32))


@pytest.mark.parametrize("depth", [2.0, 3.0, 1.2])
def test_noise_has_the_standard_deviation_of_its_law(depth: float) -> None:
    params = CLEAN.only("noise")
    clean = np.full(SR4000.shape, depth)
    out = apply_sensor(clean, SR4000, params, np.random.default_rng(11)).astype(np.float64)
    sigma = params.noise_sigma_at_2m_m * (depth / 2.0) ** 2
    assert out.std() == pytest.approx(sigma, rel=0.05)
    assert abs(out.mean() - depth) < 4 * sigma / np.sqrt(out.size)
    if depth == 2.0:
        assert out.std() == pytest.approx(0.01, rel=0.05)
    if depth == 3.0:
        assert out.std() == pytest.approx(0.01 * 2.25, rel=0.05)


def test_bias_adds_exactly_its_value_and_no_return_stays_zero() -> None:
    clean = _square_before_wall()
    clean[:10] = 0.0
    params = dataclasses.replace(CLEAN.only("bias"), bias_m=0.01, bias_per_m=0.002)
    out = apply_sensor(clean, SR4000, params, 0)
    valid = clean > 0
    expected = (clean + 0.01 + 0.002 * clean).astype(np.float32)
    np.testing.assert_array_equal(out[valid], expected[valid])
    assert np.all(out[~valid] == 0)
    noisy = apply_sensor(clean, SR4000, CLEAN.only("bias", "noise"), 0)
    assert np.all(noisy[~valid] == 0) and np.all(noisy[valid] > 0)


def test_dropouts_occur_at_their_rate() -> None:
    clean = _square_before_wall()
    clean[:, :40] = 0.0  # no-return pixels are not counted
    valid = clean > 0
    params = dataclasses.replace(CLEAN.only("dropout"), dropout_prob=0.1)
    out = apply_sensor(clean, SR4000, params, np.random.default_rng(2))
    n = int(valid.sum())
    dropped = np.count_nonzero(out[valid] == 0)
    assert abs(dropped - 0.1 * n) < 4 * np.sqrt(n * 0.1 * 0.9)
    kept = valid & (out > 0)
    np.testing.assert_array_equal(out[kept], clean[kept].astype(np.float32))
    assert np.all(out[~valid] == 0)


def test_fixed_quantisation_gives_multiples_of_the_step() -> None:
    step = 0.005
    params = dataclasses.replace(CLEAN.only("quantize"), quant_step_m=step)
    clean = np.linspace(0.5, 6.0, SR4000.width * SR4000.height).reshape(SR4000.shape)
    out = apply_sensor(clean, SR4000, params, 0).astype(np.float64)
    k = out / step
    assert np.abs(k - np.round(k)).max() < 1e-4
    assert np.abs(out - clean).max() <= step / 2 + 1e-6
    assert len(np.unique(np.round(k))) == pytest.approx(5.5 / step, abs=2)


def test_disparity_quantisation_step_grows_with_depth_squared() -> None:
    q = 0.0028
    params = dataclasses.replace(
        CLEAN.only("quantize"), quant_mode="disparity", quant_disparity_per_m=q
    )
    clean = np.linspace(0.8, 4.5, KINECT.width * KINECT.height).reshape(KINECT.shape)
    out = apply_sensor(clean, KINECT, params, 0).astype(np.float64)
    level = 1.0 / (q * out)  # inverse depth in units of q
    assert np.abs(level - np.round(level)).max() < 1e-3
    levels = np.unique(out)
    steps = np.diff(levels)
    mid = 0.5 * (levels[1:] + levels[:-1])
    np.testing.assert_allclose(steps, q * mid**2, rtol=0.02)
    # about 1.1 cm at 2 m and 4.5 cm at 4 m
    assert steps[np.argmin(np.abs(mid - 2.0))] == pytest.approx(0.0112, rel=0.03)
    assert steps[np.argmin(np.abs(mid - 4.0))] == pytest.approx(0.0448, rel=0.03)
    # the rounding error is at most half a step
    assert np.all(np.abs(out - clean) <= 0.5 * q * np.maximum(out, clean) ** 2 + 1e-6)


def test_edge_holes_only_at_edges() -> None:
    clean = _square_before_wall("kinect1")
    params = dataclasses.replace(CLEAN.only("edge_holes"), edge_hole_prob=1.0)
    out = apply_sensor(clean, KINECT, params, 0)
    edge = _local(clean, "max") - _local(clean, "min") > params.edge_threshold_m
    assert edge.sum() > 100
    np.testing.assert_array_equal(out == 0, edge)
    np.testing.assert_array_equal(out[~edge], clean[~edge].astype(np.float32))


def test_clean_params_change_nothing() -> None:
    clean = _square_before_wall()
    out = apply_sensor(clean, SR4000, CLEAN, 0)
    assert out.dtype == np.float32 and out.shape == SR4000.shape
    np.testing.assert_array_equal(out, clean.astype(np.float32))


@pytest.mark.parametrize("name", sorted(CAMERA_PROFILES))
def test_profiles_are_deterministic_and_seed_dependent(name: str) -> None:
    clean = _square_before_wall(name)
    clean[:5] = 0.0
    params = sensor_profile(name)
    cam = camera_profile(name)
    a = apply_sensor(clean, cam, params, np.random.default_rng(42))
    b = apply_sensor(clean, cam, params, np.random.default_rng(42))
    c = apply_sensor(clean, cam, params, np.random.default_rng(43))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert a.dtype == np.float32
    assert np.all(np.isfinite(a)) and np.all(a >= 0)
    assert np.all(a[:5] == 0)
    # realistic: most pixels within a few centimetres of the truth
    valid = a > 0
    assert valid.mean() > 0.9
    assert np.median(np.abs(a[valid] - clean[valid])) < 0.03


def test_effects_draw_independent_streams() -> None:
    clean = np.full(SR4000.shape, 2.0)
    noise = apply_sensor(clean, SR4000, CLEAN.only("noise"), 7)
    both = apply_sensor(clean, SR4000, CLEAN.only("noise", "dropout"), 7)
    kept = both > 0
    assert (~kept).any()
    np.testing.assert_array_equal(both[kept], noise[kept])


def test_profiles_match_the_cameras() -> None:
    assert set(SENSOR_PROFILES) == set(CAMERA_PROFILES)
    sr = sensor_profile("sr4000")
    assert sr.noise and sr.noise_sigma_at_2m_m == 0.01 and sr.mixed_pixels
    kin = sensor_profile("kinect1")
    assert kin.quantize and kin.quant_mode == "disparity"
    assert not kin.mixed_pixels and kin.edge_holes
    assert kin.noise_sigma_at_2m_m < sr.noise_sigma_at_2m_m
    with pytest.raises(ConfigError, match="known"):
        sensor_profile("xtion")


@pytest.mark.parametrize(
    "bad",
    [
        {"mixed_prob": 1.5},
        {"dropout_prob": -0.1},
        {"edge_hole_prob": float("nan")},
        {"noise_sigma_at_2m_m": -0.01},
        {"edge_threshold_m": 0.0},
        {"quant_step_m": 0.0},
        {"quant_disparity_per_m": -1.0},
        {"quant_mode": "log"},
        {"bias_m": float("inf")},
        {"noise": 1},
        {"bias_m": "0.01"},
    ],
)
def test_invalid_params_raise_config_error(bad: dict[str, object]) -> None:
    with pytest.raises(ConfigError, match="sensor"):
        SensorParams(**bad)  # type: ignore[arg-type]


def test_bad_input_raises() -> None:
    with pytest.raises(ValueError, match="shape"):
        apply_sensor(np.zeros((3, 3)), SR4000, CLEAN, 0)
    bad = np.full(SR4000.shape, 2.0)
    bad[0, 0] = -1.0
    with pytest.raises(ValueError, match=">= 0"):
        apply_sensor(bad, SR4000, CLEAN, 0)
    with pytest.raises(ConfigError, match="unknown"):
        CLEAN.only("glare")
