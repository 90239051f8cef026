"""Cost of the n-th geodesic extremum, incremental against restart (paper Fig. 3).

For one cloud, :func:`extrema_cost_per_n` measures, for n = 1 … ``params.n_extrema``, the
nodes settled and the wall time of the Dijkstra pass that finds the n-th extremum, for
the incremental Dijkstra of §3.2 and for the restart reference of [20] (a new full
multi-source Dijkstra per extremum).  Times are medians over repeated runs on the same
prepared graph; the graph construction and the components/bridging stage are timed
separately.  :func:`bench_extrema` does that for frames of a sequence, prepared as the
tracker prepares them, and averages over the frames (``posetrack bench-extrema``; the
plot of Fig. 3 in ``posetrack evaluate --extrema``).
"""

from __future__ import annotations

import dataclasses
import statistics
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypedDict

import numpy as np
from numpy.typing import NDArray

from posetrack.io.sequence import SequenceReader
from posetrack.provenance import make_provenance
from posetrack.tracking.extrema import ExtremaParams, extrema_on_graph, prepare_graph
from posetrack.tracking.prepare import prepare
from posetrack.tracking.tracker import TrackerParams

__all__ = ["ExtremaBenchmark", "ExtremaCost", "bench_extrema", "extrema_cost_per_n"]


class ExtremaCost(TypedDict):
    """What :func:`extrema_cost_per_n` returns (lists are indexed by n − 1).

    Keys
    ----
    n : list of int
        1, 2, … up to the number of extrema found (``params.n_extrema`` unless the kept
        graph has too few nodes).
    incremental_visits, restart_visits : list of int
        Nodes settled by the pass that finds the n-th extremum.
    incremental_ms, restart_ms : list of float
        Median wall time of that pass, milliseconds (kernel call, farthest-node search
        and the Python call around them, a microsecond or two).
    incremental_total_ms, restart_total_ms : float
        Median over repeats of the time of all passes, milliseconds.
    graph_ms, components_ms : float
        Median time of the graph construction (edges, CSR, bridge edges) and of
        union–find, bridging and the source, milliseconds.
    visits_ratio : float
        Sum of restart visits over sum of incremental visits (``nan`` if none).
    same_extrema : bool
        Whether both variants found the same extrema (they must).
    n_nodes, n_kept_nodes, n_components : int
        Cloud size, nodes in kept components, components of the threshold graph.
    repeats : int
        Timed runs per measurement.
    """

    n: list[int]
    incremental_visits: list[int]
    incremental_ms: list[float]
    restart_visits: list[int]
    restart_ms: list[float]
    incremental_total_ms: float
    restart_total_ms: float
    graph_ms: float
    components_ms: float
    visits_ratio: float
    same_extrema: bool
    n_nodes: int
    n_kept_nodes: int
    n_components: int
    repeats: int


def extrema_cost_per_n(
    cloud_w: NDArray[np.floating],
    pixel_index: NDArray[np.integer],
    image_shape: tuple[int, int],
    params: ExtremaParams | None = None,
    *,
    repeats: int = 5,
) -> ExtremaCost:
    """Nodes visited and time per extremum, incremental and restart (Fig. 3).

    Parameters
    ----------
    cloud_w : (N, 3) float
        Foreground points, metres, tracker world frame.
    pixel_index : (N,) int
        Flat pixel index of each point (row-major) in an image of ``image_shape``.
    image_shape : (h, w)
        Image size, pixels.
    params : ExtremaParams, optional
        ``n_extrema`` sets the largest n (default 20).
    repeats : int
        Timed runs of each measurement (after one untimed warm-up run); medians are
        reported.

    Returns
    -------
    ExtremaCost
        A plain dict (see :class:`ExtremaCost`).

    Examples
    --------
    >>> import numpy as np
    >>> x = 0.01 * np.arange(30.0)
    >>> cloud = np.stack([x, np.zeros(30), np.zeros(30)], axis=1)
    >>> cost = extrema_cost_per_n(cloud, np.arange(30), (1, 30), repeats=1)
    >>> cost["n"][:3], cost["restart_visits"][:3], cost["same_extrema"]
    ([1, 2, 3], [30, 30, 30], True)
    """
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    prm = params if params is not None else ExtremaParams()
    eg = prepare_graph(cloud_w, pixel_index, image_shape, prm)  # warm-up, and the graph
    graph_s, comp_s = [], []
    for _ in range(repeats):
        g = prepare_graph(cloud_w, pixel_index, image_shape, prm)
        graph_s.append(g.graph_seconds)
        comp_s.append(g.components_seconds)
    per_variant: dict[str, tuple[list[int], list[float], float, list[int]]] = {}
    for variant in ("incremental", "restart"):
        idx, _, visits, _, _ = extrema_on_graph(eg.graph, eg.source, prm.n_extrema, variant=variant)
        runs = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            run = extrema_on_graph(eg.graph, eg.source, prm.n_extrema, variant=variant)
            total = time.perf_counter() - t0
            runs.append((run[3], total))
        ms = [1e3 * statistics.median(float(r[0][k]) for r in runs) for k in range(idx.shape[0])]
        total_ms = 1e3 * statistics.median(r[1] for r in runs)
        per_variant[variant] = (visits.tolist(), ms, total_ms, idx.tolist())
    inc, rst = per_variant["incremental"], per_variant["restart"]
    s_inc = sum(inc[0])
    return ExtremaCost(
        n=list(range(1, len(inc[0]) + 1)),
        incremental_visits=inc[0],
        incremental_ms=inc[1],
        restart_visits=rst[0],
        restart_ms=rst[1],
        incremental_total_ms=inc[2],
        restart_total_ms=rst[2],
        graph_ms=1e3 * statistics.median(graph_s),
        components_ms=1e3 * statistics.median(comp_s),
        visits_ratio=sum(rst[0]) / s_inc if s_inc else float("nan"),
        same_extrema=inc[3] == rst[3],
        n_nodes=int(np.asarray(cloud_w).shape[0]),
        n_kept_nodes=eg.n_kept_nodes,
        n_components=eg.n_components,
        repeats=repeats,
    )


