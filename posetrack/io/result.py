"""Tracking results: one HDF5 file per tracked sequence (``posetrack track``).

The layout is documented in ``datasets/FORMAT.md`` ("Tracking result").

Reading (:func:`read_result`) validates everything a report is computed from, so that a
damaged or degenerate file fails with one line (:class:`ResultError`, naming the file,
the attribute or dataset and, where there is one, the frame) instead of being scored:
unknown ``mode`` or ``resolution``, missing or non-JSON attributes, misshapen or
non-numeric datasets, NaN or inf where a tracked frame needs a number, values beyond
:data:`MAX_ABS_VALUE`, a ``winner`` that contradicts ``tracked``.

A result records the sequence it was made from three ways: ``sequence_file`` (the path
as given to ``posetrack track``, relative to the folder it ran in), ``sequence_file_rel``
(relative to the result file's folder, so that it resolves from anywhere) and
``sequence_sha256`` (the file's SHA-256 when it was tracked; older files have it in the
provenance only).  :func:`locate_sequence` finds the file again and says whether its
bytes are still those that were tracked.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterator, Mapping, MutableMapping
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from numpy.typing import NDArray

from posetrack.body.skeleton import JOINT_NAMES, N_DOF, N_JOINTS, dof_names
from posetrack.errors import ResultError
from posetrack.io.atomic import atomic_path
from posetrack.io.schema import (
    CheckedFile,
    Dim,
    Layout,
    OpenGroup,
    attribute,
    damaged_as,
    dataset,
    file_error,
    first_bad_value,
    first_true,
    open_h5,
    validate,
)
from posetrack.provenance import file_sha256, to_json

FloatArray = NDArray[np.float64]

__all__ = [
    "MAX_ABS_VALUE",
    "MODES",
    "RESOLUTIONS",
    "RESULT_LAYOUT",
    "STAGES",
    "ResultError",
    "SequenceLocation",
    "TrackResult",
    "locate_sequence",
    "read_result",
    "tracking_folder",
    "write_result",
]

SCHEMA_VERSION = 1
KIND = "posetrack-track-result"
#: The timing columns, in order.
STAGES = ("prep", "local_opt", "extrema", "lookup", "voting")
#: The tracker's modes (paper Fig. 5 ablations) and resolutions.
MODES = ("hybrid", "local", "db")
RESOLUTIONS = ("full", "half")
#: Largest magnitude a finite value of a result may have (metres, radians, ms): anything
#: beyond it is a damaged file, not a pose.
MAX_ABS_VALUE = 1e6

_SHA256 = re.compile(r"[0-9a-f]{64}")
_NUMBERS = ("number",)
_ANY = ("bool", "number")

#: The result file, as data (``datasets/FORMAT.md``, "Tracking result").  Readers accept
#: numbers of any dtype where the tracker writes float64 (``accept``).
RESULT_LAYOUT = Layout(
    kind=KIND,
    title="posetrack tracking result",
    schema_version=SCHEMA_VERSION,
    dims=(Dim("F", "frames"), Dim("M", "markers", minimum=0), Dim("E", "extrema", minimum=5)),
    open_groups=(OpenGroup("extra", accept=_ANY),),
    plain_text=True,
    json_constants=False,
    fields=(
        attribute("kind", "str"),
        attribute("schema_version", "int"),
        attribute("sequence_name", "str"),
        attribute("sequence_file", "str"),
        attribute("sequence_file_rel", "str", required=False),
        attribute("sequence_sha256", "str", required=False),
        attribute("mode", "str"),
        attribute("resolution", "str"),
        attribute("joint_names", "JSON list", read=False),
        attribute("dof_names", "JSON list", read=False),
        attribute("config", "JSON object"),
        attribute("provenance", "JSON object"),
        attribute("frames", "str", read=False),
        # theta fixes F
        dataset("theta", ("F", N_DOF), "float64", accept=_NUMBERS, unit="m, rad"),
        dataset("joints", ("F", N_JOINTS, 3), "float64", accept=_NUMBERS, unit="m"),
        dataset("markers", ("F", "M", 3), "float64", accept=_NUMBERS, unit="m"),
        dataset("winner", ("F",), "int8", accept=("integer",)),
        dataset("tracked", ("F",), "bool", accept=("bool", "integer")),
        dataset("vote", ("F", 2), "float64", accept=_NUMBERS, unit="m"),
        dataset("extrema", ("F", "E", 3), "float64", accept=_NUMBERS, unit="m"),
        dataset("timing_ms", ("F", len(STAGES)), "float64", accept=_NUMBERS, unit="ms"),
        dataset("extra/n_points", ("F",), "int64", required=False, accept=("integer",)),
        dataset("extra/heading_rad", ("F",), "float64", required=False, accept=_ANY, unit="rad"),
        dataset("extra/cloud_scale", ("F",), "float64", required=False, accept=_ANY),
        dataset("extra/localopt_iterations", ("F",), "int64", required=False, accept=_ANY),
        dataset("extra/feature_index", ("F", 5), "int64", required=False, accept=("integer",)),
    ),
)


@dataclass(frozen=True, eq=False)
class TrackResult:
    """The tracker's output for one sequence.

    Attributes
    ----------
    sequence_name : str
    sequence_file : str
        The sequence file that was tracked, as given to the tracker (relative paths are
        relative to the folder it ran in).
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
        The two eq. 6 sums (local, database), metres, with the tracker's data-to-mesh
        term (``vote_data_weight``); NaN where not computed.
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
    sequence_sha256 : str or None
        SHA-256 of the sequence file when it was tracked; ``None`` where not recorded
        (:func:`write_result` then takes it from the provenance, if it is there).
    sequence_file_rel : str or None
        The sequence file relative to the result file's folder; ``None`` lets
        :func:`write_result` compute it from ``sequence_file``.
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
    sequence_sha256: str | None = None
    sequence_file_rel: str | None = None

    @property
    def n_frames(self) -> int:
        return int(self.theta.shape[0])

    @property
    def n_tracked(self) -> int:
        """Frames tracked."""
        return int(np.count_nonzero(self.tracked))

    @property
    def recorded_sequence_sha256(self) -> str | None:
        """The SHA-256 of the tracked sequence: the attribute, else from the provenance.

        The provenance's input whose ``path`` equals :attr:`sequence_file` is taken.
        """
        if self.sequence_sha256 is not None:
            return self.sequence_sha256
        return _provenance_sha256(self.provenance, self.sequence_file)


