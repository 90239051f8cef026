"""The lookup's features chosen by the predicted end effectors (``feature_gate_m``)."""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linear_sum_assignment

from posetrack.body.skeleton import N_DOF
from posetrack.database.store import PoseDatabase
from posetrack.errors import ConfigError, ResultError
from posetrack.evaluation.metrics import lookup_features
from posetrack.io.result import STAGES, TrackResult, read_result, write_result
from posetrack.io.sequence import Sequence, write_sequence
from posetrack.tracking.lookup import _assigned_rows, select_features
from posetrack.tracking.tracker import (
    Tracker,
    TrackerLoopParams,
    TrackerParams,
    _Scene,
    _StageClock,
    track_sequence,
)


def _line(k: int) -> np.ndarray:
    """k extrema 1 m apart along x."""
    return np.stack([np.arange(k, dtype=float), np.zeros(k), np.zeros(k)], axis=1)


def test_a_zero_gate_gives_the_first_five() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        e = rng.normal(size=(20, 3))
        assert select_features(e, rng.normal(size=(5, 3)), 0.0).tolist() == [0, 1, 2, 3, 4]


def test_gated_effectors_take_their_extremum_the_others_the_earliest_left() -> None:
    e = _line(20)
    # effectors near extrema 7 and 12 (within 5 cm), three far from every extremum
    p = np.array([[7.03, 0.0, 0.0], [50.0, 0, 0], [12.0, 0.04, 0.0], [60.0, 0, 0], [70.0, 0, 0]])
    assert select_features(e, p, 0.1).tolist() == [0, 1, 2, 7, 12]
    # a gate shorter than the offsets takes none of them
    assert select_features(e, p, 0.02).tolist() == [0, 1, 2, 3, 4]
    # the first five themselves predicted: nothing changes, whatever the order
    assert select_features(e, e[[4, 2, 0, 3, 1]], 0.5).tolist() == [0, 1, 2, 3, 4]


def test_the_most_effectors_are_matched_not_the_nearest_first() -> None:
    """Effector A is 1 cm from extremum 10 and 9 cm from 11; effector B is 5 cm from 10
    and 11 cm from every other.  Nearest first, A takes 10 and B is left without; the
    assignment gives A 11 and B 10."""
    e = _line(20) * 0.1  # extrema 10 cm apart
    far = [[5.0, 0, 0], [6.0, 0, 0], [7.0, 0, 0]]
    p = np.array([[1.01, 0.0, 0.0], [1.0, 0.05, 0.0], *far])
    assert select_features(e, p, 0.1).tolist() == [0, 1, 2, 10, 11]


def test_selection_is_one_to_one_and_brute_force_optimal() -> None:
    rng = np.random.default_rng(3)
    gate = 0.12
    for _ in range(30):
        e = rng.uniform(-1, 1, size=(8, 3))
        p = e[rng.choice(8, 5, replace=False)] + rng.normal(scale=0.05, size=(5, 3))
        out = select_features(e, p, gate)
        assert out.shape == (5,) and len(set(out.tolist())) == 5
        assert (np.diff(out) > 0).all()
        d = np.linalg.norm(e[:, None] - p[None], axis=-1)
        cost = np.where(d <= gate, d, 5 * gate + 1 + 1e-3 * np.arange(8)[:, None])

        def total(rows: tuple[int, ...], cost: np.ndarray = cost) -> float:
            return float(sum(cost[r, c] for c, r in enumerate(rows)))

        best = min(itertools.permutations(range(8), 5), key=total)
        # the chosen extrema, matched to the effectors at best, cost the brute-force optimum
        got = min(itertools.permutations(out.tolist()), key=total)
        assert total(got) == pytest.approx(total(best))
        # and match as many effectors within the gate as any choice can
        assert sum(d[r, c] <= gate for c, r in enumerate(got)) == max(
            sum(d[r, c] <= gate for c, r in enumerate(rows))
            for rows in itertools.permutations(range(8), 5)
        )


def test_select_features_checks_shapes() -> None:
    with pytest.raises(ValueError, match="extrema"):
        select_features(_line(4), _line(5), 0.2)
    with pytest.raises(ValueError, match="predictions"):
        select_features(_line(6), _line(4), 0.2)


