"""Greedy farthest-point selection of database poses, truncated at a threshold.

Strategy (paper §2, after Wang et al. [29], with the paper's truncation)
-----------------------------------------------------------------------
Keep for every input pose its distance to the selected set (``min_dist``, one float per
pose: O(N) memory).  Start from one pose; after each selection, update ``min_dist`` with
the distances to the new pose only (one pass over the N poses) and pick the pose with the
largest ``min_dist`` next.  Stop as soon as that largest distance is below the threshold.
Total time O(N·S) for S selected poses; no N×N matrix is ever formed.

Because the selection distance never increases, the result has both guarantees:
every input pose is within the threshold of a selected pose (the stop rule), and any two
selected poses are at least the threshold apart (each was at least that far from all
earlier ones when it was added).
"""

from __future__ import annotations

from collections.abc import Callable

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = [
    "farthest_point_sampling",
    "mean_joint_distances",
    "min_pairwise_distance",
    "nearest_distances",
    "nearest_poses",
]


@numba.njit(cache=True, inline="always")
def _pose_dist(pa: FloatArray, pb: FloatArray) -> float:
    """Mean joint distance of two poses (J, 3), metres."""
    nj = pa.shape[0]
    s = 0.0
    for j in range(nj):
        dx = pa[j, 0] - pb[j, 0]
        dy = pa[j, 1] - pb[j, 1]
        dz = pa[j, 2] - pb[j, 2]
        s += np.sqrt(dx * dx + dy * dy + dz * dz)
    return float(s / nj)


@numba.njit(cache=True)
def mean_joint_distances(joints_m: FloatArray, ref_m: FloatArray) -> FloatArray:
    """The mean joint distance ``d_P`` of every pose to one pose (compiled).

    Parameters
    ----------
    joints_m : (S, J, 3) float64, C-contiguous
    ref_m : (J, 3) float64

    Returns
    -------
    (S,) float64, metres; equal to
    :func:`posetrack.database.normalize.pose_distance` to rounding (1e-16 m).
    """
    out = np.empty(joints_m.shape[0])
    for i in range(joints_m.shape[0]):
        out[i] = _pose_dist(joints_m[i], ref_m)
    return out


@numba.njit(cache=True, fastmath=False)
def _update(joints: FloatArray, cur: int, min_dist: FloatArray) -> tuple[int, float]:
    n = joints.shape[0]
    best = -1
    best_d = -1.0
    c = joints[cur]
    for i in range(n):
        d = _pose_dist(joints[i], c)
        if d < min_dist[i]:
            min_dist[i] = d
        if min_dist[i] > best_d:
            best_d = min_dist[i]
            best = i
    return best, best_d


@numba.njit(cache=True)
def _fps_batch(
    joints: FloatArray,
    min_dist: FloatArray,
    selected: IntArray,
    select_dist: FloatArray,
    count: int,
    cur: int,
    cur_dist: float,
    threshold: float,
    max_new: int,
) -> tuple[int, int, float, bool]:
    """Add up to ``max_new`` poses; returns (count, next pose, its distance, finished)."""
    for _ in range(max_new):
        selected[count] = cur
        select_dist[count] = cur_dist
        count += 1
        nxt, d = _update(joints, cur, min_dist)
        if d < threshold or count >= joints.shape[0]:
            return count, nxt, d, True
        cur = nxt
        cur_dist = d
    return count, cur, cur_dist, False


def farthest_point_sampling(
    joints_m: NDArray[np.floating],
    threshold_m: float,
    *,
    start: int = 0,
    progress: Callable[[int, int], None] | None = None,
    batch: int = 256,
) -> tuple[IntArray, FloatArray, FloatArray]:
    """Select poses greedily until every pose is within ``threshold_m`` of the selection.

    Parameters
    ----------
    joints_m : (N, J, 3) float
        Normalised joint positions, metres.
    threshold_m : float
        Truncation threshold on the mean joint distance, metres.
    start : int
        Index of the first selected pose.
    progress : callable(covered, total), optional
        Called after every ``batch`` selections with the number of input poses already
        within the threshold of the selection.
    batch : int
        Selections between progress reports.

    Returns
    -------
    selected : (S,) int64
        Indices of the selected poses, in selection order.
    select_dist_m : (S,) float64
        Distance of each selected pose to the earlier selection when it was added
        (``inf`` for the first); non-increasing, all ``>= threshold_m``.
    min_dist_m : (N,) float64
        Final distance of every input pose to the selection (all ``< threshold_m``,
        0 for selected poses).
    """
    j = np.ascontiguousarray(joints_m, dtype=np.float64)
    n = j.shape[0]
    if n == 0:
        raise ValueError("no poses to sample from")
    if not 0 <= start < n:
        raise ValueError(f"start index {start} outside [0, {n})")
    if not threshold_m > 0:
        raise ValueError("threshold_m must be positive")
    min_dist = np.full(n, np.inf)
    selected = np.empty(n, dtype=np.int64)
    select_dist = np.empty(n)
    count, cur, cur_dist = 0, int(start), float(np.inf)
    finished = False
    while not finished:
        count, cur, cur_dist, finished = _fps_batch(
            j, min_dist, selected, select_dist, count, cur, cur_dist, float(threshold_m), batch
        )
        if progress is not None:
            progress(int(np.count_nonzero(min_dist < threshold_m)), n)
    return selected[:count].copy(), select_dist[:count].copy(), min_dist


