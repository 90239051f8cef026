"""Tracking results: one HDF5 file per tracked sequence (``posetrack track``).

The layout is documented in ``datasets/FORMAT.md`` ("Tracking result").
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from numpy.typing import NDArray

from posetrack.body.skeleton import JOINT_NAMES, N_DOF, N_JOINTS, dof_names
from posetrack.errors import InputFileError
from posetrack.io.atomic import atomic_path

FloatArray = NDArray[np.float64]

__all__ = ["STAGES", "ResultError", "TrackResult", "read_result", "write_result"]

SCHEMA_VERSION = 1
KIND = "posetrack-track-result"
#: The timing columns, in order.
STAGES = ("prep", "local_opt", "extrema", "lookup", "voting")


class ResultError(InputFileError):
    """A tracking-result file is missing, malformed or of an unknown schema."""


@dataclass(frozen=True, eq=False)
class TrackResult:
    """The tracker's output for one sequence.

    Attributes
    ----------
    sequence_name : str
    sequence_file : str
        The sequence file that was tracked.
    mode : {"hybrid", "local", "db"}
    resolution : {"full", "half"}
    theta : (F, N_DOF) float64
        Final pose per frame, tracker world frame (camera frame turned 180° about x).
    joints_cam : (F, 20, 3) float64
        Estimated joints, metres, the sequence's camera frame.
    markers_cam : (F, M, 3) float64
        The estimated mesh's vertices at the sequence's ``marker_vertex`` (NaN where the
        sequence has no vertex for a marker), camera frame.
    winner : (F,) int8
        0 = local optimisation, 1 = database, -1 = frame not tracked.
    vote_m : (F, 2) float64
        The two eq. 6 sums (local, database), metres; NaN where not computed.
    extrema_cam : (F, 20, 3) float64
        The first 20 geodesic extrema, camera frame; NaN where fewer were found.
    tracked : (F,) bool
        False where the frame had no usable person (the previous pose was kept).
    timing_ms : (F, 5) float64
        Milliseconds per stage, :data:`STAGES` order.
    extra : dict of str -> (F, ...) arrays
        Further per-frame diagnostics (e.g. ``n_points``, ``heading_rad``).
    config : dict
        The resolved configuration.
    provenance : dict
    """

    sequence_name: str
    sequence_file: str
    mode: str
    resolution: str
    theta: FloatArray
    joints_cam: FloatArray
    markers_cam: FloatArray
    winner: NDArray[np.int8]
    vote_m: FloatArray
    extrema_cam: FloatArray
    tracked: NDArray[np.bool_]
    timing_ms: FloatArray
    extra: dict[str, NDArray[Any]] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, Any] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.theta.shape[0])


def write_result(res: TrackResult, path: str | Path) -> None:
    """Write a result file atomically."""
    with (
        atomic_path(path, suffix=".h5.tmp") as tmp,
        h5py.File(tmp, "w", libver=("v110", "v110")) as h5,
    ):
        a = h5.attrs
        a["kind"] = KIND
        a["schema_version"] = SCHEMA_VERSION
        a["sequence_name"] = res.sequence_name
        a["sequence_file"] = res.sequence_file
        a["mode"] = res.mode
        a["resolution"] = res.resolution
        a["joint_names"] = json.dumps(list(JOINT_NAMES))
        a["dof_names"] = json.dumps(list(dof_names()))
        a["config"] = json.dumps(res.config, sort_keys=True, default=str)
        a["provenance"] = json.dumps(res.provenance, sort_keys=True, default=str)
        a["frames"] = (
            "theta: tracker world frame (camera frame turned 180 deg about x); others: camera frame"
        )

        def put(name: str, data: NDArray[Any]) -> h5py.Dataset:
            return h5.create_dataset(name, data=data, track_times=False)

        put("theta", res.theta)
        put("joints", res.joints_cam)
        put("markers", res.markers_cam)
        put("winner", res.winner.astype(np.int8))
        put("vote", res.vote_m)
        put("extrema", res.extrema_cam)
        put("tracked", res.tracked.astype(bool))
        ds = put("timing_ms", res.timing_ms)
        ds.attrs["stages"] = json.dumps(list(STAGES))
        g = h5.create_group("extra", track_order=False)
        for k in sorted(res.extra):
            g.create_dataset(k, data=res.extra[k], track_times=False)


def _ds(h5: h5py.File, path: Path, name: str, shape: tuple[int | None, ...]) -> NDArray[Any]:
    if name not in h5:
        raise ResultError(path, f"missing dataset '{name}'")
    d = h5[name]
    if len(d.shape) != len(shape) or any(
        w is not None and g != w for g, w in zip(d.shape, shape, strict=True)
    ):
        raise ResultError(path, f"dataset '{name}' has shape {d.shape}, expected {shape}")
    out: NDArray[Any] = d[()]
    return out


def read_result(path: str | Path) -> TrackResult:
    """Read and validate a result file (one-line :class:`ResultError` on any problem)."""
    p = Path(path)
    if not p.is_file():
        raise ResultError(p, "no such result file")
    try:
        h5 = h5py.File(p, "r")
    except OSError as exc:
        raise ResultError(p, f"not a readable HDF5 file ({exc})") from exc
    with h5:
        if h5.attrs.get("kind") != KIND:
            raise ResultError(p, "not a posetrack tracking result (attribute 'kind')")
        if int(h5.attrs.get("schema_version", -1)) != SCHEMA_VERSION:
            raise ResultError(p, f"schema_version {h5.attrs.get('schema_version')} not supported")
        theta = _ds(h5, p, "theta", (None, N_DOF)).astype(np.float64)
        f = theta.shape[0]
        joints = _ds(h5, p, "joints", (f, N_JOINTS, 3))
        markers = _ds(h5, p, "markers", (f, None, 3))
        extra = {k: v[()] for k, v in h5["extra"].items()} if "extra" in h5 else {}
        return TrackResult(
            sequence_name=str(h5.attrs["sequence_name"]),
            sequence_file=str(h5.attrs["sequence_file"]),
            mode=str(h5.attrs["mode"]),
            resolution=str(h5.attrs["resolution"]),
            theta=theta,
            joints_cam=joints.astype(np.float64),
            markers_cam=markers.astype(np.float64),
            winner=_ds(h5, p, "winner", (f,)).astype(np.int8),
            vote_m=_ds(h5, p, "vote", (f, 2)).astype(np.float64),
            extrema_cam=_ds(h5, p, "extrema", (f, None, 3)).astype(np.float64),
            tracked=_ds(h5, p, "tracked", (f,)).astype(bool),
            timing_ms=_ds(h5, p, "timing_ms", (f, len(STAGES))).astype(np.float64),
            extra=extra,
            config=json.loads(h5.attrs["config"]),
            provenance=json.loads(h5.attrs["provenance"]),
        )
