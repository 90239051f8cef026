"""Nearest cloud point of a few hundred query points, on a uniform grid.

Every iteration of the local optimisation and every score asks, for 75-150 model
vertices, for the nearest point of the frame's cloud (a few thousand points).
``scipy.spatial.cKDTree.query`` answers that exactly, but each call costs about 0.1 ms
of overhead and search for so few points, and the tracker makes about 60 such calls a
frame; building the tree costs 0.65 ms a frame.  :class:`CloudGrid` gives the same
answers (the distance exactly; the index of one of the nearest points where several
are equally near) from a grid of cubic cells built by a counting sort: it searches the
cells around the query's in rings of growing Chebyshev distance and stops once no
farther ring can hold a nearer point (or one within the bound).  The points'
coordinates are kept in cell order as well, one array per axis, so that the cells of a
ring that are neighbours along z are one contiguous run (1.35-1.7× faster than
reaching each point through the cell's index list: the 151 C_χ vertices against
SR4000 and Kinect clouds of walk, bounds 5 cm to none).

``CloudGrid`` has the part of ``cKDTree``'s interface the tracker uses (``n`` and
``query(x, k=1, workers=1, distance_upper_bound=inf)``), so either can be passed where
a cloud index is asked for.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: A grid as compiled kernels take it (:attr:`CloudGrid.kernel_grid`): ``(points, lo,
#: cell_m, dims, start, order, sorted_xyz)``, the last the points' coordinates (3, N) in
#: cell order (point ``order[k]`` is column ``k``).
GridArgs = tuple[FloatArray, FloatArray, float, IntArray, IntArray, IntArray, FloatArray]

__all__ = [
    "DEFAULT_CELL_M",
    "CloudGrid",
    "GridArgs",
    "bounding_box",
    "grid_bins",
    "kernel_grid_of",
    "nearest_in_grid",
    "nearest_of",
    "nearest_point",
]

#: Edge of a grid cell, metres: about the spacing of the cloud's points at 2-5 m, so
#: that the nearest point of a vertex on the surface lies in the first ring or two.
DEFAULT_CELL_M = 0.04

_MAX_CELLS = 2_000_000  # a cloud spread wider than this many cells gets larger cells


class CloudGrid:
    """A uniform grid over a point cloud for exact nearest-point queries.

    Parameters
    ----------
    points : (N, 3) float
        The cloud, metres (any frame).
    cell_m : float
        Edge of a cell, metres (enlarged when the cloud would need more than two
        million cells).

    Attributes
    ----------
    n : int
        Number of points N (the index returned where no point is within the bound).
    points : (N, 3) float64
    """

    def __init__(self, points: NDArray[np.floating], cell_m: float = DEFAULT_CELL_M):
        if not (math.isfinite(cell_m) and cell_m > 0.0):
            raise ValueError(f"cell_m must be positive, got {cell_m}")
        pts = np.ascontiguousarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
        if not np.isfinite(pts).all():
            raise ValueError("points must be finite")
        self.points = pts
        self.n = int(pts.shape[0])
        h, self._lo, self._dims, self._start, self._order, self._sorted = _build_grid(
            pts, float(cell_m), _MAX_CELLS
        )
        self.cell_m = float(h)

    @property
    def kernel_grid(self) -> GridArgs:
        """The grid as compiled code takes it: ``(points, lo, cell_m, dims, start,
        order, sorted_xyz)`` (:data:`GridArgs`, :func:`nearest_point`)."""
        return (
            self.points, self._lo, self.cell_m, self._dims, self._start, self._order,
            self._sorted,
        )  # fmt: skip

    def query(
        self,
        x: NDArray[np.floating],
        k: int = 1,
        workers: int = 1,
        distance_upper_bound: float = math.inf,
    ) -> tuple[FloatArray, IntArray]:
        """The nearest point of each query point, as ``cKDTree.query`` with ``k=1``.

        Parameters
        ----------
        x : (m, 3) float
            Query points, metres.
        k : int
            Must be 1.
        workers : int
            Ignored (one thread).
        distance_upper_bound : float
            Only points nearer than this count, metres.

        Returns
        -------
        dist : (m,) float64
            Distance to the nearest point, metres; ``inf`` where none is nearer than the
            bound (or the cloud is empty).
        idx : (m,) int64
            Its index; ``n`` where there is none.
        """
        if k != 1:
            raise ValueError(f"CloudGrid answers k=1 only, got k={k}")
        q = np.ascontiguousarray(x, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != 3:
            raise ValueError(f"query points must have shape (m, 3), got {q.shape}")
        bound = float(distance_upper_bound)
        if math.isnan(bound) or bound < 0.0:
            raise ValueError(f"distance_upper_bound must be >= 0, got {bound}")
        return nearest_in_grid(q, self.kernel_grid, bound)


@numba.njit(cache=True)
def bounding_box(pts: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The smallest and largest coordinate of points (N, 3) along each axis, (3,) each
    (zeros for no points): compiled, since numpy's reductions along the first axis of
    an (N, 3) array cost more than the grid's whole sort."""
    lo = np.zeros(3)
    hi = np.zeros(3)
    if pts.shape[0]:
        for c in range(3):
            lo[c] = pts[0, c]
            hi[c] = pts[0, c]
        for i in range(1, pts.shape[0]):
            for c in range(3):
                lo[c] = min(lo[c], pts[i, c])
                hi[c] = max(hi[c], pts[i, c])
    return lo, hi


