"""Shared fixtures.

Real-data tests find the CMU files through ``POSETRACK_DATA`` or ``../shared/datasets``
(:mod:`posetrack.paths`).  Under CI (``CI`` set) a missing data folder is a failure, not a
skip: the real-data tests must run there.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from click.testing import CliRunner

from posetrack.paths import cmu_root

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
