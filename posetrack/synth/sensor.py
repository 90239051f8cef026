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


@numba.njit(cache=True)
def _neighbourhood_range(d: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Smallest and largest valid (> 0) depth of each 3×3 neighbourhood (±inf if none)."""
    h, w = d.shape
    lo = np.empty((h, w))
    hi = np.empty((h, w))
    for v in range(h):
        v0, v1 = max(v - 1, 0), min(v + 2, h)
        for u in range(w):
            a = np.inf
            b = -np.inf
            for vv in range(v0, v1):
                for uu in range(max(u - 1, 0), min(u + 2, w)):
                    x = d[vv, uu]
                    if x > 0.0:
                        if x < a:
                            a = x
                        if x > b:
                            b = x
            lo[v, u] = a
            hi[v, u] = b
    return lo, hi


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
    d0 = np.array(depth_m, dtype=np.float64)
    if d0.shape != camera.shape:
        raise ValueError(f"depth image shape {d0.shape} is not the camera's {camera.shape}")
    if not np.isfinite(d0).all() or (d0 < 0.0).any():
        raise ValueError("depth image must be finite and >= 0 (0 = no return)")
    seeds = gen.integers(0, 2**63 - 1, size=4, dtype=np.int64)
    g_mix, g_noise, g_holes, g_drop = (np.random.default_rng(int(s)) for s in seeds)

    valid0 = d0 > 0.0
    d = d0.copy()
    if params.mixed_pixels or params.edge_holes:
        lo, hi = _neighbourhood_range(d0)
        edge = valid0 & (hi - lo > params.edge_threshold_m)
    else:
        edge = np.zeros(d0.shape, dtype=bool)

    n_edge = int(np.count_nonzero(edge))
    if params.mixed_pixels:
        # one uniform draw per edge pixel (in raster order) decides, another gives t,
        # uniform on a grid of 2^52 points inside the open interval (0, 1)
        pick = g_mix.random(n_edge) < params.mixed_prob
        t = (g_mix.integers(0, 2**52, size=n_edge, dtype=np.int64) + 0.5) / 2.0**52
        rows, cols = np.nonzero(edge)
        rows, cols, t = rows[pick], cols[pick], t[pick]
        d[rows, cols] = t * lo[rows, cols] + (1.0 - t) * hi[rows, cols]
    if params.bias:
        d = np.where(valid0, d + params.bias_m + params.bias_per_m * d, 0.0)
    if params.noise:
        sigma = params.noise_sigma_at_2m_m * (d / 2.0) ** 2
        d = np.where(valid0, d + sigma * g_noise.standard_normal(d.shape), 0.0)
    d[d <= 0.0] = 0.0
    if params.quantize:
        if params.quant_mode == "fixed":
            step = params.quant_step_m
            d = np.round(d / step) * step
        else:
            q = params.quant_disparity_per_m
            with np.errstate(divide="ignore"):
                level = np.round(1.0 / (q * d))  # +inf where d == 0
            ok = np.isfinite(level) & (level > 0)
            d = np.where(ok, 1.0 / (q * np.where(ok, level, 1.0)), 0.0)
    if params.edge_holes:
        rows, cols = np.nonzero(edge)
        hole = g_holes.random(n_edge) < params.edge_hole_prob
        d[rows[hole], cols[hole]] = 0.0
    if params.dropout:
        d[g_drop.random(d.shape) < params.dropout_prob] = 0.0
    d[~valid0] = 0.0
    return d.astype(np.float32)
