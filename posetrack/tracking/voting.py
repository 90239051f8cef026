"""Hypothesis voting by two sparse Hausdorff distances (paper §3.4, eqs. 4–6).

``d(M_χ → M_I)`` (eq. 4): the mean, over the correspondence vertices C_χ of a posed
model, of the distance to the nearest cloud point: how well the data explains the mesh.
``d(M_I → M_χ)`` (eq. 5): the mean, over the first 20 geodesic extrema, of the distance
to the nearest vertex of the posed mesh: how well the mesh explains the data, weighted
towards the limbs, which is where the extrema lie.  The hypothesis with the smaller sum
wins (eq. 6).

Beyond the paper, an :class:`OcclusionMap` of the frame says which points lie behind the
observed surface; eq. 4 given one counts those vertices as explained (distance 0, still
in the mean), since the camera cannot see them (the tracker's ``vote_occlusion``).
:func:`data_to_mesh` is the dense counterpart of eq. 5: how far a few hundred sampled
cloud points lie from the posed mesh (capped), which charges a pose for the data it leaves
unexplained, such as an arm's points when the model's arm hangs at the side (the tracker's
``vote_data_weight``).

The tracker scores a pose with :func:`hypothesis_terms`: eq. 4, eq. 5 and the data term
in one compiled pass over the frame's :class:`~posetrack.tracking.cloudgrid.CloudGrid`,
equal to the bit to the sum of the functions above (numpy's pairwise summation is
reproduced for the means), 1.27× cheaper than calling them one by one (most of a
score is the data term's search).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba
import numpy as np
from numpy.typing import NDArray

from posetrack.tracking.cloudgrid import (
    CloudGrid,
    GridArgs,
    bounding_box,
    grid_bins,
    nearest_point,
)
from posetrack.tracking.prepare import PreparedFrame
from posetrack.tracking.sums import pairwise_sum

if TYPE_CHECKING:  # scipy.spatial costs 0.3 s to import; the tracker needs no kd-tree
    from scipy.spatial import cKDTree

FloatArray = NDArray[np.float64]

#: An :class:`OcclusionMap` as compiled kernels take it: ``(enabled, depth_z, fx, fy,
#: cx, cy, centroid_w, scale, margin_m)`` (:func:`occlusion_args`).
OcclusionArgs = tuple[bool, FloatArray, float, float, float, float, FloatArray, float, float]

__all__ = [
    "OcclusionArgs",
    "OcclusionMap",
    "VoteResult",
    "cloud_to_mesh",
    "data_samples",
    "data_to_mesh",
    "hidden_behind",
    "hypothesis_score",
    "hypothesis_terms",
    "mesh_to_cloud",
    "nearest_vertex_distances",
    "nearest_vertices",
    "occlusion_args",
    "vote",
]


@dataclass(frozen=True, eq=False)
class OcclusionMap:
    """Where the prepared frame's surface hides what lies behind it.

    Attributes
    ----------
    depth_z : (h, w) float64
        The foreground's depth along the optical axis at each pixel of the prepared
        image, metres (camera frame, not scaled by ``cloud_scale``); ``inf`` where no
        foreground point was kept.
    fx, fy, cx, cy : float
        The prepared image's intrinsics, pixels.
    centroid_w : (3,) float64
        The centre of the cloud scaling, frame ``W``.
    scale : float
        ``prep.cloud_scale``: the cloud was scaled about ``centroid_w`` by this.
    margin_m : float
        A point counts as hidden when it lies more than this behind the surface.
    """

    depth_z: FloatArray
    fx: float
    fy: float
    cx: float
    cy: float
    centroid_w: FloatArray
    scale: float
    margin_m: float

    @classmethod
    def of_frame(cls, frame: PreparedFrame, cloud_scale: float, margin_m: float) -> OcclusionMap:
        """The map of a prepared frame (:func:`posetrack.tracking.prepare.prepare`) whose
        cloud was scaled by ``cloud_scale`` about its centroid."""
        cam = frame.camera
        return cls(
            np.where(frame.mask, frame.points_cam[..., 2], np.inf),
            float(cam.fx),
            float(cam.fy),
            float(cam.cx),
            float(cam.cy),
            np.asarray(frame.centroid_w, dtype=np.float64),
            float(cloud_scale),
            float(margin_m),
        )

    def hidden(self, points_w: NDArray[np.floating]) -> NDArray[np.bool_]:
        """Which points (n, 3), frame ``W`` (scaled as the cloud), lie behind the
        observed surface at their pixel by more than ``margin_m``: (n,) bool.  Points
        outside the image, behind the camera or over background are not hidden."""
        return hidden_behind(
            np.ascontiguousarray(points_w, dtype=np.float64),
            self.depth_z,
            self.fx,
            self.fy,
            self.cx,
            self.cy,
            self.centroid_w,
            self.scale,
            self.margin_m,
        )


@numba.njit(cache=True)
def hidden_behind(
    points_w: FloatArray,
    depth_z: FloatArray,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    centroid_w: FloatArray,
    scale: float,
    margin_m: float,
) -> NDArray[np.bool_]:
    """The kernel of :meth:`OcclusionMap.hidden` (its fields as arguments)."""
    h, w = depth_z.shape
    n = points_w.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        # back to the camera's metric frame, then W -> camera (y and z flip)
        x = centroid_w[0] + (points_w[i, 0] - centroid_w[0]) / scale
        y = -(centroid_w[1] + (points_w[i, 1] - centroid_w[1]) / scale)
        z = -(centroid_w[2] + (points_w[i, 2] - centroid_w[2]) / scale)
        if not z > 0.0:
            continue
        u = np.rint(fx * x / z + cx)
        v = np.rint(fy * y / z + cy)
        if not (0.0 <= u < w and 0.0 <= v < h):
            continue
        out[i] = depth_z[int(v), int(u)] < z - margin_m
    return out


_NO_OCCLUSION: OcclusionArgs = (
    False,
    np.full((1, 1), np.inf),
    1.0,
    1.0,
    0.0,
    0.0,
    np.zeros(3),
    1.0,
    0.0,
)


def occlusion_args(occlusion: OcclusionMap | None) -> OcclusionArgs:
    """The map as compiled kernels take it (``enabled`` False for None)."""
    if occlusion is None:
        return _NO_OCCLUSION
    o = occlusion
    return (
        True, np.ascontiguousarray(o.depth_z, dtype=np.float64), float(o.fx), float(o.fy),
        float(o.cx), float(o.cy), np.ascontiguousarray(o.centroid_w, dtype=np.float64),
        float(o.scale), float(o.margin_m),
    )  # fmt: skip


def mesh_to_cloud(
    corr_vertices_w: NDArray[np.floating],
    cloud_tree: cKDTree | CloudGrid,
    occlusion: OcclusionMap | None = None,
) -> float:
    """Eq. 4: mean distance of the C_χ vertices (n, 3) to their nearest cloud point.

    With ``occlusion``, a vertex hidden behind the observed surface counts as explained
    (distance 0): the camera cannot see it, so no data contradicts it.
    """
    pts = np.asarray(corr_vertices_w, dtype=np.float64)
    if occlusion is None:
        d, _ = cloud_tree.query(pts, k=1, workers=1)
        return float(np.mean(d))
    seen = ~occlusion.hidden(pts)  # only those are queried; the hidden ones add 0
    d = np.zeros(pts.shape[0])
    d[seen], _ = cloud_tree.query(pts[seen], k=1, workers=1)
    return float(np.mean(d))


def nearest_vertex_distances(
    points_w: NDArray[np.floating], vertices_w: NDArray[np.floating]
) -> FloatArray:
    """Distance of each of a few points (n, 3) to its nearest mesh vertex (V, 3), (n,)
    metres (``inf`` when there is no vertex); brute force in a compiled loop
    (:func:`nearest_vertices`), the cheapest for n <= 50 and V ~ 1200 (25 µs for 20
    points, against 68 µs for numpy's expanded ``|e|² - 2 e·v + |v|²``, which also loses
    digits to cancellation)."""
    v = np.ascontiguousarray(vertices_w, dtype=np.float64)
    every = np.ones(v.shape[0], dtype=np.bool_)
    dist, _ = nearest_vertices(np.ascontiguousarray(points_w, dtype=np.float64), v, every, np.inf)
    return dist


@numba.njit(cache=True)
def nearest_vertices(
    points: FloatArray, verts: FloatArray, vis: NDArray[np.bool_], cutoff: float
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Per point, the distance to its nearest vertex of ``vis`` and that vertex; ``inf``
    and ``-1`` when none lies within ``cutoff`` (brute force: a few hundred of each;
    also the local optimisation's data-to-model pairs)."""
    m = points.shape[0]
    dist = np.full(m, np.inf)
    vert = np.full(m, -1, dtype=np.int64)
    c2 = cutoff * cutoff
    for p in range(m):
        best = c2
        for i in range(verts.shape[0]):
            if not vis[i]:
                continue
            dx = verts[i, 0] - points[p, 0]
            dy = verts[i, 1] - points[p, 1]
            dz = verts[i, 2] - points[p, 2]
            d2 = dx * dx + dy * dy + dz * dz
            if d2 <= best:
                best = d2
                vert[p] = i
        if vert[p] >= 0:
            dist[p] = math.sqrt(best)
    return dist, vert