def _provenance_sha256(provenance: Mapping[str, Any], sequence_file: str) -> str | None:
    inputs = provenance.get("inputs")
    if not isinstance(inputs, list):
        return None
    for entry in inputs:
        if not isinstance(entry, dict) or entry.get("path") != sequence_file:
            continue
        sha = entry.get("sha256")
        if isinstance(sha, str) and _SHA256.fullmatch(sha):
            return sha
    return None


# ---------------------------------------------------------------------------------------
# writing


_EXISTS = "the result file exists already (another input or run); use --overwrite to replace it"


def write_result(res: TrackResult, path: str | Path, *, overwrite: bool = True) -> None:
    """Write a result file atomically.

    Parameters
    ----------
    res : TrackResult
    path : str or Path
    overwrite : bool
        Replace an existing file (default).  With ``False`` the file is created
        exclusively: a file that exists, or appears while writing, is a
        :class:`ResultError` and is left untouched.

    Notes
    -----
    ``sequence_file_rel`` is written as given, else computed from ``sequence_file``
    (taken relative to the current folder); ``sequence_sha256`` as given, else from the
    provenance.
    """
    dest = Path(path)
    rel = res.sequence_file_rel
    if rel is None:
        rel = os.path.relpath(os.path.abspath(res.sequence_file), os.path.abspath(dest.parent))
    sha = res.recorded_sequence_sha256
    try:
        _write(res, dest, rel, sha, exclusive=not overwrite)
    except FileExistsError:
        raise ResultError(dest, _EXISTS) from None


