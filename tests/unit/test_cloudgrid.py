"""The grid nearest-point index (posetrack.tracking.cloudgrid) against scipy's kd-tree."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from posetrack.body.mesh import build_mesh
from posetrack.body.skeleton import N_DOF, default_skeleton
from posetrack.body.vertex_sets import correspondence_vertices
from posetrack.tracking.cloudgrid import CloudGrid
from posetrack.tracking.kinematics import SkinModel
from posetrack.tracking.localopt import refine


def _same_as_kd_tree(cloud: np.ndarray, q: np.ndarray, cell: float, bound: float) -> None:
    d, i = CloudGrid(cloud, cell).query(q, distance_upper_bound=bound)
    assert d.shape == i.shape == (q.shape[0],)
    if cloud.shape[0] == 0:
        assert np.all(np.isinf(d)) and np.all(i == 0)
        return
    dr, _ = cKDTree(cloud).query(q, k=1, distance_upper_bound=bound)
    np.testing.assert_array_equal(d, dr)  # bit for bit
    found = np.isfinite(d)
    np.testing.assert_array_equal(i[~found], cloud.shape[0])
    # where several points are equally near the grid may name another of them
    np.testing.assert_array_equal(np.linalg.norm(cloud[i[found]] - q[found], axis=1), d[found])


@settings(max_examples=80, deadline=None)
@given(
    n=st.integers(0, 300),
    m=st.integers(0, 50),
    log_cell=st.floats(-2.5, 0.3),
    bounded=st.booleans(),
    log_bound=st.floats(-3.0, 0.5),
    spread=st.floats(0.01, 4.0),
    seed=st.integers(0, 2**31 - 1),
)
def test_grid_matches_the_kd_tree(
    n: int, m: int, log_cell: float, bounded: bool, log_bound: float, spread: float, seed: int
) -> None:
    """Clouds flat or round, queries inside and far outside the grid, cells from 3 mm to
    2 m, with and without a bound."""
    rng = np.random.default_rng(seed)
    cloud = rng.normal(size=(n, 3)) * rng.uniform(0.0, 1.5, size=3)
    q = rng.normal(size=(m, 3)) * spread
    _same_as_kd_tree(cloud, q, 10.0**log_cell, 10.0**log_bound if bounded else math.inf)


def test_grid_by_hand() -> None:
    cloud = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    g = CloudGrid(cloud, 0.25)
    d, i = g.query(np.array([[0.9, 0.0, 0.0], [0.0, 1.2, 0.0], [5.0, 5.0, 5.0]]))
    np.testing.assert_allclose(d, [0.1, 0.8, math.sqrt(25 + 9 + 25)])
    np.testing.assert_array_equal(i, [1, 2, 2])
    d, i = g.query(np.array([[0.9, 0.0, 0.0], [0.0, 1.2, 0.0]]), distance_upper_bound=0.5)
    np.testing.assert_array_equal(i, [1, 3])
    assert d[0] == pytest.approx(0.1) and math.isinf(d[1])
    # a point exactly at the bound is not within it (as the kd-tree)
    d, i = g.query(np.array([[0.5, 0.0, 0.0]]), distance_upper_bound=0.5)
    assert math.isinf(d[0]) and i[0] == 3
    # equally near points: the lower index
    d, i = g.query(np.array([[0.5, 0.0, 0.0]]))
    assert (d[0], i[0]) == (0.5, 0)


def test_a_wide_cloud_gets_larger_cells() -> None:
    cloud = np.array([[0.0, 0.0, 0.0], [1000.0, 1000.0, 1000.0]])
    g = CloudGrid(cloud, 0.01)
    assert g.cell_m > 0.01 and np.prod(np.floor(1000.0 / g.cell_m) + 1) <= 2_000_000
    d, i = g.query(np.array([[999.0, 1000.0, 1000.0]]))
    assert (d[0], i[0]) == (1.0, 1)


@pytest.mark.parametrize(
    "points, kwargs, match",
    [
        (np.zeros((4, 2)), {}, "shape"),
        (np.array([[0.0, np.nan, 0.0]]), {}, "finite"),
        (np.zeros((4, 3)), {"cell_m": 0.0}, "cell_m"),
    ],
)
def test_bad_grids(points: np.ndarray, kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        CloudGrid(points, **kwargs)


def test_bad_queries() -> None:
    g = CloudGrid(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="k=1"):
        g.query(np.zeros((1, 3)), k=2)
    with pytest.raises(ValueError, match="shape"):
        g.query(np.zeros(3))
    with pytest.raises(ValueError, match="distance_upper_bound"):
        g.query(np.zeros((1, 3)), distance_upper_bound=-1.0)


def test_refine_is_the_same_on_either_index() -> None:
    """The local optimisation against a body's own surface, perturbed, lands on the same
    pose bit for bit whichever index answers its queries."""
    sk = default_skeleton()
    mesh = build_mesh(sk)
    model = SkinModel.build(sk, mesh, correspondence_vertices(mesh))
    truth = np.zeros(N_DOF)
    truth[2] = -3.0
    cloud = SkinModel.build(sk, mesh).skin(truth)
    rng = np.random.default_rng(0)
    start = truth.copy()
    start[3:] += rng.normal(size=N_DOF - 3) * 0.05
    start[:3] += np.array([0.03, -0.02, 0.04])
    a = refine(start, CloudGrid(cloud), cloud, model).theta
    b = refine(start, cKDTree(cloud), cloud, model).theta
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - start).max() > 1e-3  # it did move
