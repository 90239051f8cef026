"""Sensor effects of a depth camera, applied to a clean rendered depth image.

Effects, in the order they are applied
--------------------------------------
Each has an on/off switch and its parameters in :class:`SensorParams`.  ``d`` is a depth
value of the camera's depth kind (radial distance for a time-of-flight camera, z for a
Kinect), metres; 0 means "no return" and stays 0 through every effect.

0. *Edges* are found once, on the clean input: a valid pixel is an edge pixel when the
   valid depths of its 3×3 neighbourhood (itself included; 0s ignored) span more than
   ``edge_threshold_m`` (``max − min``).  Both sides of a discontinuity are edge pixels.
1. **Mixed ("flying") pixels** (``mixed_pixels``): each edge pixel, with probability
   ``mixed_prob``, becomes ``t·near + (1 − t)·far`` where ``near``/``far`` are the
   smallest/largest valid depth of its 3×3 neighbourhood and ``t`` is uniform in the
   open interval (0, 1): a time-of-flight pixel that straddles a depth edge measures a
   blend of the two surfaces.
2. **Systematic bias** (``bias``): ``d ← d + bias_m + bias_per_m·d``.
3. **Gaussian noise** (``noise``): ``d ← d + σ(d)·N(0, 1)`` with
   ``σ(d) = noise_sigma_at_2m_m · (d / 2 m)²`` (``d`` the value before the noise).  The
   quadratic law is the usual model of Kinect v1 triangulation noise and a common
   approximation for time-of-flight cameras, whose returned amplitude falls with the
   square of the distance.  A value pushed to ``<= 0`` becomes 0.
4. **Quantisation** (``quantize``): ``quant_mode = "fixed"`` rounds to a multiple of
   ``quant_step_m``; ``quant_mode = "disparity"`` rounds the *inverse* depth to a
   multiple of ``quant_disparity_per_m`` (q, 1/m), ``d ← 1 / (q·round(1 / (q·d)))``, as
   a Kinect v1 that measures disparity in fixed sub-pixel steps: the depth step at ``d``
   is ``≈ q·d²`` (1.1 cm at 2 m, 4.5 cm at 4 m for q = 0.0028 /m).  A value that rounds
   to level 0 becomes 0.
5. **Edge holes** (``edge_holes``): each edge pixel, with probability
   ``edge_hole_prob``, becomes 0.  This models the invalid pixels a Kinect v1 leaves at
   object boundaries (projector shadow and matching failure); it is symmetric about the
   edge, a simplification of the one-sided shadow of the real sensor.
6. **Dropouts** (``dropout``): each valid pixel, with probability ``dropout_prob``,
   becomes 0.

Randomness
----------
:func:`apply_sensor` takes an explicit generator.  It first draws one seed per random
effect (always the same number of draws), so the realisation of one effect does not
depend on which other effects are switched on, and the result is a pure function of
the generator's state.  The noise's standard normal values are the normal quantiles of
32-bit uniform draws (:func:`standard_normals`: within 2e-6 σ of the exact quantile,
about a third of the cost of numpy's ziggurat), and the dropouts' positions are drawn as
geometric gaps (:func:`dropout_positions`), not as one uniform value per pixel.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields, replace
from typing import Literal

import numba
import numpy as np
from numpy.typing import NDArray

from posetrack.camera import Camera
from posetrack.errors import ConfigError

FloatArray = NDArray[np.float64]
QuantMode = Literal["fixed", "disparity"]

__all__ = [
    "SENSOR_PROFILES",
    "QuantMode",
    "SensorParams",
    "apply_sensor",
    "dropout_positions",
    "sensor_profile",
    "standard_normals",
]

_SWITCHES = ("mixed_pixels", "edge_holes", "bias", "noise", "quantize", "dropout")


@dataclass(frozen=True)
class SensorParams:
    """Parameters of the sensor effects (module docstring); defaults are the SR4000's.

    Attributes
    ----------
    edge_threshold_m : float
        Depth span of a 3×3 neighbourhood above which its centre is an edge pixel,
        metres (> 0).
    mixed_pixels : bool
        Switch of the mixed-pixel effect.
    mixed_prob : float
        Probability that an edge pixel becomes a mixed pixel, in [0, 1].
    bias : bool
        Switch of the systematic distance bias.
    bias_m : float
        Constant distance offset, metres.
    bias_per_m : float
        Depth-proportional offset, metres per metre (dimensionless).
    noise : bool
        Switch of the Gaussian noise.
    noise_sigma_at_2m_m : float
        Standard deviation of the noise at 2 m, metres (>= 0); it grows with the square
        of the depth.
    quantize : bool
        Switch of the quantisation.
    quant_mode : {"fixed", "disparity"}
        Fixed depth step, or fixed step of inverse depth.
    quant_step_m : float
        Depth step of the ``"fixed"`` mode, metres (> 0).
    quant_disparity_per_m : float
        Inverse-depth step ``q`` of the ``"disparity"`` mode, 1/m (> 0).
    edge_holes : bool
        Switch of the edge holes.
    edge_hole_prob : float
        Probability that an edge pixel becomes 0, in [0, 1].
    dropout : bool
        Switch of the random dropouts.
    dropout_prob : float
        Probability that a valid pixel becomes 0, in [0, 1].
    """

    edge_threshold_m: float = 0.1
    mixed_pixels: bool = True
    mixed_prob: float = 0.5
    bias: bool = True
    bias_m: float = 0.01
    bias_per_m: float = 0.0
    noise: bool = True
    noise_sigma_at_2m_m: float = 0.01
    quantize: bool = True
    quant_mode: QuantMode = "fixed"
    quant_step_m: float = 5.0 / 2**14
    quant_disparity_per_m: float = 0.0028
    edge_holes: bool = False
    edge_hole_prob: float = 0.5
    dropout: bool = True
    dropout_prob: float = 0.001

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in _SWITCHES:
                if not isinstance(value, bool):
                    raise ConfigError(f"sensor {f.name} must be true or false, got {value!r}")
            elif f.name != "quant_mode" and (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not math.isfinite(value)
            ):
                raise ConfigError(f"sensor {f.name} must be a finite number, got {value!r}")
        for name in ("mixed_prob", "edge_hole_prob", "dropout_prob"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ConfigError(f"sensor {name} must be in [0, 1], got {p}")
        for name in ("edge_threshold_m", "quant_step_m", "quant_disparity_per_m"):
            if not getattr(self, name) > 0.0:
                raise ConfigError(f"sensor {name} must be > 0, got {getattr(self, name)}")
        if self.noise_sigma_at_2m_m < 0.0:
            raise ConfigError(
                f"sensor noise_sigma_at_2m_m must be >= 0, got {self.noise_sigma_at_2m_m}"
            )
        if self.quant_mode not in ("fixed", "disparity"):
            raise ConfigError(
                f"sensor quant_mode must be 'fixed' or 'disparity', got {self.quant_mode!r}"
            )

    @classmethod
    def clean(cls) -> SensorParams:
        """Default parameters with every effect switched off (an ideal sensor)."""
        return cls(**dict.fromkeys(_SWITCHES, False))  # type: ignore[arg-type]

    def only(self, *switches: str) -> SensorParams:
        """These parameters with only the named effects switched on.

        >>> SensorParams().only("noise").bias
        False
        """
        unknown = set(switches) - set(_SWITCHES)
        if unknown:
            raise ConfigError(
                f"unknown sensor effect(s) {sorted(unknown)} (known: {', '.join(_SWITCHES)})"
            )
        return replace(self, **{s: s in switches for s in _SWITCHES})  # type: ignore[arg-type]


#: Sensor defaults per camera profile (:data:`posetrack.camera.CAMERA_PROFILES`).
SENSOR_PROFILES: dict[str, SensorParams] = {
    # MESA SR4000: 1 cm noise at 2 m, +1 cm bias, mixed pixels at about half the edge
    # pixels (one of the two sides of an edge, on average), distances in 14 bits over
    # the 5 m unambiguous range, few dropouts.
    "sr4000": SensorParams(),
    # PMD CamCube 2.0: noisier than the SR4000, a bias growing with distance, floating
    # point output (no quantisation), more low-amplitude dropouts.
    "camcube2": SensorParams(
        noise_sigma_at_2m_m=0.015,
        bias_m=0.01,
        bias_per_m=0.005,
        quantize=False,
        dropout_prob=0.005,
    ),
    # Microsoft Kinect v1: structured light, so no mixed pixels but holes at object
    # boundaries; disparity quantisation (1.1 cm at 2 m) with less random noise, no bias.
    "kinect1": SensorParams(
        mixed_pixels=False,
        edge_holes=True,
        edge_hole_prob=0.5,
        bias=False,
        noise_sigma_at_2m_m=0.003,
        quant_mode="disparity",
        quant_disparity_per_m=0.0028,
        dropout_prob=0.002,
    ),
}


def sensor_profile(camera_name: str) -> SensorParams:
    """The sensor defaults of a built-in camera profile, by name."""
    try:
        return SENSOR_PROFILES[camera_name]
    except KeyError:
        known = ", ".join(sorted(SENSOR_PROFILES))
        raise ConfigError(
            f"no sensor profile for camera {camera_name!r} (known: {known})"
        ) from None


# Implementation
# --------------
# The output is that of the plain whole-array numpy formulation of the effects (a copy
# of which the tests compare with, bit for bit): the random draws are the same values
# of the same generators in the same order, and the arithmetic is the same IEEE
# operations in the same order (numpy's ``(d / 2) ** 2`` is one multiplication),
# compiled by numba, which neither contracts ``a·b + c`` into a fused multiply-add nor
# reassociates without ``fastmath``.  ``error_model="numpy"`` only lets ``1 / 0`` be
# ``inf`` as in numpy, instead of a checked Python error, so that the loops have no
# branches and vectorise.
#
# The noise's normal values and the dropouts' positions are drawn for the whole image
# first (see "random draws" below).  :func:`_image_pass` then goes once through the
# image, row by row: it checks the depths, applies effects 2, 3, 4 and 6 to every pixel
# as if it were not an edge pixel, and finds the edge pixels.  The 3×3
# range is separable (a minimum of minima is the minimum), so the 1×3 range of each row
# is computed once into a ring of three rows that the 3×1 pass reads; minima and maxima
# are exact, so these are the values of a direct 3×3 loop.  Once all edge pixels are
# known, their draws are made and :func:`_edge_pixels` redoes them from their mixed
# depths, with their holes.


# --------------------------------------------------------------------------- random draws
#
# The noise needs one standard normal value per pixel (307,200 at 640 × 480), which
# numpy's ziggurat draws at about 18 ns each on this project's 2-core host (5.5 ms an
# image, most of the effects' time).  Each value is instead the normal quantile at
# ``p = (k + 0.5) / 2^32`` of 32 random bits ``k`` (half a raw 64-bit word of the
# generator), about 6 ns with the draw: inside [8/4096, 4088/4096] the cubic Hermite
# interpolation of a 4,096-bin table of the quantile and its slope (within 2e-6 of the
# exact quantile, in units of σ); outside it (0.4 % of the draws, |z| > 2.885, down to
# ±6.34) the quantile itself, by Newton's method on ``erfc``.  The dropouts are
# Bernoulli trials per pixel: their positions are drawn as geometric gaps, about
# ``p·N`` draws instead of ``N`` uniform ones, with the same distribution.

#: log2 of the number of bins of the quantile table.
_QUANTILE_BITS = 12
#: Bins at each end of the table where the quantile is computed, not interpolated.
_TAIL_BINS = 8


@functools.cache
def _quantile_table() -> FloatArray:
    """The cubic of each bin of the standard normal quantile ``Q`` over ``p`` in
    ``[i / B, (i + 1) / B]`` (``B`` = 2^12 bins), as coefficients ``c`` of
    ``c₀ + c₁t + c₂t² + c₃t³`` in ``t = B·p − i``: the Hermite cubic of ``Q`` and
    ``Q' = 1 / φ(Q)`` at the bin's ends, (B, 4) float64 (the two end bins, whose outer
    ends are infinite, are zeros and never read)."""
    from scipy.special import ndtri

    b = 1 << _QUANTILE_BITS
    q = np.zeros(b + 1)
    q[1:b] = ndtri(np.arange(1, b) / b)
    m = np.zeros(b + 1)  # the slope over one bin, Q'(p) / B
    m[1:b] = math.sqrt(2.0 * math.pi) * np.exp(0.5 * q[1:b] ** 2) / b
    q0, q1, m0, m1 = q[:-1], q[1:], m[:-1], m[1:]
    c = np.stack([q0, m0, 3.0 * (q1 - q0) - 2.0 * m0 - m1, 2.0 * (q0 - q1) + m0 + m1], axis=1)
    c[[0, -1]] = 0.0
    return np.ascontiguousarray(c)


@numba.njit(cache=True, error_model="numpy")
def _lower_tail_quantile(p: float) -> float:
    """The standard normal quantile of ``0 < p <= 0.5``: a rational approximation
    (Abramowitz & Stegun 26.2.23, within 4.5e-4) refined by three Newton steps on
    ``Φ(z) = erfc(−z / √2) / 2``."""
    t = math.sqrt(-2.0 * math.log(p))
    num = 2.515517 + t * (0.802853 + t * 0.010328)
    den = 1.0 + t * (1.432788 + t * (0.189269 + t * 0.001308))
    z = -(t - num / den)
    for _ in range(3):
        cdf = 0.5 * math.erfc(-z / math.sqrt(2.0))
        pdf = math.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi)
        z -= (cdf - p) / pdf
    return z


#: The bits below a quantile table bin's index, and the bounds of the interpolated bins
#: as 32-bit values: ``k`` in ``[_BODY_LO, _BODY_HI]`` is interpolated.
_FRACTION_BITS = 32 - _QUANTILE_BITS
_BODY_LO = _TAIL_BINS << _FRACTION_BITS
_BODY_HI = (((1 << _QUANTILE_BITS) - _TAIL_BINS) << _FRACTION_BITS) - 1


@numba.njit(cache=True, error_model="numpy", inline="always")
def _interpolated_quantile(k: int | np.int64, c: FloatArray) -> float:
    """The table's cubic interpolation of the quantile at ``(k + 0.5) / 2^32``, for
    ``_BODY_LO <= k <= _BODY_HI`` (``c``: :func:`_quantile_table`)."""
    i = k >> _FRACTION_BITS
    t = ((k & ((1 << _FRACTION_BITS) - 1)) + 0.5) * (1.0 / (1 << _FRACTION_BITS))
    return float(c[i, 0] + t * (c[i, 1] + t * (c[i, 2] + t * c[i, 3])))


@numba.njit(cache=True, inline="always")
def _clamped(k: np.int64) -> np.int64:
    """``k`` clamped into the interpolated bins, ``[_BODY_LO, _BODY_HI]``."""
    if k < _BODY_LO:
        return np.int64(_BODY_LO)
    return np.int64(_BODY_HI) if k > _BODY_HI else k


@numba.njit(cache=True, error_model="numpy")
def _tail_quantile(k: int | np.int64) -> float:
    """The quantile at ``(k + 0.5) / 2^32`` outside the interpolated bins."""
    if k < _BODY_LO:
        return _lower_tail_quantile((k + 0.5) / 4294967296.0)
    return -_lower_tail_quantile((4294967296.0 - k - 0.5) / 4294967296.0)


@numba.njit(cache=True, error_model="numpy")
def _normals_kernel(words: NDArray[np.uint64], n: int, c: FloatArray) -> FloatArray:
    """The ``n`` normal values of the 32-bit halves of ``words`` (low half first): a
    branch-free pass that interpolates every value (the tails' bins clamped), then the
    tails' values."""
    out = np.empty(n + 1)
    low = np.uint64(0xFFFFFFFF)
    half = np.uint64(32)
    for j in range((n + 1) // 2):
        w = words[j]
        a = np.int64(w & low)
        b = np.int64(w >> half)
        out[2 * j] = _interpolated_quantile(_clamped(a), c)
        out[2 * j + 1] = _interpolated_quantile(_clamped(b), c)
    for j in range((n + 1) // 2):
        w = words[j]
        a = np.int64(w & low)
        b = np.int64(w >> half)
        if a < _BODY_LO or a > _BODY_HI:
            out[2 * j] = _tail_quantile(a)
        if b < _BODY_LO or b > _BODY_HI:
            out[2 * j + 1] = _tail_quantile(b)
    return out[:n]


def standard_normals(gen: np.random.Generator, n: int) -> FloatArray:
    """``n`` standard normal values, as the noise draws them (module comment above):
    the exact normal quantile at ``(k + 0.5) / 2^32`` of consecutive 32-bit halves
    ``k`` of ``ceil(n / 2)`` raw 64-bit words of ``gen``'s bit generator, interpolated
    within 2e-6 inside the table.

    Parameters
    ----------
    gen : numpy.random.Generator
    n : int

    Returns
    -------
    (n,) float64
    """
    return _normals_kernel(_raw_words(gen, n), n, _quantile_table())


def _raw_words(gen: np.random.Generator, n: int) -> NDArray[np.uint64]:
    """The ``ceil(n / 2)`` raw 64-bit words that give ``n`` draws of 32 bits."""
    words: NDArray[np.uint64] = gen.bit_generator.random_raw((n + 1) // 2)
    return words


def dropout_positions(gen: np.random.Generator, n: int, prob: float) -> NDArray[np.int64]:
    """The indices in ``[0, n)`` that a Bernoulli(``prob``) trial per index selects,
    increasing: the gaps between them are geometric, drawn in chunks of about the
    expected count until they pass ``n``.

    Parameters
    ----------
    gen : numpy.random.Generator
    n : int
    prob : float
        In [0, 1].

    Returns
    -------
    (K,) int64
    """
    if prob <= 0.0 or n <= 0:
        return np.zeros(0, dtype=np.int64)
    chunk = int(n * prob * 1.1) + 16
    parts = []
    last = -1
    while last < n:
        pos = last + np.cumsum(gen.geometric(prob, size=chunk))
        parts.append(pos)
        last = int(pos[-1])
    out = np.concatenate(parts)
    return out[: int(np.searchsorted(out, n))]


@numba.njit(cache=True)
def _row_range(
    row: FloatArray, pad_min: FloatArray, pad_max: FloatArray, lo: FloatArray, hi: FloatArray
) -> None:
    """1×3 minimum and maximum of the valid (> 0) depths of one row (±inf if none).

    Parameters
    ----------
    row : (W,) float64
        Depths, metres, 0 = no return.
    pad_min, pad_max : (W + 2,) float64
        Work rows.
    lo, hi : (W,) float64
        Output: the minimum and maximum of each 1×3 window, metres.
    """
    w = row.shape[0]
    pad_min[0] = np.inf
    pad_max[0] = -np.inf
    pad_min[w + 1] = np.inf
    pad_max[w + 1] = -np.inf
    for u in range(w):
        x = row[u]
        pad_min[u + 1] = x if x > 0.0 else np.inf
        pad_max[u + 1] = x if x > 0.0 else -np.inf
    for u in range(w):
        a, b, c = pad_min[u], pad_min[u + 1], pad_min[u + 2]
        a = a if a < b else b
        lo[u] = a if a < c else c
        a, b, c = pad_max[u], pad_max[u + 1], pad_max[u + 2]
        a = a if a > b else b
        hi[u] = a if a > c else c


@numba.njit(cache=True, error_model="numpy", inline="always")
def _chain(
    x: float,
    z: float,
    u: float,
    bias: bool,
    bias_m: float,
    bias_per_m: float,
    noise: bool,
    sigma_at_2m_m: float,
    quant: int,
    quant_step_m: float,
    q_per_m: float,
    dropout: bool,
) -> float:
    """Effects 2, 3, 4 and 6 on the (possibly mixed) depth ``x`` of a valid pixel, metres.

    ``z`` is the pixel's standard normal draw, ``u`` is 1 where the pixel drops out and
    0 elsewhere (either is ignored when its effect is off), ``quant`` is 0 (off), 1
    (fixed) or 2 (disparity).  Scalars only: an array argument would cost a reference
    count per pixel.
    """
    if bias:
        x = x + bias_m + bias_per_m * x
    if noise:
        half = x / 2.0
        x = x + sigma_at_2m_m * (half * half) * z
    x = 0.0 if x <= 0.0 else x
    if quant == 1:
        x = np.rint(x / quant_step_m) * quant_step_m
    elif quant == 2:
        level = np.rint(1.0 / (q_per_m * x))  # +inf where x == 0
        ok = (level < np.inf) & (level > 0.0)
        x = 1.0 / (q_per_m * level) if ok else 0.0
    if dropout:
        x = 0.0 if u != 0.0 else x
    return x


@numba.njit(cache=True, error_model="numpy")
def _image_pass(
    d: FloatArray,
    normals: FloatArray,
    drop_at: NDArray[np.int64],
    out: NDArray[np.floating],
    find_edges: bool,
    threshold_m: float,
    bias: bool,
    bias_m: float,
    bias_per_m: float,
    noise: bool,
    sigma_at_2m_m: float,
    quant: int,
    quant_step_m: float,
    q_per_m: float,
    dropout: bool,
) -> tuple[int, NDArray[np.int64], FloatArray]:
    """Apply the non-edge effects to every pixel and find the edge pixels.

    Parameters
    ----------
    d : (H, W) float64
        Clean depth, metres, 0 = no return.
    normals : (H·W,) float64
        The noise's standard normal values in raster order (:func:`standard_normals`);
        empty without noise.
    drop_at : (K,) int64
        Flat indices of the pixels that drop out, increasing
        (:func:`dropout_positions`); empty without dropouts.
    out : (H, W) float32 or float64
        Output: the measured depth as if no pixel were an edge pixel (rounded to the
        array's type), metres, 0 = no return.
    find_edges : bool
        Whether to find the edge pixels.
    threshold_m : float
        Edge threshold on ``max − min`` of the valid 3×3 neighbourhood, metres.
    bias, bias_m, bias_per_m, noise, sigma_at_2m_m, quant_step_m, q_per_m, dropout :
    bool or float
        The fields of :class:`SensorParams` (``sigma_at_2m_m`` is
        ``noise_sigma_at_2m_m``, ``q_per_m`` is ``quant_disparity_per_m``).
    quant : int
        0 (no quantisation), 1 (``"fixed"``) or 2 (``"disparity"``).

    Returns
    -------
    n_edge : int
        Number of edge pixels ``E``, or -1 if a depth is not finite or < 0 (the other
        outputs are then incomplete).
    edge_index : (E,) int64
        Flat (raster-order) indices of the edge pixels, increasing.
    edge_values : (4, E) float64
        For the same pixels: the smallest and largest valid depth of the 3×3
        neighbourhood (metres), the normal draw and the dropout flag (1: drops out).
    """
    h, w = d.shape
    n_cap = h * w if find_edges else 0
    edge_index = np.empty(n_cap, dtype=np.int64)
    edge_f = np.empty((4, n_cap))
    # the 1×3 minima of row r in row r % 3 of the ring, its maxima in row 3 + r % 3,
    # then the 3×3 minima and maxima of the current row
    ring = np.empty((8, w))
    pad = np.empty((2, w + 2))
    lo, hi = ring[6], ring[7]
    z = np.zeros(w)  # stays 0 (and unused) without noise
    du = np.zeros(w)  # 1 where a pixel drops out
    n_edge = 0
    k_drop = 0
    for v in range(h):
        row = d[v]
        o = out[v]
        bad = 0
        for u in range(w):
            bad += not ((row[u] >= 0.0) & (row[u] < np.inf))  # also true for NaN
        if bad:
            return -1, edge_index[:0], edge_f[:, :0]
        if noise:
            z[:] = normals[v * w : (v + 1) * w]
        if dropout:
            du[:] = 0.0
            while k_drop < drop_at.shape[0] and drop_at[k_drop] < (v + 1) * w:
                du[drop_at[k_drop] - v * w] = 1.0
                k_drop += 1
        # one loop per quantisation mode, whose constant ``quant`` lets the compiler
        # drop the other modes' branches
        if quant == 0:
            for u in range(w):
                x = _chain(
                    row[u], z[u], du[u], bias, bias_m, bias_per_m, noise, sigma_at_2m_m,
                    0, quant_step_m, q_per_m, dropout,
                )  # fmt: skip
                o[u] = x if row[u] > 0.0 else 0.0
        elif quant == 1:
            for u in range(w):
                x = _chain(
                    row[u], z[u], du[u], bias, bias_m, bias_per_m, noise, sigma_at_2m_m,
                    1, quant_step_m, q_per_m, dropout,
                )  # fmt: skip
                o[u] = x if row[u] > 0.0 else 0.0
        else:
            for u in range(w):
                x = _chain(
                    row[u], z[u], du[u], bias, bias_m, bias_per_m, noise, sigma_at_2m_m,
                    2, quant_step_m, q_per_m, dropout,
                )  # fmt: skip
                o[u] = x if row[u] > 0.0 else 0.0
        if not find_edges:
            continue
        # the 1×3 ranges of row 0 (first) and of row v + 1; at the first and the last
        # row the missing neighbour row is replaced by the row itself, which leaves a
        # range as it is
        if v == 0:
            _row_range(row, pad[0], pad[1], ring[0], ring[3])
        if v + 1 < h:
            s = (v + 1) % 3
            _row_range(d[v + 1], pad[0], pad[1], ring[s], ring[3 + s])
        m = v % 3
        t = (v + 2) % 3 if v > 0 else m
        b = (v + 1) % 3 if v + 1 < h else m
        t_min, m_min, b_min = ring[t], ring[m], ring[b]
        t_max, m_max, b_max = ring[3 + t], ring[3 + m], ring[3 + b]
        n_row = 0
        for u in range(w):
            x, y, c = t_min[u], m_min[u], b_min[u]
            x = x if x < y else y
            lo[u] = x if x < c else c
            x, y, c = t_max[u], m_max[u], b_max[u]
            x = x if x > y else y
            hi[u] = x if x > c else c
            n_row += (row[u] > 0.0) & (hi[u] - lo[u] > threshold_m)
        if n_row == 0:
            continue
        for u in range(w):
            if row[u] > 0.0 and hi[u] - lo[u] > threshold_m:
                edge_index[n_edge] = v * w + u
                edge_f[0, n_edge] = lo[u]
                edge_f[1, n_edge] = hi[u]
                edge_f[2, n_edge] = z[u]
                edge_f[3, n_edge] = du[u]
                n_edge += 1
    return n_edge, edge_index[:n_edge], edge_f[:, :n_edge]


@numba.njit(cache=True, error_model="numpy")
def _edge_pixels(
    d0: FloatArray,
    out: NDArray[np.floating],
    edge_index: NDArray[np.int64],
    edge_f: FloatArray,
    mix_u: FloatArray,
    mix_k: NDArray[np.int64],
    hole_u: FloatArray,
    mixed_pixels: bool,
    mixed_prob: float,
    edge_holes: bool,
    edge_hole_prob: float,
    bias: bool,
    bias_m: float,
    bias_per_m: float,
    noise: bool,
    sigma_at_2m_m: float,
    quant: int,
    quant_step_m: float,
    q_per_m: float,
    dropout: bool,
) -> None:
    """Redo the edge pixels: mixed pixels, effects 2, 3, 4 and 6, then edge holes.

    Parameters
    ----------
    d0 : (N,) float64
        Clean depth, flattened in raster order, metres.
    out : (N,) float32 or float64
        The measured depth of :func:`_image_pass`, flattened; its edge pixels are
        overwritten.
    edge_index, edge_f : (E,) int64, (4, E) float64
        The edge pixels of :func:`_image_pass`.
    mix_u, mix_k, hole_u : (E,) float64, int64, float64
        Per edge pixel: the uniform draw that picks a mixed pixel, the integer in
        [0, 2^52) that gives its weight ``t``, the uniform draw that picks a hole (each
        may be empty when its effect is off).
    mixed_pixels, mixed_prob, edge_holes, edge_hole_prob, bias, bias_m, bias_per_m,
    noise, sigma_at_2m_m, quant, quant_step_m, q_per_m, dropout : bool, float or int
        The fields of :class:`SensorParams`, named as in :func:`_image_pass`.
    """
    for k in range(edge_index.shape[0]):
        i = edge_index[k]
        x = d0[i]
        if mixed_pixels and mix_u[k] < mixed_prob:
            # t uniform on a grid of 2^52 points inside the open interval (0, 1)
            t = (np.float64(mix_k[k]) + 0.5) / 4503599627370496.0
            x = t * edge_f[0, k] + (1.0 - t) * edge_f[1, k]
        x = _chain(
            x, edge_f[2, k], edge_f[3, k], bias, bias_m, bias_per_m, noise,
            sigma_at_2m_m, quant, quant_step_m, q_per_m, dropout,
        )  # fmt: skip
        if edge_holes and hole_u[k] < edge_hole_prob:
            x = 0.0
        out[i] = x


def apply_sensor(
    depth_m: NDArray[np.floating],
    camera: Camera,
    params: SensorParams,
    rng: np.random.Generator | int | None,
) -> NDArray[np.float32]:
    """Apply the sensor effects to a clean depth image.

    Parameters
    ----------
    depth_m : (H, W) float
        Clean depth image of ``camera.depth_kind``, metres, 0 where there is no return.
    camera : Camera
        The camera (its image shape is checked).
    params : SensorParams
        Which effects, with which parameters (module docstring for the order).
    rng : numpy.random.Generator or int or None
        Source of randomness (an int seeds a new generator).

    Returns
    -------
    (H, W) float32
        The measured depth image, metres, 0 = no return.

    Examples
    --------
    >>> import numpy as np
    >>> from posetrack.camera import camera_profile
    >>> cam = camera_profile("sr4000")
    >>> clean = np.full(cam.shape, 2.0)
    >>> out = apply_sensor(clean, cam, SensorParams().only("bias"), rng=0)
    >>> float(out[0, 0])
    2.009999990463257
    """
    gen = np.random.default_rng(rng)
    d0 = np.asarray(depth_m, dtype=np.float64)
    if d0.shape != camera.shape:
        raise ValueError(f"depth image shape {d0.shape} is not the camera's {camera.shape}")
    out = np.empty(d0.shape, dtype=np.float32)
    _measure(np.ascontiguousarray(d0), params, gen, out)
    return out


def _measure(
    d0: FloatArray, params: SensorParams, gen: np.random.Generator, out: NDArray[np.floating]
) -> None:
    """The body of :func:`apply_sensor`, with the output array given.

    Parameters
    ----------
    d0 : (H, W) float64, C-contiguous
        Clean depth image, metres, 0 = no return.
    params : SensorParams
    gen : numpy.random.Generator
        Source of randomness; left as it was if ``d0`` is invalid.
    out : (H, W) float32 or float64
        Output: the measured depth image, metres, 0 = no return (float32 for
        :func:`apply_sensor`; float64 gives the values before the final rounding, for
        tests).

    Raises
    ------
    ValueError
        A depth is not finite or < 0.
    """
    p = params
    state = gen.bit_generator.state  # put back if the image turns out to be invalid
    seeds = gen.integers(0, 2**63 - 1, size=4, dtype=np.int64)
    g_mix, g_noise, g_holes, g_drop = (np.random.default_rng(int(s)) for s in seeds)
    find_edges = p.mixed_pixels or p.edge_holes
    quant = 0 if not p.quantize else (1 if p.quant_mode == "fixed" else 2)
    effects = (
        p.bias, float(p.bias_m), float(p.bias_per_m),
        p.noise, float(p.noise_sigma_at_2m_m),
        quant, float(p.quant_step_m), float(p.quant_disparity_per_m),
        p.dropout,
    )  # fmt: skip
    n = d0.size
    normals = standard_normals(g_noise, n) if p.noise else np.zeros(0)
    drop_at = (
        dropout_positions(g_drop, n, float(p.dropout_prob))
        if p.dropout
        else np.zeros(0, dtype=np.int64)
    )
    n_edge, edge_index, edge_f = _image_pass(
        d0, normals, drop_at, out, find_edges, float(p.edge_threshold_m), *effects
    )
    if n_edge < 0:
        gen.bit_generator.state = state  # as if nothing had been drawn
        raise ValueError("depth image must be finite and >= 0 (0 = no return)")
    if find_edges:
        no_f = np.empty(0)
        mix_u, mix_k, hole_u = no_f, np.empty(0, dtype=np.int64), no_f
        if p.mixed_pixels:
            # one uniform draw per edge pixel (in raster order) decides, another gives t
            mix_u = g_mix.random(n_edge)
            mix_k = g_mix.integers(0, 2**52, size=n_edge, dtype=np.int64)
        if p.edge_holes:
            hole_u = g_holes.random(n_edge)
        _edge_pixels(
            d0.reshape(-1), out.reshape(-1), edge_index, edge_f,
            mix_u, mix_k, hole_u, p.mixed_pixels, float(p.mixed_prob),
            p.edge_holes, float(p.edge_hole_prob), *effects,
        )  # fmt: skip
