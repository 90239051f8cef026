"""Limb repair (posetrack.tracking.repair): limbs swung towards unexplained data."""

from __future__ import annotations

import dataclasses
import itertools
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from posetrack.body.mesh import build_mesh
from posetrack.body.skeleton import JOINT_INDEX, N_DOF, default_skeleton, group_slice, theta_limits
from posetrack.database.store import PoseDatabase
from posetrack.errors import ConfigError
from posetrack.io.sequence import Sequence
from posetrack.tracking.kinematics import SkinModel
from posetrack.tracking.repair import (
    CLUSTER_MIN_POINTS,
    leg_exchanges,
    limb_table,
    linked_components,
    swing_limb,
    unexplained_targets,
)
from posetrack.tracking.tracker import (
    Tracker,
    TrackerLoopParams,
    TrackerParams,
    _Scene,
    _StageClock,
)


@pytest.fixture(scope="module")
def model() -> SkinModel:
    sk = default_skeleton()
    return SkinModel.build(sk, build_mesh(sk))


def test_limb_table_holds_the_four_limbs_and_their_lengths(model: SkinModel) -> None:
    limbs = limb_table(model)
    j = JOINT_INDEX
    assert [(limb.root, limb.effector) for limb in limbs] == [
        (j["left_shoulder"], j["left_hand"]),
        (j["right_shoulder"], j["right_hand"]),
        (j["left_hip"], j["left_foot"]),
        (j["right_hip"], j["right_foot"]),
    ]
    rest, _ = model.kinematics(np.zeros(N_DOF))
    chain = ("left_shoulder", "left_elbow", "left_wrist", "left_hand")
    arm = sum(np.linalg.norm(rest[j[a]] - rest[j[b]]) for a, b in itertools.pairwise(chain))
    assert limbs[0].reach_m == pytest.approx(arm)
    assert limbs[0].reach_m == pytest.approx(limbs[1].reach_m)  # a symmetric model
    assert limbs[2].reach_m > limbs[0].reach_m  # legs are longer than arms


def test_a_swung_limb_points_at_its_target_and_nothing_else_moves(model: SkinModel) -> None:
    rng = np.random.default_rng(3)
    lo, hi = theta_limits()
    for limb in limb_table(model):
        theta = np.clip(rng.normal(0.0, 0.3, N_DOF), lo, hi)
        theta[:3] = (0.1, 0.9, -3.0)
        joints, rot = model.kinematics(theta)
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        target = joints[limb.root] + 0.6 * limb.reach_m * direction
        out = swing_limb(model, theta, joints, rot, limb, target)
        assert out is not None
        moved, _ = model.kinematics(out)
        d = moved[limb.effector] - moved[limb.root]
        assert float(d @ direction) / float(np.linalg.norm(d)) > 0.999
        # the limb keeps its shape: the same root-to-effector length
        assert np.linalg.norm(d) == pytest.approx(
            np.linalg.norm(joints[limb.effector] - joints[limb.root])
        )
        # only the joints below the root move
        still = ~model.descendant[limb.segment]
        assert still[limb.root] and not still[limb.effector]
        np.testing.assert_allclose(moved[still], joints[still], atol=1e-12)
        # out of reach: nothing to try
        far = joints[limb.root] + 1.2 * limb.reach_m * direction
        assert swing_limb(model, theta, joints, rot, limb, far) is None


def test_leg_exchanges_put_each_foot_where_the_other_was(model: SkinModel) -> None:
    """A stride (left foot forward, right knee bent) at the origin, facing the camera: the
    mirrored legs put each foot at the other's mirror image through the sagittal plane,
    the exchanged feet at the other's place; the upper body does not move."""
    lo, hi = theta_limits()
    theta = np.zeros(N_DOF)
    theta[:3] = (0.0, 0.95, 0.0)
    theta[group_slice("left_hip")] = (-0.5, 0.0, 0.05)
    theta[group_slice("right_hip")] = (0.3, 0.1, 0.0)
    theta[group_slice("left_knee")] = (0.2,)
    theta[group_slice("right_knee")] = (0.7,)
    limbs = limb_table(model)
    before, _ = model.kinematics(theta)
    mirrored, exchanged = leg_exchanges(model, theta, limbs, lo, hi)
    lf, rf = JOINT_INDEX["left_foot"], JOINT_INDEX["right_foot"]
    flip = np.array([-1.0, 1.0, 1.0])  # the sagittal plane is x = 0 here
    a, _ = model.kinematics(mirrored)
    np.testing.assert_allclose(a[lf], before[rf] * flip, atol=1e-9)
    np.testing.assert_allclose(a[rf], before[lf] * flip, atol=1e-9)
    b, _ = model.kinematics(exchanged)
    assert np.linalg.norm(b[lf] - before[rf]) < 0.03
    assert np.linalg.norm(b[rf] - before[lf]) < 0.03
    legs = {
        JOINT_INDEX[n] for n in JOINT_INDEX if n.split("_")[-1] in ("hip", "knee", "ankle", "foot")
    }
    upper = [j for j in range(len(before)) if j not in legs]
    for pose in (a, b):
        np.testing.assert_allclose(pose[upper], before[upper], atol=1e-12)
    for t in (mirrored, exchanged):
        assert ((t >= lo) & (t <= hi)).all()
    # exchanging twice gives the stride back
    again, _ = leg_exchanges(model, mirrored, limbs, lo, hi)
    np.testing.assert_allclose(again, theta, atol=1e-12)


