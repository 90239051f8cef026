"""Evaluation metrics on hand-made arrays with hand-computed answers."""

from __future__ import annotations

from typing import cast

import numpy as np
import pytest

from posetrack.body.skeleton import N_DOF, BodyShape
from posetrack.camera import Camera
from posetrack.evaluation.metrics import (
    METRICS,
    FeatureAccuracy,
    end_effector_targets,
    feature_accuracy,
    marker_error_stats,
    targets_in_image,
    timing_table,
)
from posetrack.io.result import STAGES, TrackResult
from posetrack.io.sequence import Sequence


def _two_frames() -> tuple[np.ndarray, np.ndarray]:
    # frame 0: markers 0, 1 visible, errors 1 and 3 cm; frame 1: only marker 2, 5 cm
    err = np.array([[0.01, 0.03, 0.7], [np.nan, 0.9, 0.05]])
    vis = np.array([[True, True, False], [False, False, True]])
    return err, vis


def test_eq7_is_total_error_over_total_visible_count() -> None:
    s = marker_error_stats(*_two_frames())
    assert s.stats.mean_error_mm == pytest.approx((10 + 30 + 50) / 3)  # 30 mm, not (20+50)/2
    assert s.stats.n_visible == 3
    assert list(s.frame_error_mm) == pytest.approx([20.0, 50.0])


def test_spread_and_worst_frame() -> None:
    s = marker_error_stats(*_two_frames())
    # over the visible marker errors 10, 30, 50 mm
    assert s.stats.std_mm == pytest.approx(np.sqrt((400 + 0 + 400) / 3))
    assert s.stats.median_mm == pytest.approx(30.0)
    assert s.stats.p95_mm == pytest.approx(30 + 0.9 * 20)  # linear interpolation at 95 %
    # over the per-frame means 20, 50 mm
    assert s.stats.frame_std_mm == pytest.approx(15.0)
    assert s.worst_frame == 1
    assert s.worst_frame_error_mm == pytest.approx(50.0)
    assert s.stats.within_share == pytest.approx(1.0)


def test_within_share_and_frames_without_markers() -> None:
    err = np.array([[0.05, 0.12], [0.02, 0.03], [0.5, 0.5]])
    vis = np.array([[True, True], [True, True], [False, False]])
    s = marker_error_stats(err, vis)
    assert s.stats.within_share == pytest.approx(0.5)  # frame 2 has no visible marker
    assert s.stats.n_frames_with_markers == 2
    assert s.frame_error_mm[2] is None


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
    assert fa.frame_correct == (True, False, None)
    assert fa.n_frames == 2 and fa.n_correct == 1
    assert fa.share == pytest.approx(0.5)


def test_feature_accuracy_fewer_extrema_is_wrong() -> None:
    tgt = _targets()[:1]
    ext = np.full((1, 20, 3), np.nan)
    ext[0, :4] = tgt[0, :4]
    fa = feature_accuracy(ext, tgt, np.ones((1, 5), dtype=bool))
    assert fa.frame_correct == (False,)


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


def test_metric_plugins_have_unique_names_and_fields() -> None:
    names = [m.name for m in METRICS]
    assert len(set(names)) == len(names)
    summary = [f for m in METRICS for f in m.summary_fields]
    assert len(set(summary)) == len(summary)  # each summary field has one owner
    columns = [c for m in METRICS for c in m.columns]
    assert len(set(columns)) == len(columns)
    for m in METRICS:
        assert callable(m.eval_sequence) and callable(m.combine)
        assert set(m.headline_fields) <= set(m.columns)


# the five end effectors' markers (LFIN, RFIN, LTOE, RTOE and the four head markers)
_EE_NAMES = ("LFIN", "RFIN", "LTOE", "RTOE", "LFHD", "RFHD", "LBHD", "RBHD")
# 8x6 pixels, f = 10 / 11 px: at z = 3 m the image spans x in [-1.2, 1.2] m (u = 10 x / 3
# + 3.5 within [-0.5, 7.5]) and y in [-0.818, 0.818] m
_TINY = Camera(8, 6, 10.0, 11.0, 3.5, 2.5, 30.0, "radial", "tiny")


def _ee_sequence() -> Sequence:
    f = 3
    base = np.array(
        [
            [-0.6, 0.0, 3.0], [0.6, 0.0, 3.0], [-0.2, 0.7, 3.0], [0.2, 0.7, 3.0],
            [-0.05, -0.7, 3.0], [0.05, -0.7, 3.0], [-0.05, -0.7, 3.1], [0.05, -0.7, 3.1],
        ]
    )  # fmt: skip
    markers = np.repeat(base[None], f, axis=0)
    markers[1, 0, 0] = 1.25  # frame 1: the left hand just outside the image (u = 7.67)
    markers[2, 0, 0] = 1.19  # frame 2: just inside (u = 7.47, on the outer pixel)
    return Sequence(
        name="ee",
        camera=_TINY,
        depth_m=np.full((f, 6, 8), 3.5, dtype=np.float32),
        background_m=np.full((6, 8), 4.5, dtype=np.float32),
        frame_times_s=np.arange(f) / 30.0,
        source_files=("x.bvh",),
        source_frame=np.arange(f, dtype=np.int64),
        origin="synthetic",
        body_shape=BodyShape(),
        markers_cam=markers,
        marker_visible=np.ones((f, len(_EE_NAMES)), dtype=bool),
        marker_vertex=np.arange(len(_EE_NAMES), dtype=np.int64),
        marker_names=_EE_NAMES,
        joints_cam=np.zeros((f, 20, 3)),
        theta=np.zeros((f, N_DOF)),
        camera_rotation=np.diag([1.0, -1.0, -1.0]),
        camera_translation_m=np.zeros(3),
    )


