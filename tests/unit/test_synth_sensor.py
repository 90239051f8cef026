"""Sensor effects: mixed pixels at edges only, noise law, bias, dropouts, quantisation;
the compiled implementation against a plain numpy formulation, bit for bit."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats
from scipy.special import ndtri

from posetrack.camera import CAMERA_PROFILES, Camera, camera_profile
from posetrack.errors import ConfigError
from posetrack.raster import rasterize, zbuffer_to_depth
from posetrack.synth import sensor
from posetrack.synth.sensor import (
    _SWITCHES,
    SENSOR_PROFILES,
    SensorParams,
    apply_sensor,
    sensor_profile,
)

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


def test_quantisation_rounds_halves_to_even() -> None:
    # as numpy.round: 1.5 and 2.5 steps both give 2 steps, 3.5 and 4.5 give 4
    cam = Camera(4, 1, 4.0, 1.0, 1.5, 0.0, 30.0, "z")
    clean = np.array([[0.375, 0.625, 0.875, 1.125]])
    params = dataclasses.replace(CLEAN.only("quantize"), quant_step_m=0.25)
    out = apply_sensor(clean, cam, params, 0)
    np.testing.assert_array_equal(out, np.array([[0.5, 0.5, 1.0, 1.0]], dtype=np.float32))
    # disparity: at 4 m, 1 / (q·d) = 0.5 levels for q = 0.5 /m rounds to level 0: no return
    params = dataclasses.replace(params, quant_mode="disparity", quant_disparity_per_m=0.5)
    out = apply_sensor(np.array([[4.0, 4.0, 0.8, 2.0]]), cam, params, 0)
    np.testing.assert_array_equal(out, np.array([[0.0, 0.0, 1.0, 2.0]], dtype=np.float32))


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


# --- the compiled implementation against the plain numpy formulation -------------------


def _reference_apply_sensor(
    depth_m: np.ndarray, params: SensorParams, rng: np.random.Generator | int
) -> np.ndarray:
    """The effects in whole-array numpy, as the module docstring states them."""
    gen = np.random.default_rng(rng)
    d0 = np.array(depth_m, dtype=np.float64)
    seeds = gen.integers(0, 2**63 - 1, size=4, dtype=np.int64)
    g_mix, g_noise, g_holes, g_drop = (np.random.default_rng(int(s)) for s in seeds)
    valid0 = d0 > 0.0
    d = d0.copy()
    lo, hi = _local(d0, "min"), _local(d0, "max")
    edge = valid0 & (hi - lo > params.edge_threshold_m)
    rows, cols = np.nonzero(edge)
    n_edge = rows.size
    if params.mixed_pixels:
        pick = g_mix.random(n_edge) < params.mixed_prob
        t = (g_mix.integers(0, 2**52, size=n_edge, dtype=np.int64) + 0.5) / 2.0**52
        r, c, t = rows[pick], cols[pick], t[pick]
        d[r, c] = t * lo[r, c] + (1.0 - t) * hi[r, c]
    if params.bias:
        d = np.where(valid0, d + params.bias_m + params.bias_per_m * d, 0.0)
    if params.noise:
        sigma = params.noise_sigma_at_2m_m * (d / 2.0) ** 2
        normal = sensor.standard_normals(g_noise, d.size).reshape(d.shape)
        d = np.where(valid0, d + sigma * normal, 0.0)
    d[d <= 0.0] = 0.0
    if params.quantize:
        if params.quant_mode == "fixed":
            d = np.round(d / params.quant_step_m) * params.quant_step_m
        else:
            q = params.quant_disparity_per_m
            with np.errstate(divide="ignore", over="ignore"):
                level = np.round(1.0 / (q * d))
            ok = np.isfinite(level) & (level > 0)
            d = np.where(ok, 1.0 / (q * np.where(ok, level, 1.0)), 0.0)
    if params.edge_holes:
        hole = g_holes.random(n_edge) < params.edge_hole_prob
        d[rows[hole], cols[hole]] = 0.0
    if params.dropout:
        d.reshape(-1)[sensor.dropout_positions(g_drop, d.size, params.dropout_prob)] = 0.0
    d[~valid0] = 0.0
    return d  # apply_sensor returns d.astype(np.float32)


def _assert_same_as_reference(
    depth: np.ndarray, cam: Camera, params: SensorParams, seed: int
) -> None:
    """Same bits as the reference, and the caller's generator left in the same state.

    Also before the final rounding to float32, which would hide most differences in
    the last bit of a float64 operation.
    """
    g_ref, g_new = np.random.default_rng(seed), np.random.default_rng(seed)
    ref = _reference_apply_sensor(depth, params, g_ref)
    out = apply_sensor(depth, cam, params, g_new)
    assert out.dtype == np.float32 and out.shape == ref.shape
    assert out.tobytes() == ref.astype(np.float32).tobytes()
    assert g_new.bit_generator.state == g_ref.bit_generator.state
    out64 = np.empty(ref.shape)
    sensor._measure(
        np.ascontiguousarray(depth, dtype=np.float64), params, np.random.default_rng(seed), out64
    )
    assert out64.tobytes() == ref.tobytes()


def _variants(name: str) -> list[SensorParams]:
    """A profile's defaults, each effect alone, all of them, the other quantisation."""
    base = sensor_profile(name)
    out = [base, base.only(*_SWITCHES)]
    out += [base.only(s) for s in _SWITCHES]
    other = "disparity" if base.quant_mode == "fixed" else "fixed"
    out.append(dataclasses.replace(base.only(*_SWITCHES), quant_mode=other))
    out.append(
        dataclasses.replace(
            base.only(*_SWITCHES), mixed_prob=1.0, edge_hole_prob=1.0, dropout_prob=0.3
        )
    )
    return out