@numba.njit(cache=True)
def _build_grid(
    pts: FloatArray, cell_m: float, max_cells: int
) -> tuple[float, FloatArray, IntArray, IntArray, IntArray, FloatArray]:
    """The grid of :class:`CloudGrid`, compiled: the cell edge (doubled while the
    box would need more than ``max_cells`` cells), the box's low corner, the cells
    along each axis, :func:`grid_bins`' ``start`` and ``order``, and the coordinates in
    cell order (3, N)."""
    n = pts.shape[0]
    lo, hi = bounding_box(pts)
    h = cell_m
    while (
        (math.floor((hi[0] - lo[0]) / h) + 1.0)
        * (math.floor((hi[1] - lo[1]) / h) + 1.0)
        * (math.floor((hi[2] - lo[2]) / h) + 1.0)
    ) > max_cells:
        h *= 2.0
    dims = np.empty(3, dtype=np.int64)
    for c in range(3):
        dims[c] = math.floor((hi[c] - lo[c]) / h) + 1
    start, order = grid_bins(pts, lo, h, dims)
    xyz = np.empty((3, n))
    for k in range(n):
        i = order[k]
        for c in range(3):
            xyz[c, k] = pts[i, c]
    return h, lo, dims, start, order, xyz


@numba.njit(cache=True)
def kernel_grid_of(pts: FloatArray, cell_m: float) -> GridArgs:
    """The grid of points (N >= 1, 3) as compiled kernels take it (:data:`GridArgs`),
    built inside a compiled caller (:class:`CloudGrid` from Python)."""
    h, lo, dims, start, order, xyz = _build_grid(pts, cell_m, _MAX_CELLS)
    return (pts, lo, h, dims, start, order, xyz)


@numba.njit(cache=True)
def grid_bins(
    pts: FloatArray, lo: FloatArray, h: float, dims: IntArray
) -> tuple[IntArray, IntArray]:
    """Counting sort of points (N, 3) into the cubic cells of edge ``h`` of a grid whose
    first cell starts at ``lo`` (3,) and which has ``dims`` (3,) cells along each axis
    (numba kernel; cell ``(x, y, z)`` is ``(x dims[1] + y) dims[2] + z``).

    Returns ``start`` (C + 1,) and ``order`` (N,): the points of cell ``c`` are
    ``order[start[c]:start[c + 1]]``.
    """
    n = pts.shape[0]
    n_cells = dims[0] * dims[1] * dims[2]
    start = np.zeros(n_cells + 1, dtype=np.int64)
    cell = np.empty(n, dtype=np.int64)
    for i in range(n):
        cx = min(int((pts[i, 0] - lo[0]) / h), dims[0] - 1)
        cy = min(int((pts[i, 1] - lo[1]) / h), dims[1] - 1)
        cz = min(int((pts[i, 2] - lo[2]) / h), dims[2] - 1)
        c = (cx * dims[1] + cy) * dims[2] + cz
        cell[i] = c
        start[c + 1] += 1
    for c in range(n_cells):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        order[fill[cell[i]]] = i
        fill[cell[i]] += 1
    return start, order


