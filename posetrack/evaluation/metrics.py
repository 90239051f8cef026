"""Evaluation metrics (paper §4) as small plug-ins, TrackEval style.

Each metric is an object with a ``name``, ``compute(seq, result) -> dict`` for one
sequence and ``combine(list of per-sequence dicts) -> dict`` for several.  The per-
sequence dicts hold plain numbers (and short per-frame lists) that go into
``report.json``; keys starting with ``_`` hold raw arrays that ``combine`` needs (pooled
errors, timings) and are dropped before the report is written.  All metrics are listed
in :data:`METRICS`: adding one touches that list only.

The numeric kernels (:func:`marker_error_stats`, :func:`feature_accuracy`,
:func:`timing_table`) are pure functions on arrays, tested on hand-made cases.

Conventions
-----------
* Errors are reported in millimetres (``*_mm``), shares in [0, 1].
* Marker and joint errors count the *tracked* frames only: an untracked frame has no
  estimate (it repeats the previous pose, or holds none), so averaging it as an error
  would score frames the tracker said it could not track.  How many frames were tracked
  is reported beside the error (:class:`TrackedFrames`: ``tracked_share``, the frames not
  tracked and, among them, those without a person), so that a tracker cannot look better
  by tracking less.  Feature accuracy, the vote share and the timing are per frame as
  documented on each plug-in.
* Eq. 7, the average marker error, is the total error over the tracked frames and the
  markers visible in each, divided by the total number of those markers; it is *not* the
  mean of per-frame means.
"""

from __future__ import annotations

from collections.abc import Sequence as SequenceABC
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from posetrack.body.skeleton import END_EFFECTORS, JOINT_NAMES
from posetrack.camera import Camera, project
from posetrack.io.result import STAGES, TrackResult
from posetrack.io.sequence import Sequence
from posetrack.tracking.tracker import TrackerParams

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

__all__ = [
    "END_EFFECTOR_MARKERS",
    "FEATURE_THRESHOLD_M",
    "METRICS",
    "WITHIN_THRESHOLD_M",
    "FeatureAccuracy",
    "JointError",
    "MarkerError",
    "Metric",
    "Timing",
    "TrackedFrames",
    "VoteShare",
    "end_effector_targets",
    "feature_accuracy",
    "marker_error_stats",
    "no_person_frames",
    "targets_in_image",
    "timing_table",
]

#: A frame is "within" when all its visible markers are within this distance, metres.
WITHIN_THRESHOLD_M = 0.10
#: An extremum is correct when within this distance of its end-effector marker, metres.
FEATURE_THRESHOLD_M = 0.20
#: The markers that stand for the five end effectors (``END_EFFECTORS`` order: left hand,
#: right hand, left foot, right foot, head).  Hands: the finger markers; feet: the toe
#: markers; head: the mean of the four head markers (the head's centre at forehead
#: height, about 0.1 m below the top of the head, where the extremum lies).
END_EFFECTOR_MARKERS: tuple[tuple[str, ...], ...] = (
    ("LFIN",),
    ("RFIN",),
    ("LTOE",),
    ("RTOE",),
    ("LFHD", "RFHD", "LBHD", "RBHD"),
)


class Metric(Protocol):
    """A metric plug-in: one sequence in, numbers out; then combined over sequences."""

    name: str

    def compute(self, seq: Sequence, result: TrackResult) -> dict[str, Any]:
        """Numbers of one sequence (a JSON-able dict; ``_`` keys are internal)."""
        ...

    def combine(self, per_sequence: list[dict[str, Any]]) -> dict[str, Any]:
        """Numbers over several sequences, from their :meth:`compute` dicts."""
        ...


def _f(x: float | np.floating[Any]) -> float | None:
    """A float for JSON: ``None`` for NaN."""
    v = float(x)
    return None if not np.isfinite(v) else v


# ---------------------------------------------------------------------------------------
# kernels