def _scene_with_gaps(camera_name: str) -> np.ndarray:
    """The square before the wall with no-return rows, columns and scattered pixels."""
    clean = _square_before_wall(camera_name)
    rng = np.random.default_rng(17)
    clean[rng.random(clean.shape) < 0.02] = 0.0
    clean[:3] = 0.0
    clean[:, -2:] = -0.0  # a negative zero is a valid "no return"
    return clean


@pytest.mark.parametrize("name", sorted(CAMERA_PROFILES))
def test_apply_sensor_equals_the_numpy_formulation_bit_for_bit(name: str) -> None:
    # the SR4000 camera (small images, quick reference) with every profile's effects
    clean = _scene_with_gaps("sr4000")
    for k, params in enumerate(_variants(name)):
        _assert_same_as_reference(clean, SR4000, params, seed=k)
    _assert_same_as_reference(clean.astype(np.float32), SR4000, sensor_profile(name), seed=99)


def test_apply_sensor_equals_the_numpy_formulation_at_kinect_resolution() -> None:
    clean = _scene_with_gaps("kinect1")
    for k, name in enumerate(sorted(SENSOR_PROFILES)):
        _assert_same_as_reference(clean, KINECT, sensor_profile(name), seed=k)


@settings(max_examples=60, deadline=None)
@given(
    h=st.integers(1, 9),
    w=st.integers(1, 9),
    seed=st.integers(0, 2**31 - 1),
    switches=st.tuples(*(st.booleans() for _ in _SWITCHES)),
    disparity=st.booleans(),
    zero_share=st.floats(0.0, 1.0),
)
def test_apply_sensor_equals_the_numpy_formulation_on_small_images(
    h: int,
    w: int,
    seed: int,
    switches: tuple[bool, ...],
    disparity: bool,
    zero_share: float,
) -> None:
    rng = np.random.default_rng(seed)
    depth = rng.choice([0.5, 1.0, 1.03, 2.0, 3.5], size=(h, w)) + rng.normal(0, 0.01, (h, w))
    depth[rng.random((h, w)) < zero_share] = 0.0
    cam = Camera(w, h, float(w), float(h), (w - 1) / 2, (h - 1) / 2, 30.0, "z")
    params = dataclasses.replace(
        SensorParams(
            **dict(zip(_SWITCHES, switches, strict=True)),  # type: ignore[arg-type]
        ),
        quant_mode="disparity" if disparity else "fixed",
        quant_disparity_per_m=0.05,  # coarse, so that levels round to 0 at depth
        quant_step_m=0.02,
        noise_sigma_at_2m_m=0.3,  # strong, so that some values are pushed below 0
        bias_m=-0.4,
        bias_per_m=0.01,
        mixed_prob=0.6,
        edge_hole_prob=0.4,
        dropout_prob=0.2,
    )
    _assert_same_as_reference(depth, cam, params, seed)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -1e-9])
def test_an_invalid_depth_in_any_row_raises_and_draws_nothing(bad: float) -> None:
    depth = _square_before_wall()
    depth[100, 50] = bad
    gen = np.random.default_rng(5)
    before = gen.bit_generator.state
    with pytest.raises(ValueError, match="finite and >= 0"):
        apply_sensor(depth, SR4000, sensor_profile("sr4000"), gen)
    assert gen.bit_generator.state == before