@numba.njit(cache=True)
def nearest_in_grid(q: FloatArray, grid: GridArgs, bound: float) -> tuple[FloatArray, IntArray]:
    """The kernel of :meth:`CloudGrid.query`: the nearest point of the grid to each of
    ``q`` (m, 3) nearer than ``bound`` (:func:`nearest_of` for all of them)."""
    return nearest_of(q, np.ones(q.shape[0], dtype=np.bool_), grid, bound)


@numba.njit(cache=True)
def nearest_of(
    q: FloatArray, which: NDArray[np.bool_], grid: GridArgs, bound: float
) -> tuple[FloatArray, IntArray]:
    """The nearest point of the grid to each of the query points (m, 3) that ``which``
    (m,) selects, nearer than ``bound`` (:func:`nearest_point` for each): distances (m,)
    (``inf`` where there is none and for the points not asked about) and indices (m,)
    (the grid's size N there)."""
    m = q.shape[0]
    n = grid[0].shape[0]
    dist = np.full(m, np.inf)
    idx = np.full(m, n, dtype=np.int64)
    if n == 0:
        return dist, idx
    b2 = bound * bound if bound < np.inf else np.inf
    for p in range(m):
        if which[p]:
            best, best_i = nearest_point(q[p, 0], q[p, 1], q[p, 2], grid, b2)
            if best_i < n:
                dist[p] = math.sqrt(best)
                idx[p] = best_i
    return dist, idx


@numba.njit(cache=True)
def nearest_point(px: float, py: float, pz: float, grid: GridArgs, b2: float) -> tuple[float, int]:
    """The nearest point of the grid (N >= 1 points) to ``(px, py, pz)`` whose squared
    distance is below ``b2``: (squared distance, index), or ``(b2, N)`` when there is
    none; ties go to the lower index.

    A point in a cell at Chebyshev cell distance ``d`` from the query's cell is at
    least ``(d - 1) h`` away, so once ring ``r`` is searched no point beyond it is
    nearer than ``r h``: stop when the best is within that, or ``r h`` reaches the
    bound.  The cells of a ring along z that are next to each other are one run of the
    cell-ordered coordinates.
    """
    _, lo, h, dims, start, order, xyz = grid
    n = order.shape[0]
    xs, ys, zs = xyz[0], xyz[1], xyz[2]
    nx, ny, nz = dims[0], dims[1], dims[2]
    # the query's cell, possibly outside the grid (floor, as integers)
    qx = math.floor((px - lo[0]) / h)
    qy = math.floor((py - lo[1]) / h)
    qz = math.floor((pz - lo[2]) / h)
    # rings nearer than the grid's box hold no cell; rings beyond its far corner none
    r0 = max(0, max(-qx, qx - (nx - 1)), max(-qy, qy - (ny - 1)), max(-qz, qz - (nz - 1)))
    r_end = max(qx, nx - 1 - qx, qy, ny - 1 - qy, qz, nz - 1 - qz)
    best = b2
    best_i = n
    r = r0
    while r <= r_end:
        if r >= 1 and (r - 1) * h * ((r - 1) * h) >= best:
            break  # every point of ring r and beyond is at least (r - 1) h away
        x0, x1 = max(qx - r, 0), min(qx + r, nx - 1)
        y0, y1 = max(qy - r, 0), min(qy + r, ny - 1)
        z0, z1 = max(qz - r, 0), min(qz + r, nz - 1)
        for cx in range(x0, x1 + 1):
            ex = abs(cx - qx) == r
            for cy in range(y0, y1 + 1):
                col = (cx * ny + cy) * nz
                # on the x-y shell every z of the box is in the ring (one run); inside
                # it only the two z faces are (the cells within were searched already)
                n_runs = 1 if ex or abs(cy - qy) == r else 2
                for run in range(n_runs):
                    if n_runs == 1:
                        a, b = z0, z1
                        if a > b:
                            continue
                    else:
                        a = qz - r if run == 0 else qz + r
                        b = a
                        if a < 0 or a >= nz:
                            continue
                    for k in range(start[col + a], start[col + b + 1]):
                        dx = xs[k] - px
                        dy = ys[k] - py
                        dz = zs[k] - pz
                        d2 = dx * dx + dy * dy + dz * dz
                        if d2 <= best:
                            i = order[k]
                            if d2 < best or (best_i < n and i < best_i):
                                best = d2
                                best_i = i
        r += 1
    return best, best_i
