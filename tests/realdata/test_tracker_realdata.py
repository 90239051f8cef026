"""Tracking accuracy on sequences rendered from real CMU motion (issue requirements).

The database is built from ``train/``; the sequences are rendered from the ``heldout/``
walk (subject 16, not in ``train/``).  Numbers measured when the test was written are in
the comments; the bounds are the issue's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from posetrack.camera import camera_profile
from posetrack.database.store import PoseDatabase
from posetrack.io.sequence import Sequence, write_sequence
from posetrack.mocap.load import load_motion
from posetrack.synth.scene import SceneParams
from posetrack.synth.sensor import SensorParams, sensor_profile
from posetrack.synth.synthesize import SynthParams, synthesize
from posetrack.tracking.tracker import TrackerParams, track_sequence

pytestmark = [pytest.mark.realdata, pytest.mark.slow]


def _eq7_m(res: object, seq: Sequence) -> float:
    assert seq.markers_cam is not None and seq.marker_visible is not None
    e = np.linalg.norm(res.markers_cam - seq.markers_cam, axis=-1)  # type: ignore[attr-defined]
    return float(e[seq.marker_visible].mean())


def _render(
    cmu_dir: Path, tmp: Path, name: str, params: SynthParams, sensor: SensorParams
) -> tuple[Path, Sequence]:
    motion = load_motion(cmu_dir / "heldout/16/16_15.amc")
    seq = synthesize(motion, camera_profile("sr4000"), params, sensor, SceneParams(), name=name)
    path = tmp / f"{name}.h5"
    write_sequence(seq, path)
    return path, seq


def test_clean_walk_with_the_models_own_shape(
    train_db: PoseDatabase, cmu_dir: Path, tmp_path: Path
) -> None:
    params = SynthParams(actor_height_scale=1.0, actor_girth_scale=1.0, max_seconds=4.0)
    path, seq = _render(cmu_dir, tmp_path, "walk_clean", params, SensorParams().clean())
    res = track_sequence(path, train_db, TrackerParams())
    assert res.tracked.all()
    assert _eq7_m(res, seq) < 0.04  # measured 36 mm


def test_noisy_sr4000_walk_with_another_actor(
    train_db: PoseDatabase, cmu_dir: Path, tmp_path: Path
) -> None:
    # the quick suite's walk_sr4000: the actor is 5 % taller and 10 % wider
    params = SynthParams(max_seconds=2.0)
    path, seq = _render(cmu_dir, tmp_path, "walk_sr4000", params, sensor_profile("sr4000"))
    err = {
        mode: _eq7_m(track_sequence(path, train_db, TrackerParams.of(mode=mode)), seq)
        for mode in ("hybrid", "local", "db")
    }
    # measured 71 mm since the level-camera placement, the mixed-pixel filter and the
    # re-initialisation (54 mm with the old placement and the paper's steps); the suite
    # as a whole is measured by benchmarks/accuracy.py
    assert err["hybrid"] < 0.08
    assert err["hybrid"] <= err["local"] and err["hybrid"] <= err["db"]
