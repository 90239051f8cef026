"""The project's benchmark suites (documented in ``datasets/SUITES.md``).

``standard``: every motion of the CMU ``heldout/`` folder (subjects absent from the
training files) at the SR4000 and at the Kinect v1, crossing the view at 45°, plus five
``train/`` motions with other actors and turned bodies: 13 sequences with fast motion
(kick, runs, jumps) and turns (a spin of more than 360°).  ``quick``: two short SR4000
sequences for tests and CI.
``procedural``: the fallback when no CMU files are at hand (posetrack's own motions).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from posetrack.body.ik import measure_skeleton
from posetrack.body.skeleton import default_skeleton, forward_kinematics
from posetrack.errors import ConfigError
from posetrack.mocap.motion import Motion, SourceMotion
from posetrack.mocap.procedural import ProceduralParams, procedural_motion
from posetrack.synth.synthesize import SynthParams

__all__ = ["SUITES", "SuiteEntry", "procedural_as_motion", "suite_entries"]


@dataclass(frozen=True)
class SuiteEntry:
    """One sequence of a suite.

    Attributes
    ----------
    name : str
        Sequence name (the file is ``<name>.h5``).
    motion : str
        Path of the motion relative to the CMU folder (``heldout/16/16_15.amc``), or
        ``procedural:<name>``.
    camera : str
        Camera profile.
    params : SynthParams
        Actor, heading, length ... (the seed is set by the caller).
    note : str
        What the sequence is for.
    """

    name: str
    motion: str
    camera: str
    params: SynthParams = field(default_factory=SynthParams)
    note: str = ""


_ACTOR_B = {"actor_height_scale": 0.95, "actor_girth_scale": 0.95}
_ACTOR_C = {"actor_height_scale": 1.0, "actor_girth_scale": 1.2, "actor_leg_length": 1.05}


def _p(**kw: float) -> SynthParams:
    return SynthParams(**kw)  # type: ignore[arg-type]


# The heldout motions travel (3 to 4 m of path).  Each crosses the view diagonally towards
# the camera (heading +45° at the SR4000, −45° at the Kinect) and is cut to the window of
# the recording that the camera holds whole within 4.5 m (SUITES.md, "Placement"):
# (name, motion, note, {camera: (start_s, max_seconds)}).
_HELDOUT: tuple[tuple[str, str, str, dict[str, tuple[float, float]]], ...] = (
    (
        "kick",
        "heldout/11/11_01.amc",
        "soccer kick (fast leg motion)",
        {"sr4000": (2.9, 2.0), "kinect1": (1.9, 3.1)},
    ),
    (
        "walk",
        "heldout/16/16_15.amc",
        "walk, diagonally towards the camera",
        {"sr4000": (1.8, 2.1), "kinect1": (0.3, 2.8)},
    ),
    (
        "run",
        "heldout/141/141_01.amc",
        "run (short, fast)",
        {"sr4000": (0.2, 0.5), "kinect1": (0.1, 0.6)},
    ),
    (
        "jumps",
        "heldout/141/141_04.amc",
        "jumps over distances (fast, whole body)",
        {"sr4000": (0.0, 3.2), "kinect1": (0.0, 3.4)},
    ),
)
_HEADING_DEG = {"sr4000": 45.0, "kinect1": -45.0}


def _heldout(cam: str) -> tuple[SuiteEntry, ...]:
    return tuple(
        SuiteEntry(
            f"{n}_{cam}",
            path,
            cam,
            _p(heading_deg=_HEADING_DEG[cam], start_s=win[cam][0], max_seconds=win[cam][1]),
            note,
        )
        for n, path, note, win in _HELDOUT
    )


SUITES: dict[str, tuple[SuiteEntry, ...]] = {
    "standard": (
        *_heldout("sr4000"),
        *_heldout("kinect1"),
        SuiteEntry(
            "run09_turned30_sr4000",
            "train/09/09_06.amc",
            "sr4000",
            _p(heading_deg=30.0, max_seconds=0.6, **_ACTOR_B),
            "run, smaller actor, body turned 30° left",
        ),
        SuiteEntry(
            "balance_turned-30_sr4000",
            "train/49/49_18.amc",
            "sr4000",
            _p(heading_deg=-30.0, max_seconds=10.0, **_ACTOR_C),
            "balance with outstretched arms, heavier actor, turned 30° right",
        ),
        SuiteEntry(
            "karate_turned20_kinect1",
            "train/135/135_06.amc",
            "kinect1",
            _p(heading_deg=20.0, max_seconds=10.0, **_ACTOR_B),
            "karate kata (punches, kicks, turns through 220°), mean heading 20°",
        ),
        SuiteEntry(
            "dance_turned-40_sr4000",
            "train/131/131_04.amc",
            "sr4000",
            _p(heading_deg=-40.0, max_seconds=5.9),
            "dance (fast arm gestures, turns through 210°), mean heading −40°",
        ),
        SuiteEntry(
            "turn_sr4000",
            "train/131/131_04.amc",
            "sr4000",
            _p(heading_deg=-30.0, start_s=4.8, max_seconds=2.6, **_ACTOR_C),
            "a hopping spin of more than a full turn (470°), heavier actor",
        ),
    ),
    "quick": (
        SuiteEntry(
            "walk_sr4000",
            "heldout/16/16_15.amc",
            "sr4000",
            _p(heading_deg=45.0, max_seconds=2.0),
            "walk, diagonally towards the camera",
        ),
        SuiteEntry(
            "jumps_turned20_sr4000",
            "heldout/141/141_04.amc",
            "sr4000",
            _p(heading_deg=20.0, max_seconds=2.0, **_ACTOR_C),
            "jumps, heavier actor, turned 20°",
        ),
    ),
    "procedural": (
        SuiteEntry(
            "p_walk_sr4000",
            "procedural:walk",
            "sr4000",
            _p(heading_deg=45.0, max_seconds=2.0),
            "walk, diagonally towards the camera",
        ),
        SuiteEntry("p_kick_sr4000", "procedural:kick", "sr4000", _p(max_seconds=4.0), "kick"),
        SuiteEntry("p_jacks_kinect1", "procedural:jacks", "kinect1", _p(max_seconds=4.0), "jacks"),
        SuiteEntry(
            "p_turn_sr4000",
            "procedural:turn",
            "sr4000",
            _p(heading_deg=25.0, max_seconds=4.0, **_ACTOR_B),
            "turning on the spot",
        ),
    ),
}


def suite_entries(name: str, seed: int) -> tuple[SuiteEntry, ...]:
    """The entries of a suite with every sequence's seed set to ``seed``."""
    if name not in SUITES:
        raise ConfigError(f"unknown suite {name!r} (known: {', '.join(SUITES)})")
    return tuple(replace(e, params=replace(e.params, seed=seed)) for e in SUITES[name])


def procedural_as_motion(name: str, params: ProceduralParams | None = None) -> Motion:
    """A procedural motion (:mod:`posetrack.mocap.procedural`) as a :class:`Motion`."""
    prm = params if params is not None else ProceduralParams(seconds=8.0)
    theta = procedural_motion(name, prm)
    skel = default_skeleton()
    joints, _ = forward_kinematics(theta, skel)
    src = SourceMotion(
        path=Path(f"procedural:{name}"),
        skeleton_path=None,
        flavour="procedural",
        joints_m=joints,
        rest_joints_m=skel.rest_joints(),
        frame_numbers=np.arange(1, theta.shape[0] + 1, dtype=np.int64),
        fps=prm.fps,
    )
    return Motion(
        source=src,
        skeleton=measure_skeleton(joints),
        theta=theta,
        fit_error_m=np.zeros(theta.shape[0]),
    )
