"""Linear blend skinning: identity, rigid motions, joint blends, subsets, batches."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from posetrack.body.mesh import PART_NAMES, BodyMesh, build_mesh
from posetrack.body.rotations import roty
from posetrack.body.skeleton import (
    JOINT_INDEX,
    N_DOF,
    BodyShape,
    Skeleton,
    default_skeleton,
    forward_kinematics,
    group_slice,
    segment_transforms,
    theta_limits,
)
from posetrack.body.skinning import skin, skin_transforms

J = JOINT_INDEX
SKELETON = default_skeleton()
MESH = build_mesh(SKELETON)


def _random_theta(rng: np.random.Generator, n: int = 1) -> np.ndarray:
    lo, hi = theta_limits()
    lo = lo.copy()
    hi = hi.copy()
    lo[0:3], hi[0:3] = -2.0, 2.0
    lo[3], hi[3] = -np.pi, np.pi
    lo[5], hi[5] = -np.pi, np.pi
    out: np.ndarray = rng.uniform(lo, hi, size=(n, N_DOF))
    return out


def test_zero_pose_gives_the_rest_mesh() -> None:
    for shape in (BodyShape(), BodyShape(height_scale=1.1, girth_scale=0.9)):
        sk = default_skeleton(shape)
        mesh = build_mesh(sk)
        v = skin(np.zeros(N_DOF), sk, mesh)
        assert v.shape == (mesh.n_vertices, 3)
        np.testing.assert_allclose(v, mesh.rest_vertices_m, rtol=0.0, atol=1e-12)
        batch = skin(np.zeros((3, N_DOF)), sk, mesh)
        assert batch.shape == (3, mesh.n_vertices, 3)
        np.testing.assert_allclose(
            batch, np.broadcast_to(mesh.rest_vertices_m, batch.shape), atol=1e-12
        )


def test_root_translation_moves_every_vertex() -> None:
    th = np.zeros(N_DOF)
    th[0:3] = [0.3, -1.2, 2.5]
    v = skin(th, SKELETON, MESH)
    np.testing.assert_allclose(
        v - MESH.rest_vertices_m, np.broadcast_to(th[0:3], v.shape), atol=1e-12
    )


def test_root_yaw_turns_the_whole_body() -> None:
    th = np.zeros(N_DOF)
    th[3] = np.pi / 2  # +Z (forward) turns to +X
    v = skin(th, SKELETON, MESH)
    np.testing.assert_allclose(v, MESH.rest_vertices_m @ roty(np.pi / 2).T, atol=1e-12)
    # Ry(90 deg) maps (x, y, z) to (z, y, -x): the left toe tip goes from in front of
    # the left hip to the left of the right hip
    toe = MESH.part("left_foot").end_pole
    x, y, z = SKELETON.rest_joints()[J["left_foot"]]
    np.testing.assert_allclose(v[toe], [z, y, -x], atol=1e-12)


def test_elbow_flexion_moves_forearm_and_blends_at_the_elbow() -> None:
    th = np.zeros(N_DOF)
    angle = np.deg2rad(90.0)
    th[group_slice("left_elbow")] = angle
    v = skin(th, SKELETON, MESH)
    rest = MESH.rest_vertices_m
    elbow = SKELETON.rest_joints()[J["left_elbow"]]
    rot, _ = segment_transforms(th, SKELETON)
    r = rot[J["left_wrist"]]  # the forearm segment's rotation
    # the forearm swings forward: the wrist goes from +X of the elbow to +Z of it
    np.testing.assert_allclose(r @ [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], atol=1e-12)
    # nothing but the left arm below the shoulder moves
    moved = np.linalg.norm(v - rest, axis=1) > 1e-12
    assert set(np.unique(MESH.part_of_vertex[moved])) == {
        PART_NAMES.index(p) for p in ("left_upper_arm", "left_forearm", "left_hand")
    }
    # mid-forearm vertices are rigid: x -> elbow + R (x - elbow)
    fore = MESH.part("left_forearm")
    mid = [fore.ring_vertex(fore.nearest_ring(0.5), i) for i in range(fore.n_around)]
    np.testing.assert_allclose(v[mid], elbow + (rest[mid] - elbow) @ r.T, atol=1e-12)
    # the elbow ring of the upper arm is 50/50: x -> elbow + (I + R)/2 (x - elbow)
    up = MESH.part("left_upper_arm")
    ring = [up.ring_vertex(up.nearest_ring(1.0), i) for i in range(up.n_around)]
    half = 0.5 * (np.eye(3) + r)
    np.testing.assert_allclose(v[ring], elbow + (rest[ring] - elbow) @ half.T, atol=1e-12)


def test_subset_equals_indexing_the_full_result() -> None:
    rng = np.random.default_rng(7)
    th = _random_theta(rng, 4)
    full = skin(th, SKELETON, MESH)
    ids = rng.choice(MESH.n_vertices, size=150, replace=False)
    np.testing.assert_array_equal(skin(th, SKELETON, MESH, ids), full[:, ids])
    np.testing.assert_array_equal(skin(th[1], SKELETON, MESH, ids[:5]), full[1, ids[:5]])
    np.testing.assert_array_equal(skin(th, SKELETON, MESH, list(ids[:3])), full[:, ids[:3]])
    with pytest.raises(ValueError, match="one-dimensional"):
        skin(th, SKELETON, MESH, ids.reshape(10, 15))


def test_batch_equals_frame_by_frame() -> None:
    th = _random_theta(np.random.default_rng(3), 5)
    batch = skin(th, SKELETON, MESH)
    for f in range(5):
        np.testing.assert_allclose(batch[f], skin(th[f], SKELETON, MESH), atol=1e-13)


def test_skin_transforms_is_the_weighted_sum() -> None:
    rng = np.random.default_rng(11)
    th = _random_theta(rng)
    rot, trans = segment_transforms(th, SKELETON)
    ids = np.arange(0, MESH.n_vertices, 37)
    got = skin_transforms(
        rot, trans, MESH.rest_vertices_m[ids], MESH.bone_ids[ids], MESH.bone_weights[ids]
    )
    for row, vid in enumerate(ids):
        x = MESH.rest_vertices_m[vid]
        want = sum(
            w * (rot[0, b] @ x + trans[0, b])
            for b, w in zip(MESH.bone_ids[vid], MESH.bone_weights[vid], strict=True)
        )
        np.testing.assert_allclose(got[0, row], want, atol=1e-12)


def _rigid_groups(mesh: BodyMesh) -> list[np.ndarray]:
    """Per part and bone, the vertices with all their weight on that one bone."""
    groups = []
    rigid = mesh.bone_weights[:, 0] == 1.0
    for p in range(len(PART_NAMES)):
        for b in np.unique(mesh.bone_ids[rigid & (mesh.part_of_vertex == p), 0]):
            sel = np.flatnonzero(rigid & (mesh.part_of_vertex == p) & (mesh.bone_ids[:, 0] == b))
            if sel.size >= 2:
                groups.append(sel)
    return groups


RIGID = _rigid_groups(MESH)


def test_every_part_has_a_rigid_region() -> None:
    parts = {int(MESH.part_of_vertex[g[0]]) for g in RIGID}
    assert parts == set(range(len(PART_NAMES)))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_single_bone_vertices_move_rigidly(seed: int) -> None:
    th = _random_theta(np.random.default_rng(seed))[0]
    v = skin(th, SKELETON, MESH)
    rot, trans = segment_transforms(th, SKELETON)
    for g in RIGID:
        a = MESH.rest_vertices_m[g]
        b = v[g]
        da = np.linalg.norm(a[:, None] - a[None], axis=2)
        db = np.linalg.norm(b[:, None] - b[None], axis=2)
        np.testing.assert_allclose(db, da, atol=1e-12)
        bone = MESH.bone_ids[g[0], 0]
        np.testing.assert_allclose(b, a @ rot[bone].T + trans[bone], atol=1e-12)


def test_skinning_follows_the_skeleton_it_is_given() -> None:
    # a mesh built on longer legs, skinned with its own skeleton, keeps its feet on its joints
    sk = default_skeleton(BodyShape(leg_length=1.2))
    mesh = build_mesh(sk)
    th = _random_theta(np.random.default_rng(5))[0]
    joints, _ = forward_kinematics(th, sk)
    v = skin(th, sk, mesh)
    for name in ("left_foot", "right_foot", "left_hand", "right_hand", "head"):
        # the part's tip pole and the joint of the same name
        np.testing.assert_allclose(v[mesh.part(name).end_pole], joints[J[name]], atol=1e-12)
    assert isinstance(mesh.skeleton, Skeleton)
