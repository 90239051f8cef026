"""Shared fixtures.

Real-data tests find the CMU files through ``POSETRACK_DATA`` or ``../shared/datasets``
(:mod:`posetrack.paths`).  Under CI (``CI`` set) a missing data folder is a failure, not a
skip: the real-data tests must run there.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
from click.testing import CliRunner

from posetrack.paths import cmu_root

if TYPE_CHECKING:
    from posetrack.database.store import PoseDatabase
    from posetrack.io.sequence import Sequence

TESTS = Path(__file__).resolve().parent
TEST_DATA = TESTS / "data"


@pytest.fixture(scope="session")
def cmu_dir() -> Path:
    """The ``cmu-mocap`` folder; skips locally and fails under CI when it is missing."""
    root = cmu_root()
    if root is None:
        msg = "CMU data not found (set POSETRACK_DATA or provide ../shared/datasets)"
        if os.environ.get("CI"):
            pytest.fail(msg)
        pytest.skip(msg)
    return root


@pytest.fixture(scope="session")
def test_data() -> Path:
    """The folder of small hand-written test files."""
    return TEST_DATA


@pytest.fixture()
def runner() -> CliRunner:
    """A click test runner."""
    return CliRunner()


@pytest.fixture(scope="session")
def clean_walk(tmp_path_factory: pytest.TempPathFactory) -> tuple[PoseDatabase, Sequence]:
    """A database of the procedural walk and wave (2 s, 30 fps, greedy threshold 2 cm)
    and the walk rendered at the SR4000 without sensor effects by an actor of the
    model's own shape: a sequence the database holds."""
    from posetrack.camera import camera_profile
    from posetrack.database.build import DatabaseParams, build_database
    from posetrack.mocap.load import load_motion
    from posetrack.mocap.procedural import ProceduralParams, write_procedural_set
    from posetrack.synth.scene import SceneParams
    from posetrack.synth.sensor import SensorParams
    from posetrack.synth.synthesize import SynthParams, synthesize

    folder = tmp_path_factory.mktemp("clean_walk")
    prm = ProceduralParams(seconds=2.0, fps=30.0)
    paths = write_procedural_set(folder, prm, names=("walk", "wave"))
    db, _ = build_database([folder], params=DatabaseParams(threshold_m=0.02))
    seq = synthesize(
        load_motion(paths[0]),
        camera_profile("sr4000"),
        SynthParams(actor_height_scale=1.0, actor_girth_scale=1.0),
        SensorParams().clean(),
        SceneParams(),
        name="walk",
    )
    return db, seq