def test_unexplained_targets_are_far_extrema_then_far_clusters() -> None:
    # a "mesh": a 0.5 m square of vertices 2 cm apart in the plane z = 0
    g = np.arange(0.0, 0.501, 0.02)
    verts = np.array([(x, y, 0.0) for x in g for y in g])
    extrema = np.array([[0.25, 0.25, 0.01], [0.25, 0.25, 0.40], [0.1, 0.1, 0.2]])
    cluster = np.array([[0.25, 0.9, 0.0], [0.25, 0.95, 0.0], [0.25, 1.0, 0.0], [0.25, 1.05, 0.0]])
    specks = np.array([[1.5, 0.0, 0.0], [1.5, 0.03, 0.0]])  # 2 points: below the minimum
    near = verts[::7] + np.array([0.0, 0.0, 0.03])  # the cloud on the mesh
    cloud = np.vstack([near, cluster, specks])
    t = unexplained_targets(verts, extrema, cloud, extremum_m=0.15, cloud_m=0.12, max_targets=2)
    # the two far extrema, farthest first, then the cluster's tip (farthest from the mesh
    # centre); the speck pair is too small
    assert CLUSTER_MIN_POINTS == 3
    np.testing.assert_allclose(t, [extrema[1], extrema[2], cluster[-1]])
    one = unexplained_targets(verts, extrema, cloud, extremum_m=0.15, cloud_m=0.12, max_targets=1)
    np.testing.assert_allclose(one, [extrema[1], cluster[-1]])
    none = unexplained_targets(
        verts, extrema[:1], near, extremum_m=0.15, cloud_m=0.12, max_targets=2
    )
    assert none.shape == (0, 3)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"repair_limbs": 1},
        {"repair_extremum_m": 0.0},
        {"repair_cloud_m": math.inf},
        {"repair_margin_m": -0.001},
        {"repair_targets": 0},
        {"repair_targets": 1.5},
    ],
)
def test_repair_params_validate(kwargs: dict[str, Any]) -> None:
    with pytest.raises(ConfigError, match="repair"):
        TrackerLoopParams(**kwargs)


def _tracked_frame(
    clean_walk: tuple[PoseDatabase, Sequence], k: int, **loop: Any
) -> tuple[Tracker, np.ndarray, _Scene]:
    """A tracker run over the clean walk's frames 0 … k, its pose of frame k and the
    scene (cloud, extrema) of frame k that hypotheses are scored against."""
    db, seq = clean_walk
    assert seq.depth_m is not None
    tr = Tracker(db, TrackerParams.of(**loop))
    for i in range(k + 1):
        tr.step(seq.depth_m[i], seq.background_m, seq.camera)
    assert tr.prev_theta is not None
    obs = tr._observe(seq.depth_m[k], seq.background_m, seq.camera, _StageClock())
    assert not isinstance(obs, int)
    scene = _Scene(
        obs.extrema_w[: obs.k],
        obs.tree,
        obs.cloud_w,
        obs.centroid_w,
        math.nan,
        obs.extrema_w[:5],
        obs.occlusion,
    )
    return tr, tr.prev_theta, scene


