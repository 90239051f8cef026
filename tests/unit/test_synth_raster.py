"""The z-buffer rasteriser: exact plane depths, extents, near plane, occlusion, the body."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from posetrack.body.mesh import PART_INDEX, build_mesh
from posetrack.body.skeleton import N_DOF, default_skeleton
from posetrack.body.skinning import skin
from posetrack.camera import Camera, camera_profile, ray_directions
from posetrack.raster import DEFAULT_NEAR_M, rasterize, zbuffer_to_depth

SR4000 = camera_profile("sr4000")
QUAD = np.array([[0, 1, 2], [0, 2, 3]])


def _square(half: float, z: float, cx: float = 0.0, cy: float = 0.0) -> np.ndarray:
    return np.array(
        [
            [cx - half, cy - half, z],
            [cx + half, cy - half, z],
            [cx + half, cy + half, z],
            [cx - half, cy + half, z],
        ]
    )


def _pixel_grid(camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    u, v = np.meshgrid(np.arange(camera.width, dtype=float), np.arange(camera.height, dtype=float))
    return u, v


@pytest.mark.parametrize("name", ["sr4000", "camcube2", "kinect1"])
def test_fronto_parallel_square_reads_its_distance_in_both_kinds(name: str) -> None:
    cam = camera_profile(name)
    z, tri = rasterize(_square(0.6, 2.5), QUAD, cam)
    covered = np.isfinite(z)
    assert covered.sum() > 100
    assert np.all((tri >= 0) == covered)
    assert np.abs(z[covered] - 2.5).max() < 1e-9
    kz = zbuffer_to_depth(z, cam, kind="z")
    kr = zbuffer_to_depth(z, cam, kind="radial")
    norm = np.linalg.norm(ray_directions(cam), axis=-1)
    assert np.abs(kz[covered] - 2.5).max() < 1e-9
    assert np.abs(kr[covered] - 2.5 * norm[covered]).max() < 1e-9
    assert np.all(kz[~covered] == 0) and np.all(kr[~covered] == 0)
    default = zbuffer_to_depth(z, cam)
    np.testing.assert_array_equal(default, kr if cam.depth_kind == "radial" else kz)


def test_tilted_plane_gives_the_ray_plane_depth_at_every_pixel() -> None:
    # the plane z = 3 + 0.5 x - 0.3 y, i.e. n . p = 3 with n = (-0.5, 0.3, 1)
    n = np.array([-0.5, 0.3, 1.0])
    xy = np.array([[-3.0, -3.0], [3.0, -3.0], [3.0, 3.0], [-3.0, 3.0]])
    verts = np.column_stack([xy, 3.0 + 0.5 * xy[:, 0] - 0.3 * xy[:, 1]])
    for cam in (SR4000, camera_profile("kinect1")):
        z, tri = rasterize(verts, QUAD, cam)
        assert np.isfinite(z).all(), "the plane fills the whole field of view"
        expected = 3.0 / (ray_directions(cam) @ n)
        assert np.abs(z - expected).max() < 1e-9
        # the 3-D points lie on the plane
        pts = ray_directions(cam) * z[..., None]
        assert np.abs(pts @ n - 3.0).max() < 1e-9
        assert set(np.unique(tri)) == {0, 1}


@pytest.mark.parametrize(("half", "depth"), [(0.5, 2.5), (0.23, 1.7), (1.1, 6.3)])
def test_square_covers_the_pixel_extent_of_the_intrinsics(half: float, depth: float) -> None:
    cam = SR4000
    z, _ = rasterize(_square(half, depth), QUAD, cam)
    covered = np.isfinite(z)
    u, v = _pixel_grid(cam)
    au = cam.fx * half / depth  # half-width in pixels
    av = cam.fy * half / depth
    du, dv = np.abs(u - cam.cx), np.abs(v - cam.cy)
    # nothing outside the predicted extent (1 pixel of tolerance at the boundary) ...
    assert not np.any(covered & ((du > au + 1) | (dv > av + 1)))
    # ... and everything inside it
    assert np.all(covered[(du <= au - 1) & (dv <= av - 1)])
    # the count: the lattice points of the rectangle, and the area within the boundary
    n_cols = np.count_nonzero(np.abs(np.arange(cam.width) - cam.cx) <= au)
    n_rows = np.count_nonzero(np.abs(np.arange(cam.height) - cam.cy) <= av)
    assert covered.sum() == n_cols * n_rows
    area = (2 * au) * (2 * av)
    assert abs(covered.sum() - area) <= 2 * (2 * au + 2 * av) + 4


def test_off_centre_square_is_where_projection_puts_it() -> None:
    cam = camera_profile("kinect1")
    z, _ = rasterize(_square(0.2, 2.0, cx=0.5, cy=-0.3), QUAD, cam)
    rows, cols = np.nonzero(np.isfinite(z))
    u_lo = cam.fx * 0.3 / 2.0 + cam.cx
    u_hi = cam.fx * 0.7 / 2.0 + cam.cx
    v_lo = cam.fy * -0.5 / 2.0 + cam.cy
    v_hi = cam.fy * -0.1 / 2.0 + cam.cy
    assert cols.min() == math.ceil(u_lo) and cols.max() == math.floor(u_hi)
    assert rows.min() == math.ceil(v_lo) and rows.max() == math.floor(v_hi)


def test_triangle_behind_the_camera_renders_nothing() -> None:
    verts = np.array([[-1.0, -1.0, -2.0], [1.0, -1.0, -2.0], [0.0, 1.0, -2.0]])
    z, tri = rasterize(verts, np.array([[0, 1, 2]]), SR4000)
    assert np.all(np.isinf(z)) and np.all(tri == -1)
    # also wholly inside the near distance
    z, _ = rasterize(verts * np.array([1, 1, -0.01]), np.array([[0, 1, 2]]), SR4000)
    assert np.all(np.isinf(z))


@pytest.mark.parametrize("z_back", [-1.0, 0.0, DEFAULT_NEAR_M])
def test_triangle_straddling_the_near_plane_is_clipped(z_back: float) -> None:
    # a long sliver from behind the camera to 3 m, slanted so that it crosses the view
    verts = np.array([[-0.2, 0.4, z_back], [0.2, 0.4, z_back], [0.0, 0.4, 3.0]])
    z, tri = rasterize(verts, np.array([[0, 1, 2]]), SR4000)
    covered = np.isfinite(z)
    assert covered.sum() > 20
    assert z[covered].min() >= DEFAULT_NEAR_M
    assert z[covered].max() <= 3.0 + 1e-9
    # the depth is the plane's: y = 0.4 everywhere on it
    pts = ray_directions(SR4000)[covered] * z[covered][:, None]
    assert np.abs(pts[:, 1] - 0.4).max() < 1e-9
    assert np.all(tri[covered] == 0)


def test_near_plane_clip_keeps_the_visible_part_of_a_floor() -> None:
    # a huge floor under the camera (1 m below), reaching behind it: every pixel below
    # the horizon sees it at z = 1 / ((v - cy) / fy)
    cam = SR4000
    verts = np.array([[-50.0, 1.0, -50.0], [50.0, 1.0, -50.0], [50.0, 1.0, 50.0], [-50, 1, 50.0]])
    z, _ = rasterize(verts, QUAD, cam)
    _, v = _pixel_grid(cam)
    slope = (v - cam.cy) / cam.fy
    expected = np.where(slope > 0, 1.0 / np.where(slope > 0, slope, 1.0), np.inf)
    expected[expected > 50.0] = np.inf  # the finite floor ends at z = 50 m
    assert np.array_equal(np.isfinite(z), np.isfinite(expected))
    fin = np.isfinite(z)
    assert np.abs(z[fin] - expected[fin]).max() < 1e-9


@pytest.mark.parametrize("order", [(0, 1), (1, 0)])
def test_nearer_of_two_overlapping_triangles_wins(order: tuple[int, int]) -> None:
    near_sq = _square(0.4, 2.0, cx=-0.1)
    far_sq = _square(0.4, 3.0, cx=0.1)
    squares = [near_sq, far_sq]
    verts = np.concatenate([squares[order[0]], squares[order[1]]])
    faces = np.concatenate([QUAD, QUAD + 4])
    z, tri = rasterize(verts, faces, SR4000)
    z_near, _ = rasterize(near_sq, QUAD, SR4000)
    z_far, _ = rasterize(far_sq, QUAD, SR4000)
    np.testing.assert_array_equal(z, np.minimum(z_near, z_far))
    near_faces = {0, 1} if order[0] == 0 else {2, 3}
    assert set(np.unique(tri[z == 2.0])) <= near_faces
    assert np.any(np.isfinite(z_near) & np.isfinite(z_far))  # they do overlap


def test_both_windings_render_the_same() -> None:
    verts = _square(0.5, 2.0)
    z1, t1 = rasterize(verts, QUAD, SR4000)
    z2, t2 = rasterize(verts, QUAD[:, ::-1], SR4000)
    np.testing.assert_array_equal(z1, z2)
    np.testing.assert_array_equal(t1, t2)


def test_zbuf_argument_composites_and_is_not_modified() -> None:
    bg = np.full(SR4000.shape, 3.0)
    bg[:, :20] = np.inf
    keep = bg.copy()
    z, tri = rasterize(_square(0.5, 2.0), QUAD, SR4000, zbuf=bg)
    np.testing.assert_array_equal(bg, keep)
    alone, _ = rasterize(_square(0.5, 2.0), QUAD, SR4000)
    np.testing.assert_array_equal(z, np.minimum(alone, bg))
    assert np.all((tri >= 0) == np.isfinite(alone))
    # a square behind the background is hidden
    z2, tri2 = rasterize(_square(0.5, 4.0), QUAD, SR4000, zbuf=bg)
    assert np.all(tri2[:, 20:] == -1)
    np.testing.assert_array_equal(z2[:, 20:], bg[:, 20:])


def test_degenerate_and_non_finite_triangles_are_skipped() -> None:
    verts = np.array(
        [[0.0, 0.0, 2.0], [0.5, 0.0, 2.0], [1.0, 0.0, 2.0], [0.0, 0.0, 0.0], [0.0, np.nan, 1.0]]
    )
    faces = np.array([[0, 1, 2], [0, 3, 1], [0, 1, 4], [0, 0, 0]])
    z, tri = rasterize(verts, faces, SR4000)
    assert np.all(np.isinf(z)) and np.all(tri == -1)
    z, _ = rasterize(np.zeros((0, 3)), np.zeros((0, 3), dtype=int), SR4000)
    assert np.all(np.isinf(z))


def test_bad_input_raises() -> None:
    with pytest.raises(ValueError, match="shape"):
        rasterize(np.zeros((3, 2)), np.array([[0, 1, 2]]), SR4000)
    with pytest.raises(ValueError, match="face indices"):
        rasterize(np.zeros((3, 3)), np.array([[0, 1, 3]]), SR4000)
    with pytest.raises(ValueError, match="zbuf"):
        rasterize(np.zeros((3, 3)), np.array([[0, 1, 2]]), SR4000, zbuf=np.zeros((2, 2)))
    with pytest.raises(ValueError, match="near_m"):
        rasterize(np.zeros((3, 3)), np.array([[0, 1, 2]]), SR4000, near_m=0.0)


def test_max_range_turns_far_pixels_into_no_return() -> None:
    z, _ = rasterize(_square(3.0, 5.0), QUAD, SR4000)
    d = zbuffer_to_depth(z, SR4000, max_range_m=5.2)
    radial = 5.0 * np.linalg.norm(ray_directions(SR4000), axis=-1)
    np.testing.assert_array_equal(d == 0, radial > 5.2)
    assert (d == 0).any() and (d > 0).any()


# ----------------------------------------------------------------------------- the body
SKELETON = default_skeleton()
MESH = build_mesh(SKELETON)


def _body_in_camera(distance_m: float) -> np.ndarray:
    """The rest-pose body facing the camera, vertically centred on the optical axis."""
    v = skin(np.zeros(N_DOF), SKELETON, MESH)
    # body frame (Y up, facing +Z, left = +X) -> camera (y down, z forward): a half turn
    # about x, so the body faces the camera (-z) and its left is on the image's right
    v = v * np.array([1.0, -1.0, -1.0])
    v[:, 1] -= 0.5 * (v[:, 1].min() + v[:, 1].max())
    v[:, 2] += distance_m
    return v


def _reference_coverage(uv: np.ndarray, faces: np.ndarray, camera: Camera) -> np.ndarray:
    """Pixel centres inside any projected triangle (plain NumPy, inclusive edges)."""
    out = np.zeros(camera.shape, dtype=bool)
    for face in faces:
        t = uv[face]  # (3, 2)
        lo = np.maximum(np.ceil(t.min(axis=0)), 0).astype(int)
        hi = np.minimum(np.floor(t.max(axis=0)), [camera.width - 1, camera.height - 1])
        hi = hi.astype(int)
        if np.any(lo > hi):
            continue
        u, v = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
        cross = [
            (t[j, 0] - t[i, 0]) * (v - t[i, 1]) - (t[j, 1] - t[i, 1]) * (u - t[i, 0])
            for i, j in ((0, 1), (1, 2), (2, 0))
        ]
        inside = (np.stack(cross) >= 0).all(axis=0) | (np.stack(cross) <= 0).all(axis=0)
        out[v[inside], u[inside]] = True
    return out


def test_body_renders_a_person_sized_silhouette_with_the_head_on_top() -> None:
    cam = SR4000
    verts = _body_in_camera(3.0)
    z, tri = rasterize(verts, MESH.faces, cam)
    covered = np.isfinite(z)
    uv = np.column_stack(
        [cam.fx * verts[:, 0] / verts[:, 2] + cam.cx, cam.fy * verts[:, 1] / verts[:, 2] + cam.cy]
    )
    # the union of the projected triangles, computed independently
    ref = _reference_coverage(uv, MESH.faces, cam)
    assert np.count_nonzero(covered != ref) <= 0.005 * ref.sum()
    # a closed surface's silhouette is at most its front-facing projected area
    a, b, c = (uv[MESH.faces[:, k]] for k in range(3))
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    front = 0.25 * np.abs(area2).sum()  # half the total, as much faces away
    assert 0.6 * front < covered.sum() < front + 200
    # person-sized: height and arm span as the intrinsics predict at 3 m
    rows, cols = np.nonzero(covered)
    height_m = verts[:, 1].max() - verts[:, 1].min()
    span_m = verts[:, 0].max() - verts[:, 0].min()
    assert abs((rows.max() - rows.min() + 1) - cam.fy * height_m / 3.0) <= 4
    assert abs((cols.max() - cols.min() + 1) - cam.fx * span_m / 3.0) <= 4
    assert 1.5 < height_m < 2.0
    # the top row of the silhouette is the head, the bottom row the feet
    top = tri[rows.min()][covered[rows.min()]]
    assert np.all(MESH.part_of_face[top] == PART_INDEX["head"])
    bottom = set(MESH.part_of_face[tri[rows.max()][covered[rows.max()]]])
    assert bottom <= {PART_INDEX["left_foot"], PART_INDEX["right_foot"]}
    # the front of the body, between its nearest and farthest vertex
    assert verts[:, 2].min() - 1e-9 <= z[covered].min()
    assert z[covered].max() <= verts[:, 2].max()
    # the actor's left hand (+X in the body) is on the image's right
    lh = MESH.part_of_face[tri[covered]] == PART_INDEX["left_hand"]
    assert cols[lh].min() > cam.cx


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 40))
def test_rendering_is_invariant_to_the_order_of_triangles(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    cam = Camera(40, 30, 35.0, 35.0, 19.5, 14.5, 30.0, "z")
    centres = rng.uniform([-1, -1, 0.5], [1, 1, 4], size=(n, 1, 3))
    verts = (centres + rng.normal(scale=0.4, size=(n, 3, 3))).reshape(-1, 3)
    faces = np.arange(3 * n).reshape(n, 3)
    perm = rng.permutation(n)
    flip = rng.random(n) < 0.5
    faces2 = faces[perm]
    faces2[flip] = faces2[flip][:, ::-1]
    z1, t1 = rasterize(verts, faces, cam)
    z2, t2 = rasterize(verts, faces2, cam)
    np.testing.assert_array_equal(z1, z2)
    # the triangle seen is the same one, except where two triangles tie in depth
    t2_orig = np.where(t2 >= 0, perm[np.maximum(t2, 0)], -1)
    assert np.array_equal(t1 == -1, t2_orig == -1)
    diff = t1 != t2_orig
    if diff.any():
        each = np.stack([rasterize(verts, faces[i : i + 1], cam)[0] for i in range(n)])
        rows, cols = np.nonzero(diff)
        np.testing.assert_array_equal(each[t1[diff], rows, cols], each[t2_orig[diff], rows, cols])
