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
