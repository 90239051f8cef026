"""The tracker through a full turn on the spot: the heading must not flip (issue 8.1)."""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from posetrack.body.ik import measure_skeleton
from posetrack.body.skeleton import default_skeleton, forward_kinematics, theta_limits
from posetrack.camera import camera_profile
from posetrack.database.build import DatabaseParams, build_database
from posetrack.database.store import PoseDatabase
from posetrack.errors import ConfigError
from posetrack.io.sequence import Sequence, read_sequence, write_sequence
from posetrack.mocap.motion import Motion, SourceMotion
from posetrack.mocap.procedural import ProceduralParams, procedural_motion, write_procedural_set
from posetrack.synth.scene import SceneParams
from posetrack.synth.sensor import SensorParams
from posetrack.synth.synthesize import SynthParams, synthesize
from posetrack.tracking.frames import world_to_cam
from posetrack.tracking.lookup import (
    LookupIndex,
    LookupParams,
    LookupResult,
    lookup,
    lookup_candidates,
)
from posetrack.tracking.tracker import Tracker, TrackerLoopParams, TrackerParams, track_sequence
from posetrack.tracking.viewdir import ViewDirParams

# over 5 s each on this machine (module fixtures that render and track)
pytestmark = pytest.mark.slow


FPS = 30.0
SECONDS = 6.0


@pytest.fixture(scope="module")
def turn_setup(tmp_path_factory: pytest.TempPathFactory) -> tuple[PoseDatabase, Path, Sequence]:
    folder = tmp_path_factory.mktemp("turn")
    write_procedural_set(folder, ProceduralParams(seconds=6.0))
    db, _ = build_database([folder], params=DatabaseParams(threshold_m=0.02))
    # walking on the spot while turning once round at 60°/s, then 2 s more facing the
    # camera again (so that the motion's mean heading, which the placement turns towards
    # the camera, is the heading it starts with)
    prm = ProceduralParams(seconds=SECONDS + 2.0, fps=FPS)
    theta = procedural_motion("turn", prm)
    t = np.arange(theta.shape[0]) / FPS
    theta[:, 3] = 2.0 * np.pi * np.minimum(t / SECONDS, 1.0)
    skel = default_skeleton()
    joints, _ = forward_kinematics(theta, skel)
    src = SourceMotion(
        path=Path("procedural:fullturn"),
        skeleton_path=None,
        flavour="procedural",
        joints_m=joints,
        rest_joints_m=skel.rest_joints(),
        frame_numbers=np.arange(1, theta.shape[0] + 1, dtype=np.int64),
        fps=FPS,
    )
    motion = Motion(src, measure_skeleton(joints), theta, np.zeros(theta.shape[0]))
    seq = synthesize(
        motion,
        camera_profile("sr4000"),
        SynthParams(actor_height_scale=1.0, actor_girth_scale=1.0),
        SensorParams().clean(),
        SceneParams(),
        name="fullturn",
    )
    path = folder / "fullturn.h5"
    write_sequence(seq, path)
    return db, path, seq


def _flipped_share(theta_est: np.ndarray, theta_gt: np.ndarray) -> float:
    d = np.angle(np.exp(1j * (theta_est[:, 3] - theta_gt[:, 3])))
    return float(np.mean(np.abs(d) > np.pi / 2))


def test_the_heading_follows_a_full_turn(turn_setup: tuple[PoseDatabase, Path, Sequence]) -> None:
    db, path, seq = turn_setup
    assert seq.theta is not None
    gt_turn = np.unwrap(seq.theta[:, 3])
    assert gt_turn[-1] - gt_turn[0] > np.deg2rad(340.0)  # the rendered body does turn once
    # the paper's heading rule, and the paper's eq. 4 and local optimisation: counting
    # hidden points as explained lets the vote and the re-initialisation mend a body
    # turned away so that the camera rule alone is no longer seen
    paper = TrackerParams(
        loop=TrackerLoopParams(
            restart_candidates=1,
            restart_both_signs=False,
            vote_occlusion=False,
            refine_occlusion=False,
        ),
        viewdir=ViewDirParams(heading_sign="camera"),
    )
    res_paper = track_sequence(path, db, paper)
    res = track_sequence(path, db, TrackerParams())
    flipped_paper = _flipped_share(res_paper.theta, seq.theta)
    flipped = _flipped_share(res.theta, seq.theta)
    # measured: the camera rule is off by more than 90° in about a third of the frames
    assert flipped_paper > 0.2
    assert flipped < 0.05
    # the tracked heading goes once round too
    est_turn = np.unwrap(res.theta[:, 3])
    assert est_turn[-1] - est_turn[0] == pytest.approx(gt_turn[-1] - gt_turn[0], abs=0.6)


