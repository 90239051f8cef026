"""The single-pose kernels equal the reference implementations; the Jacobian is the derivative."""

from __future__ import annotations

import numpy as np
import pytest

from posetrack.body.ik import apply_update as ref_apply_update
from posetrack.body.mesh import PART_NAMES, BodyMesh, build_mesh
from posetrack.body.skeleton import (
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
from posetrack.body.vertex_sets import correspondence_vertices
from posetrack.tracking.kinematics import (
    SkinModel,
    compact_jacobian_kernel,
    pose_kernel,
    rest_vertex_normals,
)


@pytest.fixture(scope="module")
def body() -> tuple[Skeleton, BodyMesh, SkinModel]:
    sk = default_skeleton()
    mesh = build_mesh(sk)
    return sk, mesh, SkinModel.build(sk, mesh)


def _random_theta(rng: np.random.Generator, n: int, shrink: float = 1.0) -> np.ndarray:
    """Poses within the limits (``shrink`` < 1: that fraction of each range about its middle)."""
    lo, hi = theta_limits()
    lo = np.where(np.isfinite(lo), lo, -np.pi)
    hi = np.where(np.isfinite(hi), hi, np.pi)
    mid = (lo + hi) / 2
    th = rng.uniform(mid - (mid - lo) * shrink, mid + (hi - mid) * shrink, size=(n, N_DOF))
    th[:, 0:3] = rng.normal(size=(n, 3))
    return th


def test_fk_equals_reference(body: tuple[Skeleton, BodyMesh, SkinModel]) -> None:
    sk, _, model = body
    for th in _random_theta(np.random.default_rng(0), 25):
        joints, rot = model.kinematics(th)
        ref_j, ref_r = forward_kinematics(th, sk)
        np.testing.assert_allclose(joints, ref_j, rtol=0, atol=1e-12)
        np.testing.assert_allclose(rot, ref_r, rtol=0, atol=1e-12)


def test_skin_equals_reference(body: tuple[Skeleton, BodyMesh, SkinModel]) -> None:
    sk, mesh, model = body
    full = SkinModel.build(sk, mesh, np.arange(mesh.n_vertices))
    for th in _random_theta(np.random.default_rng(1), 10):
        ref = skin(th, sk, mesh, vertex_ids=model.vertex_ids)
        np.testing.assert_allclose(model.skin(th), ref, rtol=0, atol=1e-12)
        v, _, _ = model.skin_jacobian(th)
        np.testing.assert_allclose(v, ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(full.skin(th), skin(th, sk, mesh), rtol=0, atol=1e-12)


def test_default_subset_is_correspondence_set(body: tuple[Skeleton, BodyMesh, SkinModel]) -> None:
    _, mesh, model = body
    np.testing.assert_array_equal(model.vertex_ids, correspondence_vertices(mesh))
    assert 100 <= model.n_vertices <= 200


def test_rest_pose_gives_rest_mesh_for_another_shape() -> None:
    sk = default_skeleton(BodyShape(height_scale=1.1, arm_length=0.9))
    mesh = build_mesh(sk)
    model = SkinModel.build(sk, mesh)
    np.testing.assert_allclose(
        model.skin(np.zeros(N_DOF)), mesh.rest_vertices_m[model.vertex_ids], atol=1e-15
    )


def _finite_differences(
    th: np.ndarray, body: tuple[Skeleton, BodyMesh, SkinModel], h: float
) -> np.ndarray:
    """Central differences (n, 3, 42) of the model's skinned vertices along the update
    parameters (the reference apply_update and skin)."""
    sk, mesh, model = body
    fd = np.empty((model.n_vertices, 3, N_DOF))
    for k in range(N_DOF):
        step = np.zeros((2, N_DOF))
        step[0, k], step[1, k] = h, -h
        moved = ref_apply_update(np.stack([th, th]), step)
        v = skin(moved, sk, mesh, vertex_ids=model.vertex_ids)
        fd[:, :, k] = (v[0] - v[1]) / (2 * h)
    return fd


def test_jacobian_equals_central_differences(body: tuple[Skeleton, BodyMesh, SkinModel]) -> None:
    model = body[2]
    h = 1e-6
    # well inside the limits, so that the clipping of apply_update does not interfere
    for th in _random_theta(np.random.default_rng(2), 4, shrink=0.8):
        _, _, jac = model.skin_jacobian(th)
        np.testing.assert_allclose(jac, _finite_differences(th, body, h), rtol=0, atol=1e-5)


def test_jacobian_structure_by_hand(body: tuple[Skeleton, BodyMesh, SkinModel]) -> None:
    _, mesh, model = body
    th = np.zeros(N_DOF)
    th[0:3] = (0.2, 0.9, -3.0)
    v, _, jac = model.skin_jacobian(th)
    # translations move every vertex by the unit vectors
    np.testing.assert_allclose(jac[:, :, 0:3], np.broadcast_to(np.eye(3), (v.shape[0], 3, 3)))
    # yaw about +Y through the pelvis: d v = Y × (v − pelvis)
    np.testing.assert_allclose(jac[:, :, 3], np.cross([0.0, 1.0, 0.0], v - th[0:3]), atol=1e-15)
    # the right knee does not move a left-hand vertex
    left_hand = np.isin(model.vertex_ids, mesh.part_vertices("left_hand"))
    knee = group_slice("right_knee").start
    assert left_hand.any()
    assert np.all(jac[left_hand, :, knee] == 0.0)


def test_compact_jacobian_leaves_out_only_dofs_that_do_not_move_the_vertex(
    body: tuple[Skeleton, BodyMesh, SkinModel],
) -> None:
    """The local optimisation's compact Jacobian (pose_kernel + compact_jacobian_kernel):
    its columns are the finite-difference derivatives of the DOFs of vertex_dofs, and
    every DOF left out moves the vertex by nothing; pose_kernel's vertices are skin's."""
    model = body[2]
    h = 1e-6
    for th in _random_theta(np.random.default_rng(7), 3, shrink=0.8):
        verts, _, frames = pose_kernel(th, model.tables)
        compact = compact_jacobian_kernel(frames, model.tables)
        np.testing.assert_array_equal(verts, model.skin(th))
        assert compact.shape == (verts.shape[0], 3, model.vertex_dofs.shape[1])
        fd = _finite_differences(th, body, h)
        for i in range(verts.shape[0]):
            m = model.vertex_n_dofs[i]
            cols = model.vertex_dofs[i, :m]
            np.testing.assert_allclose(compact[i, :, :m], fd[i][:, cols], rtol=0, atol=5e-5)
            rest = np.setdiff1d(np.arange(N_DOF), cols)
            assert np.abs(fd[i][:, rest]).max(initial=0.0) < 1e-9
        assert np.abs(compact).max() > 0.5  # not a trivially zero comparison


def test_apply_update_equals_reference(body: tuple[Skeleton, BodyMesh, SkinModel]) -> None:
    _, _, model = body
    rng = np.random.default_rng(3)
    th = _random_theta(rng, 40)
    delta = rng.normal(scale=0.5, size=th.shape)  # large: exercises the clipping
    ref = ref_apply_update(th, delta)
    got = np.array([model.apply_update(t, d) for t, d in zip(th, delta, strict=True)])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
    lo, hi = theta_limits()
    assert np.all(got >= lo) and np.all(got <= hi)


def test_difference_inverts_update(body: tuple[Skeleton, BodyMesh, SkinModel]) -> None:
    sk, _, model = body
    rng = np.random.default_rng(4)
    a, b = _random_theta(rng, 2, shrink=0.8)
    d = model.difference(b, a)
    back = model.apply_update(a, d)
    _, rot_b = forward_kinematics(b, sk)
    _, rot_back = forward_kinematics(back, sk)
    np.testing.assert_allclose(rot_back, rot_b, atol=1e-10)
    np.testing.assert_allclose(model.difference(a, a), np.zeros(N_DOF), atol=1e-15)
    # additive values are plain differences
    sl = group_slice("left_knee")
    np.testing.assert_allclose(d[sl], b[sl] - a[sl], atol=1e-15)


def test_rest_normals_point_outwards(body: tuple[Skeleton, BodyMesh, SkinModel]) -> None:
    _, mesh, _ = body
    n = rest_vertex_normals(mesh)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    for name in PART_NAMES:
        ids = mesh.part_vertices(name)
        v = mesh.rest_vertices_m[ids]
        outward = np.sum(n[ids] * (v - v.mean(axis=0)), axis=1) > 0
        assert outward.mean() > 0.9, name


def test_posed_normals_turn_with_the_body(body: tuple[Skeleton, BodyMesh, SkinModel]) -> None:
    _, _, model = body
    th = np.zeros(N_DOF)
    th[3] = np.pi / 2  # yaw: the front (+Z) turns to +X
    _, normals, _ = model.skin_jacobian(th)
    rest = model.rest_normals
    expected = np.stack([rest[:, 2], rest[:, 1], -rest[:, 0]], axis=1)
    np.testing.assert_allclose(normals, expected, atol=1e-12)
    # a bent elbow turns the forearm normals with the forearm
    th = np.zeros(N_DOF)
    th[group_slice("left_elbow")] = np.pi / 2
    _, normals, _ = model.skin_jacobian(th)
    fore = model.dominant_bone == JOINT_INDEX["left_wrist"]
    assert fore.any()
    assert not np.allclose(normals[fore], rest[fore])
    np.testing.assert_allclose(
        normals[~fore & (model.dominant_bone == 0)], rest[~fore & (model.dominant_bone == 0)]
    )


def test_build_rejects_bad_subsets(body: tuple[Skeleton, BodyMesh, SkinModel]) -> None:
    sk, mesh, _ = body
    with pytest.raises(ValueError, match="one-dimensional"):
        SkinModel.build(sk, mesh, np.zeros((2, 2), dtype=np.int64))
    with pytest.raises(ValueError, match="outside"):
        SkinModel.build(sk, mesh, np.array([mesh.n_vertices]))
    with pytest.raises(ValueError, match="shape"):
        SkinModel.build(sk, mesh).skin(np.zeros(5))
