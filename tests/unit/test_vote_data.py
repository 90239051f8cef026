"""The vote's data-to-mesh term (``tracker.vote_data_weight``) on hand-made cases."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from posetrack.database.store import PoseDatabase
from posetrack.errors import ConfigError
from posetrack.io.sequence import Sequence
from posetrack.tracking.repair import swing_limb
from posetrack.tracking.sums import pairwise_sum
from posetrack.tracking.tracker import Tracker, TrackerLoopParams, TrackerParams, _StageClock
from posetrack.tracking.voting import (
    data_samples,
    data_to_mesh,
    hypothesis_score,
    nearest_vertex_distances,
)


def _reference(points: np.ndarray, verts: np.ndarray, cutoff: float) -> float:
    if points.shape[0] == 0:
        return 0.0
    if verts.shape[0] == 0:
        return cutoff
    d, _ = cKDTree(verts).query(points, k=1)
    return float(np.minimum(d, cutoff).mean())


def test_data_to_mesh_by_hand() -> None:
    verts = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    points = np.array([[0.05, 0.0, 0.0], [0.5, 0.0, 0.0], [1.0, 0.03, 0.04]])
    # 0.05, capped 0.1 (0.5 away from both), 0.05
    assert data_to_mesh(points, verts, 0.1) == pytest.approx((0.05 + 0.1 + 0.05) / 3, abs=1e-15)
    assert data_to_mesh(points, verts, 1.0) == pytest.approx((0.05 + 0.5 + 0.05) / 3, abs=1e-15)
    assert data_to_mesh(np.zeros((0, 3)), verts, 0.1) == 0.0
    assert data_to_mesh(points, np.zeros((0, 3)), 0.1) == 0.1


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(0, 200),
    m=st.integers(0, 60),
    log_cut=st.floats(-3.0, 0.5),
    spread=st.floats(0.01, 3.0),
    seed=st.integers(0, 2**31 - 1),
)
def test_data_to_mesh_matches_a_kd_tree(
    n: int, m: int, log_cut: float, spread: float, seed: int
) -> None:
    """The grid kernel against a kd-tree, with points inside, beside and far outside the
    vertices' box, cells narrower and wider than the cut-off."""
    rng = np.random.default_rng(seed)
    verts = rng.normal(size=(n, 3)) * rng.uniform(0.001, 1.0, size=3)
    points = rng.normal(size=(m, 3)) * spread
    cut = 10.0**log_cut
    assert data_to_mesh(points, verts, cut) == pytest.approx(
        _reference(points, verts, cut), abs=1e-12
    )


