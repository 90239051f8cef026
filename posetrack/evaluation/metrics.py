"""Evaluation metrics (paper §4) as small plug-ins, TrackEval style.

Each metric is a :class:`Metric` subclass that declares

* ``name``: its key under ``metrics`` in ``report.json``;
* :meth:`~Metric.eval_sequence`: one sequence and its result in, a typed value out;
* :meth:`~Metric.combine`: the values of several sequences in, one value out;
* the columns it owns: ``summary_fields`` (its numbers in the flat summary of a
  sequence, beside ``metrics`` in ``report.json``), ``table_fields`` (its columns of
  ``per_sequence.csv``, by default the same) and ``headline_fields`` (those of its
  columns that lead the table).

The values are frozen dataclasses (:class:`MetricValue`): each says what it puts into
the summary (:meth:`MetricValue.summary`) and into its table row
(:meth:`MetricValue.cells`); a key it leaves out is ``None`` there (a metric without
its ground truth returns an :class:`Unavailable`).  Fields marked :data:`INTERNAL`
hold raw arrays that ``combine`` needs (pooled errors, timings) and are never written;
:mod:`posetrack.evaluation.schema` writes the others.  Adding a metric is one new class
and its entry in :data:`METRICS`: the summary, the table and ``report.json`` take it
from there.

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

import abc
import dataclasses
from collections.abc import Iterator, Mapping
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, ClassVar, Generic, TypeVar

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from posetrack.body.skeleton import END_EFFECTORS, JOINT_NAMES
from posetrack.camera import Camera, project
from posetrack.io.result import STAGES, TrackResult
from posetrack.io.sequence import Sequence

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

__all__ = [
    "END_EFFECTOR_MARKERS",
    "FEATURE_THRESHOLD_M",
    "INLINE",
    "INTERNAL",
    "METRICS",
    "WITHIN_THRESHOLD_M",
    "ErrorStats",
    "FeatureAccuracy",
    "FeatureAccuracyCombined",
    "FeatureAccuracySequence",
    "FeatureMatch",
    "JointError",
    "JointErrorCombined",
    "JointErrorSequence",
    "MarkerError",
    "MarkerErrorCombined",
    "MarkerErrorSequence",
    "MarkerErrorUnavailable",
    "MarkerErrorValue",
    "Metric",
    "MetricValue",
    "Timing",
    "TimingCombined",
    "TimingSequence",
    "TrackedCombined",
    "TrackedFrames",
    "TrackedSequence",
    "Unavailable",
    "VoteCombined",
    "VoteSequence",
    "VoteShare",
    "WorstFrame",
    "end_effector_targets",
    "feature_accuracy",
    "marker_error_stats",
    "no_person_frames",
    "table_columns",
    "targets_in_image",
    "timing_table",
    "value_items",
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

#: Field metadata: a raw array that ``combine`` needs, never written to the report.
INTERNAL: Mapping[str, bool] = MappingProxyType({"internal": True})
#: Field metadata: a nested value whose fields are written in its place (flat).
INLINE: Mapping[str, bool] = MappingProxyType({"inline": True})


def _f(x: float | np.floating[Any]) -> float | None:
    """A float for JSON: ``None`` for NaN."""
    v = float(x)
    return None if not np.isfinite(v) else v


# ---------------------------------------------------------------------------------------
# values


@dataclass(frozen=True)
class MetricValue:
    """Base of what a metric returns: a frozen dataclass of plain numbers and lists."""

    def summary(self) -> Mapping[str, object]:
        """Its numbers in the flat summary of a sequence (its metric's ``summary_fields``)."""
        return {}

    def cells(self) -> Mapping[str, object]:
        """Its cells of the per-sequence table (its metric's ``table_fields``)."""
        return self.summary()

    def as_dict(self) -> dict[str, object]:
        """The fields as a plain dict, internal ones under ``_`` keys, lists for tuples."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in value_items(self, True)}


def value_items(value: MetricValue, internal: bool = False) -> Iterator[tuple[str, object]]:
    """(key, value) of every field as the report writes it.

    :data:`INLINE` fields give their own fields in their place, :data:`INTERNAL` ones
    are left out (or, with ``internal``, given under ``_`` + their name).
    """
    for f in dataclasses.fields(value):
        v = getattr(value, f.name)
        if f.metadata.get("inline"):
            yield from value_items(v, internal)
        elif not f.metadata.get("internal"):
            yield f.name, v
        elif internal:
            yield f"_{f.name}", v


@dataclass(frozen=True, kw_only=True)
class Unavailable(MetricValue):
    """A metric without the ground truth it needs: ``{"available": false}``."""

    available: bool = field(default=False, init=False)


@dataclass(frozen=True, kw_only=True)
class ErrorStats(MetricValue):
    """Eq. 7 and the statistics around it, of one sequence or pooled over several.

    Attributes
    ----------
    mean_error_mm : float or None
        Eq. 7: total error over the total visible count, millimetres.
    std_mm, median_mm, p95_mm : float or None
        Over the individual visible marker errors (the population eq. 7 averages).
    frame_std_mm, frame_median_mm, frame_p95_mm : float or None
        Over the per-frame mean errors.
    within_share : float or None
        Share of the frames with a visible marker whose visible markers are all within
        the threshold.
    n_visible, n_frames_with_markers, n_within : int
    sum_mm : float
        Total visible error, millimetres.
    """

    mean_error_mm: float | None
    std_mm: float | None
    median_mm: float | None
    p95_mm: float | None
    frame_std_mm: float | None
    frame_median_mm: float | None
    frame_p95_mm: float | None
    within_share: float | None
    n_visible: int
    n_frames_with_markers: int
    n_within: int
    sum_mm: float

    def summary(self) -> Mapping[str, object]:
        return {
            "mean_error_mm": self.mean_error_mm,
            "std_mm": self.std_mm,
            "median_mm": self.median_mm,
            "p95_mm": self.p95_mm,
            "frame_std_mm": self.frame_std_mm,
            "within_10cm_share": self.within_share,
        }


def _error_stats(
    errors_mm: FloatArray, frame_mm: FloatArray, n_within: int
) -> tuple[ErrorStats, int | None]:
    """The statistics of visible errors (flat) and per-frame means (NaN: no marker).

    The one computation of :class:`ErrorStats` and the worst frame, for one sequence
    (:func:`marker_error_stats`) and pooled over several (:meth:`MarkerError.combine`,
    which concatenates their errors and per-frame means).

    Returns the statistics and the index of the worst frame (the first of the largest
    per-frame means; ``None`` when no frame has a marker).
    """
    n = int(errors_mm.size)
    has = np.isfinite(frame_mm)
    n_fr = int(has.sum())
    stats = ErrorStats(
        mean_error_mm=_f(errors_mm.sum() / n) if n else None,
        std_mm=_f(errors_mm.std()) if n else None,
        median_mm=_f(np.median(errors_mm)) if n else None,
        p95_mm=_f(np.percentile(errors_mm, 95)) if n else None,
        frame_std_mm=_f(np.nanstd(frame_mm)) if n_fr else None,
        frame_median_mm=_f(np.nanmedian(frame_mm)) if n_fr else None,
        frame_p95_mm=_f(np.nanpercentile(frame_mm, 95)) if n_fr else None,
        within_share=n_within / n_fr if n_fr else None,
        n_visible=n,
        n_frames_with_markers=n_fr,
        n_within=n_within,
        sum_mm=float(errors_mm.sum()),
    )
    return stats, int(np.nanargmax(frame_mm)) if n_fr else None


@dataclass(frozen=True, kw_only=True)
class MarkerErrorValue(MetricValue):
    """The marker error of one sequence or of several (its :class:`ErrorStats`, flat)."""

    stats: ErrorStats = field(metadata=INLINE)
    available: bool = field(default=True, init=False)


@dataclass(frozen=True, kw_only=True)
class MarkerErrorSequence(MarkerErrorValue):
    """What :func:`marker_error_stats` returns: eq. 7 of one sequence, frame by frame.

    Attributes
    ----------
    stats : ErrorStats
    worst_frame : int or None
        The frame of the largest per-frame mean error.
    worst_frame_error_mm : float or None
        That mean error, millimetres.
    frame_error_mm : tuple of F float or None
        Per-frame mean errors, millimetres (``None`` where no marker is visible).
    errors_mm : (N,) float64
        The visible errors, flat (internal: pooled by :meth:`MarkerError.combine`).
    sequence : str
        The sequence's name (set by :class:`MarkerError`).
    """

    worst_frame: int | None
    worst_frame_error_mm: float | None
    frame_error_mm: tuple[float | None, ...]
    errors_mm: FloatArray = field(metadata=INTERNAL, compare=False, repr=False)
    sequence: str = ""

    def summary(self) -> Mapping[str, object]:
        worst = None
        if self.worst_frame is not None:
            worst = {"frame": self.worst_frame, "error_mm": self.worst_frame_error_mm}
        return {**self.stats.summary(), "worst_frame": worst}

    def cells(self) -> Mapping[str, object]:
        return {
            **self.stats.summary(),
            "worst_frame": self.worst_frame,
            "worst_frame_error_mm": self.worst_frame_error_mm,
        }


@dataclass(frozen=True)
class WorstFrame:
    """The frame of the largest per-frame mean marker error among several sequences."""

    sequence: str
    frame: int
    error_mm: float | None


@dataclass(frozen=True, kw_only=True)
class MarkerErrorCombined(MarkerErrorValue):
    """Eq. 7 pooled over sequences (every visible error of every sequence), worst frame."""

    worst: WorstFrame | None
    available: bool = field(default=True)

    def summary(self) -> Mapping[str, object]:
        worst = None if self.worst is None else dataclasses.asdict(self.worst)
        return {**self.stats.summary(), "worst_frame": worst}

    def cells(self) -> Mapping[str, object]:
        w = self.worst
        return {
            **self.stats.summary(),
            "worst_frame": None if w is None else f"{w.sequence}:{w.frame}",
            "worst_frame_error_mm": None if w is None else w.error_mm,
        }


@dataclass(frozen=True, kw_only=True)
class MarkerErrorUnavailable(Unavailable):
    """A sequence without ground-truth markers."""

    sequence: str


@dataclass(frozen=True)
class FeatureMatch:
    """What :func:`feature_accuracy` returns.

    Attributes
    ----------
    share : float or None
        ``n_correct / n_frames`` (None when no frame counts).
    n_frames : int
        Frames that count.
    n_correct : int
    frame_correct : tuple of F bool or None
        Per frame: correct, wrong, or None when excluded.
    """

    share: float | None
    n_frames: int
    n_correct: int
    frame_correct: tuple[bool | None, ...]


@dataclass(frozen=True, kw_only=True)
class FeatureAccuracyCombined(MetricValue):
    """Feature accuracy over several sequences (:class:`FeatureAccuracy`).

    ``share`` is measured on the lookup's features (:func:`lookup_features`);
    ``first_five_share`` on the first five extrema, the paper's features, the same when
    the tracker's ``feature_gate_m`` is 0.
    """

    share: float | None
    n_frames: int
    n_correct: int
    n_outside_image: int
    first_five_share: float | None
    n_correct_first_five: int

    def summary(self) -> Mapping[str, object]:
        return {"feature_accuracy": self.share}


@dataclass(frozen=True, kw_only=True)
class FeatureAccuracySequence(FeatureAccuracyCombined):
    """Feature accuracy of one sequence; ``targets`` says what stood for the end effectors."""

    targets: str


@dataclass(frozen=True, kw_only=True)
class JointErrorCombined(MetricValue):
    """Joint errors over several sequences, millimetres (:class:`JointError`)."""

    n_frames: int
    mean_error_mm: float | None
    per_joint_mm: Mapping[str, float | None]
    available: bool = field(default=True, init=False)

    def summary(self) -> Mapping[str, object]:
        return {"joint_mean_error_mm": self.mean_error_mm}


@dataclass(frozen=True, kw_only=True)
class JointErrorSequence(JointErrorCombined):
    """Joint errors of one sequence; ``sum_mm`` (internal) per joint over its frames."""

    sum_mm: FloatArray = field(metadata=INTERNAL, compare=False, repr=False)


@dataclass(frozen=True, kw_only=True)
class VoteCombined(MetricValue):
    """Which hypothesis won the vote, over several sequences (:class:`VoteShare`)."""

    n_frames: int
    n_tracked: int
    n_database: int
    n_local: int
    database_share: float | None
    local_share: float | None

    def summary(self) -> Mapping[str, object]:
        return {"database_share": self.database_share}


@dataclass(frozen=True, kw_only=True)
class VoteSequence(VoteCombined):
    """The vote of one sequence; ``database_frames`` where the database won."""

    database_frames: tuple[int, ...]


@dataclass(frozen=True, kw_only=True)
class TrackedCombined(MetricValue):
    """Frames tracked over several sequences (:class:`TrackedFrames`)."""

    n_frames: int
    n_tracked: int
    n_untracked: int
    n_no_person: int | None
    tracked_share: float | None

    def summary(self) -> Mapping[str, object]:
        return {
            "tracked_share": self.tracked_share,
            "n_tracked": self.n_tracked,
            "n_frames": self.n_frames,
            "n_untracked": self.n_untracked,
            "n_no_person": self.n_no_person,
        }


@dataclass(frozen=True, kw_only=True)
class TrackedSequence(TrackedCombined):
    """Frames tracked in one sequence; ``untracked_frames`` lists those that were not."""

    untracked_frames: tuple[int, ...]


@dataclass(frozen=True, kw_only=True)
class TimingCombined(MetricValue):
    """Table 1 over several sequences (:func:`timing_table`)."""

    table: Mapping[str, Mapping[str, float | None]]


@dataclass(frozen=True, kw_only=True)
class TimingSequence(TimingCombined):
    """Table 1 of one sequence over ``frames`` frames; ``timing_ms`` (internal) raw."""

    frames: int
    timing_ms: FloatArray = field(metadata=INTERNAL, compare=False, repr=False)


# ---------------------------------------------------------------------------------------
# kernels


def marker_error_stats(
    err_m: NDArray[np.floating[Any]],
    visible: NDArray[np.bool_],
    *,
    threshold_m: float = WITHIN_THRESHOLD_M,
) -> MarkerErrorSequence:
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
    MarkerErrorSequence
        Its ``stats`` (:class:`ErrorStats`): ``mean_error_mm`` (eq. 7), the spread over
        the visible marker errors and over the per-frame means, ``within_share`` (share
        of frames with at least one visible marker whose visible markers are all within
        ``threshold_m``); ``worst_frame`` and ``worst_frame_error_mm``; ``frame_error_mm``
        (F per-frame means, ``None`` where no marker is visible); ``errors_mm`` (the
        visible errors, flat).

    Examples
    --------
    >>> import numpy as np
    >>> err = np.array([[0.01, 0.03, 0.0], [0.0, 0.0, 0.05]])
    >>> vis = np.array([[True, True, False], [False, False, True]])
    >>> s = marker_error_stats(err, vis)
    >>> round(s.stats.mean_error_mm, 6), s.worst_frame
    (30.0, 1)
    """
    e_mm = 1e3 * np.asarray(err_m, dtype=np.float64)
    vis = np.asarray(visible, dtype=bool)
    if e_mm.shape != vis.shape or e_mm.ndim != 2:
        raise ValueError(f"err_m {e_mm.shape} and visible {vis.shape} must be equal (F, M)")
    if not np.isfinite(e_mm[vis]).all():
        raise ValueError("a visible marker has a non-finite error")
    counts = vis.sum(axis=1)
    sums = np.where(vis, e_mm, 0.0).sum(axis=1)
    has = counts > 0
    frame_mean = np.full(e_mm.shape[0], np.nan)
    frame_mean[has] = sums[has] / counts[has]
    flat = e_mm[vis]
    within = has & (np.where(vis, e_mm, -np.inf).max(axis=1, initial=-np.inf) <= 1e3 * threshold_m)
    stats, worst = _error_stats(flat, frame_mean, int(within.sum()))
    return MarkerErrorSequence(
        stats=stats,
        worst_frame=worst,
        worst_frame_error_mm=None if worst is None else _f(frame_mean[worst]),
        frame_error_mm=tuple(_f(v) for v in frame_mean),
        errors_mm=flat,
    )


def feature_accuracy(
    extrema: NDArray[np.floating[Any]],
    targets: NDArray[np.floating[Any]],
    targets_visible: NDArray[np.bool_],
    *,
    threshold_m: float = FEATURE_THRESHOLD_M,
) -> FeatureMatch:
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
    FeatureMatch
        ``share`` (None when no frame counts), ``n_frames`` (frames that count),
        ``n_correct``, ``frame_correct`` (F values: true, false, or None when excluded).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.eye(5, 3)[None] * 1.0
    >>> feature_accuracy(t[:, ::-1], t, np.ones((1, 5), bool)).share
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
    return FeatureMatch(n_ok / n if n else None, n, n_ok, tuple(correct))


def lookup_features(result: TrackResult) -> FloatArray:
    """The five extrema each frame's lookup used as its features E⁵_I, camera frame.

    The first five extrema, unless the result records others
    (``extra["feature_index"]``, the tracker's ``feature_gate_m``).

    Returns
    -------
    (F, 5, 3) float64, metres (NaN rows where fewer extrema were found)
    """
    ext = np.asarray(result.extrema_cam, dtype=np.float64)
    idx = result.extra.get("feature_index")
    if idx is None:
        return ext[:, :5].copy()
    sel = np.asarray(idx, dtype=np.int64)
    out: FloatArray = np.take_along_axis(ext, sel[:, :, None], axis=1)
    return out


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
        else:  # an older result: the tracker's default (imported here only)
            from posetrack.tracking.tracker import TrackerParams

            min_points = TrackerParams().loop.min_points
    out: BoolArray = ~np.asarray(result.tracked, dtype=bool) & (np.asarray(n_pts) < min_points)
    return out


# ---------------------------------------------------------------------------------------
# plug-ins

S = TypeVar("S", bound=MetricValue)
C = TypeVar("C", bound=MetricValue)


class Metric(abc.ABC, Generic[S, C]):
    """A metric plug-in: one sequence in, a value out; then values combined over sequences.

    Subclasses set ``name`` and the fields they own (module docstring) and implement
    :meth:`eval_sequence` and :meth:`combine`.
    """

    #: Key of its values under ``metrics`` in ``report.json``.
    name: ClassVar[str]
    #: Keys it adds to the flat summary of a sequence (``None`` where its value has none).
    summary_fields: ClassVar[tuple[str, ...]] = ()
    #: Its columns of ``per_sequence.csv`` (``None``: the ``summary_fields``).
    table_fields: ClassVar[tuple[str, ...] | None] = None
    #: Those of its columns that lead the table (the error, and how much it covers).
    headline_fields: ClassVar[tuple[str, ...]] = ()

    @property
    def columns(self) -> tuple[str, ...]:
        """Its columns of ``per_sequence.csv``."""
        return self.summary_fields if self.table_fields is None else self.table_fields

    @abc.abstractmethod
    def eval_sequence(self, seq: Sequence, result: TrackResult) -> S:
        """The value of one sequence."""

    @abc.abstractmethod
    def combine(self, per_sequence: SequenceABC[S]) -> C:
        """The value over several sequences, from their :meth:`eval_sequence` values."""

    def compute(self, seq: Sequence, result: TrackResult) -> dict[str, object]:
        """:meth:`eval_sequence` as a plain dict (:meth:`MetricValue.as_dict`), for scripts."""
        return self.eval_sequence(seq, result).as_dict()


def table_columns(metrics: SequenceABC[Metric[Any, Any]]) -> tuple[str, ...]:
    """The per-sequence table's metric columns: headline fields first, in metric order."""
    lead = [c for m in metrics for c in m.columns if c in m.headline_fields]
    return (*lead, *(c for m in metrics for c in m.columns if c not in m.headline_fields))


class MarkerError(Metric[MarkerErrorSequence | MarkerErrorUnavailable, MarkerErrorCombined]):
    """Eq. 7, the average marker error, with spread, worst frame and the 10 cm share.

    Over the tracked frames only (module docstring); an untracked frame's
    ``frame_error_mm`` is ``None``.  A marker counts where the mocap ring sees it and both
    positions are finite (the result's markers are NaN only where the sequence has no
    vertex for a marker; :func:`posetrack.evaluation.report.evaluate` checks that).
    Combined, the visible errors of every sequence are pooled.
    """

    name = "marker_error"
    summary_fields = (
        "mean_error_mm", "std_mm", "median_mm", "p95_mm", "frame_std_mm", "worst_frame",
        "within_10cm_share",
    )  # fmt: skip
    table_fields = (
        "mean_error_mm", "std_mm", "median_mm", "p95_mm", "frame_std_mm", "worst_frame",
        "worst_frame_error_mm", "within_10cm_share",
    )  # fmt: skip
    headline_fields = ("mean_error_mm",)

    def eval_sequence(
        self, seq: Sequence, result: TrackResult
    ) -> MarkerErrorSequence | MarkerErrorUnavailable:
        if seq.markers_cam is None or seq.marker_visible is None:
            return MarkerErrorUnavailable(sequence=seq.name)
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
        return dataclasses.replace(marker_error_stats(err, vis), sequence=seq.name)

    def combine(
        self, per_sequence: SequenceABC[MarkerErrorSequence | MarkerErrorUnavailable]
    ) -> MarkerErrorCombined:
        avail = [d for d in per_sequence if isinstance(d, MarkerErrorSequence)]
        flat = np.concatenate([d.errors_mm for d in avail]) if avail else np.empty(0)
        frames = [np.nan if v is None else v for d in avail for v in d.frame_error_mm]
        n_within = sum(d.stats.n_within for d in avail)
        stats, k = _error_stats(flat, np.array(frames, dtype=np.float64), n_within)
        worst = None
        if k is not None:  # the first of the worst frames: which sequence, which frame
            ends = np.cumsum([len(d.frame_error_mm) for d in avail])
            i = int(np.searchsorted(ends, k, side="right"))
            frame = k - int(ends[i]) + len(avail[i].frame_error_mm)
            worst = WorstFrame(avail[i].sequence, frame, avail[i].frame_error_mm[frame])
        return MarkerErrorCombined(stats=stats, worst=worst, available=bool(avail))


class JointError(Metric[JointErrorSequence | Unavailable, JointErrorCombined | Unavailable]):
    """Per-joint mean distance to the ground-truth joints, millimetres (tracked frames)."""

    name = "joint_error"
    summary_fields = ("joint_mean_error_mm",)

    def eval_sequence(self, seq: Sequence, result: TrackResult) -> JointErrorSequence | Unavailable:
        if seq.joints_cam is None:
            return Unavailable()
        tracked = np.asarray(result.tracked, dtype=bool)
        d_mm = 1e3 * np.linalg.norm(result.joints_cam[tracked] - seq.joints_cam[tracked], axis=-1)
        n = int(d_mm.shape[0])  # (n, 20)
        return JointErrorSequence(
            n_frames=n,
            mean_error_mm=_f(d_mm.mean()) if n else None,
            per_joint_mm={
                j: _f(d_mm[:, i].mean()) if n else None for i, j in enumerate(JOINT_NAMES)
            },
            sum_mm=d_mm.sum(axis=0),
        )

    def combine(
        self, per_sequence: SequenceABC[JointErrorSequence | Unavailable]
    ) -> JointErrorCombined | Unavailable:
        avail = [d for d in per_sequence if isinstance(d, JointErrorSequence)]
        n = sum(d.n_frames for d in avail)
        if not n:
            return Unavailable()
        s = np.sum([d.sum_mm for d in avail], axis=0) / n
        return JointErrorCombined(
            n_frames=n,
            mean_error_mm=_f(s.mean()),
            per_joint_mm={j: _f(s[i]) for i, j in enumerate(JOINT_NAMES)},
        )


class FeatureAccuracy(Metric[FeatureAccuracySequence, FeatureAccuracyCombined]):
    """Share of frames whose first five extrema match the end effectors (§4, 86.1 %).

    A frame counts when the five end-effector markers are visible to the mocap ring and
    inside the depth image (:func:`end_effector_targets`); ``n_outside_image`` says how
    many frames the image rule excluded.  Such a frame counts whether it was tracked or
    not: an untracked frame with fewer than five extrema is a wrong one (the extraction
    failed where the ground truth shows a person).
    """

    name = "feature_accuracy"
    summary_fields = ("feature_accuracy",)

    def eval_sequence(self, seq: Sequence, result: TrackResult) -> FeatureAccuracySequence:
        tgt, seen, source = end_effector_targets(seq, in_image=False)
        vis = seen & targets_in_image(tgt, seq.camera)
        first = feature_accuracy(result.extrema_cam, tgt, vis)
        idx = result.extra.get("feature_index")
        chosen = idx is not None and bool((np.asarray(idx) != np.arange(5)).any())
        fa = feature_accuracy(lookup_features(result), tgt, vis) if chosen else first
        return FeatureAccuracySequence(
            share=fa.share,
            n_frames=fa.n_frames,
            n_correct=fa.n_correct,
            targets=source,
            n_outside_image=int((seen.all(axis=1) & ~vis.all(axis=1)).sum()),
            first_five_share=first.share,
            n_correct_first_five=first.n_correct,
        )

    def combine(
        self, per_sequence: SequenceABC[FeatureAccuracySequence]
    ) -> FeatureAccuracyCombined:
        n = sum(d.n_frames for d in per_sequence)
        ok = sum(d.n_correct for d in per_sequence)
        ok5 = sum(d.n_correct_first_five for d in per_sequence)
        return FeatureAccuracyCombined(
            share=ok / n if n else None,
            n_frames=n,
            n_correct=ok,
            n_outside_image=sum(d.n_outside_image for d in per_sequence),
            first_five_share=ok5 / n if n else None,
            n_correct_first_five=ok5,
        )


class VoteShare(Metric[VoteSequence, VoteCombined]):
    """Which hypothesis won the vote (eq. 6), over the tracked frames."""

    name = "vote"
    summary_fields = ("database_share",)

    def eval_sequence(self, seq: Sequence, result: TrackResult) -> VoteSequence:
        tracked = result.tracked & (result.winner >= 0)
        n = int(tracked.sum())
        db = int((tracked & (result.winner == 1)).sum())
        return VoteSequence(
            n_frames=int(result.n_frames),
            n_tracked=n,
            n_database=db,
            n_local=n - db,
            database_share=db / n if n else None,
            local_share=(n - db) / n if n else None,
            database_frames=tuple(int(k) for k in np.flatnonzero(result.winner == 1)),
        )

    def combine(self, per_sequence: SequenceABC[VoteSequence]) -> VoteCombined:
        n = sum(d.n_tracked for d in per_sequence)
        db = sum(d.n_database for d in per_sequence)
        return VoteCombined(
            n_frames=sum(d.n_frames for d in per_sequence),
            n_tracked=n,
            n_database=db,
            n_local=n - db,
            database_share=db / n if n else None,
            local_share=(n - db) / n if n else None,
        )


class TrackedFrames(Metric[TrackedSequence, TrackedCombined]):
    """How many frames were tracked, beside the errors that count tracked frames only.

    ``n_untracked`` counts every frame the tracker marked untracked, ``n_no_person`` those
    among them without a person (:func:`no_person_frames`; ``None`` when the result does
    not record the foreground points); ``tracked_share`` is ``n_tracked / n_frames``.
    """

    name = "tracked"
    summary_fields = ("tracked_share", "n_tracked", "n_frames", "n_untracked", "n_no_person")
    headline_fields = ("tracked_share",)

    def eval_sequence(self, seq: Sequence, result: TrackResult) -> TrackedSequence:
        tracked = np.asarray(result.tracked, dtype=bool)
        f = int(tracked.size)
        n = int(tracked.sum())
        none = no_person_frames(result)
        return TrackedSequence(
            n_frames=f,
            n_tracked=n,
            n_untracked=f - n,
            n_no_person=None if none is None else int(none.sum()),
            tracked_share=n / f if f else None,
            untracked_frames=tuple(int(k) for k in np.flatnonzero(~tracked)),
        )

    def combine(self, per_sequence: SequenceABC[TrackedSequence]) -> TrackedCombined:
        f = sum(d.n_frames for d in per_sequence)
        n = sum(d.n_tracked for d in per_sequence)
        known = [d.n_no_person for d in per_sequence]
        return TrackedCombined(
            n_frames=f,
            n_tracked=n,
            n_untracked=f - n,
            n_no_person=None if None in known else sum(v for v in known if v is not None),
            tracked_share=n / f if f else None,
        )


class Timing(Metric[TimingSequence, TimingCombined]):
    """Run time per stage (paper Table 1), over the frames after the first of each result.

    The first frame is left out: in a fresh process it would carry one-off costs
    (numba's compilation or cache load, first-touch allocations) that
    :meth:`~posetrack.tracking.tracker.Tracker.warm_up` moves out of the timed frames,
    but results tracked without the warm-up still have them there.
    """

    name = "timing"

    def eval_sequence(self, seq: Sequence, result: TrackResult) -> TimingSequence:
        t = result.timing_ms[1:]
        return TimingSequence(table=timing_table(t), frames=int(t.shape[0]), timing_ms=t)

    def combine(self, per_sequence: SequenceABC[TimingSequence]) -> TimingCombined:
        parts = [d.timing_ms for d in per_sequence]
        t = np.concatenate(parts, axis=0) if parts else np.empty((0, len(STAGES)))
        return TimingCombined(table=timing_table(t))


#: The metrics of a report, in column order.  Add a plug-in here.
METRICS: tuple[Metric[Any, Any], ...] = (
    MarkerError(),
    JointError(),
    FeatureAccuracy(),
    VoteShare(),
    TrackedFrames(),
    Timing(),
)