def _write(res: TrackResult, dest: Path, rel: str, sha: str | None, *, exclusive: bool) -> None:
    with (
        atomic_path(dest, suffix=".h5.tmp", exclusive=exclusive) as tmp,
        h5py.File(tmp, "w", libver=("v110", "v110")) as h5,
    ):
        a = h5.attrs
        a["kind"] = KIND
        a["schema_version"] = SCHEMA_VERSION
        a["sequence_name"] = res.sequence_name
        a["sequence_file"] = res.sequence_file
        a["sequence_file_rel"] = rel
        if sha is not None:
            a["sequence_sha256"] = sha
        a["mode"] = res.mode
        a["resolution"] = res.resolution
        a["joint_names"] = json.dumps(list(JOINT_NAMES))
        a["dof_names"] = json.dumps(list(dof_names()))
        a["config"] = to_json(res.config, indent=None)
        a["provenance"] = to_json(res.provenance, indent=None)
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


# ---------------------------------------------------------------------------------------
# reading


def read_result(path: str | Path) -> TrackResult:
    """Read and validate a result file.

    Raises
    ------
    ResultError
        One line naming the file, and the attribute, dataset and frame where there is
        one, on any problem (module docstring).
    """
    p = Path(path)
    with open_h5(p, "result file", ResultError) as h5, damaged_as(ResultError, p):
        return _read(validate(h5, RESULT_LAYOUT, file_error(ResultError, p)), p)


def _read(chk: CheckedFile, p: Path) -> TrackResult:
    mode, resolution = chk.text("mode"), chk.text("resolution")
    if mode not in MODES:
        raise ResultError(p, f"attribute 'mode' is {mode!r}, not one of {', '.join(MODES)}")
    if resolution not in RESOLUTIONS:
        raise ResultError(
            p, f"attribute 'resolution' is {resolution!r}, not one of {', '.join(RESOLUTIONS)}"
        )
    sha = chk.text("sequence_sha256") if chk.has("sequence_sha256") else None
    if sha is not None and not _SHA256.fullmatch(sha):
        raise ResultError(p, "attribute 'sequence_sha256' is not a SHA-256 (64 hex digits)")
    arrays = {name: chk.array(name).astype(np.float64) for name in _FLOAT_DATASETS}
    tracked, winner = _tracked_and_winner(p, chk.array("tracked"), chk.array("winner"))
    for name, nan_in_tracked in _FLOAT_DATASETS.items():
        _check_values(p, name, arrays[name], tracked, nan_in_tracked=nan_in_tracked)
    _check_timing_and_markers(p, arrays["timing_ms"], arrays["markers"], tracked)
    extra = chk.group("extra")
    if "n_points" in extra and (extra["n_points"] < 0).any():
        raise ResultError(p, "dataset 'extra/n_points' holds a negative count")
    if "feature_index" in extra:
        fi, n_ext = extra["feature_index"], arrays["extrema"].shape[1]
        bad = np.flatnonzero(((fi < 0) | (fi >= n_ext)).any(axis=1))
        if bad.size:
            raise ResultError(
                p,
                f"dataset 'extra/feature_index', frame {int(bad[0])}: an index outside "
                f"the {n_ext} extrema",
            )
    return TrackResult(
        sequence_name=chk.text("sequence_name"),
        sequence_file=chk.text("sequence_file"),
        mode=mode,
        resolution=resolution,
        theta=arrays["theta"],
        joints_cam=arrays["joints"],
        markers_cam=arrays["markers"],
        winner=winner,
        vote_m=arrays["vote"],
        extrema_cam=arrays["extrema"],
        tracked=tracked,
        timing_ms=arrays["timing_ms"],
        extra=extra,
        config=chk.json_object("config"),
        provenance=chk.json_object("provenance"),
        sequence_sha256=sha,
        sequence_file_rel=(chk.text("sequence_file_rel") if chk.has("sequence_file_rel") else None),
    )


# the float datasets, and whether a tracked frame may hold NaN in them
_FLOAT_DATASETS = {
    "theta": False,
    "joints": False,
    "markers": True,
    "vote": True,
    "extrema": True,
    "timing_ms": False,
}