def test_data_samples_spread_over_the_cloud() -> None:
    cloud = np.arange(1000, dtype=np.float64).repeat(3).reshape(1000, 3)  # row k = (k, k, k)
    s = data_samples(cloud, 256)
    # indices 0, 3, 7, 11, ..., 996: the whole cloud, its last rows (the feet) too
    assert s.shape == (256, 3)
    idx = s[:, 0].astype(int)
    np.testing.assert_array_equal(idx, (np.arange(256) * 1000) // 256)
    assert idx[-1] == 996 and np.all(np.diff(idx) >= 3) and np.all(np.diff(idx) <= 4)
    np.testing.assert_array_equal(data_samples(cloud[:100], 256), cloud[:100])
    np.testing.assert_array_equal(data_samples(cloud, 100), cloud[::10])


def test_the_term_tells_a_limb_folded_onto_the_body_from_the_right_one() -> None:
    """A torso and an arm held out: the pose with the arm folded onto the torso explains
    its own vertices as well as the right pose (eq. 4) and, with no extremum at the
    hand, eq. 5 cannot tell them apart either; the data-to-mesh term charges the arm's
    points that the folded pose leaves unexplained."""
    g = np.linspace(0.0, 1.0, 21)
    torso = np.array([[0.4 * x, 0.6 * y, 0.0] for x in g for y in g])
    arm = np.array([[0.4 + 0.5 * t, 0.5, 0.0] for t in np.linspace(0.02, 1.0, 25)])
    cloud = np.vstack([torso, arm])
    tree = cKDTree(cloud)
    extrema = np.array([[0.0, 0.0, 0.0], [0.4, 0.0, 0.0], [0.0, 0.6, 0.0], [0.2, 0.6, 0.0]])
    right = np.vstack([torso, arm])
    folded_arm = np.array([[0.4 - 0.35 * t, 0.5, 0.0] for t in np.linspace(0.02, 1.0, 25)])
    folded = np.vstack([torso, folded_arm])
    samples = data_samples(cloud, 128)
    assert np.isin(arm[:, 0], samples[:, 0]).sum() >= 5  # the samples reach the arm (the end)

    def score(verts: np.ndarray, w: float) -> float:
        return hypothesis_score(verts, verts, extrema, tree, samples_w=samples, data_weight=w)

    assert abs(score(right, 0.0) - score(folded, 0.0)) < 0.003  # eqs. 4 + 5: a tie
    gap = score(folded, 3.0) - score(right, 3.0)
    n_arm = np.isin(samples[:, 0], arm[:, 0]).sum()
    # each sampled arm point of the folded pose is about 0.1 m (the cap) from its mesh
    assert gap > 3.0 * 0.5 * 0.1 * n_arm / samples.shape[0]
    assert data_to_mesh(samples, right, 0.1) < 1e-12  # every datum on a vertex


def test_no_samples_or_no_weight_is_eq_4_plus_5() -> None:
    rng = np.random.default_rng(3)
    cloud = rng.normal(size=(300, 3))
    verts = rng.normal(size=(80, 3))
    ext = cloud[:20]
    tree = cKDTree(cloud)
    plain = hypothesis_score(verts[:30], verts, ext, tree)
    samples = data_samples(cloud, 64)
    assert hypothesis_score(verts[:30], verts, ext, tree, samples_w=samples) == plain
    assert hypothesis_score(verts[:30], verts, ext, tree, data_weight=2.0) == plain
    with_term = hypothesis_score(
        verts[:30], verts, ext, tree, samples_w=samples, data_weight=2.0, data_cutoff_m=0.3
    )
    assert with_term == pytest.approx(plain + 2.0 * data_to_mesh(samples, verts, 0.3))


@pytest.mark.parametrize(
    "kwargs",
    [
        {"vote_data_weight": -0.5},
        {"vote_data_weight": float("inf")},
        {"vote_data_cutoff_m": 0.0},
        {"vote_data_samples": 0},
        {"vote_data_samples": 2.5},
    ],
)
def test_vote_data_params_validate(kwargs: dict[str, Any]) -> None:
    with pytest.raises(ConfigError, match="vote_data"):
        TrackerLoopParams(**kwargs)


@pytest.mark.slow  # renders and tracks a short sequence: a few seconds
def test_tracker_scores_with_the_term(clean_walk: tuple[PoseDatabase, Sequence]) -> None:
    """The tracker's score is eq. 4 + eq. 5 plus the weighted term of its frame's
    samples; the re-initialisation thresholds see eq. 4 + eq. 5 alone; and a pose whose
    right arm is swung onto the torso scores worse by more than it did without the term.
    """
    db, seq = clean_walk
    assert seq.depth_m is not None
    k = 8
    tr = Tracker(db, TrackerParams.of(vote_data_weight=3.0))
    off = Tracker(db, TrackerParams.of(vote_data_weight=0.0))
    for i in range(k + 1):
        tr.step(seq.depth_m[i], seq.background_m, seq.camera)
    good = tr.prev_theta
    assert good is not None
    obs = tr._observe(seq.depth_m[k], seq.background_m, seq.camera, _StageClock())
    assert not isinstance(obs, int)
    from posetrack.tracking.tracker import _Scene

    def scene_of(t: Tracker) -> _Scene:
        return _Scene(
            obs.extrema_w[: obs.k], obs.tree, obs.cloud_w, obs.centroid_w, float("nan"),
            obs.extrema_w[:5], obs.occlusion, t._vote_samples(obs.cloud_w),
        )  # fmt: skip

    on_scene, off_scene = scene_of(tr), scene_of(off)
    assert off_scene.samples_w is None
    assert on_scene.samples_w is not None and on_scene.samples_w.shape == (256, 3)
    verts = tr.all_model.skin(good)
    plain = off._score(good, off_scene, temporal=False)
    term = data_to_mesh(on_scene.samples_w, verts, 0.1)
    assert tr._score(good, on_scene, temporal=False) == pytest.approx(plain + 3.0 * term)
    assert tr._threshold_score(good, 1.0, on_scene) == pytest.approx(plain)
    assert off._threshold_score(good, 1.0, off_scene) == 1.0
    assert term < 0.04  # the right pose leaves little unexplained

    # the right arm folded down across the torso: its data is left unexplained
    arm = tr.limbs[1]
    joints, rot = tr.corr_model.kinematics(good)
    target = joints[arm.root] + arm.reach_m * np.array([0.6, -0.8, 0.0])
    folded = swing_limb(tr.corr_model, good, joints, rot, arm, target)
    assert folded is not None
    gap_off = off._score(folded, off_scene, temporal=False) - plain
    gap_on = tr._score(folded, on_scene, temporal=False) - tr._score(good, on_scene, False)
    assert gap_on > gap_off + 0.01


def test_nearest_vertex_distances_is_exact() -> None:
    """Eq. 5's distances against a kd-tree, bit for bit (the compiled loop computes
    each distance directly); no vertex: inf."""
    rng = np.random.default_rng(11)
    verts = rng.normal(size=(1174, 3))
    pts = np.vstack([rng.normal(size=(20, 3)), verts[:3] + 1e-9, [[50.0, 0.0, 0.0]]])
    d, _ = cKDTree(verts).query(pts, k=1)
    np.testing.assert_array_equal(nearest_vertex_distances(pts, verts), d)
    assert nearest_vertex_distances(np.zeros((0, 3)), verts).shape == (0,)
    assert np.all(np.isinf(nearest_vertex_distances(pts[:2], np.zeros((0, 3)))))


@settings(max_examples=80, deadline=None)
@given(n=st.integers(0, 2000), lo=st.integers(0, 9), seed=st.integers(0, 2**31 - 1))
def test_the_compiled_sum_is_numpys_to_the_bit(n: int, lo: int, seed: int) -> None:
    """The means of the compiled score are numpy's: the same pairwise summation order
    (blocks of 128, eight running sums, splits at multiples of eight)."""
    rng = np.random.default_rng(seed)
    a = rng.exponential(size=n + lo) * 10.0 ** rng.uniform(-4, 4, size=n + lo)
    assert pairwise_sum(a, lo, n) == np.add.reduce(a[lo:])


def test_the_pairwise_order_matters_here() -> None:
    """The property above can fail: on such data a running sum is not numpy's sum."""
    a = np.random.default_rng(1).exponential(size=3000)
    a *= 10.0 ** np.random.default_rng(2).uniform(-4, 4, size=3000)
    assert pairwise_sum(a, 0, a.size) == np.add.reduce(a)
    assert pairwise_sum(a, 0, a.size) != float(sum(a.tolist()))


_TERMS_SCRIPT = """
import numpy as np
from posetrack.tracking.cloudgrid import CloudGrid
from posetrack.tracking.voting import hypothesis_terms
rng = np.random.default_rng(0)
cloud = rng.normal(size=(400, 3))
verts = rng.normal(size=(300, 3))
fit, data = hypothesis_terms(verts[:151], verts, cloud[:20], CloudGrid(cloud),
                             samples_w=cloud[::2], data_cutoff_m=0.1)
print(repr(fit), repr(data))
"""


def test_the_compiled_score_runs_again_from_numbas_cache(tmp_path: Path) -> None:
    """A second process loads the score kernel from numba's on-disk cache and gets the
    same numbers (a recursive kernel loaded from the cache once crashed the process)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    runs = [
        subprocess.run(
            [sys.executable, "-c", _TERMS_SCRIPT], env=env, capture_output=True, text=True
        )
        for _ in range(2)
    ]
    for r in runs:
        assert r.returncode == 0, r.stderr[-2000:]
    assert any(tmp_path.rglob("*.nbc"))  # the second run had a cache to load
    assert runs[0].stdout == runs[1].stdout and "nan" not in runs[0].stdout
