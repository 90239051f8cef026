"""The benchmark suites (``datasets/SUITES.md``) and their manifest ``suite.json``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from posetrack.camera import camera_profile
from posetrack.synth.run import SHORT_FRAMES, SynthJob, render_jobs
from posetrack.synth.scene import SceneParams
from posetrack.synth.suites import SUITES, suite_entries
from posetrack.synth.synthesize import MAX_HEADING_DEG, SynthParams


def test_standard_suite_entries() -> None:
    std = SUITES["standard"]
    names = [e.name for e in std]
    assert len(names) == len(set(names)) == 13
    # every heldout motion at both cameras, crossing the view at 45° (opposite sides)
    for motion in ("11/11_01", "16/16_15", "141/141_01", "141/141_04"):
        at = {e.camera: e.params.heading_deg for e in std if e.motion == f"heldout/{motion}.amc"}
        assert at == {"sr4000": 45.0, "kinect1": -45.0}
    # a turn from train/ (the dance's spin, SUITES.md)
    turn = next(e for e in std if e.name == "turn_sr4000")
    assert turn.motion.startswith("train/") and turn.params.start_s > 0
    for e in std:
        assert abs(e.params.heading_deg) <= MAX_HEADING_DEG
        assert e.params.max_seconds is not None and e.params.max_seconds <= 15.0
        assert e.params.max_distance_m == 4.5
    assert {e.name for e in SUITES["quick"]} == {"walk_sr4000", "jumps_turned20_sr4000"}


def test_suite_entries_set_the_seed_only() -> None:
    got = suite_entries("standard", 7)
    for a, b in zip(got, SUITES["standard"], strict=True):
        assert a.params.seed == 7
        assert a.params.start_s == b.params.start_s
        assert a.params.heading_deg == b.params.heading_deg


@pytest.fixture(scope="module")
def manifest(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, object]]:
    out = tmp_path_factory.mktemp("suite")
    cam = camera_profile("sr4000")
    jobs = [
        # 0.5 s: 15 frames at 30 fps, too short to say anything alone
        SynthJob("kick_short", "procedural:kick", cam, SynthParams(max_seconds=0.5), "kick"),
        SynthJob(
            "walk_long",
            "procedural:walk",
            cam,
            SynthParams(heading_deg=45.0, max_seconds=1.2),
            "walk",
        ),
    ]
    render_jobs(jobs, out, scene=SceneParams(), suite="test")
    doc = json.loads((out / "suite.json").read_text())
    assert doc["kind"] == "posetrack-synth-manifest" and doc["suite"] == "test"
    return {s["name"]: s for s in doc["sequences"]}


def test_manifest_marks_short_sequences(manifest: dict[str, dict[str, object]]) -> None:
    short, long_ = manifest["kick_short"], manifest["walk_long"]
    assert short["frames"] == 15 < SHORT_FRAMES
    assert short["short"] is True
    assert "short: 15 frames (0.50 s at 30 fps)" in str(short["note"])
    assert long_["frames"] == 36 and long_["short"] is False
    assert long_["note"] == "walk"


def test_manifest_records_the_placement(manifest: dict[str, dict[str, object]]) -> None:
    for s in manifest.values():
        assert s["frames_available"] == s["frames"] and s["kept_share"] == 1.0
        assert s["body_in_image_share"] == 1.0 and s["markers_in_image_share"] == 1.0
        lo, hi = s["root_distance_m"]  # type: ignore[misc]
        assert 2.0 <= lo <= hi <= 4.5
        assert len(s["camera_eye_m"]) == 3  # type: ignore[arg-type]
    lo, hi = manifest["walk_long"]["heading_range_deg"]  # type: ignore[misc]
    assert 35.0 < lo <= hi < 55.0  # a straight walk keeps its 45° heading


def test_manifest_written_beside_the_files(tmp_path: Path) -> None:
    job = SynthJob("k", "procedural:kick", camera_profile("kinect1"), SynthParams(max_seconds=0.2))
    files = render_jobs([job], tmp_path, scene=SceneParams())
    assert [p.name for p in files] == ["k.h5"]
    doc = json.loads((tmp_path / "suite.json").read_text())
    assert doc["sequences"][0]["file"] == "k.h5" and doc["suite"] is None
