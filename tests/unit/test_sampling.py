"""Greedy truncated farthest-point sampling: both guarantees, by brute force."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from posetrack.database.normalize import heading_rad, normalize_theta, pose_distance
from posetrack.database.sampling import (
    farthest_point_sampling,
    min_pairwise_distance,
    nearest_distances,
    nearest_poses,
)


def _brute(joints: np.ndarray) -> np.ndarray:
    return pose_distance(joints[:, None], joints[None, :])


def test_hand_made_line() -> None:
    # five 1-joint "poses" on a line at x = 0, 1, 2, 3, 10 (metres)
    x = np.array([0.0, 1.0, 2.0, 3.0, 10.0])
    j = np.zeros((5, 1, 3))
    j[:, 0, 0] = x
    sel, sel_d, min_d = farthest_point_sampling(j, 1.5, start=0)
    # start 0 -> farthest is 10 (d=10) -> then 3 (d=3 from 0, 7 from 10: 3)
    # -> then 1 or 2 (both 1 from the set {0, 3}): 1.0 < 1.5, stop
    assert sel.tolist() == [0, 4, 3]
    np.testing.assert_allclose(sel_d, [np.inf, 10.0, 3.0])
    np.testing.assert_allclose(min_d, [0, 1, 1, 0, 0])


def test_all_identical_poses_select_one() -> None:
    j = np.ones((7, 20, 3))
    sel, _, min_d = farthest_point_sampling(j, 0.01)
    assert sel.tolist() == [0]
    assert np.all(min_d == 0)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.05, 0.6), st.integers(0, 59))
def test_guarantees_random(seed: int, thr: float, start: int) -> None:
    rng = np.random.default_rng(seed)
    j = rng.normal(size=(60, 4, 3)) * 0.3
    sel, sel_d, min_d = farthest_point_sampling(j, thr, start=start)
    d = _brute(j)
    assert sel[0] == start
    assert len(set(sel.tolist())) == sel.size
    # every pose within the threshold of a selected one (and min_d is exactly that)
    np.testing.assert_allclose(d[:, sel].min(axis=1), min_d, atol=1e-12)
    assert np.all(min_d < thr)
    # selected poses pairwise at least the threshold apart
    ds = d[np.ix_(sel, sel)] + np.diag(np.full(sel.size, np.inf))
    assert ds.min() >= thr
    # selection distances never increase
    assert np.all(np.diff(sel_d) <= 1e-12)
    dmin, a, b = min_pairwise_distance(j[sel])
    if sel.size > 1:
        assert dmin == pytest.approx(ds.min())
        assert d[sel[a], sel[b]] == pytest.approx(dmin)


def test_progress_reports_coverage() -> None:
    rng = np.random.default_rng(5)
    j = rng.normal(size=(500, 3, 3))
    seen: list[tuple[int, int]] = []
    farthest_point_sampling(j, 0.4, progress=lambda d, t: seen.append((d, t)), batch=10)
    assert len(seen) >= 2
    assert all(t == 500 for _, t in seen)
    done = [d for d, _ in seen]
    assert done == sorted(done) and done[-1] == 500


def test_bad_arguments() -> None:
    with pytest.raises(ValueError):
        farthest_point_sampling(np.zeros((0, 20, 3)), 0.1)
    with pytest.raises(ValueError):
        farthest_point_sampling(np.zeros((3, 20, 3)), 0.1, start=3)
    with pytest.raises(ValueError):
        farthest_point_sampling(np.zeros((3, 20, 3)), 0.0)


def test_normalize_theta() -> None:
    th = np.arange(42, dtype=float)[None].repeat(2, 0) * 0.01
    th[1, 3] = 7.0
    n = normalize_theta(th)
    assert np.all(n[:, 0:4] == 0)
    np.testing.assert_array_equal(n[:, 4:], th[:, 4:])  # tilt, roll and joints stay
    assert th[1, 3] == 7.0  # input untouched
    assert heading_rad(th)[1] == pytest.approx(7.0 - 2 * np.pi)


def test_pose_distance_is_mean_joint_distance() -> None:
    a = np.zeros((2, 3))
    b = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 1.0]])
    assert pose_distance(a, b) == pytest.approx((5.0 + 1.0) / 2)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 40), st.integers(1, 30))
def test_nearest_poses_equal_brute_force(seed: int, n: int, r: int) -> None:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 5, 3))
    ref = rng.normal(size=(r, 5, 3))
    if r > 2:
        ref[2] = ref[1]  # a tie: the first index wins
    d, i = nearest_poses(q, ref)
    brute = pose_distance(q[:, None], ref[None, :])
    np.testing.assert_array_equal(i, np.argmin(brute, axis=1))
    np.testing.assert_allclose(d, brute.min(axis=1), rtol=1e-12, atol=0)
    np.testing.assert_allclose(nearest_distances(q, ref), d, rtol=0, atol=0)


def test_nearest_poses_hand_made_and_bad_shapes() -> None:
    ref = np.zeros((2, 2, 3))
    ref[1, :, 0] = 1.0  # both joints 1 m along x
    q = np.zeros((3, 2, 3))
    q[1, :, 0] = 0.75
    q[2, 0, 1] = 3.0  # one joint 3 m up: mean over 2 joints = 1.5 m from ref 0
    d, i = nearest_poses(q, ref)
    np.testing.assert_allclose(d, [0.0, 0.25, 1.5])
    assert i.tolist() == [0, 1, 0]
    with pytest.raises(ValueError, match="poses must be"):
        nearest_poses(np.zeros((2, 20, 3)), np.zeros((2, 19, 3)))
