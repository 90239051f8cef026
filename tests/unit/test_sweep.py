"""``posetrack.sweep``: grid files, points, configurations, pooling and the written tables."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from posetrack.errors import ConfigError
from posetrack.sweep import (
    SweepGrid,
    _axis_curves,
    config_hash,
    grid_points,
    params_at,
    pooled,
    read_grid,
    write_sweep,
)
from posetrack.tracking.tracker import TrackerParams

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _grid(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "grid.toml"
    p.write_text(text, encoding="utf-8")
    return p


def test_a_grid_file_with_stage_fields_modes_and_resolution(tmp_path: Path) -> None:
    g = read_grid(
        _grid(
            tmp_path,
            '"localopt.iterations" = [4, 6, 8]\n"lookup.k_nearest" = [8, 16]\n'
            'modes = ["hybrid", "local"]\nresolution = ["full", "half"]\n',
        )
    )
    assert g.names == (
        "localopt.iterations",
        "lookup.k_nearest",
        "tracker.mode",
        "tracker.resolution",
    )
    assert g.size == 3 * 2 * 2 * 2
    assert g.axes[0] == ("localopt.iterations", (4, 6, 8))


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('"nosuch.x" = [1]\n', "is not an axis"),
        ("iterations = [1]\n", "is not an axis"),
        ('"localopt.nosuch" = [1]\n', "unknown key"),
        ('"localopt.iterations" = []\n', "non-empty list"),
        ('"localopt.iterations" = 4\n', "non-empty list"),
        ('"localopt.iterations" = [0]\n', "iterations must be an integer >= 1"),
        ('"localopt.iterations" = [4, 4]\n', "a value is repeated"),
        ('modes = ["hybrid"]\n"tracker.mode" = ["db"]\n', "given twice"),
        ('modes = ["sideways"]\n', "mode must be hybrid, local or db"),
        ("", "has no axis"),
        ("x = [\n", "not a valid TOML grid"),
    ],
)
def test_bad_grids_fail_with_the_file_and_the_axis(tmp_path: Path, text: str, message: str) -> None:
    path = _grid(tmp_path, text)
    with pytest.raises(ConfigError, match=message) as info:
        read_grid(path)
    assert str(path) in str(info.value)


def test_points_are_the_product_in_order_and_a_seeded_sample_of_it() -> None:
    g = SweepGrid((("a.x", (1, 2, 3)), ("b.y", ("p", "q"))))
    pts = grid_points(g)
    assert [tuple(p.values()) for p in pts] == [
        (1, "p"), (1, "q"), (2, "p"), (2, "q"), (3, "p"), (3, "q"),
    ]  # fmt: skip
    s1, s2 = grid_points(g, sample=3, seed=7), grid_points(g, sample=3, seed=7)
    assert s1 == s2 and len(s1) == 3 and all(p in pts for p in s1)
    assert [pts.index(p) for p in s1] == sorted(pts.index(p) for p in s1)
    assert {tuple(p.values()) for seed in range(20) for p in grid_points(g, 2, seed)} == {
        tuple(p.values()) for p in pts
    }
    assert grid_points(g, sample=99) == pts


def test_params_at_sets_only_the_point_and_the_hash_follows_every_field() -> None:
    base = TrackerParams()
    p = params_at(base, {"localopt.iterations": 4, "tracker.mode": "db", "lookup.k_nearest": 8})
    assert (p.localopt.iterations, p.loop.mode, p.lookup.k_nearest) == (4, "db", 8)
    assert p.prep == base.prep and p.localopt.huber_m == base.localopt.huber_m
    assert config_hash(p) == config_hash(
        params_at(base, {"lookup.k_nearest": 8, "tracker.mode": "db", "localopt.iterations": 4})
    )
    assert config_hash(base) == config_hash(TrackerParams())
    assert config_hash(
        params_at(base, {"prep.margin_m": base.prep.margin_m + 0.001})
    ) != config_hash(base)
    assert len(config_hash(base)) == 16


def _row(cfg: str, seq: str, it: int, err_sum: float, count: int, **kw: Any) -> dict[str, Any]:
    return {
        "localopt.iterations": it, "config": cfg, "sequence": seq, "n_frames": 10,
        "mean_error_mm": err_sum / count, "feature_accuracy": 0.5, "database_share": 0.2,
        "tracked_share": 1.0, "median_ms_per_frame": kw.get("ms", 8.0),
        "marker_error_sum_mm": err_sum, "marker_count": count,
        "feature_correct": kw.get("fc", 5), "feature_frames": 10,
    }  # fmt: skip


ROWS = [
    _row("A", "walk", 4, 300.0, 10),  # 30 mm
    _row("A", "jump", 4, 900.0, 30),  # 30 mm
    _row("B", "walk", 6, 100.0, 10),  # 10 mm
    _row("B", "jump", 6, 1500.0, 30, fc=9, ms=4.0),  # 50 mm
]


def test_pooling_weighs_every_marker_and_ranks_best_first() -> None:
    ranked = pooled(ROWS)
    assert [c["config"] for c in ranked] == ["A", "B"]
    assert ranked[0]["mean_error_mm"] == pytest.approx(1200 / 40)
    # B: the mean of the sequence means would be 30 mm, the pooled error is 40 mm
    assert ranked[1]["mean_error_mm"] == pytest.approx(1600 / 40)
    assert ranked[1]["feature_accuracy"] == pytest.approx(14 / 20)
    assert ranked[1]["median_ms_per_frame"] == pytest.approx(6.0)
    assert ranked[1]["point"] == {"localopt.iterations": 6}


def test_axis_curves_are_per_sequence_and_pooled() -> None:
    curves = _axis_curves(ROWS, "localopt.iterations", (4, 6, 8))
    assert curves["walk"] == [30.0, 10.0, None]
    assert curves["jump"] == [30.0, 50.0, None]
    assert curves["pooled"] == [pytest.approx(30.0), pytest.approx(40.0), None]


def test_written_tables_mark_the_default_and_hold_every_row(tmp_path: Path) -> None:
    grid = SweepGrid((("localopt.iterations", (4, 6)),))
    files = write_sweep(ROWS, grid, tmp_path, default_config="B")
    table = pd.read_csv(files["csv"])
    assert list(table.columns[:3]) == ["localopt.iterations", "config", "sequence"]
    assert len(table) == 4 and table["mean_error_mm"].tolist() == [30.0, 30.0, 10.0, 50.0]
    md = files["md"].read_text()
    rows = [line for line in md.splitlines() if line.startswith("| 1 ") or line.startswith("| 2 ")]
    assert rows[0].startswith("| 1 | 4 | 30.0 |") and rows[1].endswith("B **default** |")
    assert files["figure:localopt.iterations"].read_bytes()[:8] == PNG_MAGIC
    files = write_sweep(ROWS, grid, tmp_path, default_config="C")
    assert "The default configuration is not a point of this grid." in files["md"].read_text()
