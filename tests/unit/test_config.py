"""Configuration files: known keys set values, unknown keys and bad types are errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from posetrack.config import Config, load_config
from posetrack.database.build import DatabaseParams
from posetrack.errors import ConfigError
from posetrack.params import params_from_mapping


def test_defaults_are_the_papers() -> None:
    c = Config()
    assert c.database.threshold_m == 0.018
    assert c.model.height_scale == 1.0


def test_load(tmp_path: Path) -> None:
    p = tmp_path / "c.toml"
    p.write_text("[database]\nthreshold_m = 0.03\n[model]\nheight_scale = 1.05\n")
    c = load_config(p)
    assert c.database.threshold_m == 0.03
    assert c.model.height_scale == 1.05
    assert c.database.frame_step == 1


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[database]\nthreshhold_m = 0.03\n", "unknown key.*threshhold_m"),
        ("[databse]\nthreshold_m = 0.03\n", "unknown table.*databse"),
        ("[database]\nthreshold_m = 'big'\n", "threshold_m = 'big' is not of type"),
        ("[database]\nframe_step = 1.5\n", "frame_step"),
        ("[database]\nthreshold_m = -1.0\n", "threshold_m must be > 0"),
        ("[model]\nheight_scale = 9.0\n", "height_scale"),
        ("[database\n", "not valid TOML"),
        ("[tracker]\nmode = 'sideways'\n", r"\[tracker\]: tracker mode must be hybrid"),
    ],
)
def test_errors_name_file_and_key(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match) as info:
        load_config(p)
    assert "\n" not in str(info.value)
    assert str(info.value).startswith(str(p))


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such configuration file"):
        load_config(tmp_path / "nope.toml")


def test_ints_accepted_for_floats() -> None:
    p = params_from_mapping(DatabaseParams, {"threshold_m": 1}, where="x")
    assert p.threshold_m == 1.0 and isinstance(p.threshold_m, float)


def test_an_infinite_value_is_recorded_so_that_results_stay_readable(tmp_path: Path) -> None:
    """``[prep] max_range_m = inf`` (no range limit) is a valid configuration; results
    record it as "inf", which strict JSON holds, so the result file reads back and a
    report's JSON can be written."""
    import math

    import numpy as np

    from posetrack.body.skeleton import N_DOF
    from posetrack.io.result import STAGES, TrackResult, read_result, write_result
    from posetrack.provenance import to_json

    p = tmp_path / "c.toml"
    p.write_text("[prep]\nmax_range_m = inf\n[viewdir]\ntorso_radius_m = 0.2\n")
    params = load_config(p).tracker_params
    assert math.isinf(params.prep.max_range_m)
    record = params.as_record()
    assert record["prep"]["max_range_m"] == "inf"
    assert record["viewdir"]["torso_radius_m"] == 0.2  # finite numbers stay numbers
    f = 2
    res = TrackResult(
        sequence_name="s", sequence_file="s.h5", mode="hybrid", resolution="full",
        theta=np.zeros((f, N_DOF)), joints_cam=np.zeros((f, 20, 3)),
        markers_cam=np.zeros((f, 2, 3)), winner=np.zeros(f, np.int8), vote_m=np.zeros((f, 2)),
        extrema_cam=np.zeros((f, 20, 3)), tracked=np.ones(f, bool),
        timing_ms=np.zeros((f, len(STAGES))), config={"tracker": record},
        sequence_sha256="0" * 64,
    )  # fmt: skip
    write_result(res, tmp_path / "r.h5")
    back = read_result(tmp_path / "r.h5")
    assert back.config["tracker"]["prep"]["max_range_m"] == "inf"
    assert '"max_range_m": "inf"' in to_json(back.config, indent=None, finite=True)