def _halves(gen: np.random.Generator, n: int) -> np.ndarray:
    """The 32-bit halves (low half first) of the raw words that give ``n`` draws."""
    words = gen.bit_generator.random_raw((n + 1) // 2)
    k = np.empty(2 * words.size, dtype=np.int64)
    k[0::2] = words & np.uint64(0xFFFFFFFF)
    k[1::2] = words >> np.uint64(32)
    return k[:n]


@pytest.mark.parametrize("seed", [0, 8, 2**40 + 3])
def test_the_normals_are_the_exact_quantiles_of_their_bits(seed: int) -> None:
    # 10^6 values: thousands in the tails' bins, where the quantile is computed
    n = 1_000_001
    gen, ref = np.random.default_rng(seed), np.random.default_rng(seed)
    z = sensor.standard_normals(gen, n)
    bits = _halves(ref, n)
    exact = ndtri((bits + 0.5) / 2.0**32)
    assert z.shape == (n,)
    assert np.abs(z - exact).max() < 2e-6
    tails = (bits < 8 << 20) | (bits >= 4088 << 20)  # outside the interpolated bins
    assert tails.sum() > 1000
    np.testing.assert_allclose(z[tails], exact[tails], rtol=1e-12)
    assert gen.bit_generator.state == ref.bit_generator.state


def test_the_normals_of_the_extreme_bits() -> None:
    # the smallest and largest 32-bit values, the tables' ends and the median
    k = np.array(
        [0, 1, (8 << 20) - 1, 8 << 20, 2**31 - 1, 2**31, (4088 << 20) - 1, 4088 << 20, 2**32 - 1]
    )
    got = np.array([sensor._tail_quantile(int(x)) for x in k[[0, 1, 2, 7, 8]]])
    np.testing.assert_allclose(got, ndtri((k[[0, 1, 2, 7, 8]] + 0.5) / 2.0**32), rtol=1e-13)
    table = sensor._quantile_table()
    body = np.array([sensor._interpolated_quantile(int(x), table) for x in k[3:7]])
    np.testing.assert_allclose(body, ndtri((k[3:7] + 0.5) / 2.0**32), atol=2e-6)
    assert got[0] == pytest.approx(-6.3379577, abs=1e-6) and got[-1] == -got[0]


def test_the_normals_are_standard_normal() -> None:
    z = sensor.standard_normals(np.random.default_rng(3), 400_000)
    assert abs(z.mean()) < 4 / np.sqrt(z.size)
    assert z.std() == pytest.approx(1.0, abs=4 * np.sqrt(2 / z.size))
    assert stats.kstest(z, "norm").pvalue > 1e-3
    # the tails as often as the normal law says
    for c in (2.0, 3.0, 4.0):
        expected = 2 * stats.norm.sf(c) * z.size
        assert abs(np.count_nonzero(np.abs(z) > c) - expected) < 5 * np.sqrt(expected) + 1


@pytest.mark.parametrize("prob", [0.002, 0.1, 0.7])
def test_dropout_positions_are_bernoulli_trials(prob: float) -> None:
    n = 200_000
    pos = sensor.dropout_positions(np.random.default_rng(4), n, prob)
    assert pos.dtype == np.int64 and np.all(np.diff(pos) > 0)
    assert pos[0] >= 0 and pos[-1] < n
    assert abs(pos.size - prob * n) < 5 * np.sqrt(n * prob * (1 - prob))
    # independent of the position: the same rate in each half, gaps geometric
    half = np.count_nonzero(pos < n // 2)
    assert abs(half - pos.size / 2) < 5 * np.sqrt(pos.size / 4)
    gaps = np.diff(pos)
    sd = np.sqrt(1 - prob) / prob  # of a geometric gap
    assert abs(gaps.mean() - 1 / prob) < 5 * sd / np.sqrt(gaps.size)
    assert gaps.std() == pytest.approx(sd, rel=0.2)


def test_dropout_positions_at_the_extreme_rates() -> None:
    g = np.random.default_rng(0)
    assert sensor.dropout_positions(g, 1000, 0.0).size == 0
    np.testing.assert_array_equal(sensor.dropout_positions(g, 1000, 1.0), np.arange(1000))
    assert sensor.dropout_positions(g, 0, 0.5).size == 0
    a = sensor.dropout_positions(np.random.default_rng(9), 5000, 0.01)
    b = sensor.dropout_positions(np.random.default_rng(9), 5000, 0.01)
    np.testing.assert_array_equal(a, b)


def test_all_switch_combinations_equal_the_numpy_formulation() -> None:
    clean = _scene_with_gaps("sr4000")
    base = dataclasses.replace(SensorParams(), edge_holes=True, dropout_prob=0.05)
    for k, on in enumerate(itertools.product([False, True], repeat=len(_SWITCHES))):
        params = dataclasses.replace(base, **dict(zip(_SWITCHES, on, strict=True)))  # type: ignore[arg-type]
        _assert_same_as_reference(clean, SR4000, params, seed=k)