def test_feature_gate_is_validated() -> None:
    for bad in (-0.1, float("inf"), float("nan"), True):
        with pytest.raises(ConfigError, match="feature_gate_m"):
            TrackerLoopParams(feature_gate_m=bad)


def _result(f: int, extra: dict[str, np.ndarray]) -> TrackResult:
    ext = np.arange(f * 20 * 3, dtype=float).reshape(f, 20, 3)
    return TrackResult(
        sequence_name="s", sequence_file="s.h5", mode="hybrid", resolution="full",
        theta=np.zeros((f, N_DOF)), joints_cam=np.zeros((f, 20, 3)),
        markers_cam=np.zeros((f, 2, 3)), winner=np.zeros(f, np.int8), vote_m=np.zeros((f, 2)),
        extrema_cam=ext, tracked=np.ones(f, bool), timing_ms=np.zeros((f, len(STAGES))),
        extra=extra, sequence_sha256="0" * 64,
    )  # fmt: skip


def test_lookup_features_follow_the_recorded_index(tmp_path: Path) -> None:
    idx = np.array([[0, 1, 2, 3, 4], [0, 2, 5, 9, 19]])
    res = _result(2, {"feature_index": idx})
    got = lookup_features(res)
    assert got.shape == (2, 5, 3)
    np.testing.assert_array_equal(got[0], res.extrema_cam[0, :5])
    np.testing.assert_array_equal(got[1], res.extrema_cam[1, [0, 2, 5, 9, 19]])
    # without the record: the first five (results written before the option)
    np.testing.assert_array_equal(lookup_features(_result(2, {})), res.extrema_cam[:, :5])
    # the index survives the file
    write_result(res, tmp_path / "r.h5")
    np.testing.assert_array_equal(read_result(tmp_path / "r.h5").extra["feature_index"], idx)


def test_a_feature_index_outside_the_extrema_is_refused(tmp_path: Path) -> None:
    res = _result(
        3, {"feature_index": np.array([[0, 1, 2, 3, 4], [0, 1, 2, 3, 4], [0, 1, 2, 3, 20]])}
    )
    write_result(res, tmp_path / "bad.h5")
    with pytest.raises(ResultError, match=r"bad\.h5.*feature_index.*frame 2"):
        read_result(tmp_path / "bad.h5")


@pytest.mark.slow  # tracks a few frames of a rendered walk: a few seconds
def test_the_tracker_takes_its_features_near_the_predicted_effectors(
    clean_walk: tuple[PoseDatabase, Sequence],
) -> None:
    """Two cloud points at the pelvis pushed in front of the extrema as ranks 1 and 2 (the
    way a shoulder or a knee steals a hand's rank): with a gate the tracker's features are
    the five real extrema again, without one the first five; the database hypothesis is
    the better refined pose of the two lookups; results record the index."""
    db, seq = clean_walk
    assert seq.depth_m is not None
    tr = Tracker(db, TrackerParams.of(feature_gate_m=0.2))
    k = 12
    for i in range(k):
        out = tr.step(seq.depth_m[i], seq.background_m, seq.camera)
    assert out.tracked and out.feature_index.tolist() == [0, 1, 2, 3, 4]  # the walk is clean
    obs = tr._observe(seq.depth_m[k], seq.background_m, seq.camera, _StageClock())
    assert not isinstance(obs, int)
    centre = np.argsort(np.linalg.norm(obs.cloud_w - obs.centroid_w, axis=1))[:2]
    ext = np.vstack([obs.extrema_w[:1], obs.cloud_w[centre], obs.extrema_w[1 : obs.k - 2]])
    stolen = dataclasses.replace(obs, extrema_w=ext)
    assert tr._feature_index(stolen, restart=False).tolist() == [0, 3, 4, 5, 6]
    assert tr._feature_index(stolen, restart=True).tolist() == [0, 1, 2, 3, 4]
    no_gate = Tracker(db, TrackerParams.of(feature_gate_m=0.0))
    no_gate.prev_theta, no_gate.prev2_theta = tr.prev_theta, tr.prev2_theta
    assert no_gate._feature_index(stolen, restart=False).tolist() == [0, 1, 2, 3, 4]

    # the database hypothesis: the better refined pose of the two lookups.  One of them is
    # made to return the pose turned round (a wrong pose that refinement cannot mend)
    feat = tr._feature_index(stolen, restart=False)
    scene = _Scene(ext, obs.tree, obs.cloud_w, obs.centroid_w, math.nan, ext[feat], obs.occlusion)
    heading = float(tr.prev_theta[3]) if tr.prev_theta is not None else 0.0
    real_lookup = tr._lookup
    right = real_lookup(scene, heading, previous=True, n=1)[0]
    wrong_theta = right.theta_w.copy()
    wrong_theta[3] += math.pi
    wrong = dataclasses.replace(right, theta_w=wrong_theta, index=right.index + 1)
    right_refined = tr._refine(right.theta_w, scene, tr.db_localopt)
    real_refine = tr._refine
    spent: list[int] = []

    def refine(theta: Any, sc: _Scene, params: Any) -> Any:
        spent.append(params.iterations)
        return real_refine(theta, sc, params)

    tr._refine = refine  # type: ignore[method-assign]
    full = tr.db_localopt.iterations
    # both refined in full, or both screened by two iterations and the better one in full
    for screen in (None, dataclasses.replace(tr.params.localopt, iterations=2)):
        tr.dual_screen_localopt = screen
        for spoiled in ("first five", "chosen"):

            def lookup(
                sc: _Scene, h: float, *, previous: bool, n: int, spoiled: str = spoiled
            ) -> Any:
                first_five = np.array_equal(sc.features_w, ext[:5])
                return [wrong if first_five == (spoiled == "first five") else right]

            tr._lookup = lookup  # type: ignore[method-assign]
            spent.clear()
            got = tr._db_hypothesis(scene, heading, _StageClock())
            assert got is not None
            np.testing.assert_array_equal(got, right_refined)
            assert spent == ([full, full] if screen is None else [2, 2, full])
    tr._lookup = real_lookup  # type: ignore[method-assign]
    tr._refine = real_refine  # type: ignore[method-assign]
    bad = tr._score(tr._refine(wrong_theta, scene, tr.db_localopt), scene, temporal=False)
    assert tr._score(right_refined, scene, temporal=False) < bad - 0.01