@pytest.mark.slow  # renders and tracks a short sequence: a few seconds
def test_repair_brings_back_a_lost_arm(clean_walk: tuple[PoseDatabase, Sequence]) -> None:
    """A pose with the right arm swung up and back, its hand 1.2 m off: the repair finds the
    arm's data unexplained, swings the arm to it and lands near the truth; the right
    pose itself is left alone."""
    tr, good, scene = _tracked_frame(clean_walk, 10, repair_limbs=True)
    right_arm = tr.limbs[1]
    joints, rot = tr.corr_model.kinematics(good)
    up = joints[right_arm.root] + right_arm.reach_m * np.array([0.0, 0.7, -0.7]) / math.sqrt(0.98)
    bad = swing_limb(tr.corr_model, good, joints, rot, right_arm, up)
    assert bad is not None

    def hand_error_m(theta: np.ndarray) -> float:
        j, _ = tr.corr_model.kinematics(theta)
        return float(np.linalg.norm(j[right_arm.effector] - joints[right_arm.effector]))

    assert hand_error_m(bad) > 0.5
    s_bad = tr._score(bad, scene, temporal=False)
    fixed, s_fixed = tr._repair(bad, s_bad, scene)
    assert s_fixed < s_bad
    assert hand_error_m(fixed) < 0.05  # measured: 12 mm (from 1.2 m)
    # the tracked pose explains the frame: the repair keeps it as it is
    s_good = tr._score(good, scene, temporal=False)
    kept, s_kept = tr._repair(good, s_good, scene)
    assert s_kept <= s_good
    # a margin no swing can beat: the pose and its own score come back (not one lowered by
    # the margin, which would feed the running score level)
    strict = dataclasses.replace(tr.params.loop, repair_margin_m=10.0)
    tr.params = dataclasses.replace(tr.params, loop=strict)
    same, s_same = tr._repair(bad, s_bad, scene)
    assert same is bad and s_same == s_bad
    assert hand_error_m(kept) < 0.1


@pytest.mark.slow  # tracks a few frames of a rendered walk
def test_swap_legs_mends_a_track_that_took_one_leg_for_the_other(
    clean_walk: tuple[PoseDatabase, Sequence],
) -> None:
    """The walk's tracked pose with its legs exchanged (feet 20+ cm off): the exchange
    brings the feet back within a few centimetres; the right pose is left alone."""
    tr, good, scene = _tracked_frame(clean_walk, 14, swap_legs=True)
    lf, rf = JOINT_INDEX["left_foot"], JOINT_INDEX["right_foot"]
    joints, _ = tr.corr_model.kinematics(good)
    s_good = tr._score(good, scene, temporal=False)
    bad = leg_exchanges(tr.corr_model, good, tr.limbs, tr.theta_lo, tr.theta_hi)[1]
    jb, _ = tr.corr_model.kinematics(bad)
    assert np.linalg.norm(jb[lf] - joints[lf]) > 0.2  # a stride: the feet are apart
    s_bad = tr._score(bad, scene, temporal=False)
    assert s_bad > s_good + 0.01
    mended, s = tr._swap_legs(bad, s_bad, scene)
    jm, _ = tr.corr_model.kinematics(mended)
    assert s < s_bad - 0.01
    assert np.linalg.norm(jm[lf] - joints[lf]) < 0.06
    assert np.linalg.norm(jm[rf] - joints[rf]) < 0.06
    same, s_same = tr._swap_legs(good, s_good, scene)
    np.testing.assert_array_equal(same, good)
    assert s_same == s_good


def test_swap_legs_is_validated() -> None:
    with pytest.raises(ConfigError, match="swap_legs"):
        TrackerLoopParams(swap_legs=1)  # type: ignore[arg-type]
    for bad in (-0.01, math.nan, True):
        with pytest.raises(ConfigError, match="swap_screen_m"):
            TrackerLoopParams(swap_screen_m=bad)
    assert TrackerLoopParams(swap_screen_m=math.inf).swap_screen_m == math.inf


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(0, 300),
    spread=st.floats(0.01, 3.0),
    link=st.floats(0.005, 0.3),
    seed=st.integers(0, 2**31 - 1),
)
def test_linked_components_equal_scipys(n: int, spread: float, link: float, seed: int) -> None:
    """The clusters of unexplained points: the components (and their numbering) of the
    graph that links points at most ``link`` apart, as scipy finds them."""
    rng = np.random.default_rng(seed)
    centres = rng.normal(size=(4, 3)) * spread
    pts = centres[rng.integers(0, 4, n)] + rng.normal(size=(n, 3)) * spread * 0.05
    got = linked_components(pts, link)
    if n == 0:
        assert got.shape == (0,)
        return
    pairs = cKDTree(pts).query_pairs(link, output_type="ndarray")
    graph = coo_matrix((np.ones(pairs.shape[0]), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, ref = connected_components(graph, directed=False)
    np.testing.assert_array_equal(got, ref)


def test_linked_components_by_hand() -> None:
    pts = np.array([[0.0, 0, 0], [5.0, 0, 0], [0.05, 0, 0], [0.1, 0, 0], [5.0, 0.01, 0]])
    assert linked_components(pts, 0.06).tolist() == [0, 1, 0, 0, 1]
    assert linked_components(pts, 0.04).tolist() == [0, 1, 2, 3, 1]