def marker_error_stats(
    err_m: NDArray[np.floating[Any]],
    visible: NDArray[np.bool_],
    *,
    threshold_m: float = WITHIN_THRESHOLD_M,
) -> dict[str, Any]:
    """Eq. 7 and the statistics around it, from per-marker errors.

    Parameters
    ----------
    err_m : (F, M) float
        Distance between each estimated and ground-truth marker, metres (any value where
        not visible; NaN allowed there).
    visible : (F, M) bool
        Which markers count in each frame.
    threshold_m : float
        Distance for ``within_share``, metres.

    Returns
    -------
    dict
        ``mean_error_mm`` (eq. 7: total error / total visible count), ``std_mm``,
        ``median_mm``, ``p95_mm`` (over the individual visible marker errors, the
        population eq. 7 averages), ``frame_std_mm``, ``frame_median_mm``,
        ``frame_p95_mm`` (over the per-frame mean errors), ``worst_frame`` and
        ``worst_frame_error_mm`` (the frame of the largest per-frame mean error),
        ``within_share`` (share of frames with at least one visible marker whose visible
        markers are all within ``threshold_m``), ``n_visible``, ``n_frames_with_markers``,
        ``sum_mm``, ``n_within``; ``frame_error_mm`` (F per-frame means, ``None`` where no
        marker is visible); ``_errors_mm`` (the visible errors, flat array).

    Examples
    --------
    >>> import numpy as np
    >>> err = np.array([[0.01, 0.03, 0.0], [0.0, 0.0, 0.05]])
    >>> vis = np.array([[True, True, False], [False, False, True]])
    >>> s = marker_error_stats(err, vis)
    >>> round(s["mean_error_mm"], 6), s["worst_frame"]
    (30.0, 1)
    """
    e_mm = 1e3 * np.asarray(err_m, dtype=np.float64)
    vis = np.asarray(visible, dtype=bool)
    if e_mm.shape != vis.shape or e_mm.ndim != 2:
        raise ValueError(f"err_m {e_mm.shape} and visible {vis.shape} must be equal (F, M)")
    if not np.isfinite(e_mm[vis]).all():
        raise ValueError("a visible marker has a non-finite error")
    e0 = np.where(vis, e_mm, 0.0)
    counts = vis.sum(axis=1)
    sums = e0.sum(axis=1)
    has = counts > 0
    frame_mean = np.full(e_mm.shape[0], np.nan)
    frame_mean[has] = sums[has] / counts[has]
    flat = e_mm[vis]
    n = int(flat.size)
    within = has & (np.where(vis, e_mm, -np.inf).max(axis=1, initial=-np.inf) <= 1e3 * threshold_m)
    out: dict[str, Any] = {
        "mean_error_mm": _f(flat.sum() / n) if n else None,
        "std_mm": _f(flat.std()) if n else None,
        "median_mm": _f(np.median(flat)) if n else None,
        "p95_mm": _f(np.percentile(flat, 95)) if n else None,
        "frame_std_mm": _f(np.nanstd(frame_mean)) if has.any() else None,
        "frame_median_mm": _f(np.nanmedian(frame_mean)) if has.any() else None,
        "frame_p95_mm": _f(np.nanpercentile(frame_mean, 95)) if has.any() else None,
        "worst_frame": int(np.nanargmax(frame_mean)) if has.any() else None,
        "worst_frame_error_mm": _f(np.nanmax(frame_mean)) if has.any() else None,
        "within_share": _f(within.sum() / has.sum()) if has.any() else None,
        "n_visible": n,
        "n_frames_with_markers": int(has.sum()),
        "n_within": int(within.sum()),
        "sum_mm": float(flat.sum()),
        "frame_error_mm": [_f(v) for v in frame_mean],
        "_errors_mm": flat,
    }
    return out


