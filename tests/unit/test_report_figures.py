"""The report's figures (issue 12): the ablation figure's median and percentile ranges,
the per-frame error plot's title, legend and shading of untracked frames."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.patches import Patch, Rectangle

from posetrack.evaluation.html_report import PNG_MAGIC
from posetrack.evaluation.plots import (
    POOLED,
    ablation_figure,
    ablation_png,
    error_spread,
    frame_error_figure,
    frame_error_png,
)


def test_error_spread_on_hand_made_numbers() -> None:
    s = error_spread([float(v) for v in range(101)])
    assert (s.median_mm, s.q05_mm, s.q25_mm, s.q75_mm, s.q95_mm, s.n) == (
        50.0, 5.0, 25.0, 75.0, 95.0, 101,
    )  # fmt: skip
    # order does not matter; None and NaN (untracked frames) are left out
    rng = np.random.default_rng(0)
    values: list[float | None] = [float(v) for v in rng.permutation(101)]
    s2 = error_spread([*values, None, float("nan")])
    assert s2 == s
    # linear interpolation between the two values of [0, 10]
    s3 = error_spread([0.0, 10.0])
    assert (s3.median_mm, s3.q05_mm, s3.q25_mm, s3.q95_mm) == pytest.approx((5.0, 0.5, 2.5, 9.5))
    empty = error_spread([None, None])
    assert empty.n == 0 and empty.median_mm is None and empty.q95_mm is None


def _segments(ax: Axes) -> list[np.ndarray]:
    return [np.asarray(seg) for c in ax.collections if isinstance(c, LineCollection)
            for seg in c.get_segments()]  # fmt: skip


def test_the_ablation_figure_draws_median_and_ranges_never_below_zero() -> None:
    # a sequence whose per-frame errors are 0..100 mm (one mode), and one of small errors
    # with a large spread, whose mean - std would be negative
    small: list[float | None] = [1.0, 1.0, 1.0, 1.0, 200.0]
    assert np.mean([1, 1, 1, 1, 200]) - np.std([1, 1, 1, 1, 200]) < 0
    fig = ablation_figure(
        ["ramp", "spiky", POOLED],
        {"hybrid": [[float(v) for v in range(101)], small, [*range(101), *small]]},
    )
    (ax,) = fig.axes
    boxes = [p for p in ax.patches if isinstance(p, Rectangle)]
    assert [(b.get_y(), b.get_y() + b.get_height()) for b in boxes[:2]] == [(25.0, 75.0),
                                                                           (1.0, 1.0)]  # fmt: skip
    segs = _segments(ax)
    vertical = [s for s in segs if s[0, 0] == s[1, 0]]
    got = sorted(s[:, 1].tolist() for s in vertical[:2])
    assert got == [[1.0, pytest.approx(1 + 0.8 * 199)], [5.0, 95.0]]  # 95 % of the spiky
    medians = [float(s[0, 1]) for s in segs if s[0, 1] == s[1, 1]]
    assert medians[:2] == [50.0, 1.0]
    assert ax.get_ylim()[0] == 0.0
    assert all(float(s[:, 1].min()) >= 0.0 for s in segs)
    assert all(b.get_y() >= 0.0 for b in boxes)
    assert "(mm)" in ax.get_ylabel() and ax.get_xlabel() == "sequence"
    assert "lower is better" in ax.get_title() and "Fig." not in ax.get_title()
    labels = [h.get_label() for h in ax.get_legend().legend_handles if h is not None]
    assert labels == ["hybrid", "median", "25–75 % of frames", "5–95 % of frames"]
    assert ablation_png(["a"], {"db": [[1.0, 2.0]], "local": [[]]})[:8] == PNG_MAGIC


def _x_extents(p: Patch) -> tuple[float, float]:
    ext = p.get_path().transformed(p.get_patch_transform()).get_extents()
    return float(ext.x0), float(ext.x1)


def test_the_frame_error_plot_names_its_mode_and_shades_untracked_frames() -> None:
    err: list[float | None] = [10.0, 20.0, None, None, None, 30.0, 40.0, 50.0, None, 60.0]
    fig = frame_error_figure(
        "kick", err, [0, 6], mode="hybrid/full", untracked_frames=[2, 3, 4, 8], mean_error_mm=35.0
    )
    (ax,) = fig.axes
    assert ax.get_title() == "kick: marker error per frame, mode hybrid/full"
    assert "(mm)" in ax.get_ylabel() and ax.get_xlabel() == "frame"
    spans = sorted(_x_extents(p) for p in ax.patches)
    assert spans == [(1.5, 4.5), (7.5, 8.5)]
    # the legend lies outside the data area, to its right
    fig.canvas.draw()  # type: ignore[no-untyped-call]
    legend = ax.get_legend()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    assert legend.get_window_extent(renderer).x0 >= ax.get_window_extent(renderer).x1
    texts = [t.get_text() for t in legend.get_texts()]
    assert texts[0] == "not tracked" and "eq. 7 average: 35.0 mm" in texts
    assert ax.get_ylim() == pytest.approx((0.0, 1.08 * 60.0))
    # nothing tracked: still a figure, no error
    assert frame_error_png("x", [None] * 3, [], untracked_frames=[0, 1, 2])[:8] == PNG_MAGIC
