"""The viewing direction: a plane fit to the torso, smoothed over time (paper §2).

Paper §2, "Normalization"; SPEC "Normalisation".  The point cloud is normalised by the
person's heading so that the database need not hold every viewing direction.

Per frame (:meth:`ViewDirectionFilter.update`)
----------------------------------------------
1. **Centre.**  The centre of the cloud is its per-axis **median** (``centre = "median"``,
   the default), which an outstretched arm or a stray blob moves far less than the mean;
   ``centre = "centroid"`` takes the mean, as the paper's "center of M_I" may be read.
2. **Torso points.**  The cloud points within ``torso_radius_m`` (0.15 m) of the centre.
   Fewer than ``min_torso_points`` of them: no direction this frame (below).
3. **Plane fit.**  The covariance ``Σ = (1/n) Σᵢ (pᵢ − p̄)(pᵢ − p̄)ᵀ`` of the torso points
   and its eigenvalues ``λ₀ ≤ λ₁ ≤ λ₂`` (``numpy.linalg.eigh``).  The normal ``n`` is the
   eigenvector of ``λ₀``, turned to point towards the camera: the camera is the origin of
   the tracker frame ``W`` (:mod:`posetrack.tracking.frames`), so ``n`` is negated when
   ``n · (0 − p̄) < 0``.
4. **Heading.**  ``n`` projected on the horizontal plane of ``W`` (its XZ plane) as an
   angle in the body-model convention (:mod:`posetrack.body.skeleton`): a body of yaw
   ``h`` (a rotation about +Y) faces ``(sin h, 0, cos h)``, so the plane's heading is

   ``ψ = atan2(n_x, n_z)``,

   0 when the person faces +Z (the camera), positive when turned towards the person's
   left.  A normal with a horizontal part below 1e-6 gives no direction.
5. **Torso-shape correction** (``torso_depth_ratio``; a **[choice]** beyond the paper).
   The torso is not a plane but roughly an elliptic cylinder, depth ``b`` by width
   ``a``.  The plane through its visible front is tangent to the ellipse where the ray
   from the camera through the torso's centre meets it, and there the surface faces the
   camera more than the body does: for a body turned by ``β`` away from that ray, the
   normal is turned by only ``φ`` with ``tan φ = ρ² tan β``, ``ρ = b / a``.  On the
   rendered actor (``ρ`` about 0.6) the uncorrected plane gives 16° for a 30° turn and
   −20° for −40°.  The correction inverts the relation about the torso → camera
   azimuth ``γ = atan2(−p̄_x, −p̄_z)``:

   ``φ = wrap(ψ − γ)``,  ``raw_heading = γ + atan2(sin φ, ρ² cos φ)``.

   ``ρ = 1`` is the paper's estimate (``raw_heading = ψ``).  The default 0.67 is the
   value that removes the bias on the rendered benchmark (median error over procedural
   motions at headings 0, ±15, 30, ±40, 45° drops from 14° to 4°), close to the
   depth/breadth ratio of an adult torso; the price is that noise and asymmetric poses
   are amplified by up to ``1/ρ²`` (about 2.2) near frontal views.

Adaptive smoothing
------------------
The fit is trusted less when it is not planar (an arm in front of the torso, the centre
off the torso: ``λ₀`` relatively large) or not round (the torso patch cut by the legs or
the image border, an arm across it: ``λ₁`` much smaller than ``λ₂``).  With the ratios

    ``r_p = λ₀ / λ₁``  (0 for a plane, 1 for a blob),
    ``r_c = λ₁ / λ₂``  (1 for a round patch, 0 for a line),

two scores ramp linearly between two thresholds each::

    P = clip((p_zero − r_p) / (p_zero − p_full), 0, 1)     planarity
    C = clip((r_c − c_zero) / (c_full − c_zero), 0, 1)     circularity
    α = alpha_max · P · C                                   the frame's weight

(``P = 1`` for ``r_p <= p_full``, ``P = 0`` for ``r_p >= p_zero``; likewise ``C``.)  The
smoothed heading moves by the fraction ``α`` of its circular difference to the frame's
heading, i.e. it is averaged on the circle with no jump at ±π:

    ``h_t = wrap(h_{t−1} + α · wrap(raw_t − h_{t−1}))``,  ``wrap`` into (−π, π].

So a frame moves the estimate by exactly ``α · |wrap(raw_t − h_{t−1})|``.

The default ramps were set on rendered SR4000 frames (procedural walk, wave, kick, punch,
reach, squat, turn at headings 0, 30, −40°; full and half resolution): the torso patch
gives ``r_p`` about 0.02–0.08 and ``r_c`` about 0.6–0.99 there, with a median heading
error of 4–5°; frames with ``r_p > 0.08`` or ``r_c < 0.6`` (arms across the torso, the
body turned side-on or away) had median errors of 11–50°.  A hemisphere (a ball seen from
one side) gives ``r_p = 0.25``, a filled ball about 1: no trust.  Sensor noise adds its
variance to ``λ₀``, so a much noisier sensor may need a larger ``p_zero``.

Heading through a full turn (``heading_sign = "continuous"``; beyond the paper)
-----------------------------------------------------------------------------
A plane fit gives an *axis*: the normal of a torso seen from behind points at the camera
just as that of a torso seen from the front does, so step 3's "towards the camera" rule
(``heading_sign = "camera"``, the paper's) can only give headings within ±90° of the
camera direction, and a body turned past that is normalised the wrong way round.  In
``"continuous"`` mode the sign is resolved from a **reference heading**, the heading of
a pose that is already known to follow the body: the tracker passes the yaw of this
frame's local-optimisation hypothesis (refined from the previous final pose), or of the
previous final pose.  Per frame:

1. the prior is the previous smoothed heading, pulled towards the reference by the
   fraction ``follow_pose``: ``h' = wrap(h_{t−1} + β · wrap(ref − h_{t−1}))``; between
   trusted plane fits (a body seen side-on gives weight 0) the estimate so follows the
   tracked body round the turn instead of freezing;
2. of the two headings the axis allows, ``raw`` and ``wrap(raw + π)``, the one nearer
   to the reference is taken (nearer to the prior when there is no reference);
3. the smoothing step below then runs from ``h'`` on that heading.

The result is an angle in (−π, π] that moves continuously through a full turn (it is
kept wrapped, and every step is a circular difference, so there is no jump at ±π).
Without any reference (the first frame, or after the track was lost) the camera rule
holds; the tracker then tries both signs and lets the vote choose
(:class:`posetrack.tracking.tracker.Tracker`).

State
-----
The filter holds the one piece of state of the tracker, the smoothed heading.  The first
update (at construction or after :meth:`~ViewDirectionFilter.reset`) takes the frame's
heading as it is when its ``α >= min_init_weight``; until then the filter reports heading
0 (facing the camera) with ``initialised = False``.  A frame without a direction (too few
torso points, a degenerate fit, a non-finite cloud) keeps the previous estimate, with
weight 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numba
import numpy as np
from numpy.typing import NDArray

from posetrack.errors import ConfigError

FloatArray = NDArray[np.float64]
Centre = Literal["median", "centroid"]
HeadingSign = Literal["camera", "continuous"]

__all__ = [
    "Centre",
    "HeadingSign",
    "ViewDirParams",
    "ViewDirectionFilter",
    "ViewEstimate",
    "wrap_angle",
]

_MIN_HORIZONTAL = 1e-6


def wrap_angle(angle_rad: float) -> float:
    """An angle wrapped into (−π, π], radians."""
    a = math.remainder(angle_rad, 2.0 * math.pi)  # in [−π, π]
    return math.pi if a == -math.pi else a


@dataclass(frozen=True)
class ViewDirParams:
    """Parameters of the viewing-direction estimate (module docstring for the formulas).

    Attributes
    ----------
    torso_radius_m : float
        Torso points lie within this distance of the cloud's centre, metres (0.15).
    centre : {"median", "centroid"}
        The cloud's centre: per-axis median (default) or mean.
    min_torso_points : int
        Fewer torso points than this give no direction (>= 3; 20).
    alpha_max : float
        Smoothing factor of a perfect fit, in (0, 1] (0.5: at 30 fps a good estimate
        follows the body within a few frames).
    p_full, p_zero : float
        Planarity ramp on ``λ₀ / λ₁``: full trust at or below ``p_full`` (0.08), none at
        or above ``p_zero`` (0.2), ``0 <= p_full < p_zero``.
    c_zero, c_full : float
        Circularity ramp on ``λ₁ / λ₂``: no trust at or below ``c_zero`` (0.4), full at
        or above ``c_full`` (0.7), ``0 <= c_zero < c_full <= 1``.
    min_init_weight : float
        The first estimate is taken from a frame whose weight ``α`` is at least this
        (0.05), in [0, alpha_max].
    torso_depth_ratio : float
        Depth-to-width ratio ``ρ`` of the torso's cross section for the shape correction
        (step 5), in (0, 1]; 1 turns the correction off (the paper's plane normal), 0.67
        by default.
    heading_sign : {"continuous", "camera"}
        How the sign of the plane's axis is chosen (module docstring, "Heading through
        a full turn"): from a reference heading, so that a body turned past 90° keeps
        its heading (default), or always towards the camera (the paper).
    follow_pose : float
        ``β`` in [0, 1]: the fraction by which each frame's prior moves towards the
        reference heading before the plane fit is applied (0.3); only with
        ``heading_sign = "continuous"`` and a reference.
    """

    torso_radius_m: float = 0.15
    centre: Centre = "median"
    min_torso_points: int = 20
    alpha_max: float = 0.5
    p_full: float = 0.08
    p_zero: float = 0.2
    c_zero: float = 0.4
    c_full: float = 0.7
    min_init_weight: float = 0.05
    torso_depth_ratio: float = 0.67
    heading_sign: HeadingSign = "continuous"
    follow_pose: float = 0.3

    def __post_init__(self) -> None:
        for name in (
            "torso_radius_m",
            "alpha_max",
            "p_full",
            "p_zero",
            "c_zero",
            "c_full",
            "min_init_weight",
            "torso_depth_ratio",
            "follow_pose",
        ):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not math.isfinite(value)
            ):
                raise ConfigError(f"viewdir.{name} must be a finite number, got {value!r}")
        if not self.torso_radius_m > 0.0:
            raise ConfigError(f"viewdir.torso_radius_m must be > 0, got {self.torso_radius_m}")
        if self.centre not in ("median", "centroid"):
            raise ConfigError(f"viewdir.centre must be 'median' or 'centroid', got {self.centre!r}")
        if (
            isinstance(self.min_torso_points, bool)
            or not isinstance(self.min_torso_points, int)
            or self.min_torso_points < 3
        ):
            raise ConfigError(
                f"viewdir.min_torso_points must be an integer >= 3, got {self.min_torso_points!r}"
            )
        if not 0.0 < self.alpha_max <= 1.0:
            raise ConfigError(f"viewdir.alpha_max must be in (0, 1], got {self.alpha_max}")
        if not 0.0 <= self.p_full < self.p_zero:
            raise ConfigError(
                f"viewdir needs 0 <= p_full < p_zero, got {self.p_full}, {self.p_zero}"
            )
        if not 0.0 <= self.c_zero < self.c_full <= 1.0:
            raise ConfigError(
                f"viewdir needs 0 <= c_zero < c_full <= 1, got {self.c_zero}, {self.c_full}"
            )
        if not 0.0 < self.torso_depth_ratio <= 1.0:
            raise ConfigError(
                f"viewdir.torso_depth_ratio must be in (0, 1], got {self.torso_depth_ratio}"
            )
        if self.heading_sign not in ("camera", "continuous"):
            raise ConfigError(
                f"viewdir.heading_sign must be 'camera' or 'continuous', got {self.heading_sign!r}"
            )
        if not 0.0 <= self.follow_pose <= 1.0:
            raise ConfigError(f"viewdir.follow_pose must be in [0, 1], got {self.follow_pose}")
        if not 0.0 <= self.min_init_weight <= self.alpha_max:
            raise ConfigError(
                f"viewdir.min_init_weight must be in [0, alpha_max], got {self.min_init_weight}"
            )


@dataclass(frozen=True, eq=False)
class ViewEstimate:
    """The viewing direction after one frame.

    Attributes
    ----------
    heading_rad : float
        Smoothed heading, radians in (−π, π], body-model convention (module docstring);
        0 while ``initialised`` is False.
    raw_heading_rad : float
        This frame's heading from the plane fit, radians; NaN when the frame gave none.
    weight : float
        This frame's smoothing factor ``α = alpha_max · P · C`` in [0, alpha_max]; 0 when
        the frame gave no direction.
    eigenvalues : (3,) float64
        ``λ₀ <= λ₁ <= λ₂`` of the torso points' covariance, m²; NaN when not fitted.
    planarity : float
        Planarity score ``P`` in [0, 1] (0 when not fitted).
    circularity : float
        Circularity score ``C`` in [0, 1] (0 when not fitted).
    normal_w : (3,) float64
        Plane normal, unit, frame ``W``, towards the camera; NaN when not fitted.
    n_torso_points : int
        Number of torso points.
    initialised : bool
        Whether the filter holds an estimate (``heading_rad`` is meaningful).
    """

    heading_rad: float
    raw_heading_rad: float
    weight: float
    eigenvalues: FloatArray
    planarity: float
    circularity: float
    normal_w: FloatArray
    n_torso_points: int
    initialised: bool


def _ramp(x: float, zero: float, full: float) -> float:
    """Linear ramp: 0 at ``zero``, 1 at ``full``, clipped to [0, 1]."""
    return min(1.0, max(0.0, (x - zero) / (full - zero)))


@numba.njit(cache=True)
def _near_median(pts: NDArray[np.float64], radius2_m2: float) -> NDArray[np.float64]:
    """Step 1 with the median centre: the points (N >= 1, 3) within ``sqrt(radius2_m2)``
    of the per-axis median, in their order: numpy's ``np.median(pts, axis=0)`` and
    squared distances ``(dx² + dy²) + dz²``, the same values, compiled (a whole
    :meth:`ViewDirectionFilter.update` 0.34 → 0.19 ms, median over a suite's frames)."""
    n = pts.shape[0]
    centre = np.empty(3)
    for c in range(3):
        centre[c] = np.median(pts[:, c].copy())
    keep = np.empty(n, dtype=np.bool_)
    m = 0
    for i in range(n):
        dx = pts[i, 0] - centre[0]
        dy = pts[i, 1] - centre[1]
        dz = pts[i, 2] - centre[2]
        keep[i] = dx * dx + dy * dy + dz * dz <= radius2_m2
        m += keep[i]
    out = np.empty((m, 3))
    k = 0
    for i in range(n):
        if keep[i]:
            out[k] = pts[i]
            k += 1
    return out


class ViewDirectionFilter:
    """Stateful, adaptively smoothed estimate of the person's heading (module docstring).

    Parameters
    ----------
    params : ViewDirParams, optional
        Defaults: ``ViewDirParams()``.

    Examples
    --------
    A flat square, 3 m in front of the camera, facing it:

    >>> import numpy as np
    >>> g = np.linspace(-0.2, 0.2, 21)
    >>> x, y = np.meshgrid(g, g)
    >>> cloud = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, -3.0)])
    >>> est = ViewDirectionFilter().update(cloud)
    >>> bool(abs(est.heading_rad) < 1e-9), est.initialised, est.weight
    (True, True, 0.5)
    """

    def __init__(self, params: ViewDirParams | None = None) -> None:
        self._params = params if params is not None else ViewDirParams()
        self._heading: float | None = None

    @property
    def params(self) -> ViewDirParams:
        """The filter's parameters."""
        return self._params

    def reset(self) -> None:
        """Forget the estimate (a new sequence, or the track was lost)."""
        self._heading = None

    @property
    def heading_rad(self) -> float | None:
        """The current smoothed heading, radians, or None before the first estimate."""
        return self._heading

    def set_heading(self, heading_rad: float) -> None:
        """Replace the estimate (the tracker's choice after a restart), radians."""
        if not math.isfinite(heading_rad):
            raise ValueError(f"heading must be finite, got {heading_rad}")
        self._heading = wrap_angle(heading_rad)

    def smooth(self, raw_heading_rad: float, weight: float) -> float | None:
        """The smoothing step alone (module docstring, "Adaptive smoothing").

        Moves the estimate by the fraction ``weight`` of its circular difference to
        ``raw_heading_rad``; an uninitialised filter takes ``raw_heading_rad`` as it is
        when ``weight >= min_init_weight`` (and ``weight > 0``).

        Parameters
        ----------
        raw_heading_rad : float
            A measured heading, radians (finite).
        weight : float
            Its smoothing factor, in [0, 1].

        Returns
        -------
        float or None
            The new smoothed heading in (−π, π], or None while uninitialised.
        """
        if not math.isfinite(raw_heading_rad):
            raise ValueError(f"raw heading must be finite, got {raw_heading_rad}")
        if not 0.0 <= weight <= 1.0:
            raise ValueError(f"weight must be in [0, 1], got {weight}")
        if self._heading is None:
            if weight >= self.params.min_init_weight and weight > 0.0:
                self._heading = wrap_angle(raw_heading_rad)
        else:
            step = weight * wrap_angle(raw_heading_rad - self._heading)
            self._heading = wrap_angle(self._heading + step)
        return self._heading

    def _keep(self, n_torso: int, eig: FloatArray | None = None) -> ViewEstimate:
        nan3 = np.full(3, np.nan)
        return ViewEstimate(
            heading_rad=self._heading if self._heading is not None else 0.0,
            raw_heading_rad=math.nan,
            weight=0.0,
            eigenvalues=eig if eig is not None else nan3,
            planarity=0.0,
            circularity=0.0,
            normal_w=nan3,
            n_torso_points=n_torso,
            initialised=self._heading is not None,
        )

    def _heading_from_normal(self, normal: FloatArray, mean: FloatArray) -> float:
        """Step 4 (and 5): the heading of the normal, corrected for the torso's shape."""
        psi = math.atan2(float(normal[0]), float(normal[2]))
        rho = self.params.torso_depth_ratio
        if rho == 1.0:
            return psi
        gamma = math.atan2(-float(mean[0]), -float(mean[2]))  # torso → camera azimuth
        phi = wrap_angle(psi - gamma)
        return wrap_angle(gamma + math.atan2(math.sin(phi), rho * rho * math.cos(phi)))

    def update(
        self, cloud_w: NDArray[np.floating], reference_heading_rad: float | None = None
    ) -> ViewEstimate:
        """Fit the torso plane of one frame's cloud and update the smoothed heading.

        Parameters
        ----------
        cloud_w : (N, 3) float
            The frame's foreground points, metres, tracker world frame ``W``
            (:attr:`posetrack.tracking.prepare.PreparedFrame.cloud_w`).  Rows with a
            non-finite coordinate are ignored.
        reference_heading_rad : float, optional
            The heading of a pose that follows the body (radians, body-model
            convention), which resolves the sign of the plane's axis and pulls the
            estimate along (``heading_sign = "continuous"``; ignored otherwise).

        Returns
        -------
        ViewEstimate
        """
        prm = self.params
        pts = np.asarray(cloud_w, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"cloud_w must have shape (N, 3), got {pts.shape}")
        ref = reference_heading_rad
        if prm.heading_sign != "continuous" or ref is None or not math.isfinite(ref):
            ref = None
        if ref is not None and self._heading is not None:
            self._heading = wrap_angle(
                self._heading + prm.follow_pose * wrap_angle(ref - self._heading)
            )
        if not np.isfinite(pts).all():
            pts = pts[np.isfinite(pts).all(axis=1)]
        if pts.shape[0] < prm.min_torso_points:
            return self._keep(0)
        if prm.centre == "median":
            torso = _near_median(np.ascontiguousarray(pts), prm.torso_radius_m**2)
        else:
            diff = pts - pts.mean(axis=0)
            torso = pts[np.einsum("ij,ij->i", diff, diff) <= prm.torso_radius_m**2]
        n = int(torso.shape[0])
        if n < prm.min_torso_points:
            return self._keep(n)
        mean = torso.mean(axis=0)
        q = torso - mean
        cov = (q.T @ q) / n
        evals, evecs = np.linalg.eigh(cov)
        evals = np.maximum(evals, 0.0)  # round-off can make λ₀ slightly negative
        normal = evecs[:, 0]
        if float(normal @ mean) > 0.0:  # n · (camera − p̄) < 0 with the camera at 0
            normal = -normal
        horizontal = math.hypot(float(normal[0]), float(normal[2]))
        l0, l1, l2 = (float(x) for x in evals)
        if horizontal < _MIN_HORIZONTAL or l2 <= 0.0:
            return self._keep(n, evals)
        raw = self._heading_from_normal(normal, mean)
        if prm.heading_sign == "continuous":
            target = ref if ref is not None else self._heading
            if target is not None and abs(wrap_angle(raw - target)) > 0.5 * math.pi:
                raw = wrap_angle(raw + math.pi)
        r_p = l0 / l1 if l1 > 0.0 else 1.0
        r_c = l1 / l2
        planarity = _ramp(r_p, prm.p_zero, prm.p_full)
        circularity = _ramp(r_c, prm.c_zero, prm.c_full)
        alpha = prm.alpha_max * planarity * circularity
        self.smooth(raw, alpha)
        return ViewEstimate(
            heading_rad=self._heading if self._heading is not None else 0.0,
            raw_heading_rad=raw,
            weight=alpha,
            eigenvalues=evals,
            planarity=planarity,
            circularity=circularity,
            normal_w=normal,
            n_torso_points=n,
            initialised=self._heading is not None,
        )