def _tracked_and_winner(
    p: Path, tracked_raw: NDArray[Any], winner_raw: NDArray[Any]
) -> tuple[NDArray[np.bool_], NDArray[np.int8]]:
    """``tracked`` (0 or 1) and ``winner`` (-1, 0, 1), consistent with each other."""
    at = first_true(~np.isin(tracked_raw, (0, 1)))
    if at is not None:
        raise ResultError(p, "dataset 'tracked' holds a value other than true/false", frame=at[0])
    at = first_true(~np.isin(winner_raw, (-1, 0, 1)))
    if at is not None:
        raise ResultError(p, "dataset 'winner' holds a value other than -1, 0, 1", frame=at[0])
    tracked, winner = tracked_raw.astype(bool), winner_raw.astype(np.int8)
    at = first_true((winner == -1) == tracked)
    if at is not None:
        k = at[0]
        what = "tracked but 'winner' is -1" if tracked[k] else "not tracked but has a winner"
        raise ResultError(p, f"frame {what}", frame=k)
    return tracked, winner


def _check_values(
    p: Path, name: str, a: FloatArray, tracked: NDArray[np.bool_], *, nan_in_tracked: bool
) -> None:
    """No inf, nothing beyond MAX_ABS_VALUE; NaN in tracked frames only if allowed."""
    flat = a.reshape(a.shape[0], -1)
    bad = first_bad_value(flat, max_abs=MAX_ABS_VALUE, allow_nan=True)
    if bad is not None:
        raise ResultError(
            p, f"dataset '{name}' holds an infinite or absurd value", frame=bad.index[0]
        )
    if not nan_in_tracked:
        at = first_true(np.isnan(flat).any(axis=1) & tracked)
        if at is not None:
            raise ResultError(p, f"dataset '{name}' holds NaN in a tracked frame", frame=at[0])


def _check_timing_and_markers(
    p: Path, timing: FloatArray, markers: FloatArray, tracked: NDArray[np.bool_]
) -> None:
    """Times not negative; a marker NaN in every tracked frame (no vertex for it) or in none."""
    at = first_true((np.isnan(timing) | (timing < 0)).any(axis=1))
    if at is not None:
        raise ResultError(p, "dataset 'timing_ms' holds NaN or a negative time", frame=at[0])
    if markers.shape[1] and tracked.any():
        nan = np.asarray(np.isnan(markers[tracked]).any(axis=2))  # (T, M)
        at = first_true(nan.any(axis=0) & ~nan.all(axis=0))
        if at is not None:
            j = at[0]
            k = int(np.flatnonzero(tracked)[np.flatnonzero(nan[:, j])[0]])
            raise ResultError(p, f"dataset 'markers' holds NaN for marker {j} in a tracked frame",
                              frame=k)  # fmt: skip


# ---------------------------------------------------------------------------------------
# finding the tracked sequence again


@dataclass(frozen=True)
class SequenceLocation:
    """Where the sequence of a result was found (:func:`locate_sequence`).

    Attributes
    ----------
    path : Path
        The sequence file.
    sha256 : str or None
        Its SHA-256 now (``None`` when the result records none, so nothing was hashed).
    recorded_sha256 : str or None
        The SHA-256 the result records for the sequence it was tracked on.
    """

    path: Path
    sha256: str | None
    recorded_sha256: str | None

    @property
    def changed(self) -> bool:
        """True when the file's bytes differ from those that were tracked."""
        return self.recorded_sha256 is not None and self.sha256 != self.recorded_sha256

    def change(self) -> str:
        """What changed, for a message: ``"tracked on a sequence with SHA-256 … but …"``."""
        return (
            f"tracked on a sequence with SHA-256 {str(self.recorded_sha256)[:12]}..., but "
            f"{self.path} has {str(self.sha256)[:12]}...: it changed since"
        )

    @property
    def verified(self) -> bool:
        """True when the file is byte for byte the sequence that was tracked."""
        return self.recorded_sha256 is not None and self.sha256 == self.recorded_sha256