def test_lookup_candidates_are_distinct_and_best_first(
    turn_setup: tuple[PoseDatabase, Path, Sequence],
) -> None:
    from posetrack.body.mesh import build_mesh

    db, _, _ = turn_setup
    index = LookupIndex.build(db, build_mesh(db.skeleton))
    rng = np.random.default_rng(4)
    row = int(rng.integers(db.size))
    # the database pose's own features, placed 3 m in front of the camera, a little noisy
    centroid = np.array([0.2, 0.0, -3.0])
    ext = index.features_rel_m[row].reshape(5, 3) + centroid
    ext = ext[[4, 2, 0, 3, 1]] + 0.005 * rng.standard_normal((5, 3))
    prm = LookupParams(k_nearest=8)

    def cands(e: np.ndarray, n: int) -> list[LookupResult]:
        return lookup_candidates(
            index, e, centroid, 0.0, prm, prev_theta_w=None, prev_effectors_w=None,
            prev_extrema_w=None, model=db.skeleton, n_candidates=n,
        )  # fmt: skip

    many = cands(ext, 6)
    one = lookup(
        index, ext, centroid, 0.0, prm, prev_theta_w=None, prev_effectors_w=None,
        prev_extrema_w=None, model=db.skeleton,
    )  # fmt: skip
    assert one is not None and len(many) == 6
    assert many[0].index == one.index and many[0].score == one.score
    assert len({c.index for c in many}) == 6
    assert all(a.score <= b.score for a, b in itertools.pairwise(many))
    assert cands(ext[:4], 3) == []


@pytest.mark.parametrize(
    "kwargs",
    [
        {"restart_candidates": 0},
        {"reinit_vote_m": -0.01},
        {"temporal_weight": float("nan")},
        {"restart_screen_iterations": -1},
        {"restart_refine_top": 0},
        {"dual_screen_iterations": -1},
    ],
)
def test_new_tracker_params_validate(kwargs: dict[str, Any]) -> None:
    with pytest.raises(ConfigError):
        TrackerParams.of(**kwargs)
    with pytest.raises(ConfigError):
        TrackerLoopParams(**kwargs)


def test_tracker_table_of_a_config_reaches_the_tracker(tmp_path: Path) -> None:
    from posetrack.config import load_config

    p = tmp_path / "c.toml"
    p.write_text(
        "[tracker]\nrestart_candidates = 2\nreinit_vote_m = 0.05\n[viewdir]\n"
        'heading_sign = "camera"\n'
    )
    prm = load_config(p).tracker_params
    assert prm.loop.restart_candidates == 2 and prm.loop.reinit_vote_m == 0.05
    assert prm.viewdir.heading_sign == "camera"


def _joint_error_mm(theta: np.ndarray, tracker: Tracker, seq: Sequence, k: int) -> float:
    assert seq.joints_cam is not None
    joints, _ = tracker.corr_model.kinematics(theta)
    return float(1e3 * np.linalg.norm(world_to_cam(joints) - seq.joints_cam[k], axis=-1).mean())


def test_reinitialisation_recovers_a_lost_track(
    turn_setup: tuple[PoseDatabase, Path, Sequence],
) -> None:
    """Previous poses that are wrong everywhere (moved, turned, random limbs): the two
    hypotheses explain the cloud badly, and the re-initialisation recovers.  The leg
    exchange is off in both trackers: with random limbs it mends such a frame as well
    (measured: 6-12 mm in four of five cases without the re-initialisation)."""
    db, path, _ = turn_setup
    seq = read_sequence(path)
    assert seq.depth_m is not None
    lo, hi = theta_limits()
    alone = {"swap_legs": False}
    on = Tracker(db, TrackerParams.of(**alone))
    off = Tracker(db, TrackerParams.of(reinit_vote_m=0.0, reinit_margin_m=0.0, **alone))
    errors: dict[bool, list[float]] = {True: [], False: []}
    for seed in range(1, 6):
        rng = np.random.default_rng(seed)
        bad: np.ndarray | None = None
        for reinit, tr in ((True, on), (False, off)):
            tr.reset()
            for k in range(5):
                tr.step(seq.depth_m[k], seq.background_m, seq.camera)
            if bad is None:
                assert tr.prev_theta is not None
                bad = tr.prev_theta.copy()
                bad[0] += 0.3
                bad[3] += 0.8
                bad[6:] = np.clip(rng.uniform(-1.0, 1.0, bad.size - 6), lo[6:], hi[6:])
            tr.prev_theta = bad.copy()
            out = tr.step(seq.depth_m[5], seq.background_m, seq.camera)
            errors[reinit].append(_joint_error_mm(out.theta, tr, seq, 5))
    # measured: 6-17 mm in four of five cases with it, 200-270 mm in four of five without
    # (one corruption is recovered by the ordinary database hypothesis either way)
    assert np.median(errors[True]) < 25.0
    assert np.median(errors[False]) > 100.0
    assert sum(e < 25.0 for e in errors[True]) > sum(e < 25.0 for e in errors[False])


