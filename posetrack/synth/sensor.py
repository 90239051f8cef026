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
the generator's state.
"""

from __future__ import annotations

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

__all__ = ["SENSOR_PROFILES", "QuantMode", "SensorParams", "apply_sensor", "sensor_profile"]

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
# :func:`_image_pass` goes once through the image, row by row.  It draws the row's
# normal and dropout values from the two numpy generators themselves (numba's
# ``Generator.standard_normal`` and ``random`` are ports of numpy's algorithms that
# advance the generator's own bit generator, so one value at a time in raster order
# gives the values of numpy's one draw for the whole image; the normals cost about half
# as much as in numpy's own loop), checks the depths, applies effects 2, 3, 4 and 6 to
# every pixel as if it were not an edge pixel, and finds the edge pixels.  The 3×3
# range is separable (a minimum of minima is the minimum), so the 1×3 range of each row
# is computed once into a ring of three rows that the 3×1 pass reads; minima and maxima
# are exact, so these are the values of a direct 3×3 loop.  Once all edge pixels are
# known, their draws are made and :func:`_edge_pixels` redoes them from their mixed
# depths, with their holes.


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
    dropout_prob: float,
) -> float:
    """Effects 2, 3, 4 and 6 on the (possibly mixed) depth ``x`` of a valid pixel, metres.

    ``z`` is the pixel's standard normal draw, ``u`` its uniform dropout draw (either
    is ignored when its effect is off), ``quant`` is 0 (off), 1 (fixed) or 2
    (disparity).  Scalars only: an array argument would cost a reference count per
    pixel.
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
        x = 0.0 if u < dropout_prob else x
    return x


@numba.njit(cache=True, error_model="numpy")
def _image_pass(
    d: FloatArray,
    g_noise: np.random.Generator,
    g_drop: np.random.Generator,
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
    dropout_prob: float,
) -> tuple[int, NDArray[np.int64], FloatArray]:
    """Apply the non-edge effects to every pixel and find the edge pixels.

    Parameters
    ----------
    d : (H, W) float64
        Clean depth, metres, 0 = no return.
    g_noise, g_drop : numpy.random.Generator
        The generators of the noise and of the dropouts: with the effect on, one
        standard normal value, resp. one uniform value, is drawn per pixel (raster
        order).
    out : (H, W) float32 or float64
        Output: the measured depth as if no pixel were an edge pixel (rounded to the
        array's type), metres, 0 = no return.
    find_edges : bool
        Whether to find the edge pixels.
    threshold_m : float
        Edge threshold on ``max − min`` of the valid 3×3 neighbourhood, metres.
    bias, bias_m, bias_per_m, noise, sigma_at_2m_m, quant_step_m, q_per_m, dropout,
    dropout_prob : bool or float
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
        neighbourhood (metres), the normal draw and the dropout draw.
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
    du = np.ones(w)  # stays 1 (and unused) without dropouts
    n_edge = 0
    for v in range(h):
        row = d[v]
        o = out[v]
        bad = 0
        for u in range(w):
            bad += not ((row[u] >= 0.0) & (row[u] < np.inf))  # also true for NaN
        if bad:
            return -1, edge_index[:0], edge_f[:, :0]
        if noise:
            for u in range(w):
                z[u] = g_noise.standard_normal()
        if dropout:
            for u in range(w):
                du[u] = g_drop.random()
        # one loop per quantisation mode, whose constant ``quant`` lets the compiler
        # drop the other modes' branches
        if quant == 0:
            for u in range(w):
                x = _chain(
                    row[u], z[u], du[u], bias, bias_m, bias_per_m, noise, sigma_at_2m_m,
                    0, quant_step_m, q_per_m, dropout, dropout_prob,
                )  # fmt: skip
                o[u] = x if row[u] > 0.0 else 0.0
        elif quant == 1:
            for u in range(w):
                x = _chain(
                    row[u], z[u], du[u], bias, bias_m, bias_per_m, noise, sigma_at_2m_m,
                    1, quant_step_m, q_per_m, dropout, dropout_prob,
                )  # fmt: skip
                o[u] = x if row[u] > 0.0 else 0.0
        else:
            for u in range(w):
                x = _chain(
                    row[u], z[u], du[u], bias, bias_m, bias_per_m, noise, sigma_at_2m_m,
                    2, quant_step_m, q_per_m, dropout, dropout_prob,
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
    dropout_prob: float,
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
    noise, sigma_at_2m_m, quant, quant_step_m, q_per_m, dropout, dropout_prob : bool,
    float or int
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
            sigma_at_2m_m, quant, quant_step_m, q_per_m, dropout, dropout_prob,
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
        p.dropout, float(p.dropout_prob),
    )  # fmt: skip
    n_edge, edge_index, edge_f = _image_pass(
        d0, g_noise, g_drop, out, find_edges, float(p.edge_threshold_m), *effects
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
