"""The tasks of batch commands: one sequence (and mode) each, for :mod:`posetrack.batch`.

Each task is a module-level function of paths and parameter dataclasses, so that it can
run in this process or on a Dask worker alike; it reads its inputs, writes its output
file atomically and returns a small summary for the command to print.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from posetrack.database.store import PoseDatabase, read_database
from posetrack.errors import SequenceError
from posetrack.evaluation.metrics import no_person_frames
from posetrack.io.result import TrackResult, write_result
from posetrack.io.sequence import SequenceReader
from posetrack.progress import Progress
from posetrack.provenance import make_provenance
from posetrack.tracking.tracker import TrackerParams, track_sequence

__all__ = [
    "SequenceInput",
    "TrackSummary",
    "cached_database",
    "result_name",
    "sequence_cost",
    "sequence_inputs",
    "track_to_file",
    "untracked_warning",
]

# per process: the database a worker read last (a batch uses one database)
_DB_CACHE: dict[tuple[str, int, int], PoseDatabase] = {}


def cached_database(path: str | Path) -> PoseDatabase:
    """:func:`~posetrack.database.store.read_database`, once per process and file version.

    The key is the resolved path, its size and its modification time, so a database
    rewritten in place is read again.  Only the last database is kept.
    """
    p = Path(path).resolve()
    st = p.stat()
    key = (str(p), st.st_size, st.st_mtime_ns)
    db = _DB_CACHE.get(key)
    if db is None:
        db = read_database(p)
        _DB_CACHE.clear()
        _DB_CACHE[key] = db
    return db


@dataclass(frozen=True)
class SequenceInput:
    """One sequence file of a batch: its name, path and a guess of its cost.

    Attributes
    ----------
    name : str
        The sequence's name (its result files are named after it).
    path : Path
    cost : float
        Frames × pixels (:attr:`posetrack.batch.Task.cost`).
    """

    name: str
    path: Path
    cost: float


def _cost(reader: SequenceReader) -> float:
    cam = reader.sequence.camera
    return float(reader.n_frames * cam.width * cam.height)


def sequence_cost(path: Path) -> float:
    """Frames × pixels of a sequence file, the cost guess of its tasks."""
    with SequenceReader(path) as reader:
        return _cost(reader)


def sequence_inputs(paths: Sequence[Path]) -> list[SequenceInput]:
    """The sequence files given (files, or folders of ``*.h5``), in order, with names.

    Raises
    ------
    SequenceError
        An unreadable sequence, or two with one name (their results would overwrite
        each other).
    """
    files: list[Path] = []
    for p in map(Path, paths):
        files.extend(sorted(p.glob("*.h5")) if p.is_dir() else [p])
    taken: dict[str, Path] = {}
    out = []
    for f in files:
        with SequenceReader(f) as reader:
            name = reader.sequence.name
            cost = _cost(reader)
        if name in taken:
            raise SequenceError(
                f, f"sequence name '{name}' is taken already by {taken[name]} in this run "
                "(their results would overwrite each other)"
            )  # fmt: skip
        taken[name] = f
        out.append(SequenceInput(name, f, cost))
    return out


def result_name(sequence_name: str, mode: str, resolution: str) -> str:
    """File name of a result: ``<sequence>.<mode>[.half].h5``."""
    return f"{sequence_name}.{mode}{'.half' if resolution == 'half' else ''}.h5"


@dataclass(frozen=True)
class TrackSummary:
    """What ``posetrack track`` says of one written result.

    Attributes
    ----------
    path : Path
        The result file.
    n_frames, n_tracked : int
        Frames in the sequence, frames tracked.
    database_share : float
        Share of the tracked frames the database hypothesis won (0–1).
    ms_per_frame : float
        Mean tracking time per frame, milliseconds.
    warning : str or None
        :func:`untracked_warning` of the result.
    pid : int
        The process that tracked it (a worker's, on a cluster).
    """

    path: Path
    n_frames: int
    n_tracked: int
    database_share: float
    ms_per_frame: float
    warning: str | None
    pid: int


def untracked_warning(res: TrackResult, min_points: int) -> str | None:
    """The warning "no person found in N of M frames" (and how many more untracked), or None."""
    none = no_person_frames(res, min_points)
    n_none = 0 if none is None else int(none.sum())
    n_untracked = res.n_frames - res.n_tracked
    if not n_untracked:
        return None
    more = n_untracked - n_none
    if not n_none:
        return f"{more} of {res.n_frames} frames not tracked"
    text = f"no person found in {n_none} of {res.n_frames} frames"
    return text + (f", {more} more not tracked" if more else "")


def track_to_file(
    sequence_path: Path,
    db_path: Path,
    params: TrackerParams,
    out_path: Path,
    *,
    command: str | None,
    config: dict[str, Any],
    overwrite: bool,
    progress: Progress | None = None,
) -> TrackSummary:
    """Track one sequence file and write its result (``posetrack track``'s task).

    Parameters
    ----------
    sequence_path, db_path : Path
        The sequence and the pose database (read once per process:
        :func:`cached_database`).
    params : TrackerParams
    out_path : Path
        The result file, written atomically (:func:`~posetrack.io.result.write_result`).
    command : str or None
        The command line, for the provenance record.
    config : dict
        The configuration recorded in the result.
    overwrite : bool
        Replace ``out_path`` if it exists (else an exclusive create).
    progress : Progress, optional
        Stage ``"tracking <name>"`` over frames.

    Returns
    -------
    TrackSummary
    """
    db = cached_database(db_path)
    prov = make_provenance(command=command, config=config, inputs=[sequence_path, db_path])
    res = track_sequence(
        sequence_path, db, params, progress=progress, provenance=prov, config=config
    )
    write_result(res, out_path, overwrite=overwrite)
    n_tracked = int(res.tracked.sum())
    return TrackSummary(
        path=out_path,
        n_frames=res.n_frames,
        n_tracked=n_tracked,
        database_share=float((res.winner == 1).sum()) / max(1, n_tracked),
        ms_per_frame=float(res.timing_ms.sum(axis=1).mean()),
        warning=untracked_warning(res, params.loop.min_points),
        pid=os.getpid(),
    )