def test_targets_in_image_border() -> None:
    pts = np.array([[1.19, 0.0, 3.0], [1.21, 0.0, 3.0], [0.0, 0.0, -3.0], [np.nan, 0.0, 3.0]])
    assert targets_in_image(pts, _TINY).tolist() == [True, False, False, False]


def test_feature_accuracy_excludes_frames_with_a_target_outside_the_image() -> None:
    seq = _ee_sequence()
    tgt, vis, source = end_effector_targets(seq)
    assert source == "markers"
    # all markers are seen by the mocap ring; only frame 1's left hand leaves the image
    assert vis.tolist() == [[True] * 5, [False] + [True] * 4, [True] * 5]
    np.testing.assert_allclose(tgt[0, 4], [0.0, -0.7, 3.05])  # the head: mean of four
    _, seen, _ = end_effector_targets(seq, in_image=False)
    assert seen.all()
    ext = np.full((3, 20, 3), np.nan)
    ext[:, :5] = tgt[:, ::-1]  # every frame's extrema exact, in another order
    fa = feature_accuracy(ext, tgt, vis)
    assert fa.frame_correct == (True, None, True)
    assert fa.n_frames == 2 and fa.share == pytest.approx(1.0)
    # the plug-in: the same two frames, and it says why the third does not count
    res = TrackResult(
        sequence_name="ee",
        sequence_file="ee.h5",
        mode="hybrid",
        resolution="full",
        theta=np.zeros((3, N_DOF)),
        joints_cam=np.zeros((3, 20, 3)),
        markers_cam=np.zeros((3, len(_EE_NAMES), 3)),
        winner=np.zeros(3, dtype=np.int8),
        vote_m=np.zeros((3, 2)),
        extrema_cam=ext,
        tracked=np.ones(3, dtype=bool),
        timing_ms=np.zeros((3, len(STAGES))),
    )
    out = FeatureAccuracy().eval_sequence(seq, res)
    assert (out.n_frames, out.n_correct, out.n_outside_image) == (2, 2, 1)
    assert out.targets == "markers"
    both = FeatureAccuracy().combine([out, out])
    assert both.n_frames == 4 and both.n_outside_image == 2
    # the plain-dict form scripts use (benchmarks/accuracy.py)
    assert FeatureAccuracy().compute(seq, res) == {
        "share": 1.0,
        "n_frames": 2,
        "n_correct": 2,
        "n_outside_image": 1,
        "first_five_share": 1.0,
        "n_correct_first_five": 2,
        "targets": "markers",
    }


def test_timing_leaves_out_the_first_frame_of_each_result() -> None:
    """Table 1 skips each result's first frame (the one that would carry the kernels'
    compilation): 1,000 ms there must not reach the mean."""
    from posetrack.evaluation.metrics import Timing

    # the timing metric reads only the result; no sequence is needed
    NO_SEQUENCE = cast(Sequence, None)

    def result(first_ms: float, rest_ms: float) -> TrackResult:
        t = np.full((4, len(STAGES)), rest_ms)
        t[0] = first_ms
        return TrackResult(
            sequence_name="t",
            sequence_file="t.h5",
            mode="hybrid",
            resolution="full",
            theta=np.zeros((4, N_DOF)),
            joints_cam=np.zeros((4, 20, 3)),
            markers_cam=np.zeros((4, 0, 3)),
            winner=np.zeros(4, dtype=np.int8),
            vote_m=np.zeros((4, 2)),
            extrema_cam=np.zeros((4, 20, 3)),
            tracked=np.ones(4, dtype=bool),
            timing_ms=t,
        )

    a = Timing().eval_sequence(NO_SEQUENCE, result(1000.0, 1.0))
    b = Timing().eval_sequence(NO_SEQUENCE, result(1000.0, 3.0))
    assert a.frames == 3
    assert a.table["total"]["mean_ms"] == pytest.approx(len(STAGES) * 1.0)
    both = Timing().combine([a, b])
    assert both.table["total"]["mean_ms"] == pytest.approx(len(STAGES) * 2.0)
    assert both.table["total"]["median_ms"] == pytest.approx(len(STAGES) * 2.0)
    # no sequence at all (an ablation's COMBINED row over no common sequence)
    assert Timing().combine([]).table["total"]["mean_ms"] is None