def feature_accuracy(
    extrema: NDArray[np.floating[Any]],
    targets: NDArray[np.floating[Any]],
    targets_visible: NDArray[np.bool_],
    *,
    threshold_m: float = FEATURE_THRESHOLD_M,
) -> dict[str, Any]:
    """Share of frames whose five first extrema each lie near their own end effector.

    A frame counts when all five targets are visible (for a sequence:
    :func:`end_effector_targets`, seen by the mocap ring and inside the depth image).
    Its extrema are matched to the targets one to one by the assignment of least total
    distance (:func:`scipy.optimize.linear_sum_assignment`); the frame is correct when
    every matched pair is within ``threshold_m``.  A frame with fewer than five (finite)
    extrema is counted as wrong.  Paper §4: 86.1 %.

    Parameters
    ----------
    extrema : (F, K, 3) float, K >= 5
        Geodesic extrema in order of extraction, metres (NaN rows where fewer found).
    targets : (F, 5, 3) float
        End-effector positions, metres, same frame.
    targets_visible : (F, 5) bool
    threshold_m : float

    Returns
    -------
    dict
        ``share`` (None when no frame counts), ``n_frames`` (frames that count),
        ``n_correct``, ``frame_correct`` (F values: true, false, or None when excluded).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.eye(5, 3)[None] * 1.0
    >>> feature_accuracy(t[:, ::-1], t, np.ones((1, 5), bool))["share"]
    1.0
    """
    ext = np.asarray(extrema, dtype=np.float64)[:, :5]
    tgt = np.asarray(targets, dtype=np.float64)
    vis = np.asarray(targets_visible, dtype=bool)
    if ext.shape[1] < 5 or tgt.shape[1:] != (5, 3) or vis.shape != tgt.shape[:2]:
        raise ValueError("extrema must be (F, >=5, 3), targets (F, 5, 3), visible (F, 5)")
    correct: list[bool | None] = []
    for k in range(tgt.shape[0]):
        if not vis[k].all() or not np.isfinite(tgt[k]).all():
            correct.append(None)
            continue
        if not np.isfinite(ext[k]).all():
            correct.append(False)
            continue
        d = np.linalg.norm(ext[k][:, None, :] - tgt[k][None, :, :], axis=-1)
        rows, cols = linear_sum_assignment(d)
        correct.append(bool((d[rows, cols] <= threshold_m).all()))
    n = sum(c is not None for c in correct)
    n_ok = sum(c is True for c in correct)
    return {
        "share": n_ok / n if n else None,
        "n_frames": n,
        "n_correct": n_ok,
        "frame_correct": correct,
    }


def timing_table(
    timing_ms: NDArray[np.floating[Any]], stages: SequenceABC[str] = STAGES
) -> dict[str, dict[str, float | None]]:
    """Paper Table 1: per stage and in total, mean, median, p95 and share of the total.

    Parameters
    ----------
    timing_ms : (F, S) float
        Milliseconds per frame and stage.
    stages : sequence of S str

    Returns
    -------
    dict of str -> dict
        One entry per stage and ``"total"`` (per-frame sum), each with ``mean_ms``,
        ``median_ms``, ``p95_ms`` and ``share`` (stage mean over total mean; the stage
        shares sum to 1).

    Examples
    --------
    >>> import numpy as np
    >>> t = timing_table(np.array([[1.0, 3.0], [1.0, 3.0]]), ["a", "b"])
    >>> t["a"]["share"], t["total"]["mean_ms"]
    (0.25, 4.0)
    """
    t = np.asarray(timing_ms, dtype=np.float64)
    if t.ndim != 2 or t.shape[1] != len(stages):
        raise ValueError(f"timing_ms has shape {t.shape}, expected (F, {len(stages)})")
    total = t.sum(axis=1)
    tot_mean = float(total.mean()) if total.size else float("nan")
    out: dict[str, dict[str, float | None]] = {}
    cols = [*((s, t[:, i]) for i, s in enumerate(stages)), ("total", total)]
    for name, col in cols:
        if col.size == 0:
            out[name] = {"mean_ms": None, "median_ms": None, "p95_ms": None, "share": None}
            continue
        mean = float(col.mean())
        out[name] = {
            "mean_ms": _f(mean),
            "median_ms": _f(np.median(col)),
            "p95_ms": _f(np.percentile(col, 95)),
            "share": _f(mean / tot_mean) if tot_mean > 0 else None,
        }
    return out


def targets_in_image(targets_cam: NDArray[np.floating[Any]], camera: Camera) -> BoolArray:
    """Which points lie in front of the camera and project inside its image.

    Parameters
    ----------
    targets_cam : (..., 3) float
        Points, metres, camera frame.
    camera : Camera

    Returns
    -------
    (...) bool
        True where the point is finite, has z > 0 and projects within the image, i.e.
        ``-0.5 <= u <= width - 0.5`` and ``-0.5 <= v <= height - 0.5`` (the outer edges
        of the outer pixels).

    Examples
    --------
    >>> import numpy as np
    >>> from posetrack.camera import camera_profile
    >>> cam = camera_profile("sr4000")
    >>> targets_in_image(np.array([[0.0, 0.0, 3.0], [0.0, 1.5, 3.0]]), cam).tolist()
    [True, False]
    """
    p = np.asarray(targets_cam, dtype=np.float64)
    uv, _ = project(p, camera)
    with np.errstate(invalid="ignore"):
        out: BoolArray = (
            np.isfinite(p).all(axis=-1)
            & (p[..., 2] > 0)
            & (uv[..., 0] >= -0.5)
            & (uv[..., 0] <= camera.width - 0.5)
            & (uv[..., 1] >= -0.5)
            & (uv[..., 1] <= camera.height - 0.5)
        )
    return out


