"""Database lookup (eqs. 1–3) and hypothesis voting (eqs. 4–6) on hand-made cases."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial import cKDTree

from posetrack.body.skeleton import N_DOF
from posetrack.tracking.lookup import (
    LookupParams,
    _best_rows,
    feet_lowest_permutations,
    neutral_pose,
    pose_in_world,
    tau_permutations,
)
from posetrack.tracking.voting import cloud_to_mesh, hypothesis_score, mesh_to_cloud, vote

# five extrema: two low (feet), three high; order is scrambled on purpose
EXTREMA = np.array(
    [
        [0.3, 1.4, 0.0],  # left hand (raised)
        [0.1, 0.05, 0.0],  # left foot
        [0.0, 1.8, 0.0],  # head
        [-0.1, 0.0, 0.0],  # right foot (lowest)
        [-0.3, 1.3, 0.0],  # right hand
    ]
)
# previous end effectors in feature order: left_hand, right_hand, left_foot, right_foot, head
PREV = np.array(
    [[0.32, 1.35, 0.0], [-0.3, 1.25, 0.0], [0.1, 0.0, 0.0], [-0.1, 0.0, 0.0], [0.0, 1.65, 0.0]]
)


def test_tau_permutations_single_labelling() -> None:
    perms = tau_permutations(EXTREMA, PREV, 0.5)
    # hands 0.6 m apart and feet 0.2 m apart: the feet may swap (0.2 < 0.5), the hands
    # may not (0.6 > 0.5), and the head is 0.55 m from the previous hands
    assert sorted(map(tuple, perms.tolist())) == [(0, 4, 1, 3, 2), (0, 4, 3, 1, 2)]


def test_tau_permutations_brute_force() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        e = rng.normal(size=(5, 3)) * 0.4
        p = e[rng.permutation(5)] + rng.normal(size=(5, 3)) * 0.1
        got = {tuple(r) for r in tau_permutations(e, p, 0.5).tolist()}
        want = {
            s
            for s in itertools.permutations(range(5))
            if all(np.linalg.norm(e[s[n]] - p[n]) < 0.5 for n in range(5))
        }
        assert got == want


def test_feet_lowest_permutations() -> None:
    perms = feet_lowest_permutations(EXTREMA)
    assert perms.shape == (12, 5)
    assert len({tuple(r) for r in perms.tolist()}) == 12
    for r in perms:
        assert set(r[2:4].tolist()) == {1, 3}  # the two lowest go to the feet
        assert set(r[[0, 1, 4]].tolist()) == {0, 2, 4}


def test_pose_in_world_places_centroid_and_heading() -> None:
    th = neutral_pose()
    assert th.shape == (N_DOF,)
    placed = pose_in_world(th, np.pi / 2, np.array([0.0, 0.1, 0.2]), np.array([1.0, 2.0, 3.0]))
    assert placed[3] == pytest.approx(np.pi / 2)
    # Ry(90°) maps (0, 0.1, 0.2) to (0.2, 0.1, 0): root = centroid_w - that
    np.testing.assert_allclose(placed[0:3], [0.8, 1.9, 3.0], atol=1e-12)
    np.testing.assert_array_equal(placed[6:], th[6:])


def test_lookup_params_validate() -> None:
    from posetrack.errors import ConfigError

    with pytest.raises(ConfigError, match="lam"):
        LookupParams(lam=2.0)


def test_voting_hand_computed() -> None:
    cloud = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    tree = cKDTree(cloud)
    # eq. 4: vertices at distance 0.1 and 0.3 from their nearest cloud points
    assert mesh_to_cloud(np.array([[0.1, 0.0, 0.0], [1.0, 0.3, 0.0]]), tree) == pytest.approx(0.2)
    # eq. 5: extrema at distance 0.5 and 0 from the nearest vertex
    verts = np.array([[0.0, 0.5, 0.0], [5.0, 5.0, 5.0], [1.0, 0.0, 0.0]])
    assert cloud_to_mesh(cloud, verts) == pytest.approx(0.25)
    good = np.array([[0.0, 0.01, 0.0], [1.0, 0.01, 0.0]])
    bad = good + np.array([0.0, 0.2, 0.0])
    v = vote(
        local_corr_w=bad, local_vertices_w=bad, db_corr_w=good, db_vertices_w=good,
        extrema_w=cloud, cloud_tree=tree,
    )  # fmt: skip
    assert v.winner == 1
    assert v.db_m == pytest.approx(0.02) and v.local_m == pytest.approx(0.42)
    v = vote(
        local_corr_w=good, local_vertices_w=good, db_corr_w=good, db_vertices_w=good,
        extrema_w=cloud, cloud_tree=tree,
    )  # fmt: skip
    assert v.winner == 0  # a tie keeps the local hypothesis
    # eq. 4 + eq. 5 of one posed model: 0.2 + 0.25
    corr = np.array([[0.1, 0.0, 0.0], [1.0, 0.3, 0.0]])
    assert hypothesis_score(corr, verts, cloud, tree) == pytest.approx(0.45)


def test_pose_distances_of_every_database_pose_and_their_cache() -> None:
    from posetrack.body.skeleton import (
        BodyShape,
        default_skeleton,
        forward_kinematics,
        theta_limits,
    )
    from posetrack.database.normalize import normalize_theta, pose_distance
    from posetrack.database.store import PoseDatabase
    from posetrack.tracking.lookup import LookupIndex

    skel = default_skeleton()
    rng = np.random.default_rng(7)
    lo, hi = theta_limits()
    theta = rng.uniform(np.maximum(lo, -1.0), np.minimum(hi, 1.0), size=(40, N_DOF))
    joints, _ = forward_kinematics(normalize_theta(theta), skel)
    s = joints.shape[0]
    db = PoseDatabase(
        joints_m=joints,
        features_m=np.zeros((s, 15)),
        theta=normalize_theta(theta),
        source_file=np.array(["a.bvh"] * s),
        source_frame=np.arange(s, dtype=np.int64) + 1,
        select_dist_m=np.full(s, np.inf),
        threshold_m=0.018,
        model_bone_lengths_m=skel.bone_lengths_m,
        body_shape=BodyShape(),
        end_effector_vertices=np.arange(5, dtype=np.int64),
        n_input_poses=s,
        coverage_m=0.0,
        mirror=False,
        mirrored=np.zeros(s, dtype=bool),
    )
    index = LookupIndex(db, np.zeros((s, 3)), np.zeros((s, 15)), np.zeros((15, s)))
    # a reference placed anywhere and turned: d_P is taken in the normalised frame
    ref = theta[3].copy()
    ref[0:4] = [1.0, 0.5, -2.0, 2.0]
    got = index.pose_distances(ref, skel)
    ref_joints, _ = forward_kinematics(normalize_theta(ref), skel)
    np.testing.assert_allclose(got, pose_distance(joints, ref_joints), rtol=0, atol=1e-12)
    assert got[3] == pytest.approx(0.0, abs=1e-12) and np.all(np.delete(got, 3) > 0.01)
    assert index.pose_distances(ref.copy(), skel) is got  # the same reference: kept
    # the same angles on a taller body are another reference
    tall = default_skeleton(BodyShape(height_scale=1.2))
    assert not np.allclose(index.pose_distances(ref, tall), got)
    # only the last few references are kept
    for k in range(6):
        index.pose_distances(theta[k], skel)
    assert index.pose_distances(ref, skel) is not got
    np.testing.assert_array_equal(index.pose_distances(ref, skel), got)


def _eq3_by_kd_tree(
    pts: np.ndarray, queries: np.ndarray, k: int, dp: np.ndarray | None, lam: float, n: int
) -> tuple[list[int], list[int], list[float], list[float]]:
    """The reference: a kd-tree's k nearest of each query, eq. 3 over them, and the n
    best distinct rows in the order of a stable sort of the flat (query, neighbour)
    scores."""
    dist, idx = cKDTree(pts).query(queries, k=k)
    dist, idx = np.asarray(dist).reshape(len(queries), k), np.asarray(idx).reshape(len(queries), k)
    delta = dist / 5.0
    score = delta if dp is None else lam * delta + (1.0 - lam) * dp[idx]
    rows: list[int] = []
    perms: list[int] = []
    scores: list[float] = []
    deltas: list[float] = []
    for f in np.argsort(score.ravel(), kind="stable"):
        p, j = np.unravel_index(int(f), score.shape)
        if int(idx[p, j]) in rows:
            continue
        rows.append(int(idx[p, j]))
        perms.append(int(p))
        scores.append(float(score[p, j]))
        deltas.append(float(delta[p, j]))
        if len(rows) == n:
            break
    return rows, perms, scores, deltas


@pytest.mark.parametrize(("k", "n", "prior"), [(256, 1, True), (256, 8, True), (40, 3, False),
                                               (500, 5, True), (1, 1, False)])  # fmt: skip
def test_best_rows_equal_a_kd_tree_and_eq_3_to_the_bit(k: int, n: int, prior: bool) -> None:
    """The lookup's compiled pass against a kd-tree query followed by eq. 3: the same
    rows, permutations, scores and δ, bit for bit (no exact ties in random data)."""
    rng = np.random.default_rng(k + n)
    pts = rng.normal(scale=0.3, size=(500, 15))
    queries = rng.normal(scale=0.3, size=(12, 15))
    dp = rng.uniform(0.0, 0.2, size=500) if prior else None
    got = _best_rows(
        queries, np.ascontiguousarray(pts.T), k, dp if prior else np.zeros(0), 0.5, prior, n
    )
    ref = _eq3_by_kd_tree(pts, queries, k, dp, 0.5, n)
    assert [a.tolist() for a in got] == [list(r) for r in ref]
    assert len(ref[0]) == min(n, 500)
    # the prior matters: without it other rows win
    if prior and n > 1:
        assert _eq3_by_kd_tree(pts, queries, k, None, 0.5, n)[0] != ref[0]


def test_best_rows_keep_only_the_k_nearest_of_each_query() -> None:
    # row 2 is the nearest to nobody within k = 1, however small its prior distance
    pts = np.array([[0.0], [1.0], [0.6]])
    queries = np.array([[0.1], [0.9]])
    dp = np.array([0.5, 0.5, 0.0])
    feats = np.ascontiguousarray(pts.T)
    rows, perms, scores, deltas = _best_rows(queries, feats, 1, dp, 0.5, True, 3)
    assert rows.tolist() == [0, 1] and perms.tolist() == [0, 1]
    np.testing.assert_allclose(deltas, [0.1 / 5, 0.1 / 5])
    np.testing.assert_allclose(scores, [0.5 * 0.02 + 0.25, 0.5 * 0.02 + 0.25])
    # with k = 2 it is the second nearest of both, and its prior makes it the best
    rows2, _, scores2, _ = _best_rows(queries, feats, 2, dp, 0.5, True, 3)
    assert rows2[0] == 2 and scores2[0] == pytest.approx(0.5 * 0.3 / 5)


def test_surface_centroids_equal_the_numpy_skinning() -> None:
    """The lookup index's compiled surface centroids against numpy's skinning and
    posed normals (the camera-facing vertices weighted by area times cosine)."""
    from posetrack.body.mesh import build_mesh
    from posetrack.body.skeleton import default_skeleton, segment_transforms
    from posetrack.body.skinning import skin
    from posetrack.tracking.kinematics import SkinModel, rest_vertex_normals
    from posetrack.tracking.lookup import _surface_centroids, _vertex_areas

    sk = default_skeleton()
    mesh = build_mesh(sk)
    rng = np.random.default_rng(5)
    thetas = rng.normal(scale=0.4, size=(6, N_DOF))
    thetas[:, :3] = 0.0
    model = SkinModel.build(sk, mesh, np.arange(mesh.n_vertices))
    got = _surface_centroids(thetas, model.tables, _vertex_areas(mesh))
    verts = skin(thetas, sk, mesh)
    rot, _ = segment_transforms(thetas, sk)
    dom = mesh.bone_ids[np.arange(mesh.n_vertices), np.argmax(mesh.bone_weights, axis=1)]
    nz = np.einsum("fvb,vb->fv", rot[:, dom, 2, :], rest_vertex_normals(mesh))
    w = _vertex_areas(mesh)[None, :] * np.clip(nz, 0.0, None)
    ref = (verts * w[..., None]).sum(axis=1) / w.sum(axis=1)[:, None]
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-13)
    # the weights matter: the plain vertex mean is centimetres away
    assert np.abs(verts.mean(axis=1) - ref).max() > 0.01