@numba.njit(cache=True, inline="always")
def _bounded_distance(pa: FloatArray, pb: FloatArray, bound: float) -> float:
    """Mean joint distance of two poses (J, 3); stops early once it exceeds ``bound``."""
    nj = pa.shape[0]
    s = 0.0
    for k in range(nj):
        dx = pa[k, 0] - pb[k, 0]
        dy = pa[k, 1] - pb[k, 1]
        dz = pa[k, 2] - pb[k, 2]
        s += np.sqrt(dx * dx + dy * dy + dz * dz)
        if s >= bound * nj:
            break
    d: float = s / nj
    return d


@numba.njit(cache=True)
def _min_pair(joints: FloatArray) -> tuple[float, int, int]:
    n = joints.shape[0]
    best = np.inf
    bi, bj = -1, -1
    for a in range(n):
        for b in range(a + 1, n):
            d = _bounded_distance(joints[a], joints[b], best)
            if d < best:
                best = d
                bi, bj = a, b
    return best, bi, bj


def min_pairwise_distance(joints_m: NDArray[np.floating]) -> tuple[float, int, int]:
    """Smallest mean joint distance between two distinct poses, by exhaustive search.

    O(S²) time (with early exit per pair), O(1) extra memory.

    Returns
    -------
    distance_m : float
        ``inf`` for fewer than two poses.
    i, j : int
        The pair (``-1`` when there is none).
    """
    j = np.ascontiguousarray(joints_m, dtype=np.float64)
    d, a, b = _min_pair(j)
    return float(d), int(a), int(b)


@numba.njit(cache=True)
def _nearest(joints: FloatArray, ref: FloatArray, out: FloatArray, arg: IntArray) -> None:
    for i in range(joints.shape[0]):
        best = np.inf
        best_r = -1
        for r in range(ref.shape[0]):
            d = _bounded_distance(joints[i], ref[r], best)
            if d < best:
                best = d
                best_r = r
        out[i] = best
        arg[i] = best_r


def nearest_distances(joints_m: NDArray[np.floating], ref_m: NDArray[np.floating]) -> FloatArray:
    """For every pose, the mean joint distance to its nearest pose in ``ref_m``.

    Exhaustive search (O(N·R) time, O(N) memory); an independent check of
    :func:`farthest_point_sampling`'s coverage.

    Parameters
    ----------
    joints_m : (N, J, 3) float
    ref_m : (R, J, 3) float

    Returns
    -------
    (N,) float64
    """
    return nearest_poses(joints_m, ref_m)[0]


def nearest_poses(
    joints_m: NDArray[np.floating], ref_m: NDArray[np.floating]
) -> tuple[FloatArray, IntArray]:
    """For every pose, its nearest pose in ``ref_m`` and the mean joint distance to it.

    Exact exhaustive search: every pair is compared, with an early exit once a pair's
    partial sum exceeds the best distance so far (O(N·R) time at worst, O(N) memory;
    about 2 to 3 s for 3,000 × 5,000 poses of 20 joints on one core).

    Parameters
    ----------
    joints_m : (N, J, 3) float
        Query poses, metres.
    ref_m : (R, J, 3) float
        Reference poses (for instance a database's ``joints_m``), metres.

    Returns
    -------
    distance_m : (N,) float64
        ``min_r d_P(joints_m[i], ref_m[r])`` (``inf`` when ``R = 0``).
    index : (N,) int64
        The minimising ``r`` (the first one on ties; ``-1`` when ``R = 0``).
    """
    j = np.ascontiguousarray(joints_m, dtype=np.float64)
    r = np.ascontiguousarray(ref_m, dtype=np.float64)
    if j.ndim != 3 or r.ndim != 3 or j.shape[1:] != r.shape[1:] or j.shape[2] != 3:
        raise ValueError(f"poses must be (N, J, 3) and (R, J, 3), got {j.shape} and {r.shape}")
    out = np.empty(j.shape[0])
    arg = np.empty(j.shape[0], dtype=np.int64)
    _nearest(j, r, out, arg)
    return out, arg