def cloud_to_mesh(extrema_w: NDArray[np.floating], vertices_w: NDArray[np.floating]) -> float:
    """Eq. 5: mean distance of the extrema (n, 3) to their nearest mesh vertex (V, 3)."""
    d = nearest_vertex_distances(extrema_w, vertices_w)
    return float(np.mean(d)) if d.size else 0.0


def data_samples(cloud_w: NDArray[np.floating], n: int) -> FloatArray:
    """``min(n, N)`` of the ``N`` cloud points, evenly spaced over the whole cloud in its
    order (image order: top to bottom), (m, 3) float64: the points the data-to-mesh
    term asks about."""
    pts = np.asarray(cloud_w, dtype=np.float64)
    total = pts.shape[0]
    if total <= n:
        return np.ascontiguousarray(pts)
    return np.ascontiguousarray(pts[(np.arange(n) * total) // n])


_GRID_CELLS = 48  # at most this many cells along each axis of the vertex grid


@numba.njit(cache=True)
def _capped_nearest_mean(points: FloatArray, verts: FloatArray, cutoff: float) -> float:
    """Mean over ``points`` of min(distance to the nearest of ``verts``, ``cutoff``).

    The vertices are binned into a grid of cells at least ``cutoff`` wide
    (:func:`~posetrack.tracking.cloudgrid.grid_bins`) and copied in cell order, one
    array per coordinate: every vertex within ``cutoff`` of a point lies in the 27
    cells around the point's, and the three cells of a column along z are one run of
    that copy (about 1/15 of the brute-force distances for a body mesh at 0.1 m; the
    runs make it 2× faster than a ring search over the cells).
    """
    m = points.shape[0]
    n = verts.shape[0]
    if m == 0:
        return 0.0
    if n == 0:
        return cutoff
    lo, hi = bounding_box(verts)
    h = cutoff
    for a in range(3):
        h = max(h, (hi[a] - lo[a]) / (_GRID_CELLS - 1))
    dims = np.empty(3, dtype=np.int64)
    for a in range(3):
        dims[a] = int((hi[a] - lo[a]) / h) + 1
    start, order = grid_bins(verts, lo, h, dims)
    xs = np.empty(n)
    ys = np.empty(n)
    zs = np.empty(n)
    for k in range(n):
        i = order[k]
        xs[k] = verts[i, 0]
        ys[k] = verts[i, 1]
        zs[k] = verts[i, 2]
    c2 = cutoff * cutoff
    nx, ny, nz = dims[0], dims[1], dims[2]
    total = 0.0
    for p in range(m):
        px, py, pz = points[p, 0], points[p, 1], points[p, 2]
        qx = math.floor((px - lo[0]) / h)
        qy = math.floor((py - lo[1]) / h)
        qz = math.floor((pz - lo[2]) / h)
        z0, z1 = max(qz - 1, 0), min(qz + 1, nz - 1)
        best = c2  # the cap: sqrt(c2) when no vertex is nearer
        if z0 <= z1:
            for cx in range(max(qx - 1, 0), min(qx + 1, nx - 1) + 1):
                for cy in range(max(qy - 1, 0), min(qy + 1, ny - 1) + 1):
                    col = (cx * ny + cy) * nz
                    for k in range(start[col + z0], start[col + z1 + 1]):
                        dx = xs[k] - px
                        dy = ys[k] - py
                        dz = zs[k] - pz
                        best = min(best, dx * dx + dy * dy + dz * dz)
        total += math.sqrt(best)
    return float(total / m)


def data_to_mesh(
    samples_w: NDArray[np.floating], vertices_w: NDArray[np.floating], cutoff_m: float
) -> float:
    """Mean distance of sampled cloud points (m, 3) to their nearest mesh vertex (V, 3),
    each capped at ``cutoff_m``, metres: how much of the data the posed mesh leaves
    unexplained (the dense counterpart of eq. 5; the tracker's ``vote_data_weight``)."""
    return float(
        _capped_nearest_mean(
            np.ascontiguousarray(samples_w, dtype=np.float64),
            np.ascontiguousarray(vertices_w, dtype=np.float64),
            float(cutoff_m),
        )
    )


def hypothesis_terms(
    corr_w: NDArray[np.floating],
    vertices_w: NDArray[np.floating],
    extrema_w: NDArray[np.floating],
    cloud_tree: cKDTree | CloudGrid,
    occlusion: OcclusionMap | None = None,
    *,
    samples_w: NDArray[np.floating] | None = None,
    data_cutoff_m: float = 0.1,
) -> tuple[float, float]:
    """Eq. 4 + eq. 5 of one posed model, and the :func:`data_to_mesh` of the samples
    (NaN without samples), metres: one compiled pass (:func:`_terms_kernel`) with the
    values of :func:`mesh_to_cloud`, :func:`cloud_to_mesh` and :func:`data_to_mesh` to
    the bit (the means summed pairwise, as numpy sums).  Parameters as
    :func:`hypothesis_score`; a kd-tree is answered through a grid over its points."""
    grid = cloud_tree if isinstance(cloud_tree, CloudGrid) else CloudGrid(cloud_tree.data)
    with_data = samples_w is not None
    fit, data = _terms_kernel(
        np.ascontiguousarray(corr_w, dtype=np.float64),
        np.ascontiguousarray(vertices_w, dtype=np.float64),
        np.ascontiguousarray(extrema_w, dtype=np.float64),
        grid.kernel_grid,
        occlusion_args(occlusion),
        np.ascontiguousarray(samples_w if with_data else np.zeros((0, 3)), dtype=np.float64),
        float(data_cutoff_m),
        with_data,
    )
    return float(fit), float(data)


def hypothesis_score(
    corr_w: NDArray[np.floating],
    vertices_w: NDArray[np.floating],
    extrema_w: NDArray[np.floating],
    cloud_tree: cKDTree | CloudGrid,
    occlusion: OcclusionMap | None = None,
    *,
    samples_w: NDArray[np.floating] | None = None,
    data_weight: float = 0.0,
    data_cutoff_m: float = 0.1,
) -> float:
    """Eq. 4 + eq. 5 of one posed model, metres (smaller explains the cloud better).

    Parameters
    ----------
    corr_w : (n, 3) float
        The posed C_χ vertices, frame W.
    vertices_w : (V, 3) float
        All posed mesh vertices, frame W.
    extrema_w : (k, 3) float
        The frame's geodesic extrema (up to 20), frame W.
    cloud_tree : CloudGrid or cKDTree
        Nearest-point index over the frame's cloud.
    occlusion : OcclusionMap, optional
        Count C_χ vertices hidden behind the observed surface as explained (eq. 4).
    samples_w : (m, 3) float, optional
        Sampled cloud points (:func:`data_samples`); with ``data_weight`` > 0 the score
        adds ``data_weight`` times their :func:`data_to_mesh` (capped at
        ``data_cutoff_m``).
    data_weight : float
    data_cutoff_m : float
    """
    use_data = samples_w is not None and data_weight > 0.0
    score, data = hypothesis_terms(
        corr_w, vertices_w, extrema_w, cloud_tree, occlusion,
        samples_w=samples_w if use_data else None, data_cutoff_m=data_cutoff_m,
    )  # fmt: skip
    if use_data:
        score += data_weight * data
    return score


@numba.njit(cache=True)
def _terms_kernel(
    corr: FloatArray,
    verts: FloatArray,
    extrema: FloatArray,
    grid: GridArgs,
    occ: OcclusionArgs,
    samples: FloatArray,
    cutoff: float,
    with_data: bool,
) -> tuple[float, float]:
    """The kernel of :func:`hypothesis_terms`: (eq. 4 + eq. 5, data term or NaN)."""
    n = corr.shape[0]
    d = np.zeros(n)
    enabled, depth_z, fx, fy, cx, cy, centroid, scale, margin = occ
    if enabled:
        hidden = hidden_behind(corr, depth_z, fx, fy, cx, cy, centroid, scale, margin)
    else:
        hidden = np.zeros(n, dtype=np.bool_)
    if grid[0].shape[0] == 0:
        d[:] = np.inf
    else:
        for i in range(n):
            if not hidden[i]:  # a hidden vertex counts as explained: 0
                best, _ = nearest_point(corr[i, 0], corr[i, 1], corr[i, 2], grid, np.inf)
                d[i] = math.sqrt(best)
    fit = pairwise_sum(d, 0, n) / n if n else math.nan
    k = extrema.shape[0]
    if k:
        every = np.ones(verts.shape[0], dtype=np.bool_)
        e_dist, _ = nearest_vertices(extrema, verts, every, np.inf)
        fit += pairwise_sum(e_dist, 0, k) / k
    data = math.nan
    if with_data:
        data = _capped_nearest_mean(samples, verts, cutoff)
    return fit, data


@dataclass(frozen=True)
class VoteResult:
    """The two eq. 6 sums and the winner.

    Attributes
    ----------
    local_m : float
        ``d(M_χ → M_I) + d(M_I → M_χ)`` of the local-optimisation hypothesis, metres.
    db_m : float
        The same for the database hypothesis.
    winner : int
        0 = local optimisation, 1 = database.
    """

    local_m: float
    db_m: float
    winner: int


def vote(
    *,
    local_corr_w: NDArray[np.floating],
    local_vertices_w: NDArray[np.floating],
    db_corr_w: NDArray[np.floating],
    db_vertices_w: NDArray[np.floating],
    extrema_w: NDArray[np.floating],
    cloud_tree: cKDTree | CloudGrid,
) -> VoteResult:
    """Eq. 6: the hypothesis with the smaller sum of eqs. 4 and 5 (ties: local)."""
    s_loc = hypothesis_score(local_corr_w, local_vertices_w, extrema_w, cloud_tree)
    s_db = hypothesis_score(db_corr_w, db_vertices_w, extrema_w, cloud_tree)
    return VoteResult(local_m=s_loc, db_m=s_db, winner=int(s_db < s_loc))
