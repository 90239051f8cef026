"""Evaluation metrics on hand-made arrays with hand-computed answers."""

from __future__ import annotations

import numpy as np
import pytest

from posetrack.evaluation.metrics import (
    METRICS,
    feature_accuracy,
    marker_error_stats,
    timing_table,
)


def _two_frames() -> tuple[np.ndarray, np.ndarray]:
    # frame 0: markers 0, 1 visible, errors 1 and 3 cm; frame 1: only marker 2, 5 cm
    err = np.array([[0.01, 0.03, 0.7], [np.nan, 0.9, 0.05]])
    vis = np.array([[True, True, False], [False, False, True]])
    return err, vis


def test_eq7_is_total_error_over_total_visible_count() -> None:
    s = marker_error_stats(*_two_frames())
    assert s["mean_error_mm"] == pytest.approx((10 + 30 + 50) / 3)  # 30 mm, not (20+50)/2
    assert s["n_visible"] == 3
    assert s["frame_error_mm"] == pytest.approx([20.0, 50.0])


def test_spread_and_worst_frame() -> None:
    s = marker_error_stats(*_two_frames())
    # over the visible marker errors 10, 30, 50 mm
    assert s["std_mm"] == pytest.approx(np.sqrt((400 + 0 + 400) / 3))
    assert s["median_mm"] == pytest.approx(30.0)
    assert s["p95_mm"] == pytest.approx(30 + 0.9 * 20)  # linear interpolation at 95 %
    # over the per-frame means 20, 50 mm
    assert s["frame_std_mm"] == pytest.approx(15.0)
    assert s["worst_frame"] == 1
    assert s["worst_frame_error_mm"] == pytest.approx(50.0)
    assert s["within_share"] == pytest.approx(1.0)


def test_within_share_and_frames_without_markers() -> None:
    err = np.array([[0.05, 0.12], [0.02, 0.03], [0.5, 0.5]])
    vis = np.array([[True, True], [True, True], [False, False]])
    s = marker_error_stats(err, vis)
    assert s["within_share"] == pytest.approx(0.5)  # frame 2 has no visible marker
    assert s["n_frames_with_markers"] == 2
    assert s["frame_error_mm"][2] is None


def _targets() -> np.ndarray:
    base = np.array(
        [[-0.6, 0.0, 2.0], [0.6, 0.0, 2.0], [-0.2, -0.9, 2.0], [0.2, -0.9, 2.0], [0.0, 0.8, 2.0]]
    )
    return np.repeat(base[None], 3, axis=0)


def test_feature_accuracy_assignment() -> None:
    tgt = _targets()
    vis = np.ones((3, 5), dtype=bool)
    ext = np.full((3, 20, 3), np.nan)
    perm = [4, 2, 0, 3, 1]
    ext[0, :5] = tgt[0, perm] + 0.05  # permuted and 8.7 cm off: correct
    ext[1, :5] = tgt[1, perm]
    ext[1, 2, 0] += 0.25  # one extremum 0.25 m off: wrong
    ext[2, :5] = tgt[2]
    vis[2, 3] = False  # an invisible end-effector marker: frame excluded
    fa = feature_accuracy(ext, tgt, vis)
    assert fa["frame_correct"] == [True, False, None]
    assert fa["n_frames"] == 2 and fa["n_correct"] == 1
    assert fa["share"] == pytest.approx(0.5)


def test_feature_accuracy_fewer_extrema_is_wrong() -> None:
    tgt = _targets()[:1]
    ext = np.full((1, 20, 3), np.nan)
    ext[0, :4] = tgt[0, :4]
    fa = feature_accuracy(ext, tgt, np.ones((1, 5), dtype=bool))
    assert fa["frame_correct"] == [False]


def test_timing_table() -> None:
    t = np.array([[1.0, 5.0, 6.0, 1.0, 1.0], [1.0, 7.0, 6.0, 1.0, 1.0], [4.0, 6.0, 6.0, 1.0, 1.0]])
    tab = timing_table(t)
    assert list(tab) == ["prep", "local_opt", "extrema", "lookup", "voting", "total"]
    assert tab["prep"]["mean_ms"] == pytest.approx(2.0)
    assert tab["prep"]["median_ms"] == pytest.approx(1.0)
    assert tab["local_opt"]["p95_ms"] == pytest.approx(6.9)
    assert tab["total"]["mean_ms"] == pytest.approx(16.0)
    assert tab["total"]["share"] == pytest.approx(1.0)
    shares = [tab[s]["share"] for s in ("prep", "local_opt", "extrema", "lookup", "voting")]
    assert sum(shares) == pytest.approx(1.0)  # type: ignore[arg-type]
    assert tab["extrema"]["share"] == pytest.approx(6.0 / 16.0)


def test_metric_plugins_have_unique_names() -> None:
    names = [m.name for m in METRICS]
    assert len(set(names)) == len(names)
    for m in METRICS:
        assert callable(m.compute) and callable(m.combine)
