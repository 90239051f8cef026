"""Geodesic extrema of a depth-image point cloud (paper §3.2, Fig. 3; SPEC "Geodesic extrema").

Pipeline
--------
1. **Graph.**  One node per cloud point.  A node is joined to each of its 8 pixel
   neighbours that is also a cloud point, with the 3-D distance as weight, when that
   distance is below :attr:`ExtremaParams.edge_threshold_m` **and** (beyond the paper)
   the depth step ``|Δz|`` of the two points is at most
   :attr:`ExtremaParams.max_depth_step_m`.  A limb lying in front of the torso meets it
   in the image along a contact line with a depth step of a few centimetres; wherever
   the noise brings the two surfaces within the 3-D threshold an edge joins them, and
   one such edge is a short cut that makes the hand's tip geodesically close to the
   centre.  The depth-step test cuts these edges while keeping the steps of a slanted
   surface (a 60° slope at 3 m is 2.4 cm per pixel at full resolution).  A step limit
   at or above the 3-D threshold is no test at all (``|Δz|`` never exceeds the 3-D
   length): the paper's graph.  The adjacency is written row by row straight into CSR
   form (both directions of each edge; each distance is computed twice, which is
   cheaper than a scattered second pass).
2. **Components.**  Union–find over the edges (path compression, union by size).
   The largest component (ties: the one holding the smallest node index) is the torso
   and is always kept.  The others are *candidates* when they have at least
   :attr:`ExtremaParams.min_component_nodes` nodes and, with the default
   ``bridging = "plausible"`` (beyond the paper), at least
   :attr:`ExtremaParams.min_bridge_share` of the cloud's N points.  Each candidate is
   joined to the torso by **one** edge between their closest pair of points (3-D
   distance) if that pair is closer than :attr:`ExtremaParams.max_bridge_m` (always with
   ``bridging = "all"``, the paper's reading); the other components are dropped: their
   nodes are never reached, so never extrema.  Noise specks on the floor and the walls
   are small and far from the body, and with the paper's bridging a speck 0.8 m away
   becomes one of the first extrema through its bridge.  The pair is found exactly by a
   sweep: the torso's points are sorted by x, and for each point of the component only
   torso points whose |Δx| does not exceed the best distance so far (initially the
   bridge limit) are examined.
3. **Source.**  The kept point nearest the centroid of the kept points.
4. **Extrema.**  Incremental Dijkstra (below), or the restart reference.

Incremental strategy (§3.2, Fig. 3)
-----------------------------------
Plagemann et al. [20] find the n-th extremum by adding a zero-cost edge between the
source and every earlier extremum and running Dijkstra again from scratch: every pass
settles every node, O(n · D) for n extrema.  Baak et al. keep the distance array δ of
the previous pass instead.  After pass k, δ holds the geodesic distance of every node to
its nearest source in S_k = {source, e¹ … eᵏ⁻¹} (a multi-source shortest path; a
zero-cost edge to the source is the same as a second source at distance 0).  The
farthest node is eᵏ.  For pass k + 1 we set δ[eᵏ] = 0 and run Dijkstra from eᵏ on the
*same* array, relaxing an edge only when it lowers a distance.  A node is pushed only
when its distance decreases, i.e. only nodes that are geodesically nearer to eᵏ than to
every earlier source are touched; the rest of δ is already correct, because it already
satisfies δ[v] ≤ δ[u] + w(u, v) on every edge that does not start at a lowered node.
The pass therefore costs time proportional to the region that eᵏ "captures", which
shrinks quickly with k (a fingertip's neighbourhood instead of the whole body).

Both variants compute, to the last bit, the same array: with non-negative weights and
IEEE rounding (monotone, ``fl(a + w) ≥ a``), each is the minimum over all paths from
any source of the left-to-right floating-point sum of the path's weights.  The farthest
node is taken with a deterministic tie-break (largest distance, then smallest node
index), so both give the same extrema.

The priority queue is a binary min-heap kept in two flat arrays (keys, node ids) with
lazy deletion: a node is pushed again whenever its distance drops, and a popped entry
whose key is larger than the node's current distance is stale and skipped.  A *visit*
is a non-stale pop (a node settled), the quantity of Fig. 3 (a).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Literal

import numba
import numpy as np
from numpy.typing import NDArray

from posetrack.errors import ConfigError
from posetrack.tracking.cloudgrid import kernel_grid_of, nearest_point

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]
Variant = Literal["incremental", "restart"]
Bridging = Literal["plausible", "all"]

__all__ = [
    "Bridging",
    "ExtremaGraph",
    "ExtremaParams",
    "ExtremaResult",
    "Graph",
    "Variant",
    "build_graph",
    "extrema_on_graph",
    "geodesic_distances",
    "geodesic_extrema",
    "prepare_graph",
    "union_find_components",
]


def _is_int(x: object) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


@dataclass(frozen=True)
class ExtremaParams:
    """Parameters of the geodesic extrema (paper §3.2).

    Attributes
    ----------
    edge_threshold_m : float
        Two neighbouring pixels are joined when their 3-D distance is below this, metres
        (SPEC: 5 to 10 cm).  Default 0.07: an SR4000 pixel spans about 1.4 cm at 3 m at
        full resolution and 2.8 cm at half, up to 3.6 cm at 4 m; a diagonal neighbour is
        √2 farther and a surface slanted by 45° another √2, which 7 cm still bridges at
        half resolution and 3 m, while a limb held ≥ 7 cm in front of the torso stays
        apart from it.
    min_component_nodes : int
        Components with fewer nodes are dropped (mixed pixels, noise).  Default 4: the
        specks of mixed pixels that survive the contour erosion have 1 to 3 pixels, while
        at half resolution a hand or foot cut off by an occlusion may have only 5 to 8.
        On synthetic SR4000 frames (procedural motions, about 3 m) 4 kept all five
        extrema within 0.2 m of the end effectors in 78 % of the frames at both
        resolutions; 8 dropped half resolution to 69 %, 1 or 2 ruined full resolution.
        The largest component is always kept, whatever its size.
    max_depth_step_m : float
        **[choice]** Beyond the paper: an edge also needs a depth step ``|Δz|`` (the
        difference of the two points' z coordinates, along the optical axis in the
        camera frame and in ``W``) of at most this, metres (finite, > 0).  Any value
        ``>= edge_threshold_m`` gives the paper's graph (0.07 with the default
        threshold).  Default 0.05, measured on the rendered ``standard`` suite (1158
        frames): all five end effectors are among the first five extrema in 36 % of the
        frames (paper's graph 32 %; 0.04: 36 % but the head drops from 99 % to 96 %,
        its neck is steep; 0.03: 31 %; 0.02 cuts the body apart: 15 %).
    bridging : {"plausible", "all"}
        **[choice]** Which components are joined to the torso (module docstring, step 2).
        ``"all"``, the paper's reading: every component of at least
        ``min_component_nodes`` nodes, however far.  ``"plausible"`` (default): only those
        that may be body parts, with at least ``min_bridge_share`` of the cloud's points
        **and** a bridge shorter than ``max_bridge_m``.
    min_bridge_share : float
        ``"plausible"`` bridging: the smallest component joined, as a share of the
        cloud's N points, in [0, 1) (0.005: 8 to 15 nodes for 1500 to 3000 points).
    max_bridge_m : float
        ``"plausible"`` bridging: bridges must be shorter than this, metres (finite, >
        0).  Default 0.5: on the rendered ``standard`` suite 95 % of the components that
        are body parts (a hand or foot cut off by an occlusion) lie within 0.25 m of the
        torso component, a few up to 0.6 m, while noise specks lie 0.25 to 0.9 m away.
    n_extrema : int
        Number of extrema to extract (the vote of §3.4 uses 20).
    n_features : int
        Number of them used as the lookup feature E⁵_I (§3.3), the first ones.
    """

    edge_threshold_m: float = 0.07
    min_component_nodes: int = 4
    max_depth_step_m: float = 0.05
    bridging: Bridging = "plausible"
    min_bridge_share: float = 0.005
    max_bridge_m: float = 0.5
    n_extrema: int = 20
    n_features: int = 5

    def __post_init__(self) -> None:
        t = self.edge_threshold_m
        if isinstance(t, bool) or not (isinstance(t, int | float) and math.isfinite(t) and t > 0.0):
            raise ConfigError(f"extrema.edge_threshold_m must be positive and finite, got {t}")
        if not (_is_int(self.min_component_nodes) and self.min_component_nodes >= 1):
            raise ConfigError(
                f"extrema.min_component_nodes must be an integer >= 1, "
                f"got {self.min_component_nodes}"
            )
        t = self.max_depth_step_m
        if isinstance(t, bool) or not (isinstance(t, int | float) and math.isfinite(t) and t > 0.0):
            raise ConfigError(f"extrema.max_depth_step_m must be positive and finite, got {t}")
        if self.bridging not in ("plausible", "all"):
            raise ConfigError(
                f"extrema.bridging must be 'plausible' or 'all', got {self.bridging!r}"
            )
        t = self.min_bridge_share
        if isinstance(t, bool) or not (isinstance(t, int | float) and 0.0 <= t < 1.0):
            raise ConfigError(f"extrema.min_bridge_share must be in [0, 1), got {t}")
        t = self.max_bridge_m
        if isinstance(t, bool) or not (isinstance(t, int | float) and math.isfinite(t) and t > 0.0):
            raise ConfigError(f"extrema.max_bridge_m must be positive and finite, got {t}")
        if not (_is_int(self.n_extrema) and self.n_extrema >= 1):
            raise ConfigError(f"extrema.n_extrema must be an integer >= 1, got {self.n_extrema}")
        if not (_is_int(self.n_features) and 1 <= self.n_features <= self.n_extrema):
            raise ConfigError(
                f"extrema.n_features must be an integer within [1, n_extrema = "
                f"{self.n_extrema}], got {self.n_features}"
            )


@dataclass(frozen=True, eq=False)
class Graph:
    """An undirected weighted graph in CSR form (both directions of each edge stored).

    Attributes
    ----------
    indptr : (N + 1,) int64
        Row ``i`` of the adjacency is ``indices[indptr[i]:indptr[i + 1]]``.
    indices : (2E,) int64
        Neighbour node of each directed edge.
    weights_m : (2E,) float64
        Edge weight, metres (3-D distance).
    """

    indptr: IntArray
    indices: IntArray
    weights_m: FloatArray

    @property
    def n_nodes(self) -> int:
        """Number of nodes ``N``."""
        return int(self.indptr.shape[0] - 1)

    @property
    def n_edges(self) -> int:
        """Number of undirected edges ``E``."""
        return int(self.indices.shape[0] // 2)


@dataclass(frozen=True, eq=False)
class ExtremaGraph:
    """The connected graph the extrema are searched on (steps 1–3 of the module docstring).

    Attributes
    ----------
    graph : Graph
        Threshold edges plus the bridge edges; dropped components keep their own edges but
        are not connected to the rest.
    labels : (N,) int64
        Connected component of each node in the threshold graph (before bridging),
        numbered by first appearance in node order.
    sizes : (C,) int64
        Nodes per component.
    torso : int
        Label of the largest component (``-1`` for an empty cloud).
    kept : (N,) bool
        Nodes of the kept components.
    bridges : (K, 2) int64
        One bridge edge per kept non-torso component: (node of the component, node of the
        torso), in order of component label.
    bridge_m : (K,) float64
        Length of each bridge, metres.
    source : int
        The kept node nearest the centroid of the kept nodes (``-1`` for an empty cloud).
    graph_seconds, components_seconds : float
        Wall time of step 1 (edges and CSR) and of steps 2–3 (union–find, bridges,
        source), seconds.
    """

    graph: Graph
    labels: IntArray
    sizes: IntArray
    torso: int
    kept: BoolArray
    bridges: IntArray
    bridge_m: FloatArray
    source: int
    graph_seconds: float
    components_seconds: float

    @property
    def n_components(self) -> int:
        """Number of connected components of the threshold graph."""
        return int(self.sizes.shape[0])

    @property
    def n_kept_components(self) -> int:
        """Number of components kept (torso included)."""
        return int(self.bridges.shape[0] + (1 if self.torso >= 0 else 0))

    @property
    def n_kept_nodes(self) -> int:
        """Number of nodes in the kept components."""
        return int(np.count_nonzero(self.kept))


@dataclass(frozen=True, eq=False)
class ExtremaResult:
    """Geodesic extrema of one cloud.

    Fewer than ``n_extrema`` are returned when the kept graph runs out of nodes: the
    search stops once every kept node is at geodesic distance 0 from a source (with
    ``M`` kept nodes, at most ``M − 1`` extrema exist).  An empty cloud gives ``n = 0``.

    Attributes
    ----------
    indices : (n,) int64
        Extrema, in order of extraction, as indices into the cloud.
    points_w : (n, 3) float64
        Their positions, metres, the cloud's frame (tracker world frame ``W``).
    geodesic_m : (n,) float64
        Geodesic distance of each extremum from the earlier sources (the source and the
        earlier extrema) when it was found, metres; non-increasing.
    visits : (n,) int64
        Nodes settled by the Dijkstra pass that found each extremum.
    seconds : (n,) float64
        Wall time of each pass (kernel call and farthest-node search), seconds.
    source : int
        Cloud index of the Dijkstra source (``-1`` for an empty cloud).
    n_kept_nodes : int
        Nodes in the kept components.
    n_components : int
        Connected components of the threshold graph, before dropping and bridging.
    n_kept_components : int
        Components kept (the torso included).
    graph_seconds, components_seconds : float
        Wall time of the graph construction and of components/bridging/source, seconds.
    """

    indices: IntArray
    points_w: FloatArray
    geodesic_m: FloatArray
    visits: IntArray
    seconds: FloatArray
    source: int
    n_kept_nodes: int
    n_components: int
    n_kept_components: int
    graph_seconds: float
    components_seconds: float

    @property
    def n(self) -> int:
        """Number of extrema found."""
        return int(self.indices.shape[0])


# --------------------------------------------------------------------------------------
# numba kernels
# --------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _neighbour_csr(
    cloud: FloatArray,
    pixel_index: IntArray,
    h: int,
    w: int,
    threshold_m: float,
    max_step_m: float,
) -> tuple[IntArray, IntArray, FloatArray, int]:
    """CSR of the pixel-neighbour edges below the threshold (step 1).

    An edge needs a 3-D length below ``threshold_m`` and a depth step ``|Δz|`` of at
    most ``max_step_m`` (``inf``: no such test).

    Row ``i`` lists the 8-neighbours of node ``i`` in a fixed order (row above left to
    right, same row left then right, row below left to right).  Both directions of an
    edge get the same weight, to the bit: the coordinate differences only change sign.
    Returns ``(indptr, indices, weights, status)``; status 0 ok, 1 a pixel index out of
    range, 2 two points on one pixel.
    """
    n = cloud.shape[0]
    indptr = np.zeros(n + 1, dtype=np.int64)
    node_of = np.full(h * w, -1, dtype=np.int64)
    for i in range(n):
        p = pixel_index[i]
        if p < 0 or p >= h * w:
            return indptr, np.empty(0, np.int64), np.empty(0), 1
        if node_of[p] >= 0:
            return indptr, np.empty(0, np.int64), np.empty(0), 2
        node_of[p] = i
    indices = np.empty(8 * n, dtype=np.int64)
    weights = np.empty(8 * n, dtype=np.float64)
    m = 0
    for i in range(n):
        p = pixel_index[i]
        r = p // w
        c = p - r * w
        for dr in range(-1, 2):
            rr = r + dr
            if rr < 0 or rr >= h:
                continue
            for dc in range(-1, 2):
                cc = c + dc
                if cc < 0 or cc >= w or (dr == 0 and dc == 0):
                    continue
                j = node_of[rr * w + cc]
                if j < 0:
                    continue
                dx = cloud[i, 0] - cloud[j, 0]
                dy = cloud[i, 1] - cloud[j, 1]
                dz = cloud[i, 2] - cloud[j, 2]
                d = math.sqrt(dx * dx + dy * dy + dz * dz)
                if d < threshold_m and abs(dz) <= max_step_m:
                    indices[m] = j
                    weights[m] = d
                    m += 1
        indptr[i + 1] = m
    return indptr, indices[:m], weights[:m], 0


@numba.njit(cache=True)
def _add_edges(
    indptr: IntArray,
    indices: IntArray,
    weights: FloatArray,
    ei: IntArray,
    ej: IntArray,
    ew: FloatArray,
) -> tuple[IntArray, IntArray, FloatArray]:
    """A CSR graph with the undirected edges ``(ei, ej, ew)`` added.

    Each row keeps its old entries first, then the new ones in edge order.
    """
    n = indptr.shape[0] - 1
    extra = np.zeros(n, dtype=np.int64)
    for e in range(ei.shape[0]):
        extra[ei[e]] += 1
        extra[ej[e]] += 1
    out_ptr = np.empty(n + 1, dtype=np.int64)
    out_ptr[0] = 0
    for i in range(n):
        out_ptr[i + 1] = out_ptr[i] + (indptr[i + 1] - indptr[i]) + extra[i]
    m = out_ptr[n]
    out_ind = np.empty(m, dtype=np.int64)
    out_w = np.empty(m, dtype=np.float64)
    pos = np.empty(n, dtype=np.int64)
    for i in range(n):
        q = out_ptr[i]
        for e in range(indptr[i], indptr[i + 1]):
            out_ind[q] = indices[e]
            out_w[q] = weights[e]
            q += 1
        pos[i] = q
    for e in range(ei.shape[0]):
        a = ei[e]
        b = ej[e]
        out_ind[pos[a]] = b
        out_w[pos[a]] = ew[e]
        pos[a] += 1
        out_ind[pos[b]] = a
        out_w[pos[b]] = ew[e]
        pos[b] += 1
    return out_ptr, out_ind, out_w


@numba.njit(cache=True, inline="always")
def _find(parent: IntArray, x: int) -> int:
    """Root of ``x``, compressing the path on the way."""
    root = x
    while parent[root] != root:
        root = parent[root]
    while parent[x] != root:
        nxt = parent[x]
        parent[x] = root
        x = nxt
    return root


@numba.njit(cache=True)
def _union_find(indptr: IntArray, indices: IntArray) -> tuple[IntArray, IntArray]:
    """Component labels (by first appearance in node order) and sizes of a CSR graph.

    Union by size with path compression; each undirected edge is united once (from its
    smaller end node).
    """
    n = indptr.shape[0] - 1
    parent = np.arange(n, dtype=np.int64)
    size = np.ones(n, dtype=np.int64)
    for i in range(n):
        for e in range(indptr[i], indptr[i + 1]):
            j = indices[e]
            if j <= i:
                continue
            a = _find(parent, i)
            b = _find(parent, j)
            if a == b:
                continue
            if size[a] < size[b]:
                a, b = b, a
            parent[b] = a
            size[a] += size[b]
    label_of_root = np.full(n, -1, dtype=np.int64)
    labels = np.empty(n, dtype=np.int64)
    c = 0
    for i in range(n):
        r = _find(parent, i)
        if label_of_root[r] < 0:
            label_of_root[r] = c
            c += 1
        labels[i] = label_of_root[r]
    sizes = np.zeros(c, dtype=np.int64)
    for i in range(n):
        sizes[labels[i]] += 1
    return labels, sizes


#: Grid cell of the bridges' nearest-pair search, metres.
_BRIDGE_CELL_M = 0.04


@numba.njit(cache=True)
def _bridges(
    cloud: FloatArray, labels: IntArray, sizes: IntArray, min_nodes: int, max_len: float
) -> tuple[int, BoolArray, IntArray, FloatArray]:
    """Torso label, kept mask and one closest-pair bridge per kept non-torso component.

    Candidates: components of at least ``min_nodes`` nodes.  A candidate is kept when its
    closest pair to the torso is shorter than ``max_len`` (``inf``: always).
    """
    n = labels.shape[0]
    n_comp = sizes.shape[0]
    torso = 0
    for c in range(n_comp):
        if sizes[c] > sizes[torso]:
            torso = c
    keep_comp = sizes >= min_nodes
    keep_comp[torso] = True
    # nodes grouped by component, ascending node index within a group (counting sort)
    start = np.zeros(n_comp + 1, dtype=np.int64)
    for c in range(n_comp):
        start[c + 1] = start[c] + sizes[c]
    pos = start[:n_comp].copy()
    members = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = labels[i]
        members[pos[c]] = i
        pos[c] += 1
    n_br = 0
    for c in range(n_comp):
        if keep_comp[c] and c != torso:
            n_br += 1
    br = np.empty((n_br, 2), dtype=np.int64)
    bw = np.empty(n_br)
    if n_br == 0:
        kept = np.empty(n, dtype=np.bool_)
        for i in range(n):
            kept[i] = keep_comp[labels[i]]
        return torso, kept, br, bw
    # the torso's nodes in a grid (in increasing node order, so that the grid's lower
    # index on a tie is the lower node): each component node asks for its nearest torso
    # node strictly nearer than the best pair so far.  The component's nodes come in
    # increasing order, so the first of equally near pairs is kept: the minimum of
    # (distance, component node, torso node), as a search of every pair gives it.
    tn = members[start[torso] : start[torso + 1]]
    nt = tn.shape[0]
    tp = np.empty((nt, 3))
    for k in range(nt):
        for d in range(3):
            tp[k, d] = cloud[tn[k], d]
    grid = kernel_grid_of(tp, _BRIDGE_CELL_M)
    q = 0
    max2 = max_len * max_len
    for c in range(n_comp):
        if c == torso or not keep_comp[c]:
            continue
        best2 = max2  # only pairs strictly shorter than max_len are accepted
        ba = -1
        bb = -1
        for s in range(start[c], start[c + 1]):
            a = members[s]
            d2, k = nearest_point(cloud[a, 0], cloud[a, 1], cloud[a, 2], grid, best2)
            if k < nt:
                best2 = d2
                ba = a
                bb = tn[k]
        if ba < 0:
            keep_comp[c] = False  # no torso point within max_len: dropped
            continue
        br[q, 0] = ba
        br[q, 1] = bb
        bw[q] = math.sqrt(best2)
        q += 1
    kept = np.empty(n, dtype=np.bool_)
    for i in range(n):
        kept[i] = keep_comp[labels[i]]
    return torso, kept, br[:q].copy(), bw[:q].copy()


@numba.njit(cache=True)
def _nearest_centroid(cloud: FloatArray, kept: BoolArray) -> int:
    """The kept node nearest the centroid of the kept nodes (ties: smallest index)."""
    n = cloud.shape[0]
    cx = 0.0
    cy = 0.0
    cz = 0.0
    m = 0
    for i in range(n):
        if kept[i]:
            cx += cloud[i, 0]
            cy += cloud[i, 1]
            cz += cloud[i, 2]
            m += 1
    if m == 0:
        return -1
    cx /= m
    cy /= m
    cz /= m
    best = -1
    bd = np.inf
    for i in range(n):
        if kept[i]:
            dx = cloud[i, 0] - cx
            dy = cloud[i, 1] - cy
            dz = cloud[i, 2] - cz
            d2 = dx * dx + dy * dy + dz * dz
            if d2 < bd:
                bd = d2
                best = i
    return best


@numba.njit(cache=True, inline="always")
def _heap_push(keys: FloatArray, vals: IntArray, size: int, key: float, val: int) -> int:
    """Push onto the binary min-heap ``keys[:size]``; returns the new size.

    ``keys[size]`` (one past the end) is kept at ``+inf`` as a sentinel for
    :func:`_heap_pop`.
    """
    k = size
    while k > 0:
        parent = (k - 1) >> 1
        pk = keys[parent]
        if pk <= key:
            break
        keys[k] = pk
        vals[k] = vals[parent]
        k = parent
    keys[k] = key
    vals[k] = val
    keys[size + 1] = np.inf
    return size + 1


@numba.njit(cache=True, inline="always")
def _heap_pop(keys: FloatArray, vals: IntArray, size: int) -> int:
    """Remove the root of the heap (read it first from ``keys[0]``, ``vals[0]``).

    Bottom-up deletion: the hole left by the root moves down to a leaf along the smaller
    children (one comparison per level; the ``+inf`` sentinel past the end stands in for
    a missing right child), then the former last entry fills it and sifts up.
    """
    size -= 1
    key = keys[size]
    val = vals[size]
    keys[size] = np.inf
    k = 0
    while True:
        child = 2 * k + 1
        if child >= size:
            break
        if keys[child + 1] < keys[child]:
            child += 1
        keys[k] = keys[child]
        vals[k] = vals[child]
        k = child
    while k > 0:
        parent = (k - 1) >> 1
        pk = keys[parent]
        if pk <= key:
            break
        keys[k] = pk
        vals[k] = vals[parent]
        k = parent
    keys[k] = key
    vals[k] = val
    keys[size] = np.inf
    return size


@numba.njit(cache=True)
def _dijkstra(
    indptr: IntArray,
    indices: IntArray,
    weights: FloatArray,
    dist: FloatArray,
    sources: IntArray,
    heap_keys: FloatArray,
    heap_vals: IntArray,
) -> int:
    """Dijkstra on ``dist`` in place from ``sources`` (set to 0); returns nodes settled.

    Only distances that decrease are written, so on an array that already holds
    shortest distances to other sources this is the incremental pass.  The heap arrays
    must hold at least ``len(sources) + len(indices) + 2`` entries.
    """
    size = 0
    heap_keys[0] = np.inf
    for s in sources:
        dist[s] = 0.0
        size = _heap_push(heap_keys, heap_vals, size, 0.0, s)
    visits = 0
    while size > 0:
        d = heap_keys[0]
        u = heap_vals[0]
        size = _heap_pop(heap_keys, heap_vals, size)
        if d > dist[u]:
            continue  # stale entry (lazy deletion)
        visits += 1
        for e in range(indptr[u], indptr[u + 1]):
            v = indices[e]
            nd = d + weights[e]
            if nd < dist[v]:
                dist[v] = nd
                size = _heap_push(heap_keys, heap_vals, size, nd, v)
    return visits


@numba.njit(cache=True)
def _farthest(dist: FloatArray) -> int:
    """Node of the largest finite distance (ties: smallest index); -1 if none is > 0.

    Two passes (the maximum, then its first occurrence): the first has no data-dependent
    branch and runs several times faster than a running arg-max.
    """
    m = 0.0
    for i in range(dist.shape[0]):
        d = dist[i]
        m = d if (d > m and d < np.inf) else m
    if m <= 0.0:
        return -1
    for i in range(dist.shape[0]):
        if dist[i] == m:
            return i
    return -1


@numba.njit(cache=True)
def _extremum_step(
    indptr: IntArray,
    indices: IntArray,
    weights: FloatArray,
    dist: FloatArray,
    sources: IntArray,
    k: int,
    incremental: bool,
    heap_keys: FloatArray,
    heap_vals: IntArray,
) -> tuple[int, int]:
    """Find extremum ``k`` (0-based); ``sources[: k + 1]`` are the source and e¹ … eᵏ.

    Incremental: pass 0 is a full Dijkstra from ``sources[0]``; pass k > 0 runs from
    ``sources[k]`` on the kept ``dist``.  Restart: ``dist`` is reset and a full
    multi-source Dijkstra runs from ``sources[: k + 1]``.  Returns ``(node, visits)``,
    ``node = -1`` when no node is farther than 0.
    """
    if incremental and k > 0:
        visits = _dijkstra(indptr, indices, weights, dist, sources[k : k + 1], heap_keys, heap_vals)
    else:
        dist[:] = np.inf
        visits = _dijkstra(indptr, indices, weights, dist, sources[: k + 1], heap_keys, heap_vals)
    return _farthest(dist), visits


# --------------------------------------------------------------------------------------
# Python API
# --------------------------------------------------------------------------------------


def _check_cloud(
    cloud_w: NDArray[np.floating], pixel_index: NDArray[np.integer], image_shape: tuple[int, int]
) -> tuple[FloatArray, IntArray, int, int]:
    cloud = np.ascontiguousarray(cloud_w, dtype=np.float64)
    pix = np.ascontiguousarray(pixel_index, dtype=np.int64)
    if cloud.ndim != 2 or cloud.shape[1] != 3:
        raise ValueError(f"cloud_w must have shape (N, 3), got {cloud.shape}")
    if pix.shape != (cloud.shape[0],):
        raise ValueError(f"pixel_index must have shape ({cloud.shape[0]},), got {pix.shape}")
    if len(image_shape) != 2:
        raise ValueError(f"image_shape must be (h, w), got {image_shape}")
    h, w = int(image_shape[0]), int(image_shape[1])
    if h < 1 or w < 1:
        raise ValueError(f"image_shape must be positive, got {image_shape}")
    if not np.isfinite(cloud).all():
        raise ValueError("cloud_w holds non-finite coordinates")
    return cloud, pix, h, w


def _threshold_graph(
    cloud: FloatArray, pix: IntArray, h: int, w: int, threshold_m: float, max_step_m: float
) -> Graph:
    indptr, indices, weights, status = _neighbour_csr(
        cloud, pix, h, w, float(threshold_m), float(max_step_m)
    )
    if status == 1:
        raise ValueError(f"pixel_index must lie in [0, {h * w}) for an image of {h}x{w}")
    if status == 2:
        raise ValueError("pixel_index holds the same pixel twice")
    return Graph(indptr, indices, weights)


def build_graph(
    cloud_w: NDArray[np.floating],
    pixel_index: NDArray[np.integer],
    image_shape: tuple[int, int],
    threshold_m: float,
    *,
    max_depth_step_m: float = math.inf,
) -> Graph:
    """The pixel-neighbourhood graph of a cloud (step 1 of the module docstring).

    Parameters
    ----------
    cloud_w : (N, 3) float
        Points, metres (any frame; the tracker passes ``W``).
    pixel_index : (N,) int
        Flat (row-major) pixel index of each point in an image of ``image_shape``; no
        pixel twice.
    image_shape : (h, w)
        Image size, pixels.
    threshold_m : float
        Edges are kept when their 3-D length is strictly below this, metres.
    max_depth_step_m : float
        ... and their depth step ``|Δz|`` (z: the optical axis, in the camera frame and
        in ``W``) at most this, metres (default ``inf``: no such test, the paper's graph).

    Returns
    -------
    Graph
        Without bridges.

    Examples
    --------
    >>> import numpy as np
    >>> cloud = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.5, 0, 0]])
    >>> g = build_graph(cloud, np.array([0, 1, 2]), (1, 3), 0.05)
    >>> g.indptr.tolist(), g.indices.tolist()
    ([0, 1, 2, 2], [1, 0])
    """
    cloud, pix, h, w = _check_cloud(cloud_w, pixel_index, image_shape)
    return _threshold_graph(cloud, pix, h, w, threshold_m, max_depth_step_m)


def union_find_components(
    n_nodes: int, edges_i: NDArray[np.integer], edges_j: NDArray[np.integer]
) -> tuple[IntArray, IntArray]:
    """Connected components of an undirected graph by union–find.

    Parameters
    ----------
    n_nodes : int
        Number of nodes ``N``.
    edges_i, edges_j : (E,) int
        End nodes of each edge, in ``[0, N)``.

    Returns
    -------
    labels : (N,) int64
        Component of each node, numbered 0, 1, … in order of first appearance.
    sizes : (C,) int64
        Nodes per component.
    """
    a = np.ascontiguousarray(edges_i, dtype=np.int64)
    b = np.ascontiguousarray(edges_j, dtype=np.int64)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"edges_i and edges_j must be (E,) alike, got {a.shape}, {b.shape}")
    if a.size and (min(a.min(), b.min()) < 0 or max(a.max(), b.max()) >= n_nodes):
        raise ValueError(f"edge end nodes must lie in [0, {n_nodes})")
    g = _add_edges(
        np.zeros(int(n_nodes) + 1, dtype=np.int64), a[:0], np.zeros(0), a, b, np.ones(a.shape[0])
    )
    return _union_find(g[0], g[1])


def _bridge_limits(prm: ExtremaParams, n: int) -> tuple[int, float]:
    """Smallest component and longest bridge (metres) of the bridging rule for N = n."""
    if prm.bridging == "all":
        return prm.min_component_nodes, math.inf
    share_nodes = math.ceil(prm.min_bridge_share * n)
    return max(prm.min_component_nodes, share_nodes), float(prm.max_bridge_m)


def prepare_graph(
    cloud_w: NDArray[np.floating],
    pixel_index: NDArray[np.integer],
    image_shape: tuple[int, int],
    params: ExtremaParams | None = None,
) -> ExtremaGraph:
    """Graph, components, bridges and source (steps 1–3 of the module docstring).

    Parameters
    ----------
    cloud_w : (N, 3) float
        Foreground points, metres, tracker world frame.
    pixel_index : (N,) int
        Flat pixel index of each point (row-major) in an image of ``image_shape``.
    image_shape : (h, w)
        Image size, pixels.
    params : ExtremaParams, optional

    Returns
    -------
    ExtremaGraph
    """
    prm = params if params is not None else ExtremaParams()
    t0 = time.perf_counter()
    cloud, pix, h, w = _check_cloud(cloud_w, pixel_index, image_shape)
    n = cloud.shape[0]
    if n == 0:
        empty_i = np.zeros(0, dtype=np.int64)
        return ExtremaGraph(
            graph=Graph(np.zeros(1, dtype=np.int64), empty_i, np.zeros(0)),
            labels=empty_i,
            sizes=empty_i.copy(),
            torso=-1,
            kept=np.zeros(0, dtype=bool),
            bridges=np.zeros((0, 2), dtype=np.int64),
            bridge_m=np.zeros(0),
            source=-1,
            graph_seconds=0.0,
            components_seconds=0.0,
        )
    graph = _threshold_graph(cloud, pix, h, w, prm.edge_threshold_m, prm.max_depth_step_m)
    t1 = time.perf_counter()
    labels, sizes = _union_find(graph.indptr, graph.indices)
    min_nodes, max_len = _bridge_limits(prm, n)
    torso, kept, br, bw = _bridges(cloud, labels, sizes, min_nodes, max_len)
    source = _nearest_centroid(cloud, kept)
    t2 = time.perf_counter()
    if br.shape[0]:
        g = graph
        graph = Graph(*_add_edges(g.indptr, g.indices, g.weights_m, br[:, 0], br[:, 1], bw))
    t3 = time.perf_counter()
    return ExtremaGraph(
        graph=graph,
        labels=labels,
        sizes=sizes,
        torso=int(torso),
        kept=kept,
        bridges=br,
        bridge_m=bw,
        source=int(source),
        graph_seconds=(t1 - t0) + (t3 - t2),
        components_seconds=t2 - t1,
    )


def _heap_arrays(graph: Graph, n_sources: int) -> tuple[FloatArray, IntArray]:
    cap = graph.indices.shape[0] + n_sources + 2
    return np.empty(cap), np.empty(cap, dtype=np.int64)


def geodesic_distances(graph: Graph, sources: NDArray[np.integer]) -> FloatArray:
    """Multi-source geodesic distances (a full Dijkstra).

    Parameters
    ----------
    graph : Graph
    sources : (S,) int
        Source nodes (distance 0).

    Returns
    -------
    (N,) float64
        Distance of each node to its nearest source along the graph, metres; ``inf`` where
        unreachable.
    """
    src = np.ascontiguousarray(sources, dtype=np.int64).reshape(-1)
    n = graph.n_nodes
    if src.size and (src.min() < 0 or src.max() >= n):
        raise ValueError(f"sources must lie in [0, {n})")
    dist = np.full(n, np.inf)
    keys, vals = _heap_arrays(graph, src.shape[0])
    _dijkstra(graph.indptr, graph.indices, graph.weights_m, dist, src, keys, vals)
    return dist


def extrema_on_graph(
    graph: Graph,
    source: int,
    n_extrema: int,
    *,
    variant: Variant = "incremental",
    return_distances: bool = False,
) -> tuple[IntArray, FloatArray, IntArray, FloatArray, FloatArray | None]:
    """The first ``n_extrema`` geodesic extrema from ``source`` (step 4).

    Parameters
    ----------
    graph : Graph
    source : int
        Source node (``-1``: none, no extrema).
    n_extrema : int
        How many to find at most.
    variant : {"incremental", "restart"}
        The incremental Dijkstra of §3.2, or the restart reference of [20] (a full
        multi-source Dijkstra per extremum).  Both give the same extrema.
    return_distances : bool
        Also return the distance array after each pass.

    Returns
    -------
    indices : (n,) int64
        Extrema (``n <= n_extrema``: the search stops when no node is farther than 0).
    geodesic_m : (n,) float64
        Distance of each extremum to the earlier sources when found, metres.
    visits : (n,) int64
        Nodes settled per pass.
    seconds : (n,) float64
        Wall time per pass, seconds.
    distances : (n, N) float64 or None
        Row ``k``: geodesic distance of every node to {source, e¹ … eᵏ⁻¹}, the array
        eᵏ was taken from (``inf`` for nodes not connected to the source).
    """
    if variant not in ("incremental", "restart"):
        raise ValueError(f"variant must be 'incremental' or 'restart', got {variant!r}")
    if n_extrema < 0:
        raise ValueError(f"n_extrema must be >= 0, got {n_extrema}")
    n = graph.n_nodes
    if source >= n:
        raise ValueError(f"source {source} is not a node of a graph of {n} nodes")
    incremental = variant == "incremental"
    idx = np.zeros(n_extrema, dtype=np.int64)
    geo = np.zeros(n_extrema)
    visits = np.zeros(n_extrema, dtype=np.int64)
    secs = np.zeros(n_extrema)
    hist = np.zeros((n_extrema, n)) if return_distances else None
    found = 0
    if source >= 0 and n_extrema > 0:
        sources = np.empty(n_extrema + 1, dtype=np.int64)
        sources[0] = source
        dist = np.empty(n)
        keys, vals = _heap_arrays(graph, n_extrema + 1)
        ip, ind, wt = graph.indptr, graph.indices, graph.weights_m
        for k in range(n_extrema):
            t0 = time.perf_counter()
            e, v = _extremum_step(ip, ind, wt, dist, sources, k, incremental, keys, vals)
            secs[k] = time.perf_counter() - t0
            visits[k] = v
            if hist is not None:
                hist[k] = dist
            if e < 0:
                break
            idx[k] = e
            geo[k] = dist[e]
            sources[k + 1] = e
            found = k + 1
    return (
        idx[:found],
        geo[:found],
        visits[:found],
        secs[:found],
        None if hist is None else hist[:found],
    )


def geodesic_extrema(
    cloud_w: NDArray[np.floating],
    pixel_index: NDArray[np.integer],
    image_shape: tuple[int, int],
    params: ExtremaParams | None = None,
    *,
    variant: Variant = "incremental",
) -> ExtremaResult:
    """The first ``params.n_extrema`` geodesic extrema of a depth-image cloud (§3.2).

    Parameters
    ----------
    cloud_w : (N, 3) float
        Foreground points, metres, tracker world frame ``W`` (any metric frame works).
    pixel_index : (N,) int
        Flat (row-major) pixel index of each point in an image of ``image_shape``; the
        8-neighbourhood of the image gives the graph.  No pixel twice.
    image_shape : (h, w)
        Size of the image the cloud came from, pixels.
    params : ExtremaParams, optional
    variant : {"incremental", "restart"}
        Incremental Dijkstra (the paper's method) or the restart reference of [20]; the
        extrema are the same, only the cost differs.

    Returns
    -------
    ExtremaResult
        Fewer than ``n_extrema`` extrema when the kept graph has too few nodes; an empty
        result for an empty cloud.

    Raises
    ------
    ValueError
        On malformed arrays (wrong shapes, non-finite points, pixel indices out of range
        or repeated).

    Examples
    --------
    >>> import numpy as np
    >>> x = 0.01 * np.arange(11.0)
    >>> strip = np.stack([x, np.zeros(11), np.zeros(11)], axis=1)
    >>> res = geodesic_extrema(strip, np.arange(11), (1, 11), ExtremaParams(n_extrema=2,
    ...     n_features=1, min_component_nodes=1))
    >>> res.source, res.indices.tolist(), res.geodesic_m.round(6).tolist()
    (5, [0, 10], [0.05, 0.05])
    """
    prm = params if params is not None else ExtremaParams()
    eg = prepare_graph(cloud_w, pixel_index, image_shape, prm)
    cloud = np.asarray(cloud_w, dtype=np.float64)
    idx, geo, visits, secs, _ = extrema_on_graph(
        eg.graph, eg.source, prm.n_extrema, variant=variant
    )
    return ExtremaResult(
        indices=idx,
        points_w=cloud[idx].reshape(-1, 3),
        geodesic_m=geo,
        visits=visits,
        seconds=secs,
        source=eg.source,
        n_kept_nodes=eg.n_kept_nodes,
        n_components=eg.n_components,
        n_kept_components=eg.n_kept_components,
        graph_seconds=eg.graph_seconds,
        components_seconds=eg.components_seconds,
    )
