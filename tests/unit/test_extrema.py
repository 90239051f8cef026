"""Geodesic extrema (§3.2): graph, union–find, bridges, incremental and restart Dijkstra.

Hand-made micro-cases use a pixel pitch of ``S = 2**-7`` m (7.8 mm): coordinates, edge
lengths and path sums are then exact in binary floating point, so distances and the
tie-break (farthest, then smallest node index) can be checked exactly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment
from scipy.sparse.csgraph import connected_components, dijkstra

from posetrack.body.mesh import build_mesh
from posetrack.body.skeleton import N_DOF, default_skeleton
from posetrack.body.skinning import skin
from posetrack.body.vertex_sets import end_effector_vertices
from posetrack.camera import Camera, camera_profile, ray_directions
from posetrack.errors import ConfigError
from posetrack.raster import rasterize
from posetrack.synth.scene import CameraPose
from posetrack.tracking.extrema import (
    ExtremaParams,
    Graph,
    Variant,
    build_graph,
    extrema_on_graph,
    geodesic_distances,
    geodesic_extrema,
    prepare_graph,
    union_find_components,
)
from posetrack.tracking.extrema_bench import extrema_cost_per_n
from posetrack.tracking.frames import cam_to_world

S = 2.0**-7  # metres, exact in binary

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _params(**kw: float | str) -> ExtremaParams:
    base: dict[str, float | str] = {"min_component_nodes": 1, "n_features": 1}
    base.update(kw)
    return ExtremaParams(**base)  # type: ignore[arg-type]


def _csr(g: Graph) -> sp.csr_matrix:
    n = g.n_nodes
    return sp.csr_matrix((g.weights_m, g.indices, g.indptr), shape=(n, n))


def _same_partition(a: IntArray, b: IntArray) -> bool:
    """Two labelings describe the same partition (labels up to renaming)."""
    pairs = set(zip(a.tolist(), b.tolist(), strict=True))
    return len(pairs) == len(set(a.tolist())) == len(set(b.tolist()))


def _strip(
    n: int, row: int = 0, col0: int = 0, width: int | None = None
) -> tuple[FloatArray, IntArray, tuple[int, int]]:
    """n points S apart along x, on pixels (row, col0 ... col0 + n - 1)."""
    w = width if width is not None else col0 + n
    pts = np.stack([S * np.arange(n), np.zeros(n), np.zeros(n)], axis=1)
    return pts, row * w + col0 + np.arange(n, dtype=np.int64), (row + 1, w)


def _grid_cloud(
    rng: np.random.Generator, h: int, w: int, hole_frac: float
) -> tuple[FloatArray, IntArray]:
    """A bumpy surface on an h x w pixel grid (1 cm pitch) with random holes.

    Every 8 columns the depth steps by 10 cm, so that a threshold of a few cm cuts the
    surface into bands (components to bridge); the noise cuts a few more edges.
    """
    mask = rng.random((h, w)) >= hole_frac
    vv, uu = np.mgrid[0:h, 0:w]
    z = 0.1 * (uu // 8) + 0.01 * np.sin(vv / 3.0) + 0.004 * rng.standard_normal((h, w))
    pts = np.stack([0.01 * uu, 0.01 * vv, z], axis=-1)
    return pts[mask], np.flatnonzero(mask)


# --------------------------------------------------------------------------- parameters


def test_default_parameters() -> None:
    p = ExtremaParams()
    assert (p.edge_threshold_m, p.n_extrema, p.n_features) == (0.07, 20, 5)
    assert 0.05 <= p.edge_threshold_m <= 0.10
    assert p.min_component_nodes >= 1


@pytest.mark.parametrize(
    "kw",
    [
        {"edge_threshold_m": 0.0},
        {"edge_threshold_m": -0.05},
        {"edge_threshold_m": math.inf},
        {"edge_threshold_m": math.nan},
        {"min_component_nodes": 0},
        {"n_extrema": 0},
        {"n_features": 0},
        {"n_features": 21},
        {"n_extrema": 3, "n_features": 5},
        {"n_extrema": 2.5},
        {"n_extrema": True},
    ],
)
def test_invalid_parameters_raise_config_error(kw: dict[str, float]) -> None:
    with pytest.raises(ConfigError, match="extrema"):
        ExtremaParams(**kw)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- graph


def test_graph_of_a_3x3_patch_has_8_neighbours_and_exact_weights() -> None:
    vv, uu = np.mgrid[0:3, 0:3]
    pts = np.stack([S * uu, S * vv, np.zeros((3, 3))], axis=-1).reshape(-1, 3)
    g = build_graph(pts, np.arange(9), (3, 3), 2 * S)
    deg = np.diff(g.indptr)
    assert deg.tolist() == [3, 5, 3, 5, 8, 5, 3, 5, 3]
    assert g.n_edges == 20  # 12 straight + 8 diagonal
    row = slice(g.indptr[4], g.indptr[5])
    assert sorted(g.indices[row].tolist()) == [0, 1, 2, 3, 5, 6, 7, 8]
    w = dict(zip(g.indices[row].tolist(), g.weights_m[row].tolist(), strict=True))
    assert w[1] == S and w[3] == S and w[5] == S and w[7] == S
    assert w[0] == pytest.approx(S * math.sqrt(2), rel=1e-15)
    # symmetric, to the bit
    m = _csr(g)
    assert (m != m.T).nnz == 0
    # below the diagonal length only the 12 straight edges remain
    assert build_graph(pts, np.arange(9), (3, 3), 1.2 * S).n_edges == 12


def test_threshold_is_strict_and_uses_3d_distance() -> None:
    pts = np.array([[0.0, 0.0, 0.0], [0.25, 0.0, 0.0], [0.5, 0.0, 1.0]])
    pix = np.array([0, 1, 2])
    assert build_graph(pts, pix, (1, 3), 0.25).n_edges == 0  # 0.25 is not below 0.25
    g = build_graph(pts, pix, (1, 3), 0.2500001)
    assert g.indices[g.indptr[0] : g.indptr[1]].tolist() == [1]
    assert g.n_edges == 1  # node 2 is a pixel neighbour of 1 but 1.03 m away in 3-D


def test_no_edge_across_the_row_wrap() -> None:
    # pixels (0, 2) and (1, 0) have adjacent flat indices but are not neighbours
    pts = np.array([[0.0, 0.0, 0.0], [0.001, 0.0, 0.0]])
    g = build_graph(pts, np.array([2, 3]), (2, 3), 0.5)
    assert g.n_edges == 0
    g = build_graph(pts, np.array([2, 5]), (2, 3), 0.5)  # (0, 2) and (1, 2): neighbours
    assert g.n_edges == 1


def test_bad_input_raises_value_error() -> None:
    pts = np.zeros((2, 3))
    with pytest.raises(ValueError, match="twice"):
        geodesic_extrema(pts, np.array([1, 1]), (2, 2))
    with pytest.raises(ValueError, match="lie in"):
        geodesic_extrema(pts, np.array([0, 4]), (2, 2))
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        geodesic_extrema(np.zeros((2, 2)), np.array([0, 1]), (2, 2))
    with pytest.raises(ValueError, match="non-finite"):
        geodesic_extrema(np.array([[0.0, np.nan, 0.0]]), np.array([0]), (1, 1))


# --------------------------------------------------------------------------- union-find


@pytest.mark.parametrize("seed", range(6))
def test_union_find_matches_scipy_on_random_graphs(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 300))
    m = int(rng.integers(0, 2 * n))
    ei = rng.integers(0, n, m)
    ej = rng.integers(0, n, m)
    labels, sizes = union_find_components(n, ei, ej)
    adj = sp.coo_matrix((np.ones(m), (ei, ej)), shape=(n, n))
    n_ref, ref = connected_components(adj, directed=False)
    assert sizes.shape[0] == n_ref
    assert _same_partition(labels, ref)
    assert np.array_equal(np.bincount(labels), sizes)
    # labels by first appearance: label k first occurs before label k + 1
    first = [int(np.flatnonzero(labels == k)[0]) for k in range(n_ref)]
    assert first == sorted(first) and labels[0] == 0


def test_components_of_a_pixel_graph_match_scipy() -> None:
    rng = np.random.default_rng(7)
    pts, pix = _grid_cloud(rng, 30, 40, 0.35)
    g = build_graph(pts, pix, (30, 40), 0.03)
    eg = prepare_graph(pts, pix, (30, 40), _params(edge_threshold_m=0.03))
    n_ref, ref = connected_components(_csr(g), directed=False)
    assert eg.n_components == n_ref > 5
    assert _same_partition(eg.labels, ref)


# --------------------------------------------------------------------------- micro-cases


def test_strip_extrema_are_the_ends_then_the_midpoints() -> None:
    pts, pix, shape = _strip(21)
    res = geodesic_extrema(pts, pix, shape, _params(n_extrema=8))
    assert res.source == 10  # the centroid is node 10 exactly
    # ends (tie at 10 S: smallest index first), then the middles of the halves, then
    # the points 2 S from the nearest source, smallest index first
    assert res.indices.tolist() == [0, 20, 5, 15, 2, 7, 12, 17]
    assert (res.geodesic_m / S).tolist() == [10, 10, 5, 5, 2, 2, 2, 2]
    assert np.array_equal(res.points_w, pts[res.indices])
    assert res.n_kept_nodes == 21 and res.n_components == 1 and res.n_kept_components == 1
    # visits by hand: pass 1 settles all 21 nodes; pass 2 from e1 = 0 lowers only the
    # nodes nearer to 0 than to 10, i.e. 1 ... 4 (node 5 is 5 S from both and is not
    # touched): 0 ... 4, five nodes; pass 3 likewise 16 ... 20; pass 4 from e3 = 5 lowers
    # 3, 4, 6 and 7 (nodes 2 and 8 stay 2 S from 0 and from 10, 3 S from 5): five nodes.
    assert res.visits[:4].tolist() == [21, 5, 5, 5]


def test_l_shaped_strip_distance_follows_the_l() -> None:
    # an L on a 11 x 11 image: row 0 (x from 0 to 10 S), then column 10 (y down)
    leg1 = [(0, c) for c in range(11)]
    leg2 = [(r, 10) for r in range(1, 11)]
    rc = np.array(leg1 + leg2)
    pts = np.stack([S * rc[:, 1], -S * rc[:, 0], np.zeros(len(rc))], axis=1)
    order = np.argsort(rc[:, 0] * 11 + rc[:, 1])
    pts, rc = pts[order], rc[order]
    pix = rc[:, 0] * 11 + rc[:, 1]
    a = int(np.flatnonzero((rc == (0, 0)).all(1))[0])
    b = int(np.flatnonzero((rc == (10, 10)).all(1))[0])
    straight = float(np.linalg.norm(pts[a] - pts[b]))
    # no diagonal edges (threshold below S sqrt 2): the path is the L, 20 S
    d = geodesic_distances(build_graph(pts, pix, (11, 11), 1.2 * S), np.array([a]))
    assert d[b] == 20 * S
    assert d[b] >= straight == pytest.approx(10 * math.sqrt(2) * S)
    # with diagonals the corner is cut once: 9 S + S sqrt 2 + 9 S
    d = geodesic_distances(build_graph(pts, pix, (11, 11), 2 * S), np.array([a]))
    assert d[b] == pytest.approx((18 + math.sqrt(2)) * S, rel=1e-14)
    # the two extrema from the source near the centroid are the two ends
    res = geodesic_extrema(pts, pix, (11, 11), _params(edge_threshold_m=1.2 * S, n_extrema=2))
    assert sorted(res.indices.tolist()) == sorted([a, b])
    assert np.all(res.geodesic_m >= np.linalg.norm(res.points_w - pts[res.source], axis=1))


def test_separate_strip_is_bridged_by_its_closest_pair() -> None:
    # A: 31 points along x on row 0; B: 10 points on row 4 going diagonally away from
    # A[10], starting 4 S (3.1 cm) above it; threshold 2 cm: no edge between them.
    w = 31
    a_pts = np.stack([S * np.arange(31), np.zeros(31), np.zeros(31)], axis=1)
    k = np.arange(10)
    b_pts = np.stack([S * (10 + k), S * (4 + k), np.zeros(10)], axis=1)
    pts = np.concatenate([a_pts, b_pts])
    pix = np.concatenate([np.arange(31), 4 * w + 10 + k])
    prm = _params(edge_threshold_m=0.02, n_extrema=3)
    eg = prepare_graph(pts, pix, (5, w), prm)
    assert eg.n_components == 2 and eg.sizes.tolist() == [31, 10] and eg.torso == 0
    assert eg.bridges.tolist() == [[31, 10]]  # B[0] -- A[10], the unique closest pair
    assert eg.bridge_m.tolist() == [4 * S]
    assert eg.graph.n_edges == 30 + 9 + 1
    res = geodesic_extrema(pts, pix, (5, w), prm)
    # source: nearest the centroid (x = 14.88 S, y = 2.07 S) -> A[15]
    assert res.source == 15
    # e1: B[9]: 5 S along A, the 4 S bridge, 9 diagonal steps of S sqrt 2
    assert res.indices[0] == 40
    assert res.geodesic_m[0] == pytest.approx((5 + 4 + 9 * math.sqrt(2)) * S, rel=1e-14)
    # then the two ends of A, both exactly 15 S from A[15]: the smaller index first
    assert res.indices[1:].tolist() == [0, 30]
    assert (res.geodesic_m[1:] / S).tolist() == [15, 15]


def test_small_component_is_dropped_and_never_an_extremum() -> None:
    a_pts, a_pix, _ = _strip(30, width=40)
    far = np.array([[1.0, 1.0, 0.0], [1.0 + S, 1.0, 0.0], [1.0 + 2 * S, 1.0, 0.0]])
    pts = np.concatenate([a_pts, far])
    pix = np.concatenate([a_pix, 2 * 40 + np.arange(3)])
    res = geodesic_extrema(pts, pix, (3, 40), _params(min_component_nodes=4, n_extrema=30))
    assert res.n_components == 2 and res.n_kept_components == 1 and res.n_kept_nodes == 30
    assert res.indices.size == 29  # every kept node but the source, then it stops
    assert res.indices.max() < 30
    # kept (min 3), the paper's bridging joins the far blob, and its end is the first
    # extremum; the plausible bridging drops it: 1.3 m away (max_bridge_m 0.5 m)
    old = _params(min_component_nodes=3, n_extrema=1, bridging="all")
    res = geodesic_extrema(pts, pix, (3, 40), old)
    assert res.n_kept_components == 2 and res.indices.tolist() == [32]
    res = geodesic_extrema(pts, pix, (3, 40), _params(min_component_nodes=3, n_extrema=1))
    assert res.n_kept_components == 1 and res.indices.tolist() == [29]


def test_largest_component_is_kept_even_when_small() -> None:
    pts, pix, shape = _strip(4)
    res = geodesic_extrema(pts, pix, shape, ExtremaParams(min_component_nodes=10))
    assert res.n_kept_nodes == 4
    assert res.indices.size == 3  # fewer than asked: 4 nodes, one is the source


def test_empty_and_single_point_clouds() -> None:
    res = geodesic_extrema(np.zeros((0, 3)), np.zeros(0, dtype=np.int64), (144, 176))
    assert res.n == 0 and res.points_w.shape == (0, 3) and res.source == -1
    assert res.n_kept_nodes == 0 and res.n_components == 0
    res = geodesic_extrema(np.zeros((0, 3)), np.zeros(0, dtype=np.int64), (4, 4), variant="restart")
    assert res.n == 0
    res = geodesic_extrema(np.array([[0.0, 1.0, -3.0]]), np.array([7]), (4, 4))
    assert res.n == 0 and res.source == 0 and res.n_kept_nodes == 1


# --------------------------------------------------------------------------- Dijkstra


@pytest.mark.parametrize("variant", ["incremental", "restart"])
def test_distances_equal_scipy_multi_source_after_each_extremum(variant: Variant) -> None:
    rng = np.random.default_rng(3)
    pts, pix = _grid_cloud(rng, 24, 32, 0.25)
    prm = _params(edge_threshold_m=0.03, min_component_nodes=5)
    eg = prepare_graph(pts, pix, (24, 32), prm)
    assert eg.n_kept_components > 2  # several bridges in use
    idx, geo, _, _, hist = extrema_on_graph(
        eg.graph, eg.source, 20, variant=variant, return_distances=True
    )
    assert hist is not None and idx.size == 20
    m = _csr(eg.graph)
    for k in range(20):
        src = [eg.source, *idx[:k].tolist()]
        ref = dijkstra(m, directed=False, indices=src, min_only=True)
        assert np.array_equal(np.isinf(ref), np.isinf(hist[k]))
        fin = np.isfinite(ref)
        np.testing.assert_allclose(hist[k][fin], ref[fin], rtol=1e-12, atol=0)
        assert geo[k] == hist[k][idx[k]] == np.max(hist[k][fin])
    # dropped nodes stay unreachable
    assert np.all(np.isinf(hist[:, ~eg.kept]))
    assert np.all(np.isfinite(hist[:, eg.kept]))


def test_incremental_and_restart_agree_exactly_and_incremental_visits_fewer() -> None:
    rng = np.random.default_rng(11)
    pts, pix = _grid_cloud(rng, 40, 50, 0.15)
    prm = _params(edge_threshold_m=0.035, min_component_nodes=5)
    eg = prepare_graph(pts, pix, (40, 50), prm)
    inc = extrema_on_graph(eg.graph, eg.source, 20, variant="incremental", return_distances=True)
    rst = extrema_on_graph(eg.graph, eg.source, 20, variant="restart", return_distances=True)
    assert np.array_equal(inc[0], rst[0])
    assert np.array_equal(inc[1], rst[1])
    assert inc[4] is not None and rst[4] is not None
    assert np.array_equal(inc[4], rst[4])  # same distance arrays, to the bit
    assert np.all(rst[2] == eg.n_kept_nodes)  # every restart pass settles every node
    assert inc[2][0] == eg.n_kept_nodes
    assert np.all(inc[2][1:] < rst[2][1:])
    assert np.all(np.diff(inc[1]) <= 0)  # the extrema get nearer


@settings(max_examples=40, deadline=None)
@given(
    h=st.integers(1, 7),
    w=st.integers(1, 7),
    seed=st.integers(0, 2**31 - 1),
    threshold=st.floats(0.012, 0.2),
    n_src=st.integers(1, 4),
)
def test_geodesic_distance_is_at_least_the_straight_line_distance(
    h: int, w: int, seed: int, threshold: float, n_src: int
) -> None:
    rng = np.random.default_rng(seed)
    pts, pix = _grid_cloud(rng, h, w, 0.2)
    if pts.shape[0] == 0:
        return
    g = build_graph(pts, pix, (h, w), threshold)
    src = rng.choice(pts.shape[0], size=min(n_src, pts.shape[0]), replace=False)
    d = geodesic_distances(g, src)
    euclid = np.linalg.norm(pts[:, None, :] - pts[None, src, :], axis=-1).min(axis=1)
    fin = np.isfinite(d)
    assert np.all(d[src] == 0.0)
    assert np.all(d[fin] >= euclid[fin] * (1 - 1e-12))
    # and the incremental extrema: their distance is at least that to the nearest source
    eg = prepare_graph(pts, pix, (h, w), _params(edge_threshold_m=threshold))
    idx, geo, _, _, _ = extrema_on_graph(eg.graph, eg.source, 5)
    for k in range(idx.size):
        s = [eg.source, *idx[:k].tolist()]
        e = float(np.linalg.norm(pts[s] - pts[idx[k]], axis=1).min())
        assert geo[k] >= e * (1 - 1e-12)


# --------------------------------------------------------------------------- the body


def _render_t_pose(camera: Camera) -> tuple[FloatArray, IntArray, FloatArray]:
    """Cloud (W), pixel indices and end-effector vertices (W) of the T-pose 3 m away."""
    sk = default_skeleton()
    mesh = build_mesh(sk)
    verts = skin(np.zeros(N_DOF), sk, mesh)  # body frame: Y up, facing +Z
    mid = 0.5 * (verts[:, 1].min() + verts[:, 1].max())
    pose = CameraPose.from_look_at((0.0, mid, 3.0), (0.0, mid, 0.0))
    vc = pose.to_camera(verts)
    z, _ = rasterize(vc, mesh.faces, camera)
    mask = np.isfinite(z)
    pts_cam = z[..., None] * ray_directions(camera)  # z depth times (x/z, y/z, 1)
    ee_w = cam_to_world(vc[end_effector_vertices(mesh)])
    return cam_to_world(pts_cam[mask]), np.flatnonzero(mask), ee_w


@pytest.fixture(scope="module")
def t_pose_full() -> tuple[FloatArray, IntArray, FloatArray]:
    return _render_t_pose(camera_profile("sr4000"))


@pytest.fixture(scope="module")
def t_pose_half() -> tuple[FloatArray, IntArray, FloatArray]:
    return _render_t_pose(camera_profile("sr4000").scaled(0.5))


@pytest.mark.parametrize("which", ["full", "half"])
def test_first_five_extrema_of_the_t_pose_are_hands_feet_head(
    which: str, request: pytest.FixtureRequest
) -> None:
    cloud, pix, ee_w = request.getfixturevalue(f"t_pose_{which}")
    cam = camera_profile("sr4000") if which == "full" else camera_profile("sr4000").scaled(0.5)
    res = geodesic_extrema(cloud, pix, cam.shape, ExtremaParams())
    assert res.n == 20 and res.n_kept_nodes == cloud.shape[0]
    first5 = res.points_w[:5]
    # The reference of each end effector is the visible surface point nearest its vertex
    # (all of them on a tie: the body is symmetric).  The vertex itself can lie 3-7 cm
    # behind the visible surface: the head-top pole is inside the head's outline.
    to_v = np.linalg.norm(cloud[:, None, :] - ee_w[None, :, :], axis=-1)  # (N, 5)
    nearest = to_v <= to_v.min(axis=0) + 1e-3
    d = np.linalg.norm(first5[:, None, :] - cloud[None, :, :], axis=-1)  # (5, N)
    cost = np.stack([d[:, nearest[:, j]].min(axis=1) for j in range(5)], axis=1)
    rows, cols = linear_sum_assignment(cost)
    assert sorted(cols.tolist()) == [0, 1, 2, 3, 4]
    assert cost[rows, cols].max() < 0.05  # about 3 cm at most here
    # hands first (farthest from the chest), then feet, then the head
    order = cols[np.argsort(rows)]
    assert set(order[:2].tolist()) == {0, 1} and set(order[2:4].tolist()) == {2, 3}
    assert order[4] == 4


def test_incremental_visits_at_least_5x_fewer_on_the_body(
    t_pose_full: tuple[FloatArray, IntArray, FloatArray],
) -> None:
    cloud, pix, _ = t_pose_full
    shape = camera_profile("sr4000").shape
    inc = geodesic_extrema(cloud, pix, shape, ExtremaParams())
    rst = geodesic_extrema(cloud, pix, shape, ExtremaParams(), variant="restart")
    assert np.array_equal(inc.indices, rst.indices)
    assert np.array_equal(inc.geodesic_m, rst.geodesic_m)
    ratio = rst.visits.sum() / inc.visits.sum()
    assert ratio >= 5.0  # about 7.9 here
    assert np.all(inc.seconds >= 0) and inc.graph_seconds >= 0


def test_cost_per_n_helper(t_pose_half: tuple[FloatArray, IntArray, FloatArray]) -> None:
    cloud, pix, _ = t_pose_half
    shape = camera_profile("sr4000").scaled(0.5).shape
    cost = extrema_cost_per_n(cloud, pix, shape, ExtremaParams(), repeats=2)
    assert cost["n"] == list(range(1, 21))
    assert cost["same_extrema"]
    assert cost["restart_visits"] == [cloud.shape[0]] * 20
    res = geodesic_extrema(cloud, pix, shape, ExtremaParams())
    assert cost["incremental_visits"] == res.visits.tolist()
    assert cost["visits_ratio"] == pytest.approx(20 * cloud.shape[0] / res.visits.sum())
    assert len(cost["incremental_ms"]) == len(cost["restart_ms"]) == 20
    assert all(t > 0 for t in cost["incremental_ms"] + cost["restart_ms"])
    assert cost["graph_ms"] > 0 and cost["components_ms"] > 0
