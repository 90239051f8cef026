"""The generated body mesh: topology, closed outward parts, dimensions, weights, preview."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from posetrack.body.mesh import (
    GIRTH_TABLE_M,
    N_INFLUENCES,
    PART_NAMES,
    PART_TOPOLOGY,
    BodyMesh,
    build_mesh,
)
from posetrack.body.preview import render_preview
from posetrack.body.skeleton import JOINT_INDEX, PARENTS, BodyShape, Skeleton, default_skeleton

J = JOINT_INDEX
SHAPES = (
    BodyShape(),
    BodyShape(height_scale=1.1, girth_scale=0.9),
    BodyShape(leg_length=1.1),
)


@pytest.fixture(scope="module", params=SHAPES, ids=["default", "tall-thin", "long-legs"])
def mesh(request: pytest.FixtureRequest) -> BodyMesh:
    return build_mesh(default_skeleton(request.param))


@pytest.fixture(scope="module")
def default_mesh() -> BodyMesh:
    return build_mesh(default_skeleton())


def _signed_volume(v: np.ndarray, f: np.ndarray) -> float:
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def _point_segment_distance(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(((x - a) @ ab) / max(float(ab @ ab), 1e-30), 0.0, 1.0)
    out: np.ndarray = np.linalg.norm(x - (a + t[:, None] * ab), axis=1)
    return out


def test_vertex_count_and_face_indices(mesh: BodyMesh) -> None:
    assert 1100 <= mesh.n_vertices <= 1250
    assert mesh.rest_vertices_m.shape == (mesh.n_vertices, 3)
    assert mesh.faces.dtype == np.int32 and mesh.faces.shape[1] == 3
    assert mesh.faces.min() == 0 and mesh.faces.max() == mesh.n_vertices - 1
    # every vertex is used, no degenerate triangle
    assert np.unique(mesh.faces).size == mesh.n_vertices
    assert np.all(mesh.faces[:, 0] != mesh.faces[:, 1])
    assert np.all(mesh.faces[:, 1] != mesh.faces[:, 2])
    assert np.all(mesh.faces[:, 0] != mesh.faces[:, 2])
    # one closed tube per part: T = 2 (V - 2 P)
    assert mesh.n_faces == 2 * (mesh.n_vertices - 2 * len(PART_NAMES))
    assert [p.name for p in mesh.parts] == list(PART_NAMES)
    assert np.bincount(mesh.part_of_vertex).tolist() == [p.n_vertices for p in mesh.parts]


def test_every_part_closed_and_outward(mesh: BodyMesh) -> None:
    v = mesh.rest_vertices_m
    for name in PART_NAMES:
        f = mesh.part_faces(name)
        verts = mesh.part_vertices(name)
        assert np.isin(f, verts).all(), name  # faces stay inside their part
        directed = Counter(
            (int(a), int(b))
            for tri in f
            for a, b in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0]))
        )
        # closed and consistently oriented: each directed edge once, its reverse once
        assert max(directed.values()) == 1, name
        assert all((b, a) in directed for a, b in directed), name
        undirected = Counter(tuple(sorted(e)) for e in directed)
        assert set(undirected.values()) == {2}, name
        vol = _signed_volume(v, f)
        assert vol > 0.0, name
        # no degenerate (zero-area) triangle
        n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        assert np.all(np.linalg.norm(n, axis=1) > 1e-10), name


def test_torso_volume_is_plausible(default_mesh: BodyMesh) -> None:
    # a 1.63 m model: torso about 25-40 litres, each thigh 5-9 litres
    v = default_mesh.rest_vertices_m
    torso = _signed_volume(v, default_mesh.part_faces("torso"))
    thigh = _signed_volume(v, default_mesh.part_faces("left_thigh"))
    assert 0.025 < torso < 0.040
    assert 0.005 < thigh < 0.009


def test_height_matches_skeleton(mesh: BodyMesh) -> None:
    v = mesh.rest_vertices_m
    h = float(v[:, 1].max() - v[:, 1].min())
    assert h == pytest.approx(mesh.skeleton.height_m(), rel=0.02)
    # the top of the head is the head joint; the sole lies just below the toe tip
    rest = mesh.skeleton.rest_joints()
    assert v[:, 1].max() == pytest.approx(rest[J["head"], 1], abs=1e-12)
    assert rest[J["left_foot"], 1] - 0.02 < v[:, 1].min() < rest[J["left_foot"], 1]


def test_tips_sit_on_their_joints(mesh: BodyMesh) -> None:
    v = mesh.rest_vertices_m
    rest = mesh.skeleton.rest_joints()
    for part, joint in (
        ("left_hand", "left_hand"),
        ("right_hand", "right_hand"),
        ("left_foot", "left_foot"),
        ("right_foot", "right_foot"),
        ("head", "head"),
    ):
        np.testing.assert_allclose(v[mesh.part(part).end_pole], rest[J[joint]], atol=1e-12)


def test_cross_sections_follow_the_girth_table() -> None:
    # first body ring of the left thigh at the hip, phi = 0 along +X: r1 = 0.080 m x g
    for g in (1.0, 0.8):
        m = build_mesh(default_skeleton(), girth_scale=g)
        thigh = m.part("left_thigh")
        hip = m.skeleton.rest_joints()[J["left_hip"]]
        np.testing.assert_allclose(
            m.rest_vertices_m[thigh.ring_vertex(1, 0)],
            hip + np.array([0.080 * g, 0.0, 0.0]),
            atol=1e-12,
        )
        # phi = 90 degrees: along e2 = +Z, r2 = 0.085 m x g
        np.testing.assert_allclose(
            m.rest_vertices_m[thigh.ring_vertex(1, 3)],
            hip + np.array([0.0, 0.0, 0.085 * g]),
            atol=1e-12,
        )
    # the torso is wider than deep at every body ring
    for _, depth, width in GIRTH_TABLE_M["torso"]:
        assert width > depth


def test_default_girth_scale_comes_from_the_shape() -> None:
    shape = BodyShape(height_scale=1.2, girth_scale=0.75)
    sk = default_skeleton(shape)
    m = build_mesh(sk)
    assert m.girth_scale == pytest.approx(0.9)
    again = build_mesh(sk, girth_scale=1.2 * 0.75)
    np.testing.assert_array_equal(m.rest_vertices_m, again.rest_vertices_m)
    # a measured skeleton (default shape) gets the table's girths
    measured = Skeleton(sk.bone_lengths_m)
    assert build_mesh(measured).girth_scale == 1.0
    with pytest.raises(ValueError, match="girth_scale"):
        build_mesh(sk, girth_scale=0.0)
    with pytest.raises(ValueError, match="girth_scale"):
        build_mesh(sk, girth_scale=float("nan"))


def test_same_topology_for_every_shape() -> None:
    meshes = [build_mesh(default_skeleton(s)) for s in SHAPES]
    ref = meshes[0]
    for m in meshes[1:]:
        np.testing.assert_array_equal(m.faces, ref.faces)
        np.testing.assert_array_equal(m.part_of_vertex, ref.part_of_vertex)
        np.testing.assert_array_equal(m.bone_ids, ref.bone_ids)
        np.testing.assert_array_equal(m.bone_weights, ref.bone_weights)
        assert m.parts == ref.parts
        assert not np.allclose(m.rest_vertices_m, ref.rest_vertices_m)


def test_left_and_right_are_mirror_images(default_mesh: BodyMesh) -> None:
    v = default_mesh.rest_vertices_m
    for limb in ("upper_arm", "forearm", "hand", "thigh", "shin", "foot"):
        left = v[default_mesh.part_vertices(f"left_{limb}")] * [-1.0, 1.0, 1.0]
        right = v[default_mesh.part_vertices(f"right_{limb}")]
        d = np.linalg.norm(left[:, None, :] - right[None, :, :], axis=2).min(axis=1)
        assert d.max() < 1e-12, limb


def test_weights_are_convex_and_local(mesh: BodyMesh) -> None:
    assert mesh.bone_ids.shape == mesh.bone_weights.shape == (mesh.n_vertices, N_INFLUENCES)
    assert N_INFLUENCES <= 4
    assert np.all(mesh.bone_weights >= 0.0)
    np.testing.assert_allclose(mesh.bone_weights.sum(axis=1), 1.0, atol=1e-12)
    assert np.all(np.diff(mesh.bone_weights, axis=1) <= 0.0)  # largest first
    assert mesh.bone_ids.min() >= 0 and mesh.bone_ids.max() < 20
    # every vertex is near the bone that moves it most: within 1.25 x the part's
    # largest cross-section radius of that bone's rest segment (the root's "segment" is
    # the pelvis, hip to hip, which moves with it rigidly)
    rest = mesh.skeleton.rest_joints()
    v = mesh.rest_vertices_m
    top = mesh.bone_ids[:, 0]
    for bone in np.unique(top):
        sel = np.flatnonzero(top == bone)
        if bone == 0:
            a, b = rest[J["right_hip"]], rest[J["left_hip"]]
        else:
            a, b = rest[PARENTS[bone]], rest[bone]
        d = _point_segment_distance(v[sel], a, b)
        limit = 1.25 * mesh.part_radius_m[mesh.part_of_vertex[sel]] + 0.005
        assert np.all(d <= limit), (bone, float((d - limit).max()))


def test_part_radius_matches_the_table(default_mesh: BodyMesh) -> None:
    for topo in PART_TOPOLOGY:
        r = default_mesh.part_radius_m[PART_NAMES.index(topo.name)]
        if topo.kind == "tube":
            big = max(max(row[1], row[2]) for row in GIRTH_TABLE_M[topo.girth])
            assert 0.9 * big <= r <= big + 1e-12, topo.name
    # the foot's rings are shifted down to a flat sole, so they reach further from the bone
    foot = default_mesh.part_radius_m[PART_NAMES.index("left_foot")]
    assert 0.047 < foot < 0.07


def test_weights_blend_smoothly_across_joints(default_mesh: BodyMesh) -> None:
    w = default_mesh.dense_weights()
    for part, own, child in (
        ("left_upper_arm", J["left_elbow"], J["left_wrist"]),
        ("left_forearm", J["left_wrist"], J["left_hand"]),
        ("right_thigh", J["right_knee"], J["right_ankle"]),
        ("left_shin", J["left_ankle"], J["left_foot"]),
    ):
        lay = default_mesh.part(part)
        ring = lay.nearest_ring(1.0)
        assert lay.ring_u[ring] == pytest.approx(1.0)
        ids = [lay.ring_vertex(ring, i) for i in range(lay.n_around)]
        # 50/50 at the distal joint, the child's share rising with u, no jumps
        np.testing.assert_allclose(w[ids, child], 0.5, atol=1e-12)
        np.testing.assert_allclose(w[ids, own], 0.5, atol=1e-12)
        share = [w[lay.ring_vertex(k, 0), child] for k in range(lay.n_rings)]
        assert np.all(np.diff(share) >= 0.0)
        assert share[0] == 0.0 and share[-1] > 0.5
        # the middle of the segment is rigid
        mid = lay.nearest_ring(0.5)
        assert w[lay.ring_vertex(mid, 0), own] == 1.0
    # the same joint seen from the child part: the elbow ring of the forearm is 50/50 too
    fore = default_mesh.part("left_forearm")
    k = fore.nearest_ring(0.0)
    assert w[fore.ring_vertex(k, 0), J["left_elbow"]] == pytest.approx(0.5)


def test_foot_sole_is_flat(default_mesh: BodyMesh) -> None:
    v = default_mesh.rest_vertices_m
    foot = default_mesh.part("left_foot")
    topo = PART_TOPOLOGY[PART_NAMES.index("left_foot")]
    body = range(topo.n_cap_start, topo.n_cap_start + topo.n_body)
    lows = [min(v[foot.ring_vertex(k, i), 1] for i in range(foot.n_around)) for k in body]
    np.testing.assert_allclose(lows, lows[0], atol=1e-12)
    assert lows[0] == pytest.approx(v[:, 1].min(), abs=1e-12)


def test_render_preview_writes_a_png(tmp_path: Path, default_mesh: BodyMesh) -> None:
    out = tmp_path / "p.png"
    got = render_preview(
        default_mesh.rest_vertices_m,
        default_mesh.faces,
        out,
        joints=default_mesh.skeleton.rest_joints(),
        title="rest",
    )
    assert got == out
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert [p.name for p in tmp_path.iterdir()] == ["p.png"]  # no temporary file left
    with pytest.raises(ValueError):
        render_preview(default_mesh.rest_vertices_m[:, :2], default_mesh.faces, out)
