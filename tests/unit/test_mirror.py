"""Left-right mirroring of θ: exact reflection of the joints, an involution, inside the limits."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from posetrack.body.mesh import build_mesh
from posetrack.body.mirror import (
    MIRROR_JOINTS,
    MIRROR_SIGN,
    MIRROR_SOURCE,
    is_symmetric,
    mirror_joints,
    mirror_preserves_limits,
    mirror_theta,
)
from posetrack.body.skeleton import (
    END_EFFECTORS,
    JOINT_INDEX,
    N_DOF,
    BodyShape,
    Skeleton,
    default_skeleton,
    forward_kinematics,
    group_slice,
    theta_limits,
)
from posetrack.body.skinning import skin
from posetrack.body.vertex_sets import end_effector_vertices


def _random_theta(rng: np.random.Generator, n: int) -> np.ndarray:
    """Random poses inside the joint limits (root position ±1 m, free angles ±pi)."""
    lo, hi = theta_limits()
    lo = np.where(np.isfinite(lo), lo, -np.pi)
    hi = np.where(np.isfinite(hi), hi, np.pi)
    t = rng.uniform(lo, hi, size=(n, N_DOF))
    t[:, 0:3] = rng.uniform(-1.0, 1.0, size=(n, 3))
    return t


def test_joint_partners() -> None:
    j = JOINT_INDEX
    assert MIRROR_JOINTS[j["left_hand"]] == j["right_hand"]
    assert MIRROR_JOINTS[j["right_foot"]] == j["left_foot"]
    for mid in ("pelvis", "spine", "neck", "head"):
        assert MIRROR_JOINTS[j[mid]] == j[mid]
    assert all(MIRROR_JOINTS[MIRROR_JOINTS[k]] == k for k in range(20))


def test_theta_map_hand_checked() -> None:
    # root: x and yaw and roll change sign; pitch, y, z stay
    np.testing.assert_array_equal(MIRROR_SOURCE[:6], np.arange(6))
    np.testing.assert_array_equal(MIRROR_SIGN[:6], [-1, 1, 1, -1, 1, -1])
    # spine: flexion stays, lateral bend and twist change sign
    sl = group_slice("lower_spine")
    np.testing.assert_array_equal(MIRROR_SIGN[sl], [1, -1, -1])
    # left shoulder rotation vector <- right shoulder's (x, -y, -z)
    left, right = group_slice("left_shoulder"), group_slice("right_shoulder")
    np.testing.assert_array_equal(MIRROR_SOURCE[left], np.arange(right.start, right.stop))
    np.testing.assert_array_equal(MIRROR_SIGN[left], [1, -1, -1])
    # hinges keep their (anatomical) angle and swap sides
    assert MIRROR_SOURCE[group_slice("left_knee").start] == group_slice("right_knee").start
    assert MIRROR_SIGN[group_slice("left_knee").start] == 1


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_mirrored_theta_gives_reflected_swapped_joints(seed: int) -> None:
    rng = np.random.default_rng(seed)
    t = _random_theta(rng, 8)
    for skel in (default_skeleton(), default_skeleton(BodyShape(1.1, 0.9, 1.2, 0.8, 1.05))):
        p, _ = forward_kinematics(t, skel)
        q, _ = forward_kinematics(mirror_theta(t), skel)
        np.testing.assert_allclose(q, mirror_joints(p), rtol=0, atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_mirror_twice_is_identity_and_stays_in_limits(seed: int) -> None:
    t = _random_theta(np.random.default_rng(seed), 16)
    m = mirror_theta(t)
    np.testing.assert_array_equal(mirror_theta(m), t)
    lo, hi = theta_limits()
    assert np.all((m >= lo) & (m <= hi))


def test_limit_box_maps_onto_itself() -> None:
    # left and right groups share their limits; every value that changes sign has limits
    # symmetric about zero (the spine's and neck's lateral bend and twist, the y and z of
    # the shoulder and hip rotation vectors, the root's yaw and roll)
    assert mirror_preserves_limits()
    lo, hi = theta_limits()
    flipped = MIRROR_SIGN < 0
    np.testing.assert_array_equal(lo[flipped], -hi[flipped])


def test_left_arm_raised_mirrors_to_right_arm_raised() -> None:
    skel = default_skeleton()
    t = np.zeros(N_DOF)
    # left upper arm from the T-pose (+X) up to +Y: +90 degrees about +Z
    t[group_slice("left_shoulder")] = [0.0, 0.0, np.pi / 2]
    p, _ = forward_kinematics(t, skel)
    j = JOINT_INDEX
    assert p[j["left_hand"], 1] > p[j["head"], 1]  # the left hand is above the head
    q, _ = forward_kinematics(mirror_theta(t), skel)
    # now the right hand (joint 11) is up, at the left hand's (joint 7) height, at -x
    assert j["right_hand"] == 11 and j["left_hand"] == 7
    assert q[11, 1] == pytest.approx(p[7, 1], abs=1e-12)
    assert q[11, 0] == pytest.approx(-p[7, 0], abs=1e-12)
    assert q[7, 1] == pytest.approx(p[11, 1], abs=1e-12)  # the left arm is now level
    np.testing.assert_allclose(q[11], p[7] * [-1.0, 1.0, 1.0], rtol=0, atol=1e-12)
    # and the angle moved to the right shoulder: (x, -y, -z) of the left one
    np.testing.assert_allclose(mirror_theta(t)[group_slice("right_shoulder")], [0, 0, -np.pi / 2])


def test_end_effector_features_mirror_too() -> None:
    # the generated mesh is symmetric, so the stored E5 of a mirrored θ are the reflected
    # E5 of the original with left and right swapped
    skel = default_skeleton()
    mesh = build_mesh(skel)
    ee = np.asarray(end_effector_vertices(mesh), dtype=np.int64)
    t = _random_theta(np.random.default_rng(3), 20)
    a = np.asarray(skin(t, skel, mesh, vertex_ids=ee))
    b = np.asarray(skin(mirror_theta(t), skel, mesh, vertex_ids=ee))
    ee_joints = [JOINT_INDEX[n] for n in END_EFFECTORS]
    swap = [ee_joints.index(MIRROR_JOINTS[k]) for k in ee_joints]
    assert swap == [1, 0, 3, 2, 4]
    np.testing.assert_allclose(b, a[:, swap] * [-1.0, 1.0, 1.0], atol=1e-9)


def test_symmetry_check_and_bad_shapes() -> None:
    assert is_symmetric(default_skeleton())
    b = default_skeleton().bone_lengths_m.copy()
    b[JOINT_INDEX["left_elbow"]] += 0.01
    assert not is_symmetric(Skeleton(b))
    with pytest.raises(ValueError, match="42"):
        mirror_theta(np.zeros(41))
    with pytest.raises(ValueError, match="20, 3"):
        mirror_joints(np.zeros((19, 3)))
