"""Fixtures of the real-data tests: the CMU train/ files are read and fitted once per run."""

from __future__ import annotations

from pathlib import Path

import pytest

from posetrack.database.build import InputPoses, database_from_poses, poses_from_motions
from posetrack.database.store import PoseDatabase


@pytest.fixture(scope="session")
def train_poses(cmu_dir: Path) -> InputPoses:
    """Every pose of train/ (and its mirror image), fitted to the body model, once."""
    return poses_from_motions([cmu_dir / "train"])


@pytest.fixture(scope="session")
def train_db(train_poses: InputPoses) -> PoseDatabase:
    """The default database of train/, from the poses read once."""
    db, _ = database_from_poses(train_poses, command="test")
    return db