def test_screening_refines_few_candidates_in_full_and_still_recovers(
    turn_setup: tuple[PoseDatabase, Path, Sequence], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A re-initialised frame: with screening, only ``restart_refine_top`` candidates get
    the full iterations, the frame costs a fraction of the unscreened one, and both land
    on the body."""
    import posetrack.tracking.tracker as tracker_module

    db, path, _ = turn_setup
    seq = read_sequence(path)
    assert seq.depth_m is not None
    calls: list[int] = []
    real = tracker_module.refine_pose

    def counting(theta0: Any, grid: Any, model: Any, params: Any, occlusion: Any = None) -> Any:
        calls.append(params.iterations)
        return real(theta0, grid, model, params, occlusion)

    monkeypatch.setattr(tracker_module, "refine_pose", counting)
    lo, hi = theta_limits()
    spent: dict[int, list[int]] = {}
    errors: dict[int, float] = {}
    for seed in range(1, 6):  # the first corruption that the re-initialisation must fix
        rng = np.random.default_rng(seed)
        for screen in (0, 2):
            tr = Tracker(db, TrackerParams.of(restart_screen_iterations=screen))
            for k in range(5):
                tr.step(seq.depth_m[k], seq.background_m, seq.camera)
            assert tr.prev_theta is not None
            if screen == 0:
                bad = tr.prev_theta.copy()
                bad[0] += 0.3
                bad[3] += 0.8
                bad[6:] = np.clip(rng.uniform(-1.0, 1.0, bad.size - 6), lo[6:], hi[6:])
            tr.prev_theta = bad.copy()
            calls.clear()
            out = tr.step(seq.depth_m[5], seq.background_m, seq.camera)
            spent[screen] = list(calls)
            errors[screen] = _joint_error_mm(out.theta, tr, seq, 5)
        if len(spent[0]) > 2:
            break
    full = TrackerParams().localopt.iterations + TrackerParams().loop.db_extra_iterations
    # unscreened: local + database hypothesis + every candidate in full
    assert spent[0].count(full) >= 1 + TrackerParams().loop.restart_candidates
    # screened: the database hypothesis and restart_refine_top candidates in full
    assert spent[2].count(full) == 1 + TrackerParams().loop.restart_refine_top
    assert spent[2].count(2) >= TrackerParams().loop.restart_candidates
    assert sum(spent[2]) < 0.5 * sum(spent[0])
    assert errors[2] < 25.0 and errors[0] < 25.0


def test_warm_up_changes_no_pose(
    turn_setup: tuple[PoseDatabase, Path, Sequence], tmp_path: Path
) -> None:
    """The untimed warm-up frame is forgotten: the poses are bit for bit those of a run
    without it, and a tracker that warmed up starts from no previous pose."""
    db, _, seq = turn_setup
    assert seq.depth_m is not None and seq.markers_cam is not None
    n = 24  # frames 60-83: turned about 120-170 degrees, a warm-up that is not frame 0
    cut = {
        f: getattr(seq, f)[60 : 60 + n]
        for f in ("depth_m", "frame_times_s", "source_frame", "markers_cam",
                  "marker_visible", "joints_cam", "theta")
        if getattr(seq, f) is not None
    }  # fmt: skip
    if seq.source_file_index is not None:
        cut["source_file_index"] = seq.source_file_index[60 : 60 + n]
    path = tmp_path / "cut.h5"
    write_sequence(dataclasses.replace(seq, name="cut", **cut), path)
    a = track_sequence(path, db, TrackerParams(), warm_up=True)
    b = track_sequence(path, db, TrackerParams(), warm_up=False)
    np.testing.assert_array_equal(a.theta, b.theta)
    np.testing.assert_array_equal(a.winner, b.winner)
    tr = Tracker(db, TrackerParams())
    tr.warm_up(seq.depth_m[40], seq.background_m, seq.camera)
    assert tr.prev_theta is None and tr.score_level is None and tr.view.heading_rad is None
