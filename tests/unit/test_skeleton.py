"""Forward kinematics, θ layout and rotations on hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from posetrack.body.rotations import matrix_to_rotvec, rotvec_to_matrix, shortest_arc
from posetrack.body.skeleton import (
    DOF_GROUPS,
    END_EFFECTORS,
    JOINT_INDEX,
    JOINT_NAMES,
    N_DOF,
    PARENTS,
    BodyShape,
    default_skeleton,
    dof_names,
    forward_kinematics,
    group_slice,
    segment_transforms,
    theta_limits,
)

J = JOINT_INDEX


def test_joint_names_and_chain() -> None:
    assert len(JOINT_NAMES) == 20
    for name in ("head", "left_hand", "right_hand", "left_foot", "right_foot"):
        assert name in JOINT_NAMES
    assert set(END_EFFECTORS) == {"head", "left_hand", "right_hand", "left_foot", "right_foot"}
    assert PARENTS[0] == -1
    assert all(PARENTS[j] < j for j in range(1, 20))  # topological order
    assert N_DOF == 42 == len(dof_names())
    lo, hi = theta_limits()
    assert lo.shape == hi.shape == (N_DOF,)
    assert np.all(lo < hi)


def test_rest_pose_is_t_pose() -> None:
    s = default_skeleton()
    p, g = forward_kinematics(np.zeros(N_DOF), s)
    np.testing.assert_allclose(p, s.rest_joints(), atol=1e-15)
    np.testing.assert_allclose(g, np.broadcast_to(np.eye(3), (20, 3, 3)), atol=1e-15)
    # left side is +X, head above pelvis above feet, arms horizontal
    assert p[J["left_hand"], 0] > 0.7 and p[J["right_hand"], 0] < -0.7
    assert p[J["head"], 1] > p[J["neck"], 1] > p[J["pelvis"], 1] > p[J["left_ankle"], 1]
    assert p[J["left_hand"], 1] == pytest.approx(p[J["left_shoulder"], 1])
    assert p[J["left_foot"], 2] > 0.15  # feet point forward (+Z)


def test_root_translation_and_yaw() -> None:
    s = default_skeleton()
    th = np.zeros(N_DOF)
    th[0:3] = [1.0, 2.0, 3.0]
    th[3] = np.pi / 2  # yaw 90° about +Y: +Z (forward) turns to +X
    p, _ = forward_kinematics(th, s)
    rest = s.rest_joints()
    np.testing.assert_allclose(p[0], [1.0, 2.0, 3.0])
    # Ry(90°) maps (x, y, z) -> (z, y, -x)
    expect = np.stack([rest[:, 2], rest[:, 1], -rest[:, 0]], axis=1) + np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(p, expect, atol=1e-12)


def test_elbow_and_knee_flexion_directions() -> None:
    s = default_skeleton()
    th = np.zeros(N_DOF)
    th[group_slice("left_elbow")] = np.pi / 2
    th[group_slice("right_elbow")] = np.pi / 2
    th[group_slice("left_knee")] = np.pi / 2
    p, _ = forward_kinematics(th, s)
    fore = s.bone_lengths_m[J["left_wrist"]]
    # a 90° elbow flexion from the T-pose points both forearms forward (+Z)
    np.testing.assert_allclose(p[J["left_wrist"]] - p[J["left_elbow"]], [0, 0, fore], atol=1e-12)
    np.testing.assert_allclose(p[J["right_wrist"]] - p[J["right_elbow"]], [0, 0, fore], atol=1e-12)
    shin = s.bone_lengths_m[J["left_ankle"]]
    # a 90° knee flexion points the shin backwards (-Z)
    np.testing.assert_allclose(p[J["left_ankle"]] - p[J["left_knee"]], [0, 0, -shin], atol=1e-12)


def test_shoulder_rotvec_lowers_arm() -> None:
    s = default_skeleton()
    th = np.zeros(N_DOF)
    th[group_slice("left_shoulder")] = [0.0, 0.0, -np.pi / 2]  # about -Z: +X arm -> -Y
    p, _ = forward_kinematics(th, s)
    up = s.bone_lengths_m[J["left_elbow"]]
    np.testing.assert_allclose(p[J["left_elbow"]] - p[J["left_shoulder"]], [0, -up, 0], atol=1e-12)


def test_body_shape_scales_lengths() -> None:
    base = default_skeleton()
    tall = default_skeleton(BodyShape(height_scale=1.1))
    np.testing.assert_allclose(tall.bone_lengths_m, 1.1 * base.bone_lengths_m)
    assert tall.height_m() == pytest.approx(1.1 * base.height_m())
    legs = default_skeleton(BodyShape(leg_length=1.2))
    assert legs.bone_lengths_m[J["left_knee"]] == pytest.approx(
        1.2 * base.bone_lengths_m[J["left_knee"]]
    )
    assert legs.bone_lengths_m[J["spine"]] == pytest.approx(base.bone_lengths_m[J["spine"]])
    with pytest.raises(ValueError, match="height_scale"):
        BodyShape(height_scale=3.0)


def _random_theta(rng: np.random.Generator, n: int) -> np.ndarray:
    lo, hi = theta_limits()
    lo = np.where(np.isfinite(lo), lo, -np.pi)
    hi = np.where(np.isfinite(hi), hi, np.pi)
    th = rng.uniform(lo, hi, size=(n, N_DOF))
    th[:, 0:3] = rng.normal(size=(n, 3))
    return th


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_bone_lengths_preserved(seed: int) -> None:
    s = default_skeleton()
    p, g = forward_kinematics(_random_theta(np.random.default_rng(seed), 4), s)
    seg = np.linalg.norm(p[:, 1:] - p[:, list(PARENTS[1:])], axis=-1)
    np.testing.assert_allclose(seg, np.broadcast_to(s.bone_lengths_m[1:], seg.shape), atol=1e-12)
    # global rotations are rotations
    np.testing.assert_allclose(
        g @ np.swapaxes(g, -1, -2), np.broadcast_to(np.eye(3), g.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(g), 1.0, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_segment_transforms_move_rest_joints(seed: int) -> None:
    s = default_skeleton()
    th = _random_theta(np.random.default_rng(seed), 3)
    rot, trans = segment_transforms(th, s)
    p, _ = forward_kinematics(th, s)
    rest = s.rest_joints()
    # joint j is rigidly attached to the segment that ends at it
    moved = np.einsum("fjab,jb->fja", rot, rest) + trans
    np.testing.assert_allclose(moved, p, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(0.0, 3.1))
def test_rotvec_round_trip(x: float, y: float, z: float, angle: float) -> None:
    axis = np.array([x, y, z])
    if np.linalg.norm(axis) < 1e-3:
        axis = np.array([0.0, 0.0, 1.0])
    v = axis / np.linalg.norm(axis) * angle
    r = rotvec_to_matrix(v)
    np.testing.assert_allclose(rotvec_to_matrix(matrix_to_rotvec(r)), r, atol=1e-9)


def test_shortest_arc() -> None:
    a = np.array([[1.0, 0, 0], [0, 1.0, 0], [1.0, 0, 0]])
    b = np.array([[0, 1.0, 0], [0, 1.0, 0], [-1.0, 0, 0]])
    r = rotvec_to_matrix(shortest_arc(a, b))
    np.testing.assert_allclose(np.einsum("nij,nj->ni", r, a), b, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(shortest_arc(a, b), axis=1), [np.pi / 2, 0, np.pi])


def test_dof_groups_cover_theta_once() -> None:
    covered = np.zeros(N_DOF, dtype=int)
    covered[0:6] = 1
    for g in DOF_GROUPS:
        covered[group_slice(g)] += 1
    assert np.all(covered == 1)