@pytest.mark.slow
def test_track_results_record_the_feature_index(
    clean_walk: tuple[PoseDatabase, Sequence], tmp_path: Path
) -> None:
    db, seq = clean_walk
    seq_path = tmp_path / "walk.h5"
    write_sequence(seq, seq_path)
    res = track_sequence(seq_path, db, TrackerParams.of(feature_gate_m=0.2))
    idx = res.extra["feature_index"]
    assert idx.shape == (seq.n_frames, 5) and idx.dtype == np.int64
    assert ((idx >= 0) & (idx < res.extrema_cam.shape[1])).all()
    assert (np.diff(idx, axis=1) > 0).all()


@settings(max_examples=150, deadline=None)
@given(
    k=st.integers(5, 20),
    gate=st.floats(0.0, 0.6),
    seed=st.integers(0, 2**31 - 1),
)
def test_the_assignment_gives_scipys_rows(k: int, gate: float, seed: int) -> None:
    """select_features' own assignment against scipy's, on extrema scattered about the
    predictions (some within the gate, some not)."""
    rng = np.random.default_rng(seed)
    pred = rng.normal(scale=0.5, size=(5, 3))
    ext = pred[rng.integers(0, 5, k)] + rng.normal(scale=0.2, size=(k, 3))
    d = np.linalg.norm(ext[:, None, :] - pred[None, :, :], axis=-1)
    far = 5.0 * gate + 1.0 + 1e-3 * np.arange(k, dtype=np.float64)[:, None]
    cost = np.where(d <= gate, d, far)
    rows, _ = linear_sum_assignment(cost)
    got = _assigned_rows(np.ascontiguousarray(cost))
    assert got.tolist() == sorted(rows.tolist())
    assert select_features(ext, pred, gate).tolist() == sorted(rows.tolist())


def test_the_assignment_by_hand() -> None:
    # the cheapest one-to-one choice is not the greedy one: column 0 must yield row 0
    cost = np.array([[1.0, 1.1], [1.05, 9.0], [5.0, 5.0]])
    assert _assigned_rows(cost).tolist() == [0, 1]  # 1.1 + 1.05 < 1.0 + 5.0
    assert _assigned_rows(np.array([[3.0], [1.0], [2.0]])).tolist() == [1]
