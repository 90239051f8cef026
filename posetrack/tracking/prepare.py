"""Preparation of one depth frame: foreground, contour deletion, median, point cloud.

Paper §2, "Depth data": the distance image is turned into a metric point cloud, the
static prerecorded background is subtracted, contour pixels are deleted to remove mixed
("flying") pixels, and a 3×3 median filter reduces the noise.  SPEC "Preparation".

Steps (:func:`prepare`), all at the input resolution
----------------------------------------------------
1. **Valid pixels.**  A depth that is not finite (NaN, ±inf) or not > 0 is *no return*.
   The same holds for the background.
2. **Foreground.**  A valid pixel is foreground when it is nearer than the background by
   *strictly* more than ``margin_m``: ``d < b − margin_m`` (``d``, ``b`` in the file's
   depth kind, i.e. along the pixel's ray for radial depth).  A pixel exactly at the
   margin is **not** foreground.  Where the background has no return, any valid depth
   ``d < max_range_m`` is foreground.  A pixel without a return is never foreground.
3. **Contour deletion** (``contour``).  A time-of-flight pixel that straddles a depth
   edge measures a blend of the two surfaces: a *mixed* ("flying") pixel, floating in the
   gap between the person and what lies behind.  Three methods:

   * ``"mixed"`` (default; beyond the paper): a **mixed-pixel filter** that deletes the
     pixels lying *between* two surfaces and keeps the near side of every edge, then a
     **speck removal**.  Let ``d`` be a foreground pixel's depth, ``near`` and ``far``
     the smallest and largest depth with a return in its 3×3 window (itself, its
     foreground and its background neighbours; holes and pixels outside the image are
     left out).  The pixel is deleted when ``d − near > mixed_tolerance_m`` **and**
     ``far − d > mixed_tolerance_m``: it lies more than the tolerance behind the nearest
     surface and more than the tolerance in front of the farthest, so the window spans a
     depth jump of more than twice the tolerance.  A pixel on the near surface of an
     edge stays even where it touches the background (so a hand two pixels wide
     survives), and so does a pixel on the far surface (the torso beside an arm held in
     front of it).  The erosion's other effect, deleting the specks of background noise
     that pass the foreground test (the wall 5 m away has 7 cm of noise against a 10 cm
     margin: about 6 % of its pixels), is done by the speck removal: the remaining
     pixels are split into connected pieces (8-neighbours whose depths differ by at most
     ``speck_step_m``) and every piece of at most ``speck_max_pixels`` pixels is deleted
     (``speck_max_pixels = 0``: none).  Pieces are counted at the input resolution.
     A small piece that lies well in front of the background is kept
     (``speck_keep_gap_m``, 0.5 m): the speck removal took most of the visible hands
     that went missing at SR4000 resolution (a hand beside the body whose arm is hidden
     behind it forms a piece of its own).  Alone, keeping them changes the tracking
     within noise (eq. 7 of the standard suite, hybrid, seeds 0-1 59.7 → 60.2 mm, seeds
     2-3 61.6 → 60.3 mm; the local optimisation from the true previous pose 30.6 mm
     both, ``make bench-floors``); with the limb repair of the tracker, which swings a
     lost arm to such a hand, 59.7 / 61.6 → 57.2 / 56.4 mm.  0 gives the old removal.
   * ``"erode"`` (the paper's step): one-pixel binary erosion of the foreground mask: a
     foreground pixel survives when none of its neighbours is a non-foreground pixel
     (background *or* hole).  The neighbourhood is the **8-neighbourhood** by default
     (``erosion_connectivity = 8``: the 3×3 window, the same window in which a
     time-of-flight pixel straddling an edge mixes two surfaces), or the 4-neighbourhood.
     Neighbours outside the image are ignored: the image border is not a depth edge, so
     a body cut by the border keeps its border pixels.
   * ``"none"``: no contour deletion.

   Measured on the SR4000 sequences of the rendered ``standard`` and ``quick`` suites
   (665 frames; ``scripts/diag_extrema.py``): of the pixels where the actor's hands are
   rendered, the erosion leaves 41 % in the cloud within 5 cm of their true depth, the
   mixed-pixel filter 64 % (feet: 44 % and 79 %; the whole actor 77 % and 87 %), while
   98.5 % of the cloud lies within 5 cm of the actor's surface with either.  Without
   contour deletion more than half of the cloud is mixed pixels and background noise.
   The tolerance (0.12 m) and the speck size (16) were chosen on the whole suites:
   0.10 to 0.20 m give the same extrema within 2 %, larger tolerances keep more mixed
   pixels (19, 22 and 33 bad points per frame at 0.10, 0.12 and 0.20 m), 0.06 m tracks
   5 mm worse; with 8 pixels wall specks of 9 to 12 pixels stay and become extrema.
4. **Depth kind.**  Radial distances become z depths, ``z = r / ‖((u − cx)/fx,
   (v − cy)/fy, 1)‖``, so that everything below works on z, which is the same along
   neighbouring rays of a fronto-parallel surface.
5. **Median** (``median``).  Each remaining pixel's z becomes the median of the z values of
   the *remaining* pixels (after step 3) of its 3×3 window, itself included: background
   pixels, holes and deleted contour (mixed) pixels are not mixed in.  An even count takes the
   mean of the two middle values.
6. **Half resolution** (``resolution = "half"``), or a **point budget** (``point_budget``:
   the smallest block size s that leaves at most that many points).  Each 2×2 (s×s) block
   of the full-resolution result becomes one pixel of the camera ``Camera.scaled(0.5)``
   (``1 / s``; a last row or column that does not fill a block is dropped first).  The
   block is foreground when at least ``half_min_pixels`` of its four pixels (the same
   share of its s² pixels) remain after step 5; its z is the *lower median* of their z
   values (for 4 values the 2nd smallest, for 2 the smaller): always a value that was
   measured, never an average of a near and a far surface.  Its ray is the reduced
   camera's ray of the block, which passes through the centre of the block.
7. **Cloud.**  Back-projection ``p_cam = z · ((u − cx)/fx, (v − cy)/fy, 1)`` with the
   output camera, then the tracker world frame ``W`` (:mod:`posetrack.tracking.frames`):
   ``p_W = (x, −y, −z)``.  With ``cloud_scale ≠ 1`` (paper Fig. 7: an actor of other
   proportions is scaled to roughly fit the model), ``cloud_w`` is scaled about its
   centroid, ``c + s·(p − c)``, which leaves the centroid in place; ``points_cam`` stays
   the measured geometry.

Bad frames
----------
:func:`prepare` never raises on bad depth *values*: NaN and inf count as no return, and a
frame without foreground (empty, all background, all NaN) gives an empty cloud (N = 0,
``centroid_w`` all NaN).  A frame with a handful of points gives a small N; deciding
whether that is enough is the tracker's business.  Wrong array *shapes* are programming
errors (``ValueError``).

The work is done by numba kernels, one pass over the image per step (the median sorts
each window with a branch-free network; the speck removal is one flood fill that looks
at each pixel about once), compiled once and cached on disk (``cache=True``).  A
176×144 SR4000 frame takes 0.86 ms on one core of the development machine with the
mixed-pixel filter and 0.67 ms with the erosion (median over 547 frames, fastest of 7
runs), at full and at half resolution alike (half resolution still prepares the full
image, then reduces it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import numba
import numpy as np
from numpy.typing import NDArray

from posetrack.camera import Camera
from posetrack.errors import ConfigError, ImageShapeError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]
Resolution = Literal["full", "half"]
Contour = Literal["mixed", "erode", "none"]

__all__ = ["Contour", "PrepParams", "PreparedFrame", "Resolution", "prepare"]


@dataclass(frozen=True)
class PrepParams:
    """Parameters of the preparation stage (module docstring for the steps).

    Attributes
    ----------
    margin_m : float
        Foreground margin, metres (>= 0): a pixel is foreground when its depth is
        nearer than the background by strictly more than this (0.10 m).
    max_range_m : float
        Where the background has no return, a valid depth below this, metres (> 0), is
        foreground (6.0 m; ``inf`` allowed).
    contour : {"mixed", "erode", "none"}
        Contour deletion (step 3): the mixed-pixel filter (default), the paper's
        one-pixel erosion of the foreground mask, or none.
    mixed_tolerance_m : float
        Mixed-pixel filter: a foreground pixel is deleted when its depth lies more than
        this behind the nearest *and* more than this in front of the farthest depth of
        its 3×3 window, metres (finite, > 0; 0.12).  Above 0.10 m so that where a hand
        held up to 10 cm in front of the torso meets the torso and the background, the
        torso's pixels stay.
    speck_max_pixels : int
        Mixed-pixel filter: connected pieces of at most this many pixels are deleted
        (>= 0; 0 = no speck removal; 16, at the input resolution).
    speck_step_m : float
        Mixed-pixel filter: two neighbouring pixels belong to one piece when their
        depths differ by at most this, metres (finite, > 0; 0.3: a hand held in front of
        the torso is part of the body's piece, noise on a wall 2 m behind it is not).
    speck_keep_gap_m : float
        **[choice]** Mixed-pixel filter: a small piece is kept when its pixels lie on
        average more than this in front of the background, metres (finite, >= 0; 0
        deletes every small piece, as before).  Background noise lies just in front of
        the background (the wall's 7 cm of noise against the 10 cm margin); a hand seen
        beside the body while its arm is hidden does not, and at SR4000 resolution it
        is a piece of 4 to 16 pixels.  Where the background has no return a pixel
        counts with a gap of 0.  Default 0.5, measured on the rendered standard suite
        (seed 0): visible hands with no cloud point within 10 cm, 8.7 % of them with 0,
        1.7 % with 0.5 m (1.5 % without speck removal); the tracking gains with the
        limb repair (``tracker.repair_limbs``) that uses those hands (module
        docstring, step 3).
    speck_keep_area_m2 : float
        With ``speck_keep_gap_m``: the kept piece must also cover at least this surface,
        m² (>= 0), each pixel counting ``d² / (fx fy)``; 0 (default) lets any size pass.
    erosion_connectivity : int
        Neighbourhood of the erosion: 8 (the 3×3 window, default) or 4.
    erode_at_holes : bool
        **[choice]** Whether pixels next to a hole (no return: a dropout, an edge hole)
        count as contour too.  Mixed pixels arise where the person meets the background,
        not at dropouts, and eroding around every dropout cuts thin limbs apart, so by
        default only neighbours with a return that are not foreground delete a pixel.
    median : bool
        3×3 median filter of the remaining pixels' depths.
    resolution : {"full", "half"}
        Output resolution: the input's, or half of it (2×2 blocks → one pixel).
    half_min_pixels : int
        At half resolution, a block is foreground when at least this many of its four
        pixels are, in [1, 4] (2); larger blocks need the same share of their pixels.
    point_budget : int
        **[choice]** At most about this many cloud points: when the foreground after
        step 5 has more than ``point_budget · s²`` pixels (s = 1, or 2 at half
        resolution), step 6 reduces the image by the smallest block size that brings it
        within the budget, as half resolution does with 2×2 blocks.  Everything after
        the preparation (extrema, local optimisation, vote) then works on that cloud.
        0 = no budget.  The default, 6,000, leaves every SR4000 frame of the standard
        suite as it is (at most 3,140 points) and reduces Kinect frames (640×480:
        12,000 to 36,000 points) by 2×2 or 3×3 blocks.  On the suite's Kinect sequences
        (seeds 0-2, hybrid) the full cloud measured 41.5 mm, budgets of 6,000 / 4,000 /
        3,000 points 41.7 / 41.7 / 42.4 mm, with 2.5× shorter runs than the full cloud
        at 6,000 and 12.2 / 11.9 / 11.6 ms a frame (walk_kinect1, one core).
    cloud_scale : float
        Scale factor of the cloud about its centroid (paper Fig. 7), dimensionless (> 0,
        default 1.0 = no scaling).
    """

    margin_m: float = 0.10
    max_range_m: float = 6.0
    contour: Contour = "mixed"
    mixed_tolerance_m: float = 0.12
    speck_max_pixels: int = 16
    speck_step_m: float = 0.3
    speck_keep_gap_m: float = 0.5
    speck_keep_area_m2: float = 0.0
    erosion_connectivity: int = 8
    erode_at_holes: bool = False
    median: bool = True
    resolution: Resolution = "full"
    half_min_pixels: int = 2
    point_budget: int = 6000
    cloud_scale: float = 1.0

    def _check_types(self) -> None:
        for name in ("median", "erode_at_holes"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"prepare.{name} must be true or false")
        for name in (
            "margin_m",
            "max_range_m",
            "mixed_tolerance_m",
            "speck_step_m",
            "speck_keep_gap_m",
            "speck_keep_area_m2",
            "cloud_scale",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"prepare.{name} must be a number, got {value!r}")
        for name in ("erosion_connectivity", "half_min_pixels", "speck_max_pixels", "point_budget"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(f"prepare.{name} must be an integer, got {value!r}")

    def __post_init__(self) -> None:
        if self.contour not in ("mixed", "erode", "none"):
            raise ConfigError(
                f"prepare.contour must be 'mixed', 'erode' or 'none', got {self.contour!r}"
            )
        self._check_types()
        if not (math.isfinite(self.margin_m) and self.margin_m >= 0.0):
            raise ConfigError(f"prepare.margin_m must be finite and >= 0, got {self.margin_m}")
        if not (math.isfinite(self.mixed_tolerance_m) and self.mixed_tolerance_m > 0.0):
            raise ConfigError(
                f"prepare.mixed_tolerance_m must be finite and > 0, got {self.mixed_tolerance_m}"
            )
        if self.speck_max_pixels < 0:
            raise ConfigError(f"prepare.speck_max_pixels must be >= 0, got {self.speck_max_pixels}")
        if not (math.isfinite(self.speck_keep_gap_m) and self.speck_keep_gap_m >= 0.0):
            raise ConfigError(
                f"prepare.speck_keep_gap_m must be finite and >= 0, got {self.speck_keep_gap_m}"
            )
        if not (math.isfinite(self.speck_keep_area_m2) and self.speck_keep_area_m2 >= 0.0):
            raise ConfigError(
                f"prepare.speck_keep_area_m2 must be finite and >= 0, got {self.speck_keep_area_m2}"
            )
        if not (math.isfinite(self.speck_step_m) and self.speck_step_m > 0.0):
            raise ConfigError(
                f"prepare.speck_step_m must be finite and > 0, got {self.speck_step_m}"
            )
        if not self.max_range_m > 0.0:  # NaN fails too; inf is allowed
            raise ConfigError(f"prepare.max_range_m must be > 0, got {self.max_range_m}")
        if self.erosion_connectivity not in (4, 8):
            raise ConfigError(
                f"prepare.erosion_connectivity must be 4 or 8, got {self.erosion_connectivity}"
            )
        if self.resolution not in ("full", "half"):
            raise ConfigError(
                f"prepare.resolution must be 'full' or 'half', got {self.resolution!r}"
            )
        if not 1 <= self.half_min_pixels <= 4:
            raise ConfigError(
                f"prepare.half_min_pixels must be in [1, 4], got {self.half_min_pixels}"
            )
        if not (math.isfinite(self.cloud_scale) and self.cloud_scale > 0.0):
            raise ConfigError(f"prepare.cloud_scale must be finite and > 0, got {self.cloud_scale}")
        if self.point_budget < 0:
            raise ConfigError(f"prepare.point_budget must be >= 0, got {self.point_budget}")


@dataclass(frozen=True, eq=False)
class PreparedFrame:
    """One prepared depth frame.

    Attributes
    ----------
    camera : Camera
        The camera of the output image (``Camera.scaled(0.5)`` at half resolution); its
        ``shape`` is ``(h, w)``.
    mask : (h, w) bool
        Foreground after contour deletion (and block reduction at half resolution).
    points_cam : (h, w, 3) float64
        Back-projected points, metres, camera frame (x right, y down, z forward), after
        the median; (0, 0, 0) where ``mask`` is False.  Not scaled by ``cloud_scale``.
    cloud_w : (N, 3) float64
        The foreground points, metres, tracker world frame ``W`` (Y up, camera looking
        along −Z), in row-major order of ``mask``; scaled about ``centroid_w`` by
        ``cloud_scale``.
    pixel_index : (N,) int64
        Flat index ``v * w + u`` of each cloud point in the (h, w) image.
    centroid_w : (3,) float64
        Mean of ``cloud_w``, metres, frame ``W``; NaN when N = 0.
    """

    camera: Camera
    mask: BoolArray
    points_cam: FloatArray
    cloud_w: FloatArray
    pixel_index: IntArray
    centroid_w: FloatArray

    @property
    def n_points(self) -> int:
        """N, the number of cloud points."""
        return int(self.cloud_w.shape[0])


# ---------------------------------------------------------------------------------------
# kernels


@numba.njit(cache=True)
def _foreground(
    depth: FloatArray | NDArray[np.float32],
    background: FloatArray | NDArray[np.float32],
    margin: float,
    max_range: float,
) -> BoolArray:
    """Step 2: ``d < b − margin`` (valid b) or ``d < max_range`` (no background), for a
    valid d (finite, > 0); without branches, so that the loop vectorises."""
    h, w = depth.shape
    fg = np.empty((h, w), dtype=np.bool_)
    for v in range(h):
        for u in range(w):
            d = np.float64(depth[v, u])
            b = np.float64(background[v, u])
            valid_b = (b > 0.0) & (b < np.inf)  # false for NaN
            limit = b - margin if valid_b else max_range
            fg[v, u] = (d > 0.0) & (d < np.inf) & (d < limit)
    return fg


@numba.njit(cache=True)
def _erode(fg: BoolArray, solid: BoolArray, conn8: bool) -> BoolArray:
    """Step 3: keep foreground pixels none of whose in-image neighbours is ``solid``.

    ``solid`` marks what counts as "not the person" for the contour: every
    non-foreground pixel, or (``erode_at_holes=False``) only those with a return.
    """
    h, w = fg.shape
    out = np.zeros((h, w), dtype=np.bool_)
    for v in range(h):
        # clamping to the image makes an outside neighbour the pixel itself (ignored)
        vm, vp = max(v - 1, 0), min(v + 1, h - 1)
        for u in range(w):
            if fg[v, u]:
                um, up = max(u - 1, 0), min(u + 1, w - 1)
                keep = not (solid[vm, u] or solid[vp, u] or solid[v, um] or solid[v, up])
                if conn8:
                    keep = keep and not (
                        solid[vm, um] or solid[vm, up] or solid[vp, um] or solid[vp, up]
                    )
                out[v, u] = keep
    return out


@numba.njit(cache=True)
def _mixed(depth: FloatArray, fg: BoolArray, tolerance: float) -> BoolArray:
    """Step 3, ``"mixed"``: keep the foreground pixels that do not lie between two surfaces.

    ``near``/``far``: the smallest/largest depth with a return (finite, > 0) of the
    in-image 3×3 window, the pixel itself included; the pixel goes when ``d − near >
    tolerance`` and ``far − d > tolerance``.  The depths are first copied into an image
    padded by one pixel, NaN where there is no return or no pixel, so that the window
    needs no bounds or validity tests (every comparison with NaN is false).
    """
    h, w = fg.shape
    q = np.full((h + 2, w + 2), np.nan, dtype=np.float32)
    for v in range(h):
        for u in range(w):
            x = depth[v, u]
            if x > 0.0 and x < np.inf:
                q[v + 1, u + 1] = x
    out = np.zeros((h, w), dtype=np.bool_)
    for v in range(h):
        for u in range(w):
            if not fg[v, u]:
                continue
            d = q[v + 1, u + 1]
            near = d
            far = d
            for dv in range(3):
                for du in range(3):
                    x = q[v + dv, u + du]
                    near = x if x < near else near
                    far = x if x > far else far
            out[v, u] = not (d - near > tolerance and far - d > tolerance)
    return out


@numba.njit(cache=True)
def _specks(
    depth: FloatArray,
    mask: BoolArray,
    tolerance: float,
    max_pixels: int,
    background: FloatArray,
    keep_gap: float,
    keep_area: float,
    inv_fxfy: float,
) -> BoolArray:
    """Step 3, ``"mixed"``: delete the connected pieces of ``mask`` of ``<= max_pixels``,
    except (``keep_gap > 0``) those whose depths lie on average more than ``keep_gap``
    in front of ``background`` (a pixel without a background return counts 0) and that
    cover at least ``keep_area`` m² (a pixel of depth ``d``: ``d² · inv_fxfy``).

    Two masked 8-neighbours are connected when their depths differ by at most
    ``tolerance``.  A flood fill from each unvisited pixel (raster order) stops as soon
    as its piece has more than ``max_pixels`` pixels or reaches a pixel already known to
    lie in a large piece, and a pixel connected to an earlier one of a large piece joins
    it without a fill, so that every pixel is looked at about once.  The state and the
    depths live in flat images padded by one pixel, so that no neighbour needs a bounds
    test.
    """
    h, w = mask.shape
    pw = w + 2
    # state: 0 unseen, 1 in the current fill, 2 large piece, 3 speck, 4 no pixel
    state = np.full((h + 2) * pw, 4, dtype=np.int8)
    dz = np.zeros((h + 2) * pw)
    n_mask = 0
    for v in range(h):
        row = (v + 1) * pw + 1
        for u in range(w):
            if mask[v, u]:
                state[row + u] = 0
                dz[row + u] = depth[v, u]
                n_mask += 1
    stack = np.empty(n_mask + 1, dtype=np.int64)  # a pixel is pushed at most once
    seen = np.empty(max_pixels + 1, dtype=np.int64)
    for v0 in range(1, h + 1):
        for p0 in range(v0 * pw + 1, v0 * pw + w + 1):
            if state[p0] != 0:
                continue
            d0 = dz[p0]
            joined = False
            for q in (p0 - 1, p0 - pw - 1, p0 - pw, p0 - pw + 1):  # the earlier neighbours
                if state[q] == 2 and abs(dz[q] - d0) <= tolerance:
                    joined = True
                    break
            if joined:
                state[p0] = 2
                continue
            state[p0] = 1
            stack[0] = p0
            top = 1
            n = 0
            large = False
            while top > 0 and not large:
                top -= 1
                p = stack[top]
                seen[n] = p
                n += 1
                if n > max_pixels:
                    large = True
                    break
                d = dz[p]
                for q in (
                    p - pw - 1,
                    p - pw,
                    p - pw + 1,
                    p - 1,
                    p + 1,
                    p + pw - 1,
                    p + pw,
                    p + pw + 1,
                ):
                    st = state[q]
                    if (st == 0 or st == 2) and abs(dz[q] - d) <= tolerance:
                        if st == 2:
                            large = True
                            break
                        state[q] = 1
                        stack[top] = q
                        top += 1
            mark = 2 if large else 3
            if not large and keep_gap > 0.0:
                # a small piece well in front of the background is no background noise
                gap = 0.0
                area = 0.0
                for i in range(n):
                    p = seen[i]
                    pv = p // pw - 1
                    pu = p - (pv + 1) * pw - 1
                    b = background[pv, pu]
                    area += dz[p] * dz[p] * inv_fxfy
                    if np.isfinite(b) and b > 0.0:
                        gap += b - dz[p]
                if gap > keep_gap * n and area >= keep_area:
                    mark = 5
            for i in range(n):
                state[seen[i]] = mark
            for i in range(top):
                state[stack[i]] = mark
    out = np.zeros((h, w), dtype=np.bool_)
    for v in range(h):
        row = (v + 1) * pw + 1
        for u in range(w):
            st = state[row + u]
            out[v, u] = st == 2 or st == 5
    return out


@numba.njit(cache=True)
def _to_z(
    depth: FloatArray,
    mask: BoolArray,
    radial: bool,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    u0: int = 0,
    v0: int = 0,
) -> FloatArray:
    """Step 4: z depth of the masked pixels (0 elsewhere); the arrays are the window of
    the image whose top-left pixel is column ``u0``, row ``v0``."""
    h, w = depth.shape
    z = np.zeros((h, w))
    for v in range(h):
        y = (v + v0 - cy) / fy
        for u in range(w):
            if mask[v, u]:
                if radial:
                    x = (u + u0 - cx) / fx
                    z[v, u] = depth[v, u] / np.sqrt(x * x + y * y + 1.0)
                else:
                    z[v, u] = depth[v, u]
    return z


#: A selection network of 19 compare-exchanges whose position 4 receives the median of
#: 9 values (the 0-1 principle checks it on all 512 binary inputs, in the tests).
MEDIAN9_NETWORK = (
    (1, 2), (4, 5), (7, 8), (0, 1), (3, 4), (6, 7), (1, 2), (4, 5), (7, 8), (0, 3),
    (5, 8), (4, 7), (3, 6), (1, 4), (2, 5), (4, 7), (4, 2), (6, 4), (4, 2),
)  # fmt: skip


@numba.njit(cache=True, inline="always")
def _median_of_9(b: FloatArray) -> float:
    """The median of ``b[:9]`` by :data:`MEDIAN9_NETWORK`, each compare-exchange written
    out (a loop over the table is not unrolled by numba: 3x slower)."""
    p0, p1, p2, p3, p4, p5, p6, p7, p8 = b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7], b[8]
    p1, p2 = min(p1, p2), max(p1, p2)
    p4, p5 = min(p4, p5), max(p4, p5)
    p7, p8 = min(p7, p8), max(p7, p8)
    p0, p1 = min(p0, p1), max(p0, p1)
    p3, p4 = min(p3, p4), max(p3, p4)
    p6, p7 = min(p6, p7), max(p6, p7)
    p1, p2 = min(p1, p2), max(p1, p2)
    p4, p5 = min(p4, p5), max(p4, p5)
    p7, p8 = min(p7, p8), max(p7, p8)
    p0, p3 = min(p0, p3), max(p0, p3)
    p5, p8 = min(p5, p8), max(p5, p8)
    p4, p7 = min(p4, p7), max(p4, p7)
    p3, p6 = min(p3, p6), max(p3, p6)
    p1, p4 = min(p1, p4), max(p1, p4)
    p2, p5 = min(p2, p5), max(p2, p5)
    p4, p7 = min(p4, p7), max(p4, p7)
    p4, p2 = min(p4, p2), max(p4, p2)
    p6, p4 = min(p6, p4), max(p6, p4)
    p4, p2 = min(p4, p2), max(p4, p2)
    return float(p4)


@numba.njit(cache=True)
def _median3(z: FloatArray, mask: BoolArray) -> FloatArray:
    """Step 5: median of the masked z values of each masked pixel's 3×3 window."""
    h, w = z.shape
    out = np.zeros((h, w))
    buf = np.empty(9)
    for v in range(h):
        for u in range(w):
            if not mask[v, u]:
                continue
            # the window's masked values, +inf for the others (outside, unmasked) ...
            n = 0
            k = 0
            for vv in range(v - 1, v + 2):
                for uu in range(u - 1, u + 2):
                    if 0 <= vv < h and 0 <= uu < w and mask[vv, uu]:
                        buf[k] = z[vv, uu]
                        n += 1
                    else:
                        buf[k] = np.inf
                    k += 1
            if n == 9:  # a full window (most pixels): the median alone
                out[v, u] = _median_of_9(buf)
                continue
            # ... sorted by an odd-even transposition network (9 rounds sort 9 values;
            # branch-free min/max), so the n masked values come first, in order
            for r in range(9):
                for i in range(r % 2, 8, 2):
                    a = buf[i]
                    b = buf[i + 1]
                    buf[i] = min(a, b)
                    buf[i + 1] = max(a, b)
            if n % 2 == 1:
                out[v, u] = buf[n // 2]
            else:
                out[v, u] = 0.5 * (buf[n // 2 - 1] + buf[n // 2])
    return out


@numba.njit(cache=True)
def _reduce(
    z: FloatArray, mask: BoolArray, s: int, min_pixels: int
) -> tuple[FloatArray, BoolArray]:
    """Step 6: s×s blocks → lower median of the masked z values (``min_pixels`` needed)."""
    h2, w2 = z.shape[0] // s, z.shape[1] // s
    zo = np.zeros((h2, w2))
    mo = np.zeros((h2, w2), dtype=np.bool_)
    buf = np.empty(s * s)
    for i in range(h2):
        for j in range(w2):
            n = 0
            for v in range(s * i, s * i + s):
                for u in range(s * j, s * j + s):
                    if mask[v, u]:
                        x = z[v, u]
                        k = n
                        while k > 0 and buf[k - 1] > x:
                            buf[k] = buf[k - 1]
                            k -= 1
                        buf[k] = x
                        n += 1
            if n >= min_pixels:
                mo[i, j] = True
                zo[i, j] = buf[(n - 1) // 2]
    return zo, mo


@numba.njit(cache=True)
def _cloud(
    z: FloatArray,
    mask: BoolArray,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    scale: float,
) -> tuple[FloatArray, FloatArray, IntArray, FloatArray]:
    """Step 7: ``points_cam`` (h, w, 3), ``cloud_w`` (N, 3), pixel index (N,), centroid."""
    h, w = z.shape
    n = 0
    for v in range(h):
        for u in range(w):
            if mask[v, u]:
                n += 1
    pts = np.zeros((h, w, 3))
    cloud = np.empty((n, 3))
    index = np.empty(n, dtype=np.int64)
    sx = 0.0
    sy = 0.0
    sz = 0.0
    k = 0
    for v in range(h):
        ry = (v - cy) / fy
        for u in range(w):
            if mask[v, u]:
                zz = z[v, u]
                x = (u - cx) / fx * zz
                y = ry * zz
                pts[v, u, 0] = x
                pts[v, u, 1] = y
                pts[v, u, 2] = zz
                cloud[k, 0] = x
                cloud[k, 1] = -y
                cloud[k, 2] = -zz
                index[k] = v * w + u
                sx += x
                sy -= y
                sz -= zz
                k += 1
    centroid = np.full(3, np.nan)
    if n > 0:
        centroid[0] = sx / n
        centroid[1] = sy / n
        centroid[2] = sz / n
        if scale != 1.0:
            for k in range(n):
                for a in range(3):
                    cloud[k, a] = centroid[a] + scale * (cloud[k, a] - centroid[a])
    return pts, cloud, index, centroid


# ---------------------------------------------------------------------------------------


def _as_image(a: NDArray[np.floating]) -> NDArray[np.float32] | FloatArray:
    """A C-contiguous float32 or float64 view (or copy) of a depth image."""
    if isinstance(a, np.ndarray) and a.dtype in (np.float32, np.float64):
        return np.ascontiguousarray(a)
    return np.ascontiguousarray(a, dtype=np.float64)


def _reduced_camera(camera: Camera, s: int) -> Camera:
    """``Camera.scaled(1 / s)`` of the camera cropped to a multiple of ``s`` pixels."""
    ws, hs = camera.width // s, camera.height // s
    if ws < 1 or hs < 1:
        raise ImageShapeError(f"a {camera.width}x{camera.height} image has no 1/{s} resolution")
    even = camera
    if (s * ws, s * hs) != (camera.width, camera.height):
        even = replace(camera, width=s * ws, height=s * hs)
    return even.scaled(1.0 / s)


def _window(mask: BoolArray, pad: int, minimum: int) -> tuple[int, int, int, int]:
    """Rows ``v0:v1`` and columns ``u0:u1`` of the mask's bounding box grown by ``pad``
    pixels (within the image); at least ``minimum`` pixels wide and high when the mask is
    empty (then at the top-left corner)."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return 0, min(minimum, mask.shape[0]), 0, min(minimum, mask.shape[1])
    cols = np.flatnonzero(mask.any(axis=0))
    h, w = mask.shape
    return (
        max(int(rows[0]) - pad, 0),
        min(int(rows[-1]) + pad + 1, h),
        max(int(cols[0]) - pad, 0),
        min(int(cols[-1]) + pad + 1, w),
    )


def reduction_factor(n_points: int, resolution: Resolution, point_budget: int) -> int:
    """The block size of step 6: 2 at half resolution (else 1), raised to the smallest
    factor that brings ``n_points`` full-resolution points within ``point_budget``
    (0: no budget).

    Examples
    --------
    >>> reduction_factor(5000, "full", 6000), reduction_factor(5000, "half", 6000)
    (1, 2)
    >>> reduction_factor(15000, "full", 6000), reduction_factor(60000, "half", 6000)
    (2, 4)
    >>> reduction_factor(60000, "full", 0)
    1
    """
    s = 2 if resolution == "half" else 1
    if point_budget > 0:
        while n_points > point_budget * s * s:
            s += 1
    return s


def _contour(
    d: FloatArray, mask: BoolArray, prm: PrepParams, b: FloatArray, camera: Camera
) -> BoolArray:
    """The contour step on a foreground mask: mixed-pixel filter (and specks), erosion, or
    nothing (``prm.contour``)."""
    if prm.contour == "mixed":
        mask = _mixed(d, mask, float(prm.mixed_tolerance_m))
        if prm.speck_max_pixels > 0:
            mask = _specks(
                d,
                mask,
                float(prm.speck_step_m),
                prm.speck_max_pixels,
                b,
                float(prm.speck_keep_gap_m),
                float(prm.speck_keep_area_m2),
                1.0 / (camera.fx * camera.fy),
            )
    elif prm.contour == "erode":
        solid = ~mask
        if not prm.erode_at_holes:
            solid &= np.isfinite(d) & (d > 0.0)
        mask = _erode(mask, solid, prm.erosion_connectivity == 8)
    return mask


def prepare(
    depth_m: NDArray[np.floating],
    background_m: NDArray[np.floating],
    camera: Camera,
    params: PrepParams | None = None,
) -> PreparedFrame:
    """Foreground, contour deletion, median and point cloud of one depth frame.

    Parameters
    ----------
    depth_m : (H, W) float
        The depth frame, metres, in ``camera.depth_kind``; 0 (or NaN, inf, negative) =
        no return.  float32 or float64; computed in float64.
    background_m : (H, W) float
        The scene without the actor, metres, same depth kind; 0 (or NaN ...) = no return.
    camera : Camera
        Intrinsics and depth kind of the frame, ``camera.shape == (H, W)``.
    params : PrepParams, optional
        Defaults: ``PrepParams()``.

    Returns
    -------
    PreparedFrame
        At full resolution ``(h, w) = (H, W)``; at half resolution ``(H // 2, W // 2)``.
        N may be 0 (module docstring, "Bad frames").

    Raises
    ------
    ValueError
        When the shapes of ``depth_m`` or ``background_m`` are not ``camera.shape``.

    Examples
    --------
    >>> import numpy as np
    >>> from posetrack.camera import Camera
    >>> cam = Camera(7, 7, 10.0, 10.0, 3.0, 3.0, 30.0, "z")
    >>> bg = np.full((7, 7), 3.0)
    >>> d = bg.copy()
    >>> d[1:6, 1:6] = 2.0  # a 5×5 block in front of the background
    >>> d[0, 3] = 2.5  # a mixed pixel on its contour
    >>> int(prepare(d, bg, cam).mask.sum())  # the mixed-pixel filter keeps the block
    25
    >>> out = prepare(d, bg, cam, PrepParams(contour="erode"))  # the paper's erosion
    >>> int(out.mask.sum()), out.cloud_w[4].tolist()  # keeps the inner 3×3
    (9, [0.0, -0.0, -2.0])
    """
    prm = params if params is not None else PrepParams()
    # the foreground test reads the images as they are (float32 or float64, whose values
    # it compares in float64 alike); only the window around the foreground is converted
    d = _as_image(depth_m)
    b = _as_image(background_m)
    if d.shape != camera.shape:
        raise ImageShapeError(f"depth image shape {d.shape} is not the camera's {camera.shape}")
    if b.shape != camera.shape:
        raise ImageShapeError(f"background shape {b.shape} is not the camera's {camera.shape}")

    fg = _foreground(d, b, float(prm.margin_m), float(prm.max_range_m))
    # steps 3-5 look at most two pixels beyond the foreground: they run on its bounding
    # box with that margin, which gives the same values as the whole image
    v0, v1, u0, u1 = _window(fg, 2, 1)
    dw = np.ascontiguousarray(d[v0:v1, u0:u1], dtype=np.float64)
    mw = _contour(
        dw,
        np.ascontiguousarray(fg[v0:v1, u0:u1]),
        prm,
        np.ascontiguousarray(b[v0:v1, u0:u1], dtype=np.float64),
        camera,
    )
    radial = camera.depth_kind == "radial"
    zw = _to_z(dw, mw, radial, camera.fx, camera.fy, camera.cx, camera.cy, u0, v0)
    if prm.median:
        zw = _median3(zw, mw)
    out_cam = camera
    s = reduction_factor(int(np.count_nonzero(mw)), prm.resolution, prm.point_budget)
    if s > 1:
        out_cam = _reduced_camera(camera, s)
        # the same share of a block's pixels as half_min_pixels of four
        need = -(-prm.half_min_pixels * s * s // 4)
        z = np.zeros(out_cam.shape)
        mask = np.zeros(out_cam.shape, dtype=bool)
        # the blocks that meet the window; the others hold no foreground pixel
        bv0, bu0 = v0 // s, u0 // s
        bv1, bu1 = min(-(-v1 // s), out_cam.height), min(-(-u1 // s), out_cam.width)
        if bv1 > bv0 and bu1 > bu0:
            zf = np.zeros((s * (bv1 - bv0), s * (bu1 - bu0)))
            mf = np.zeros(zf.shape, dtype=bool)
            hv, hu = min(v1, s * bv1) - v0, min(u1, s * bu1) - u0
            zf[v0 - s * bv0 : v0 - s * bv0 + hv, u0 - s * bu0 : u0 - s * bu0 + hu] = zw[:hv, :hu]
            mf[v0 - s * bv0 : v0 - s * bv0 + hv, u0 - s * bu0 : u0 - s * bu0 + hu] = mw[:hv, :hu]
            zb, mb = _reduce(zf, mf, s, need)
            z[bv0:bv1, bu0:bu1] = zb
            mask[bv0:bv1, bu0:bu1] = mb
    else:
        z = np.zeros(camera.shape)
        mask = np.zeros(camera.shape, dtype=bool)
        z[v0:v1, u0:u1] = zw
        mask[v0:v1, u0:u1] = mw
    pts, cloud, index, centroid = _cloud(
        z, mask, out_cam.fx, out_cam.fy, out_cam.cx, out_cam.cy, float(prm.cloud_scale)
    )
    return PreparedFrame(
        camera=out_cam,
        mask=mask,
        points_cam=pts,
        cloud_w=cloud,
        pixel_index=index,
        centroid_w=centroid,
    )