def _candidates(
    result_path: Path, res: TrackResult, search_dirs: SequenceABC[Path]
) -> Iterator[Path]:
    given = Path(res.sequence_file)
    for d in search_dirs:
        yield d / given.name
        if res.sequence_file_rel is not None:
            yield d / Path(res.sequence_file_rel).name
    if res.sequence_file_rel is not None:  # normalised as it was computed (os.path.relpath)
        yield Path(os.path.normpath(result_path.parent / res.sequence_file_rel))
    yield given
    yield result_path.parent / given
    yield result_path.parent / given.name


def locate_sequence(
    result_path: str | Path,
    res: TrackResult,
    *,
    search_dirs: SequenceABC[str | Path] = (),
    hashes: MutableMapping[Path, str] | None = None,
) -> SequenceLocation:
    """Find the sequence file a result was tracked on.

    Candidates, in order: in each of ``search_dirs`` the file of the recorded name; the
    recorded path relative to the result file (``sequence_file_rel``); the path as given
    to the tracker (``sequence_file``, relative to the current folder); the legacy
    guesses beside the result file; and last every ``*.h5`` file in ``search_dirs``
    (moved and renamed sequences, found by their hash).  When the result records the
    sequence's SHA-256 the first candidate with that hash is taken, else the first
    candidate that exists (then :attr:`SequenceLocation.changed` is true).  Without a
    recorded hash the first existing candidate is taken.

    Parameters
    ----------
    result_path : str or Path
        The result file (relative paths in it resolve against its folder).
    res : TrackResult
        The result, as read from ``result_path``.
    search_dirs : paths
        Folders to look in first (``--sequences``).
    hashes : mutable mapping, optional
        A cache of file hashes (resolved path -> SHA-256), shared between calls.

    Returns
    -------
    SequenceLocation

    Raises
    ------
    ResultError
        No candidate exists (the message names the recorded path).
    """
    rp = Path(result_path)
    dirs = [Path(d) for d in search_dirs]
    cache: MutableMapping[Path, str] = hashes if hashes is not None else {}
    want = res.recorded_sequence_sha256

    def sha(path: Path) -> str:
        key = path.resolve()
        if key not in cache:
            cache[key] = file_sha256(path)
        return cache[key]

    seen: set[Path] = set()
    first: Path | None = None

    def consider(cands: Iterator[Path]) -> Path | None:
        nonlocal first
        for c in cands:
            if not c.is_file() or c.resolve() in seen:
                continue
            seen.add(c.resolve())
            if want is None:
                return c
            if first is None:
                first = c
            if sha(c) == want:
                return c
        return None

    found = consider(_candidates(rp, res, dirs))
    if found is None and want is not None:
        found = consider(iter([f for d in dirs if d.is_dir() for f in sorted(d.glob("*.h5"))]))
    if found is not None:
        return SequenceLocation(found, None if want is None else sha(found), want)
    if first is not None:
        return SequenceLocation(first, sha(first), want)
    where = f" (nor in {', '.join(str(d) for d in dirs)})" if dirs else ""
    raise ResultError(rp, f"its sequence file '{res.sequence_file}' does not exist{where}")


def tracking_folder(result_path: str | Path, res: TrackResult) -> Path | None:
    """The folder ``posetrack track`` ran in, inferred from the two recorded paths.

    ``sequence_file`` is relative to that folder and ``sequence_file_rel`` to the result
    file's, so the folder is what remains of ``<result folder>/<sequence_file_rel>`` once
    ``sequence_file`` is taken off its end.  Other relative paths of the provenance (the
    database) resolve against it.

    Returns
    -------
    Path or None
        ``None`` when ``sequence_file`` is absolute, ``sequence_file_rel`` is not
        recorded, or the two do not end alike.  For example a result
        ``/w/out/res/kick.hybrid.h5`` with ``sequence_file`` ``seqs/kick.h5`` and
        ``sequence_file_rel`` ``../../seqs/kick.h5`` was tracked in ``/w``.
    """
    given = Path(res.sequence_file)
    if given.is_absolute() or res.sequence_file_rel is None:
        return None
    full = Path(os.path.normpath(Path(result_path).absolute().parent / res.sequence_file_rel))
    parts = Path(os.path.normpath(given)).parts
    if not parts or ".." in parts or full.parts[-len(parts) :] != parts:
        return None
    return Path(*full.parts[: -len(parts)])