def end_effector_targets(
    seq: Sequence, *, in_image: bool = True
) -> tuple[FloatArray, BoolArray, str]:
    """The five end-effector positions of a sequence and whether each counts.

    Markers (:data:`END_EFFECTOR_MARKERS`) are used when the sequence has them all; a
    marker group is visible when any of its markers is visible (to the mocap ring) and
    all its positions are finite.  Otherwise the ground-truth joints ``left_hand`` …
    ``head`` are used, taken as visible.  With ``in_image`` (the default) a target counts
    only when it also projects inside the depth image (:func:`targets_in_image` with the
    sequence's camera): the depth camera cannot find an extremum it does not see.

    Returns
    -------
    targets : (F, 5, 3) float64, metres, camera frame
    visible : (F, 5) bool
    source : {"markers", "joints", "none"}
    """
    f = int(seq.frame_times_s.shape[0])
    names = list(seq.marker_names or ())
    if (
        seq.markers_cam is not None
        and seq.marker_visible is not None
        and all(m in names for grp in END_EFFECTOR_MARKERS for m in grp)
    ):
        tgt = np.empty((f, 5, 3))
        vis = np.empty((f, 5), dtype=bool)
        for i, grp in enumerate(END_EFFECTOR_MARKERS):
            idx = [names.index(m) for m in grp]
            pos = seq.markers_cam[:, idx, :]
            tgt[:, i] = pos.mean(axis=1)
            vis[:, i] = seq.marker_visible[:, idx].any(axis=1) & np.isfinite(pos).all(axis=(1, 2))
        source = "markers"
    elif seq.joints_cam is not None:
        idx = [JOINT_NAMES.index(j) for j in END_EFFECTORS]
        tgt, vis, source = seq.joints_cam[:, idx, :].copy(), np.ones((f, 5), dtype=bool), "joints"
    else:
        return np.full((f, 5, 3), np.nan), np.zeros((f, 5), dtype=bool), "none"
    if in_image:
        vis &= targets_in_image(tgt, seq.camera)
    return tgt, vis, source


# ---------------------------------------------------------------------------------------
# plug-ins


def _pooled_stats(per_sequence: list[dict[str, Any]]) -> dict[str, Any]:
    """Combine :func:`marker_error_stats` dicts by pooling their visible errors."""
    errs = [np.asarray(d["_errors_mm"], dtype=np.float64) for d in per_sequence]
    flat = np.concatenate(errs) if errs else np.empty(0)
    frames = np.array(
        [np.nan if v is None else v for d in per_sequence for v in d["frame_error_mm"]],
        dtype=np.float64,
    )
    n = int(flat.size)
    has = np.isfinite(frames)
    n_fr = sum(int(d["n_frames_with_markers"]) for d in per_sequence)
    n_within = sum(int(d["n_within"]) for d in per_sequence)
    worst = None
    for d in per_sequence:
        if d["worst_frame"] is not None and (
            worst is None or d["worst_frame_error_mm"] > worst["error_mm"]
        ):
            worst = {
                "sequence": d.get("sequence"),
                "frame": d["worst_frame"],
                "error_mm": d["worst_frame_error_mm"],
            }
    return {
        "mean_error_mm": _f(flat.sum() / n) if n else None,
        "std_mm": _f(flat.std()) if n else None,
        "median_mm": _f(np.median(flat)) if n else None,
        "p95_mm": _f(np.percentile(flat, 95)) if n else None,
        "frame_std_mm": _f(np.std(frames[has])) if has.any() else None,
        "frame_median_mm": _f(np.median(frames[has])) if has.any() else None,
        "frame_p95_mm": _f(np.percentile(frames[has], 95)) if has.any() else None,
        "worst": worst,
        "within_share": n_within / n_fr if n_fr else None,
        "n_visible": n,
        "n_frames_with_markers": n_fr,
        "n_within": n_within,
        "sum_mm": float(flat.sum()),
    }