class ExtremaBenchmark(TypedDict):
    """What :func:`bench_extrema` returns (the file ``posetrack bench-extrema`` writes).

    Keys
    ----
    kind : str
        ``"posetrack-extrema-cost"``.
    sequence, sequence_file, resolution : str
    frames : list of int
        The frames measured.
    n : list of int
        1, 2, … up to the most extrema any frame gave.
    incremental_visits, restart_visits : list of float
        Mean nodes settled for the n-th extremum, over the frames that reach n.
    incremental_ms, restart_ms : list of float
        Mean of the per-frame median times, milliseconds.
    visits_ratio : float or None
        Sum of restart visits over sum of incremental visits.
    same_extrema : bool
        Whether both variants found the same extrema in every frame.
    per_frame : list of ExtremaCost
    provenance : dict
    """

    kind: str
    sequence: str
    sequence_file: str
    resolution: str
    frames: list[int]
    n: list[int]
    incremental_visits: list[float]
    restart_visits: list[float]
    incremental_ms: list[float]
    restart_ms: list[float]
    visits_ratio: float | None
    same_extrema: bool
    per_frame: list[ExtremaCost]
    provenance: Mapping[str, Any]


def _mean_per_n(values: list[list[int]] | list[list[float]], n_max: int) -> list[float]:
    """The mean at each n (index n - 1) over the frames that reach n."""
    return [float(np.mean([float(v[i]) for v in values if len(v) > i])) for i in range(n_max)]


def bench_extrema(
    sequence_path: str | Path,
    params: TrackerParams | None = None,
    *,
    frames: int = 10,
    repeats: int = 3,
    command: str | None = None,
    config: Mapping[str, Any] | None = None,
) -> ExtremaBenchmark:
    """Nodes visited and time for the n-th extremum over frames of a sequence (Fig. 3).

    ``frames`` frames evenly spaced over the sequence are prepared as the tracker does
    (``params.prep`` at ``params.loop.resolution``) and measured with
    :func:`extrema_cost_per_n`; frames with fewer than ``params.loop.min_points`` points are
    skipped.  The per-n numbers are means over the frames that reach that n.

    Parameters
    ----------
    sequence_path : str or Path
        A sequence file (``posetrack synth``, ``posetrack import``).
    params : TrackerParams, optional
        Its ``prep``, ``resolution``, ``min_points`` and ``extrema`` are used.
    frames : int
        Frames measured, evenly spaced.
    repeats : int
        Timed runs per measurement (:func:`extrema_cost_per_n`).
    command : str, optional
        The command line, for the provenance record.
    config : mapping, optional
        The resolved configuration, for the provenance record.

    Returns
    -------
    ExtremaBenchmark
        A plain dict (``posetrack evaluate --extrema`` reads it back).
    """
    prm = params if params is not None else TrackerParams()
    if frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    prep = dataclasses.replace(prm.prep, resolution=prm.loop.resolution)
    per_frame: list[ExtremaCost] = []
    used: list[int] = []
    with SequenceReader(sequence_path) as reader:
        seq = reader.sequence
        f = reader.n_frames
        picks = np.unique(np.linspace(0, f - 1, min(f, frames)).round().astype(np.int64))
        for k in picks:
            fr = prepare(reader.read_frame(int(k)), seq.background_m, seq.camera, prep)
            if fr.n_points < max(prm.loop.min_points, 2):
                continue
            per_frame.append(
                extrema_cost_per_n(
                    fr.cloud_w, fr.pixel_index, fr.mask.shape, prm.extrema, repeats=repeats
                )
            )
            used.append(int(k))
    n_max = max((len(c["n"]) for c in per_frame), default=0)
    inc = _mean_per_n([c["incremental_visits"] for c in per_frame], n_max)
    rst = _mean_per_n([c["restart_visits"] for c in per_frame], n_max)
    return ExtremaBenchmark(
        kind="posetrack-extrema-cost",
        sequence=seq.name,
        sequence_file=str(sequence_path),
        resolution=prm.loop.resolution,
        frames=used,
        n=list(range(1, n_max + 1)),
        incremental_visits=inc,
        restart_visits=rst,
        incremental_ms=_mean_per_n([c["incremental_ms"] for c in per_frame], n_max),
        restart_ms=_mean_per_n([c["restart_ms"] for c in per_frame], n_max),
        visits_ratio=(sum(rst) / sum(inc)) if sum(inc) > 0 else None,
        same_extrema=all(bool(c["same_extrema"]) for c in per_frame),
        per_frame=per_frame,
        provenance=make_provenance(
            command=command, config=dict(config or {}), inputs=[sequence_path]
        ),
    )
