"""Plausible bridging and the depth-step test of the extrema graph (beyond the paper).

Hand-made clouds on a pixel pitch of ``S = 2**-7`` m (7.8 mm), as in ``test_extrema.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from posetrack.errors import ConfigError
from posetrack.tracking.extrema import (
    ExtremaParams,
    _bridges,
    build_graph,
    extrema_on_graph,
    geodesic_distances,
    geodesic_extrema,
    prepare_graph,
)

S = 2.0**-7  # metres

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

PAPER = {"bridging": "all", "max_depth_step_m": 0.07}  # = edge_threshold_m: no depth test


def _cloud(z: FloatArray) -> tuple[FloatArray, IntArray, tuple[int, int]]:
    """The points of an (h, w) depth map (NaN: no point), x = S·u, y = −S·v, z as given."""
    h, w = z.shape
    vv, uu = np.mgrid[0:h, 0:w]
    pts = np.stack([S * uu, -S * vv, z], axis=-1)
    ok = np.isfinite(z)
    return pts[ok], np.flatnonzero(ok), (h, w)


def test_defaults_and_bad_values() -> None:
    p = ExtremaParams()
    assert p.bridging == "plausible"
    assert 0.0 < p.max_depth_step_m < p.edge_threshold_m
    assert 0.0 < p.min_bridge_share < 0.05 and 0.1 <= p.max_bridge_m <= 1.0
    bad: list[dict[str, object]] = [
        {"bridging": "some"},
        {"max_depth_step_m": 0.0},
        {"max_depth_step_m": math.nan},
        {"min_bridge_share": 1.0},
        {"min_bridge_share": -0.1},
        {"max_bridge_m": 0.0},
        {"max_bridge_m": True},
        {"max_bridge_m": math.inf},  # not representable in the JSON of a result
        {"max_depth_step_m": math.inf},
    ]
    for kw in bad:
        with pytest.raises(ConfigError, match="extrema"):
            ExtremaParams(**kw)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- bridging


def _body_and_speck(gap_px: int) -> tuple[FloatArray, IntArray, tuple[int, int], int]:
    """A 10×20 body slab and a 2×3 speck ``gap_px`` pixels to its right, same depth."""
    w = 20 + gap_px + 3
    z = np.full((10, w), np.nan)
    z[:, :20] = 0.0
    z[4:6, 20 + gap_px :] = 0.0
    pts, pix, shape = _cloud(z)
    return pts, pix, shape, 200


def test_a_speck_far_away_is_not_bridged_and_gives_no_extremum() -> None:
    gap = 77  # 0.6 m: the speck's nearest point is 78 S = 0.609 m from the body
    pts, pix, shape, n_body = _body_and_speck(gap)
    speck = np.flatnonzero(pts[:, 0] > 0.3)
    assert speck.size == 6 and pts.shape[0] == n_body + 6
    prm = ExtremaParams(max_bridge_m=0.3, min_bridge_share=0.0)
    eg = prepare_graph(pts, pix, shape, prm)
    assert eg.n_components == 2 and eg.n_kept_components == 1
    assert eg.bridges.shape == (0, 2) and not eg.kept[speck].any()
    res = geodesic_extrema(pts, pix, shape, prm)
    assert res.n == 20 and not np.isin(res.indices, speck).any()
    # the paper's bridging joins it and its far end is the first extremum
    old = geodesic_extrema(pts, pix, shape, ExtremaParams(**PAPER))  # type: ignore[arg-type]
    assert old.n_kept_components == 2 and old.indices[0] in speck
    assert old.geodesic_m[0] > 0.6


def test_bridge_length_limit_is_strict() -> None:
    pts, pix, shape, _ = _body_and_speck(37)  # 38 S = 0.297 m apart
    d = 38 * S
    near = ExtremaParams(max_bridge_m=d + 1e-9, min_bridge_share=0.0)
    assert prepare_graph(pts, pix, shape, near).bridge_m.tolist() == [d]
    at = ExtremaParams(max_bridge_m=d, min_bridge_share=0.0)
    assert prepare_graph(pts, pix, shape, at).n_kept_components == 1


def test_a_speck_too_small_for_the_cloud_is_not_bridged() -> None:
    pts, pix, shape, _ = _body_and_speck(3)  # close by: 4 S = 3 cm
    n = pts.shape[0]  # 206
    # 6 nodes: bridged when 6 >= ceil(share * N)
    eg = prepare_graph(pts, pix, shape, ExtremaParams(min_bridge_share=5.5 / n))
    assert eg.n_kept_components == 2
    eg = prepare_graph(pts, pix, shape, ExtremaParams(min_bridge_share=6.5 / n))
    assert eg.n_kept_components == 1 and eg.n_kept_nodes == 200
    # min_component_nodes still applies on its own
    prm = ExtremaParams(min_bridge_share=0.0, min_component_nodes=7)
    assert prepare_graph(pts, pix, shape, prm).n_kept_components == 1


# --------------------------------------------------------------------------- short cuts


def _arm_in_front_of_torso() -> tuple[FloatArray, IntArray, tuple[int, int], int, float, int]:
    """A torso slab (60×30 px at z = 0) with an arm lying on it, 8 cm in front.

    The arm is a strip two pixels wide (columns 4–5) from row 2 down to row 57, in front
    of the slab in the image (it hides the slab behind it; the slab's pixels on both
    sides touch it).  Rows 2–5 are the shoulder: a ramp from the slab up to 8 cm in
    front, 2 cm per row.  The torso pixels beside the arm's lower half bulge 3 cm
    forwards (noise, a fold of clothing): there the depth step to the arm is 5 cm and
    the 3-D distance 5.1 cm, below the 3-D threshold of 7 cm.

    Returns the cloud, pixel indices, shape, the node of the arm's tip (row 57, column
    4), the arm's length along the strip from the top of the ramp (row 5) to the tip,
    metres, and the node on top of the ramp (row 5, column 4; column 5 is the next).
    """
    h, w = 60, 30
    z = np.zeros((h, w))
    z[2:58, 4:6] = 0.08
    for k, r in enumerate(range(2, 6)):
        z[r, 4:6] = 0.02 * (k + 1)
    z[30:58, 3] += 0.03
    z[30:58, 6] += 0.03
    pts, pix, shape = _cloud(z)
    tip = int(np.flatnonzero(pix == 57 * w + 4)[0])
    top = int(np.flatnonzero(pix == 5 * w + 4)[0])
    return pts, pix, shape, tip, (57 - 5) * S, top


def test_an_arm_in_front_of_the_torso_is_not_short_cut() -> None:
    pts, pix, shape, tip, arm_m, top = _arm_in_front_of_torso()
    prm = ExtremaParams(max_depth_step_m=0.04)
    eg = prepare_graph(pts, pix, shape, prm)
    assert eg.n_components == 1  # joined at the shoulder only
    src = eg.source
    assert pts[src, 2] == 0.0  # the source lies on the torso
    d = geodesic_distances(eg.graph, np.array([src]))
    assert d[tip] >= arm_m
    # the path runs down the whole arm from the top of the ramp
    assert d[tip] >= min(d[top], d[top + 1]) + arm_m - 1e-12
    # the tip is the first extremum
    idx, geo, _, _, _ = extrema_on_graph(eg.graph, src, 1)
    assert idx[0] == tip and geo[0] == d[tip]
    # the paper's graph takes the short cut through the bulge
    old = prepare_graph(pts, pix, shape, ExtremaParams(**PAPER))  # type: ignore[arg-type]
    assert old.source == src
    d_old = geodesic_distances(old.graph, np.array([src]))
    assert d_old[tip] < arm_m and d_old[tip] < 0.6 * d[tip]


def test_depth_step_test_by_hand() -> None:
    # three points in a row: steps of 3 cm and 5 cm in z, 1 cm apart in x
    pts = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.03], [0.02, 0.0, -0.02]])
    pix = np.arange(3)
    assert build_graph(pts, pix, (1, 3), 0.07).n_edges == 2
    assert build_graph(pts, pix, (1, 3), 0.07, max_depth_step_m=0.05).n_edges == 2  # <= kept
    g = build_graph(pts, pix, (1, 3), 0.07, max_depth_step_m=0.04)
    assert g.n_edges == 1 and g.indices[g.indptr[0] : g.indptr[1]].tolist() == [1]


@pytest.mark.parametrize("seed", range(3))
def test_incremental_equals_restart_with_the_new_graph(seed: int) -> None:
    rng = np.random.default_rng(seed)
    h, w = 30, 40
    z = 0.1 * (np.arange(w)[None, :] // 8) + 0.02 * rng.standard_normal((h, w))
    z[rng.random((h, w)) < 0.15] = np.nan
    pts, pix, shape = _cloud(z)
    prm = ExtremaParams(max_depth_step_m=0.03, min_component_nodes=5)
    eg = prepare_graph(pts, pix, shape, prm)
    assert eg.n_kept_components >= 2
    inc = extrema_on_graph(eg.graph, eg.source, 20, variant="incremental", return_distances=True)
    rst = extrema_on_graph(eg.graph, eg.source, 20, variant="restart", return_distances=True)
    assert np.array_equal(inc[0], rst[0]) and np.array_equal(inc[1], rst[1])
    assert inc[4] is not None and rst[4] is not None and np.array_equal(inc[4], rst[4])


def _bridges_by_every_pair(
    cloud: FloatArray, labels: IntArray, sizes: IntArray, min_nodes: int, max_len: float
) -> tuple[int, list[tuple[int, int, float]]]:
    """The bridging rule over every pair: per candidate component, the pair shorter than
    ``max_len`` that is least by (distance, component node, torso node)."""
    torso = int(np.argmax(sizes))  # the first of equally large ones
    out = []
    for c in range(sizes.size):
        if c == torso or sizes[c] < min_nodes:
            continue
        a_nodes, t_nodes = np.flatnonzero(labels == c), np.flatnonzero(labels == torso)
        diff = cloud[a_nodes][:, None, :] - cloud[t_nodes][None, :, :]
        d2 = (diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1]) + diff[..., 2] ** 2
        best = min(
            (float(d2[i, j]), int(a_nodes[i]), int(t_nodes[j]))
            for i in range(a_nodes.size)
            for j in range(t_nodes.size)
        )
        if best[0] < max_len * max_len:
            out.append((best[1], best[2], math.sqrt(best[0])))
    return torso, out


@pytest.mark.parametrize("seed", range(12))
def test_bridges_are_the_least_pairs_of_every_pair(seed: int) -> None:
    # random components on a coarse lattice, so that many pairs are equally near
    rng = np.random.default_rng(seed)
    n = int(rng.integers(30, 300))
    cloud = rng.integers(-12, 13, size=(n, 3)).astype(np.float64) * 0.02
    if seed % 3 == 0:
        cloud[n // 2 :] = cloud[: n - n // 2]  # duplicated points: ties at distance 0
    labels = rng.integers(0, int(rng.integers(2, 7)), size=n).astype(np.int64)
    labels[0] = 0  # every label up to the largest one is used
    _, labels = np.unique(labels, return_inverse=True)
    sizes = np.bincount(labels).astype(np.int64)
    for min_nodes, max_len in ((1, math.inf), (4, 0.05), (10, 0.2)):
        torso, kept, br, bw = _bridges(cloud, labels, sizes, min_nodes, max_len)
        want_torso, want = _bridges_by_every_pair(cloud, labels, sizes, min_nodes, max_len)
        assert torso == want_torso
        assert [(int(a), int(b)) for a, b in br] == [(a, b) for a, b, _ in want]
        np.testing.assert_array_equal(bw, [w for _, _, w in want])
        bridged = {int(labels[a]) for a, _ in br} | {torso}
        np.testing.assert_array_equal(kept, np.isin(labels, sorted(bridged)))