class MarkerError:
    """Eq. 7, the average marker error, with spread, worst frame and the 10 cm share.

    Over the tracked frames only (module docstring); an untracked frame's
    ``frame_error_mm`` is ``None``.  A marker counts where the mocap ring sees it and both
    positions are finite (the result's markers are NaN only where the sequence has no
    vertex for a marker; :func:`posetrack.evaluation.report.evaluate` checks that).
    """

    name = "marker_error"

    def compute(self, seq: Sequence, result: TrackResult) -> dict[str, Any]:
        if seq.markers_cam is None or seq.marker_visible is None:
            return {"available": False, "sequence": seq.name}
        gt = seq.markers_cam
        est = result.markers_cam
        if gt.shape != est.shape:
            raise ValueError(f"markers of sequence {gt.shape} and result {est.shape} differ")
        vis = (
            seq.marker_visible
            & np.asarray(result.tracked, dtype=bool)[:, None]
            & np.isfinite(est).all(axis=-1)
            & np.isfinite(gt).all(axis=-1)
        )
        err = np.linalg.norm(np.nan_to_num(est) - np.nan_to_num(gt), axis=-1)
        out = marker_error_stats(err, vis)
        out["available"] = True
        out["sequence"] = seq.name
        return out

    def combine(self, per_sequence: list[dict[str, Any]]) -> dict[str, Any]:
        avail = [d for d in per_sequence if d.get("available")]
        out = _pooled_stats(avail)
        out["available"] = bool(avail)
        return out


class JointError:
    """Per-joint mean distance to the ground-truth joints, millimetres (tracked frames)."""

    name = "joint_error"

    def compute(self, seq: Sequence, result: TrackResult) -> dict[str, Any]:
        if seq.joints_cam is None:
            return {"available": False}
        tracked = np.asarray(result.tracked, dtype=bool)
        d_mm = 1e3 * np.linalg.norm(result.joints_cam[tracked] - seq.joints_cam[tracked], axis=-1)
        n = int(d_mm.shape[0])  # (n, 20)
        return {
            "available": True,
            "n_frames": n,
            "mean_error_mm": _f(d_mm.mean()) if n else None,
            "per_joint_mm": {
                j: _f(d_mm[:, i].mean()) if n else None for i, j in enumerate(JOINT_NAMES)
            },
            "_sum_mm": d_mm.sum(axis=0),
        }

    def combine(self, per_sequence: list[dict[str, Any]]) -> dict[str, Any]:
        avail = [d for d in per_sequence if d.get("available")]
        n = sum(int(d["n_frames"]) for d in avail)
        if not n:
            return {"available": False}
        s = np.sum([d["_sum_mm"] for d in avail], axis=0) / n
        return {
            "available": True,
            "n_frames": n,
            "mean_error_mm": _f(s.mean()),
            "per_joint_mm": {j: _f(s[i]) for i, j in enumerate(JOINT_NAMES)},
        }


class FeatureAccuracy:
    """Share of frames whose first five extrema match the end effectors (§4, 86.1 %).

    A frame counts when the five end-effector markers are visible to the mocap ring and
    inside the depth image (:func:`end_effector_targets`); ``n_outside_image`` says how
    many frames the image rule excluded.  Such a frame counts whether it was tracked or
    not: an untracked frame with fewer than five extrema is a wrong one (the extraction
    failed where the ground truth shows a person).
    """

    name = "feature_accuracy"

    def compute(self, seq: Sequence, result: TrackResult) -> dict[str, Any]:
        tgt, seen, source = end_effector_targets(seq, in_image=False)
        vis = seen & targets_in_image(tgt, seq.camera)
        out = feature_accuracy(result.extrema_cam, tgt, vis)
        out.pop("frame_correct")
        out["targets"] = source
        out["n_outside_image"] = int((seen.all(axis=1) & ~vis.all(axis=1)).sum())
        return out

    def combine(self, per_sequence: list[dict[str, Any]]) -> dict[str, Any]:
        n = sum(int(d["n_frames"]) for d in per_sequence)
        ok = sum(int(d["n_correct"]) for d in per_sequence)
        out = sum(int(d.get("n_outside_image", 0)) for d in per_sequence)
        return {
            "share": ok / n if n else None,
            "n_frames": n,
            "n_correct": ok,
            "n_outside_image": out,
        }


class VoteShare:
    """Which hypothesis won the vote (eq. 6), over the tracked frames."""

    name = "vote"

    def compute(self, seq: Sequence, result: TrackResult) -> dict[str, Any]:
        tracked = result.tracked & (result.winner >= 0)
        n = int(tracked.sum())
        db = int((tracked & (result.winner == 1)).sum())
        return {
            "n_frames": int(result.n_frames),
            "n_tracked": n,
            "n_database": db,
            "n_local": n - db,
            "database_share": db / n if n else None,
            "local_share": (n - db) / n if n else None,
            "database_frames": [int(k) for k in np.flatnonzero(result.winner == 1)],
        }

    def combine(self, per_sequence: list[dict[str, Any]]) -> dict[str, Any]:
        n = sum(int(d["n_tracked"]) for d in per_sequence)
        db = sum(int(d["n_database"]) for d in per_sequence)
        return {
            "n_frames": sum(int(d["n_frames"]) for d in per_sequence),
            "n_tracked": n,
            "n_database": db,
            "n_local": n - db,
            "database_share": db / n if n else None,
            "local_share": (n - db) / n if n else None,
        }


def no_person_frames(result: TrackResult, min_points: int | None = None) -> BoolArray | None:
    """The untracked frames that had no person: fewer foreground points than the tracker needs.

    Parameters
    ----------
    result : TrackResult
        Its ``extra["n_points"]`` (foreground points per frame) is used.
    min_points : int, optional
        The tracker's ``min_points``; default the result's configuration
        (``config["tracker"]["min_points"]``), else :class:`TrackerParams`' default.

    Returns
    -------
    (F,) bool or None
        ``None`` when the result does not record ``n_points``.

    Examples
    --------
    >>> import numpy as np
    >>> from types import SimpleNamespace
    >>> r = SimpleNamespace(tracked=np.array([True, False, False]),
    ...                     extra={"n_points": np.array([900, 0, 400])}, config={})
    >>> no_person_frames(r).tolist()
    [False, True, False]
    """
    n_pts = result.extra.get("n_points")
    if n_pts is None or np.shape(n_pts) != np.shape(result.tracked):
        return None
    if min_points is None:
        tracker = result.config.get("tracker")
        value = tracker.get("min_points") if isinstance(tracker, dict) else None
        if isinstance(value, int) and not isinstance(value, bool):
            min_points = value
        else:
            min_points = TrackerParams().min_points
    out: BoolArray = ~np.asarray(result.tracked, dtype=bool) & (np.asarray(n_pts) < min_points)
    return out


class TrackedFrames:
    """How many frames were tracked, beside the errors that count tracked frames only.

    ``n_untracked`` counts every frame the tracker marked untracked, ``n_no_person`` those
    among them without a person (:func:`no_person_frames`; ``None`` when the result does
    not record the foreground points); ``tracked_share`` is ``n_tracked / n_frames``.
    """

    name = "tracked"

    def compute(self, seq: Sequence, result: TrackResult) -> dict[str, Any]:
        tracked = np.asarray(result.tracked, dtype=bool)
        f = int(tracked.size)
        n = int(tracked.sum())
        none = no_person_frames(result)
        return {
            "n_frames": f,
            "n_tracked": n,
            "n_untracked": f - n,
            "n_no_person": None if none is None else int(none.sum()),
            "tracked_share": n / f if f else None,
            "untracked_frames": [int(k) for k in np.flatnonzero(~tracked)],
        }

    def combine(self, per_sequence: list[dict[str, Any]]) -> dict[str, Any]:
        f = sum(int(d["n_frames"]) for d in per_sequence)
        n = sum(int(d["n_tracked"]) for d in per_sequence)
        known = [d["n_no_person"] for d in per_sequence]
        return {
            "n_frames": f,
            "n_tracked": n,
            "n_untracked": f - n,
            "n_no_person": None if None in known else sum(int(v) for v in known),
            "tracked_share": n / f if f else None,
        }


class Timing:
    """Run time per stage (paper Table 1), over the frames after the first of each result.

    The first frame is left out: in a fresh process it would carry one-off costs
    (numba's compilation or cache load, first-touch allocations) that
    :meth:`~posetrack.tracking.tracker.Tracker.warm_up` moves out of the timed frames,
    but results tracked without the warm-up still have them there.
    """

    name = "timing"

    def compute(self, seq: Sequence, result: TrackResult) -> dict[str, Any]:
        t = result.timing_ms[1:]
        return {"table": timing_table(t), "_timing_ms": t, "frames": int(t.shape[0])}

    def combine(self, per_sequence: list[dict[str, Any]]) -> dict[str, Any]:
        t = np.concatenate([d["_timing_ms"] for d in per_sequence], axis=0)
        return {"table": timing_table(t)}


#: The metrics of a report, in column order.  Add a plug-in here.
METRICS: tuple[Metric, ...] = (
    MarkerError(),
    JointError(),
    FeatureAccuracy(),
    VoteShare(),
    TrackedFrames(),
    Timing(),
)
