"""The per-frame tracker (paper §3, SPEC "Per frame") and its run over a sequence.

Per frame: prepare the point cloud (background subtraction, contour deletion, median),
estimate the viewing direction, extract 20 geodesic extrema, look up a database pose
from the first five under label permutations and refine it (θ^DB), refine the previous
pose (θ^LocOpt), and keep the hypothesis that wins the sparse Hausdorff vote.  The
first frame, and the first frame after a frame without a usable person, start from the
database alone.  A frame with no foreground, too few points or bad values never stops a
run: the previous pose is kept and the frame is marked as not tracked.

Beyond the paper (each one parameter away from the paper's step, measured on the
standard suite; :class:`TrackerParams`): the viewing direction is continuous through a
full turn, its sign resolved by the local hypothesis' yaw (so the local optimisation
runs before the lookup); the first frame refines several database candidates and keeps
the best by eq. 4 + eq. 5 (``restart_candidates``); a frame whose better hypothesis
still explains the cloud badly is re-initialised from such candidates
(``reinit_vote_m``); limbs are swung towards the data the final pose leaves unexplained
(``repair_limbs``, :mod:`posetrack.tracking.repair`) and the legs exchanged where the
track may have taken one for the other (``swap_legs``); the lookup's five features are
the extrema nearest the predicted end effectors (``feature_gate_m``), looked up beside
the first five; the vote's eq. 4 counts what the observed surface hides as explained and
the local optimisation leaves it out (``vote_occlusion``, ``refine_occlusion``); every
score adds how far sampled cloud points lie from the posed mesh, the data a pose leaves
unexplained (``vote_data_weight``); the vote can take a temporal term
(``temporal_weight``, off).

Modes (the paper's ablations, Fig. 5): ``hybrid`` as above; ``local``: local
optimisation from the previous pose only (the database initialises the first frame);
``db``: the refined database pose only, no local hypothesis.
"""

from __future__ import annotations

import math
import time
import weakref
from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from posetrack.body.mesh import BodyMesh, build_mesh
from posetrack.body.skeleton import N_DOF, forward_kinematics, theta_limits
from posetrack.body.vertex_sets import correspondence_vertices, end_effector_vertices
from posetrack.camera import Camera, radial_to_z
from posetrack.database.store import PoseDatabase
from posetrack.errors import ConfigError
from posetrack.io.result import STAGES, TrackResult
from posetrack.io.sequence import Sequence, SequenceReader
from posetrack.progress import Progress, report
from posetrack.provenance import file_sha256, finite_numbers
from posetrack.raster import rasterize, zbuffer_to_depth
from posetrack.tracking.cloudgrid import CloudGrid
from posetrack.tracking.extrema import ExtremaParams, geodesic_extrema
from posetrack.tracking.frames import world_to_cam
from posetrack.tracking.kinematics import SkinModel
from posetrack.tracking.localopt import LocalOptParams, refine, refine_pose
from posetrack.tracking.lookup import (
    LookupIndex,
    LookupParams,
    LookupResult,
    lookup_candidates,
    neutral_pose,
    select_features,
)
from posetrack.tracking.prepare import PrepParams, prepare
from posetrack.tracking.repair import leg_exchanges, limb_table, swings, unexplained_targets
from posetrack.tracking.viewdir import ViewDirectionFilter, ViewDirParams, wrap_angle
from posetrack.tracking.voting import OcclusionMap, data_samples, data_to_mesh, hypothesis_terms

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Mode = Literal["hybrid", "local", "db"]

__all__ = ["FrameOutput", "Tracker", "TrackerLoopParams", "TrackerParams", "track_sequence"]

N_EXTREMA = 20
_SAME_HEADING = math.radians(5.0)  # re-initialisation: headings closer than this are one
_LEVEL_RATE = 0.1  # smoothing rate of the running score level (``reinit_margin_m``)


@dataclass(frozen=True)
class TrackerLoopParams:
    """The tracker loop's own parameters (the ``[tracker]`` table of a config file).

    Attributes
    ----------
    mode : {"hybrid", "local", "db"}
    resolution : {"full", "half"}
        Works on the depth image as it is or at half resolution.
    min_points : int
        Fewer foreground points than this: the frame is not tracked.
    auto_scale : bool
        **[choice]** Scale the point cloud so that the actor's height matches the body
        model's (the paper, Fig. 7, scales by hand): :func:`estimate_cloud_scale`
        compares the cloud's vertical extent (1st to 99th percentile of the height) in
        up to ``scale_frames`` frames spread over the sequence with that of the model
        rendered in a neutral pose into the same view, and sets ``prep.cloud_scale`` to
        the median ratio.  The outputs are scaled back about each frame's centroid.
        Off by default: on the rendered benchmark it helps actors of other sizes in
        upright motions but misjudges crouching ones (a squat looks short).
    scale_frames : int
        Frames used for that estimate.
    db_extra_iterations : int
        **[choice]** Local-optimisation iterations added for the database hypothesis,
        which starts farther from the data than the previous pose does.
    restart_candidates : int
        **[choice]** In the first frame and after a lost track there is no previous pose
        to judge a database pose by: the best ``restart_candidates`` distinct database
        poses are each refined and the one with the best eq. 4 + eq. 5 score is kept
        (1: the paper's single pose).  Also used by the re-initialisation.
    restart_both_signs : bool
        **[choice]** With no previous pose the viewing direction cannot tell a body seen
        from the front from one seen from behind; by default the body is taken to face
        the camera (the paper).  True looks the candidates up under the heading turned
        by 180° as well and lets the score choose: measured worse, since a body turned
        round and mirrored explains a depth image almost as well (one kick sequence
        stayed flipped throughout).
    restart_screen_iterations : int
        **[choice]** The (re-)initialisation candidates are first refined by this many
        local-optimisation iterations each and scored; only the best
        ``restart_refine_top`` of them are refined in full (``localopt.iterations +
        db_extra_iterations``) and scored again.  0 refines every candidate in full.
        Screening cuts the iterations of a re-initialised frame from about
        ``2 × restart_candidates × 14`` to ``2 × restart_candidates × 2 + 2 × 14``
        (mean iterations per frame on walk_sr4000 53 → 31, on jumps_sr4000 102 → 40),
        measured 2.4 mm worse on the standard suite (seeds 0, 1; noise level; 3
        iterations and 3 kept, or 2 and 4, were no better).
    restart_refine_top : int
        Candidates refined in full after the screening (at least 1).
    dual_screen_iterations : int
        **[choice]** When the two lookups of the database hypothesis give different poses
        (:meth:`Tracker._db_hypothesis`), each is first refined by this many iterations
        and scored, and only the better one is refined in full from its database pose
        (the same refinement as without screening).  0 refines both in full.  Default
        2: such a frame's iterations fall from 28 to 18, and the standard suite (seeds
        0-2) measured 43.3 mm against 43.2 in full (141_04 seed 3: 72.8 against 71.7;
        both within the noise).
    reinit_vote_m : float
        **[choice]** Re-initialise from the database when the better of the two
        hypotheses still explains the cloud badly: eq. 4 + eq. 5 of the vote's winner
        above this (metres) makes the tracker look up ``restart_candidates`` poses under
        the current heading, refine them, and keep the best of all by the same score
        (the candidates are scored with the neutral prior instead of the previous pose,
        which is what went wrong).  0 turns it off (the paper).  Hybrid mode only.  The
        default 0.06 m, with ``vote_occlusion``: on the standard suite (seeds 0-1) the
        winner's sum has a median of 42 mm (10th-90th percentile 36-53 mm) in frames
        tracked within 50 mm; 15 % of the frames score above 60 mm and a third of
        those are over 100 mm off (above 95 mm, the default without
        ``vote_occlusion``: 2 % of the frames).  Eq. 7 at 0.05 / 0.06 / 0.07 m:
        47.0 / 47.7 / 48.9 mm, local-optimisation iterations per frame 48.9 / 37.7 /
        33.9.
    reinit_margin_m : float
        **[choice]** Re-initialise as well when the better hypothesis scores more than
        this (metres) above the sequence's running level of the final pose's score (an
        exponential average, rate 0.1): the level depends on the sensor's noise, so a
        clean sequence whose right pose scores 60 mm is re-initialised at 80 mm although
        that is below ``reinit_vote_m``.  0 turns this test off.
    temporal_weight : float
        **[choice]** A temporal term in the vote (eq. 6): each hypothesis' sum gets
        ``temporal_weight`` times the mean joint distance (metres) between it and the
        pose predicted from the two previous final poses (constant joint velocity), so
        that a jump must explain the cloud clearly better to win.  0: the paper's vote,
        and the default: measured on the standard suite (seed 0) with re-initialisation
        on, 0.3 made the hybrid 11 mm worse, since it also holds back the database
        pose where it is a correct recovery.
    predict_weight : float
        **[choice]** The local hypothesis starts from the previous pose moved on by this
        share of the last frame-to-frame change, ``θ_{t-1} + w (θ_{t-1} − θ_{t-2})``
        (angles wrapped, clipped to the joint limits), when the two previous frames were
        tracked; 0 starts from ``θ_{t-1}`` (the paper), and the default: 0.5 measured
        2 mm worse on the standard suite (seeds 0, 1; noise level), although from the
        true previous pose it brings a jump frame 4 mm closer (43 → 39 mm joint error).
    repair_limbs : bool
        **[choice]** Limb repair (:mod:`posetrack.tracking.repair`), hybrid mode only:
        after the vote (and any re-initialisation), each limb whose reach covers an
        unexplained datum (an extremum or a cluster of cloud points far from the posed
        mesh) is swung towards it, refined (``localopt``) and scored; the best is kept
        when it beats the frame's pose by ``repair_margin_m`` (eq. 4 + eq. 5).  The
        winner stays that of the pose it repaired.  On by default: on the standard suite
        (hybrid, eq. 7, seeds 0-1 / 2-3) the defaults give 57.2 / 56.4 mm against 59.7 /
        61.6 without repair and without ``prep.speck_keep_gap_m``; either alone gives
        58.4 / 62.0 (repair) and 60.2 / 60.3 (kept specks): the repair needs the hands
        that the speck removal would delete.  Frames over 100 mm: 15.1 / 16.5 → 13.1 /
        12.4 %.  False: the paper's tracker.
    repair_extremum_m : float
        An extremum farther than this from every vertex of the posed mesh is
        unexplained, metres.
    repair_cloud_m : float
        A cloud point farther than this from the posed mesh is unexplained, metres.
    repair_targets : int
        At most this many unexplained extrema and this many clusters per frame (1; 2
        measured the same).
    repair_margin_m : float
        A repaired pose must score at least this much better, metres (0.003; 0 measured
        worse, since a swing that scores a hair better and is wrong is fed back; 0.005
        the same as 0.003).
    repair_swings : int
        At most this many swung poses are refined per frame, the limbs that look lost
        first (their end effector farthest from every extremum;
        :func:`~posetrack.tracking.repair.swings`).  3: seeds 0-1 / 2-3 57.2 / 56.4 mm,
        the same as 4 (every limb in reach: 56.7 / 57.1) for three quarters of the
        refinements; 2: 58.2 / 57.8.
    repair_legs : bool
        Swing the legs as well as the arms (arms only, with 4 swings: seeds 0-1 / 2-3
        57.0 / 57.6 mm, within noise of all four limbs' 56.7 / 57.1; it helps kick_sr4000
        and hurts kick_kinect1).
    feature_gate_m : float
        **[choice]** How the lookup's five features ``E⁵_I`` are chosen among the 20
        extrema, metres.  0: the first five geodesic extrema (the paper).  Positive
        (default 0.2): when the previous frame was tracked, each end effector where the
        final poses predict it (the previous one's, moved on at the velocity of the two
        previous ones when both were tracked) takes the nearest extremum within this
        distance, one to one, and the others the earliest extrema left
        (:func:`~posetrack.tracking.lookup.select_features`).  A hand hanging against
        the hip is geodesically near the centre, so shoulders and knees come before it
        although it is among the 20 (on the standard suite, seed 0, 47 % of the wrong
        first-five extrema sit at a shoulder, 30 % at a knee).  The database hypothesis
        is then looked up from both the chosen and the first five and the better refined
        pose kept (:meth:`Tracker._db_hypothesis`); the first frame and the
        re-initialisation's prior-free lookups use the first five, which do not depend
        on a track that may be lost.  The result records the chosen extrema
        (``extra["feature_index"]``), and feature accuracy is measured on them.
        Standard suite, hybrid: feature accuracy 41 → 63 % (first five: 41 %), eq. 7
        seeds 0-1 / 2-3 57.1 / 56.4 → 55.9 / 56.9 mm (noise level; the walks 4-6 mm
        better), local-optimisation iterations +9 %.
    swap_legs : bool
        **[choice]** Hybrid mode only: after the limb repair, the legs exchanged
        (:func:`~posetrack.tracking.repair.leg_exchanges`: mirrored leg angles, or the
        feet exchanged by turning the hips); the one of the two that scores better as it
        is gets refined and is kept when it scores ``repair_margin_m`` better by eq. 4
        + eq. 5.  Seen from the side or in a jump the legs look alike, and a track that
        took one for the other kept them so: on the standard suite (seeds 0-1, with
        ``feature_gate_m``) the feet sat nearer the other foot's truth (by 15 cm
        summed) in 10.4 % of the frames, which carried 23 % of the joint error (jumps
        38-55 % of their frames, kick_sr4000 30-43 %); with the exchange 5.7 %.  Eq. 7,
        seeds 0-1 / 2-3: 55.9 / 56.9 → 52.7 / 54.5 mm (with ``swap_screen_m``).
        Refining both exchanges gave 52.7 / 55.4 for two refinements per frame.  False:
        the paper's tracker.
    swap_screen_m : float
        The exchange is refined only when, as it is, it scores at most this much worse
        than the pose (eq. 4 + eq. 5, metres; ``inf``: always).  Where the legs are
        told apart, the exchanged pose is far worse and is not refined: 0.01 refines it
        in about one frame in eight (local-optimisation iterations 34.1 → 34.8 per
        frame, against 39.6 refining it always, which measured 53.8 / 55.6 mm).
    vote_occlusion : bool
        **[choice]** Eq. 4 counts a C_χ vertex that lies behind the observed surface at
        its pixel (by more than ``occlusion_margin_m``) as explained
        (:class:`~posetrack.tracking.voting.OcclusionMap`).  The camera cannot see it,
        so no data speaks against it; the paper's eq. 4 charges it the distance to the
        nearest cloud point, which is large for an arm stretched out behind the body
        (and for the body's own back), so the score preferred poses that put a hidden
        limb into the visible data.  On kick_sr4000 (seed 0, frames 47-59) the tracked
        pose, 235 mm off, scored 70-85 mm and the true pose refined 80-95 mm; with the
        occlusion the true pose scores best.  Eq. 7, seeds 0-1 / 2-3: 52.7 / 54.5 →
        51.1 / 51.5 mm; with ``reinit_vote_m`` 0.06 (the scores are lower) 48.9 / 50.7.
        False: the paper's eq. 4.
    occlusion_margin_m : float
        How far behind the observed surface a vertex must lie to count as hidden,
        metres (the sensor's noise and the median filter blur the surface).  Eq. 7
        (seeds 0-1) at 0.035 / 0.05 / 0.08 m: 47.2 / 47.7 / 48.8 mm (2-3: 47.6 / 47.1 at
        0.035 / 0.05).
    refine_occlusion : bool
        **[choice]** The local optimisation leaves out vertices hidden behind the
        observed surface as it leaves out back-facing ones: the surface in front of a
        hand held behind the torso is the torso, which pulled the hand into it.  Eq. 7,
        seeds 0-1 / 2-3: 48.9 / 50.7 → 47.7 / 47.1 mm; feature accuracy 65.5 → 66.9 %.
        False: every facing vertex takes its nearest point (the paper).
    vote_data_weight : float
        **[choice]** Every score of a pose (the vote, the choice among candidates, the
        repairs and the leg exchange) adds this times the data-to-mesh term
        (:func:`~posetrack.tracking.voting.data_to_mesh`): the mean distance from
        ``vote_data_samples`` cloud points, spread evenly over the cloud, to their
        nearest vertex of the posed mesh, each capped at ``vote_data_cutoff_m``.  Eq. 4
        asks only whether the model's points lie on data and eq. 5 only whether the 20
        extrema lie on the model, so a pose whose limb lies on the body, or hangs where
        the arm was, explains as well as the right one the data that the real limb
        leaves unexplained.  The re-initialisation thresholds (``reinit_*``) keep
        judging eq. 4 + eq. 5 alone, since the term shifts every score (its median is
        27 mm on a right pose: the gaps between vertices and the sensor's noise).  On
        the standard suite (seed 0, the default tracker's run, scored open-loop) the
        vote picked the hypothesis more than 5 mm worse in 9.7 % of the frames, 7.7 %
        with the term; what it lost against always picking the better one, 2.6 →
        1.7 mm.  Eq. 7, hybrid, seeds 0-1 / 2-3: 44.5 / 44.7 → 43.0 / 42.8 mm, frames
        over 100 mm 5.1 / 5.0 → 3.4 / 3.3 %; weight 5: 43.0 (seeds 0-1).  0: the
        paper's eqs. 4 + 5.
    vote_data_samples : int
        Cloud points of the term (256; 128 / 512 measured 44.3 / 43.4 mm, seeds 0-1).
    vote_data_cutoff_m : float
        Cap of each point's distance, metres (0.1; 0.05 / 0.2 measured 44.2 / 42.7 mm,
        seeds 0-1, and 0.2 42.9 on seeds 2-3: the same as 0.1 for 1.4× the time).
    """

    mode: Mode = "hybrid"
    resolution: Literal["full", "half"] = "full"
    min_points: int = 150
    auto_scale: bool = False
    scale_frames: int = 30
    db_extra_iterations: int = 8
    restart_candidates: int = 8
    restart_both_signs: bool = False
    restart_screen_iterations: int = 2
    restart_refine_top: int = 2
    dual_screen_iterations: int = 2
    reinit_vote_m: float = 0.06
    reinit_margin_m: float = 0.02
    temporal_weight: float = 0.0
    predict_weight: float = 0.0
    repair_limbs: bool = True
    repair_extremum_m: float = 0.15
    repair_cloud_m: float = 0.12
    repair_targets: int = 1
    repair_margin_m: float = 0.003
    repair_swings: int = 3
    repair_legs: bool = True
    feature_gate_m: float = 0.2
    swap_legs: bool = True
    swap_screen_m: float = 0.01
    vote_occlusion: bool = True
    occlusion_margin_m: float = 0.05
    refine_occlusion: bool = True
    vote_data_weight: float = 3.0
    vote_data_samples: int = 256
    vote_data_cutoff_m: float = 0.1

    def __post_init__(self) -> None:
        if self.mode not in ("hybrid", "local", "db"):
            raise ConfigError(f"tracker mode must be hybrid, local or db, got {self.mode!r}")
        if self.resolution not in ("full", "half"):
            raise ConfigError(f"tracker resolution must be full or half, got {self.resolution!r}")
        if self.min_points < 10:
            raise ConfigError(f"tracker min_points must be >= 10, got {self.min_points}")
        if self.scale_frames < 1:
            raise ConfigError(f"tracker scale_frames must be >= 1, got {self.scale_frames}")
        if self.db_extra_iterations < 0:
            raise ConfigError("tracker db_extra_iterations must be >= 0")
        if self.restart_candidates < 1:
            raise ConfigError(
                f"tracker restart_candidates must be >= 1, got {self.restart_candidates}"
            )
        if self.restart_screen_iterations < 0:
            raise ConfigError(
                "tracker restart_screen_iterations must be >= 0, "
                f"got {self.restart_screen_iterations}"
            )
        if self.dual_screen_iterations < 0:
            raise ConfigError(
                f"tracker dual_screen_iterations must be >= 0, got {self.dual_screen_iterations}"
            )
        if self.restart_refine_top < 1:
            raise ConfigError(
                f"tracker restart_refine_top must be >= 1, got {self.restart_refine_top}"
            )
        if not (math.isfinite(self.reinit_vote_m) and self.reinit_vote_m >= 0.0):
            raise ConfigError(f"tracker reinit_vote_m must be >= 0, got {self.reinit_vote_m}")
        if not (math.isfinite(self.reinit_margin_m) and self.reinit_margin_m >= 0.0):
            raise ConfigError(f"tracker reinit_margin_m must be >= 0, got {self.reinit_margin_m}")
        if not (math.isfinite(self.predict_weight) and 0.0 <= self.predict_weight <= 1.0):
            raise ConfigError(
                f"tracker predict_weight must be in [0, 1], got {self.predict_weight}"
            )
        if not (math.isfinite(self.temporal_weight) and self.temporal_weight >= 0.0):
            raise ConfigError(f"tracker temporal_weight must be >= 0, got {self.temporal_weight}")
        flags = ("repair_legs", "repair_limbs", "swap_legs", "vote_occlusion", "refine_occlusion")
        for name in flags:
            v = getattr(self, name)
            if not isinstance(v, bool):
                raise ConfigError(f"tracker {name} must be true or false, got {v!r}")
        for name, positive, finite in (
            ("repair_extremum_m", True, True),
            ("repair_cloud_m", True, True),
            ("repair_margin_m", False, True),
            ("feature_gate_m", False, True),
            ("swap_screen_m", False, False),  # inf: always refine
            ("occlusion_margin_m", False, True),
            ("vote_data_weight", False, True),
            ("vote_data_cutoff_m", True, True),
        ):
            v = getattr(self, name)
            ok = not isinstance(v, bool) and isinstance(v, int | float)
            ok = ok and (v > 0 if positive else v >= 0) and (math.isfinite(v) or not finite)
            if not ok:
                bound = "positive" if positive else ">= 0"
                raise ConfigError(
                    f"tracker {name} must be {bound}{' and finite' if finite else ''}, got {v!r}"
                )
        for name in ("repair_targets", "repair_swings", "vote_data_samples"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"tracker {name} must be an integer >= 1, got {v!r}")


@dataclass(frozen=True)
class TrackerParams:
    """Parameters of the tracker: its loop's and every stage's.

    Attributes
    ----------
    loop : TrackerLoopParams
        The loop's own (mode, resolution, re-initialisation, ...).
    prep, viewdir, extrema, lookup, localopt : stage parameters
    """

    loop: TrackerLoopParams = field(default_factory=TrackerLoopParams)
    prep: PrepParams = field(default_factory=PrepParams)
    viewdir: ViewDirParams = field(default_factory=ViewDirParams)
    extrema: ExtremaParams = field(default_factory=ExtremaParams)
    lookup: LookupParams = field(default_factory=LookupParams)
    localopt: LocalOptParams = field(default_factory=LocalOptParams)

    @classmethod
    def of(cls, **loop_fields: Any) -> TrackerParams:
        """Default stages and a loop with ``loop_fields`` changed, e.g. ``of(mode="local")``."""
        return cls(loop=TrackerLoopParams(**loop_fields))

    def with_loop(self, **loop_fields: Any) -> TrackerParams:
        """A copy with ``loop_fields`` of the loop changed."""
        return replace(self, loop=replace(self.loop, **loop_fields))

    def as_record(self) -> dict[str, Any]:
        """The parameters as results record them (``config["tracker"]``): the loop's
        fields, then one table per stage, as the ``[tracker]`` table and the stage tables
        of a configuration file.  A non-finite number is spelled as TOML spells it
        (``"inf"``: :func:`~posetrack.provenance.finite_numbers`), which strict JSON can
        hold."""
        out = asdict(self.loop)
        for f in fields(self):
            if f.name != "loop":
                out[f.name] = asdict(getattr(self, f.name))
        record: dict[str, Any] = finite_numbers(out)
        return record


@dataclass(frozen=True)
class FrameOutput:
    """What the tracker produced for one frame (tracker world frame W)."""

    theta: FloatArray
    tracked: bool
    winner: int
    vote_m: tuple[float, float]
    extrema_w: FloatArray  # (20, 3), NaN rows where fewer were found
    timing_ms: dict[str, float]  # milliseconds per stage (the keys of io.result.STAGES)
    n_points: int
    heading_rad: float
    centroid_w: FloatArray  # (3,) the cloud's centroid (the centre of the cloud scaling)
    iterations: int = 0  # local-optimisation iterations spent on the frame (all refinements)
    feature_index: IntArray = field(default_factory=lambda: np.arange(5, dtype=np.int64))


@dataclass(frozen=True, eq=False)
class _Observation:
    """What one frame shows: the prepared cloud, its nearest-point grid and the geodesic
    extrema."""

    cloud_w: FloatArray  # (N, 3)
    tree: CloudGrid
    centroid_w: FloatArray  # (3,)
    extrema_w: FloatArray  # (20, 3), NaN rows where fewer were found
    k: int  # extrema found (>= 5)
    occlusion: OcclusionMap | None  # what the surface hides (``*_occlusion``; else None)
    n_points: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_points", int(self.cloud_w.shape[0]))


@dataclass(frozen=True, eq=False)
class _Scene:
    """What the hypotheses of one frame are judged against."""

    extrema_w: FloatArray  # (k, 3), k <= 20
    tree: CloudGrid
    cloud_w: FloatArray
    centroid_w: FloatArray
    raw_heading_rad: float  # this frame's own plane fit (NaN when none), before smoothing
    features_w: FloatArray  # (5, 3) the lookup's features E⁵_I (extrema chosen for it)
    occlusion: OcclusionMap | None  # eq. 4 counts hidden vertices as explained
    samples_w: FloatArray | None = None  # cloud samples of the vote's data term, if on


class _StageClock:
    """Milliseconds per stage (the result's timing columns), lap by lap."""

    def __init__(self) -> None:
        self.ms = dict.fromkeys(STAGES, 0.0)
        self._t = time.perf_counter()

    def lap(self, stage: str) -> float:
        """Charge the time since the last lap to ``stage``; its total so far, ms."""
        now = time.perf_counter()
        self.ms[stage] += (now - self._t) * 1e3
        self._t = now
        return self.ms[stage]


# the lookup index of a database (its surface centroids: a second or two to compute),
# kept while the database object lives, so that a batch of sequences computes it once
_INDEX_CACHE: weakref.WeakKeyDictionary[PoseDatabase, LookupIndex] = weakref.WeakKeyDictionary()


def _lookup_index(db: PoseDatabase, mesh: BodyMesh) -> LookupIndex:
    """:meth:`LookupIndex.build` of ``db`` on its own body model, once per database."""
    index = _INDEX_CACHE.get(db)
    if index is None:
        index = LookupIndex.build(db, mesh)
        _INDEX_CACHE[db] = index
    return index


class Tracker:
    """The stateful per-frame tracker (module docstring).

    Parameters
    ----------
    db : PoseDatabase
        The pose database; its body model is the tracker's model.
    params : TrackerParams
    """

    def __init__(self, db: PoseDatabase, params: TrackerParams) -> None:
        self.db = db
        self.params = params
        self.skeleton = db.skeleton
        self.mesh = build_mesh(self.skeleton)
        self.corr_ids = correspondence_vertices(self.mesh)
        self.ee_ids = end_effector_vertices(self.mesh)
        self.index = _lookup_index(db, self.mesh)
        self.all_model = SkinModel.build(self.skeleton, self.mesh, np.arange(self.mesh.n_vertices))
        self.corr_model = SkinModel.build(self.skeleton, self.mesh, self.corr_ids)
        self.ee_model = SkinModel.build(self.skeleton, self.mesh, self.ee_ids)
        self.view = ViewDirectionFilter(params.viewdir)
        self.prep = replace(params.prep, resolution=params.loop.resolution)
        self.db_localopt = replace(
            params.localopt, iterations=params.localopt.iterations + params.loop.db_extra_iterations
        )
        self.screen_localopt = (
            replace(params.localopt, iterations=params.loop.restart_screen_iterations)
            if params.loop.restart_screen_iterations > 0
            else None
        )
        self.dual_screen_localopt = (
            replace(params.localopt, iterations=params.loop.dual_screen_iterations)
            if params.loop.dual_screen_iterations > 0
            else None
        )
        rest = self.mesh.rest_vertices_m
        self.model_height_m = float(rest[:, 1].max() - rest[:, 1].min())
        self.prev_theta: FloatArray | None = None
        self.prev2_theta: FloatArray | None = None
        self.theta_lo, self.theta_hi = theta_limits()
        self.prev_extrema: FloatArray | None = None
        self.prev_joints: FloatArray | None = None
        self.prev2_joints: FloatArray | None = None
        self.prev_tracked = False
        self.score_level: float | None = None
        self._iterations = 0
        # _terms of this frame: eq. 4 + eq. 5, the data term (NaN: not yet), the vertices
        self._frame_terms: dict[bytes, tuple[float, float, FloatArray]] = {}
        limbs = limb_table(self.corr_model)
        self.limbs = limbs if params.loop.repair_legs else limbs[:2]

    def reset(self) -> None:
        """Forget the previous frame (the next frame initialises from the database)."""
        self.view.reset()
        self.prev_theta = None
        self.prev2_theta = None
        self.prev_extrema = None
        self.prev_joints = None
        self.prev2_joints = None
        self.prev_tracked = False
        self.score_level = None

    def warm_up(
        self, depth_m: NDArray[np.floating], background_m: NDArray[np.floating], camera: Camera
    ) -> None:
        """Run the numba kernels once, untimed, and forget the frame.

        A fresh process compiles (or loads from numba's on-disk cache) every kernel on
        its first call, which would otherwise be charged to the first timed frame.  This
        tracks ``depth_m`` once (preparation, extrema, lookup, refinement, vote), refines
        the neutral pose against the model's own vertices (the local optimisation and
        skinning kernels, also when ``depth_m`` shows no person) and then
        :meth:`reset` s, so the frames tracked afterwards are exactly as without it.

        Parameters
        ----------
        depth_m, background_m : (H, W) float
            A frame of the sequence (usually its first) and the background, metres.
        camera : Camera
        """
        verts = self.all_model.skin(np.zeros(N_DOF))
        scene_tree = CloudGrid(verts)
        one = replace(self.params.localopt, iterations=1)
        refine(np.zeros(N_DOF), scene_tree, verts, self.corr_model, one)
        self.step(depth_m, background_m, camera)
        self.reset()

    def _untracked(self, ms: Mapping[str, float], n: int) -> FrameOutput:
        """A frame without a usable person: the previous pose kept, only ``prep`` timed."""
        self.prev_tracked = False
        theta = self.prev_theta if self.prev_theta is not None else np.full(N_DOF, np.nan)
        return FrameOutput(
            theta=theta.copy(),
            tracked=False,
            winner=-1,
            vote_m=(np.nan, np.nan),
            extrema_w=np.full((N_EXTREMA, 3), np.nan),
            timing_ms={**dict.fromkeys(STAGES, 0.0), "prep": ms["prep"]},
            n_points=n,
            heading_rad=float("nan"),
            centroid_w=np.full(3, np.nan),
            iterations=self._iterations,
        )

    def step(
        self, depth_m: NDArray[np.floating], background_m: NDArray[np.floating], camera: Camera
    ) -> FrameOutput:
        """Track one frame.

        Parameters
        ----------
        depth_m : (H, W) float
            The depth image (the camera's depth kind), metres, 0 = no return.
        background_m : (H, W) float
            The scene without the actor, same kind.
        camera : Camera
        """
        clock = _StageClock()
        self._iterations = 0
        self._frame_terms.clear()
        obs = self._observe(depth_m, background_m, camera, clock)
        if isinstance(obs, int):  # too few points or extrema: obs is the point count
            return self._untracked(clock.ms, obs)
        restart = self.prev_theta is None or not self.prev_tracked
        theta_loc = None if restart else self._local_hypothesis(obs)
        clock.lap("local_opt")
        heading, raw_heading = self._heading(obs.cloud_w, theta_loc, restart)
        clock.lap("prep")
        feat = self._feature_index(obs, restart)
        scene = _Scene(
            obs.extrema_w[: obs.k],
            obs.tree,
            obs.cloud_w,
            obs.centroid_w,
            raw_heading,
            obs.extrema_w[feat],
            obs.occlusion,
            self._vote_samples(obs.cloud_w),
        )
        chosen = (
            self._initialise(scene, heading, clock)
            if restart
            else self._vote_frame(scene, heading, theta_loc, clock)
        )
        if chosen is None:
            return self._untracked(clock.ms, obs.n_points)
        winner, final, vote_m = chosen
        clock.lap("voting")
        self._remember(final, scene.features_w)
        return FrameOutput(
            theta=final.copy(),
            tracked=True,
            winner=winner,
            vote_m=vote_m,
            extrema_w=obs.extrema_w,
            timing_ms=dict(clock.ms),
            n_points=obs.n_points,
            heading_rad=float(heading),
            centroid_w=np.asarray(obs.centroid_w, dtype=np.float64).copy(),
            iterations=self._iterations,
            feature_index=feat,
        )

    # --- the parts of a frame ---------------------------------------------------------

    def _observe(
        self,
        depth_m: NDArray[np.floating],
        background_m: NDArray[np.floating],
        camera: Camera,
        clock: _StageClock,
    ) -> _Observation | int:
        """Preparation (§3, with the cloud's nearest-point grid) and the 20 geodesic extrema (§3.2).

        Returns the observation, or the number of cloud points when the frame cannot be
        tracked (fewer than ``min_points`` points, or fewer than five extrema).
        """
        frame = prepare(depth_m, background_m, camera, self.prep)
        n = int(frame.cloud_w.shape[0])
        if n < self.params.loop.min_points:
            clock.lap("prep")
            return n
        cloud = frame.cloud_w
        tree = CloudGrid(cloud)
        clock.lap("prep")
        ext = geodesic_extrema(cloud, frame.pixel_index, frame.mask.shape, self.params.extrema)
        ext_w = np.full((N_EXTREMA, 3), np.nan)
        k = min(N_EXTREMA, ext.points_w.shape[0])
        ext_w[:k] = ext.points_w[:k]
        clock.lap("extrema")
        if k < 5:
            return n
        loop = self.params.loop
        occ = None
        if loop.vote_occlusion or loop.refine_occlusion:
            occ = OcclusionMap.of_frame(frame, self.prep.cloud_scale, loop.occlusion_margin_m)
        return _Observation(cloud, tree, frame.centroid_w, ext_w, k, occ)

    def _feature_index(self, obs: _Observation, restart: bool) -> IntArray:
        """Which of the frame's extrema are the lookup's features (``feature_gate_m``)."""
        gate = self.params.loop.feature_gate_m
        if restart or gate <= 0.0 or self.prev_theta is None:
            return np.arange(5, dtype=np.int64)
        predicted = self.ee_model.skin(self.prev_theta)
        if self.prev2_theta is not None:  # constant velocity of the end effectors
            predicted = 2.0 * predicted - self.ee_model.skin(self.prev2_theta)
        return select_features(obs.extrema_w[: obs.k], predicted, gate)

    def _local_hypothesis(self, obs: _Observation) -> FloatArray | None:
        """θ^LocOpt_t: the previous pose refined against this frame (§3.1); none in db mode."""
        if self.params.loop.mode == "db":
            return None
        start = self._predicted_start()
        return self._refine_on(start, obs.tree, self.params.localopt, obs.occlusion)

    def _heading(
        self, cloud_w: FloatArray, theta_loc: FloatArray | None, restart: bool
    ) -> tuple[float, float]:
        """The viewing heading after the local hypothesis, whose yaw resolves the sign of
        the torso plane's axis (viewdir, "Heading through a full turn"): (smoothed, this
        frame's own fit or NaN), radians."""
        ref = theta_loc if theta_loc is not None else (None if restart else self.prev_theta)
        view = self.view.update(cloud_w, None if ref is None else float(ref[3]))
        return float(view.heading_rad), float(view.raw_heading_rad)

    def _initialise(
        self, scene: _Scene, heading: float, clock: _StageClock
    ) -> tuple[int, FloatArray, tuple[float, float]] | None:
        """A first frame (or one after a lost track): the best database candidate."""
        best = self._best_candidate(
            scene, heading, clock, both_signs=self.params.loop.restart_both_signs
        )
        if best is None:
            return None
        self._track_level(self._threshold_score(best[1], best[0], scene))
        if self.params.viewdir.heading_sign == "continuous":
            self.view.set_heading(float(best[1][3]))
        return 1, best[1], (float("nan"), best[0])

    def _remember(self, final: FloatArray, extrema5_w: FloatArray) -> None:
        if self.params.loop.temporal_weight > 0.0:  # the joints feed only the temporal term
            joints, _ = self.corr_model.kinematics(final)
            self.prev2_joints = self.prev_joints if self.prev_tracked else None
            self.prev_joints = joints
        self.prev2_theta = self.prev_theta if self.prev_tracked else None
        self.prev_theta = final
        self.prev_extrema = extrema5_w.copy()
        self.prev_tracked = True

    def _predicted_start(self) -> FloatArray:
        """The local hypothesis' start pose (``predict_weight``)."""
        prev = self.prev_theta
        assert prev is not None
        w = self.params.loop.predict_weight
        if w <= 0.0 or self.prev2_theta is None:
            return prev
        step = prev - self.prev2_theta
        step[3:] = np.angle(np.exp(1j * step[3:]))  # angles: the shorter way round
        out: FloatArray = np.clip(prev + w * step, self.theta_lo, self.theta_hi)
        return out

    def _vote_samples(self, cloud_w: FloatArray) -> FloatArray | None:
        """The cloud samples of the vote's data term (``vote_data_weight``), or None."""
        loop = self.params.loop
        if loop.vote_data_weight <= 0.0:
            return None
        return data_samples(cloud_w, loop.vote_data_samples)

    def _score(
        self, theta: FloatArray, scene: _Scene, temporal: bool, *, data: bool = True
    ) -> float:
        """Eq. 4 + eq. 5 of a pose, plus the data term (``vote_data_weight``; not with
        ``data=False``) and the temporal term when asked."""
        fit, unexplained = self._terms(theta, scene, data=data)
        loop = self.params.loop
        sc = fit
        if data and scene.samples_w is not None and loop.vote_data_weight > 0.0:
            sc += loop.vote_data_weight * unexplained
        w = self.params.loop.temporal_weight
        if temporal and w > 0.0 and self.prev_joints is not None:
            pred = self.prev_joints
            if self.prev2_joints is not None:
                pred = 2.0 * self.prev_joints - self.prev2_joints
            joints, _ = self.corr_model.kinematics(theta)
            sc += w * float(np.linalg.norm(joints - pred, axis=1).mean())
        return sc

    def _terms(self, theta: FloatArray, scene: _Scene, *, data: bool = True) -> tuple[float, float]:
        """Eq. 4 + eq. 5 of a pose and, with ``data``, its data term (NaN when off or
        not asked for), kept for the frame: a frame asks about the same pose more than
        once (its vote, the threshold score, the database hypothesis' two lookups), and
        some questions are answered by eq. 4 + eq. 5 alone (:meth:`_fit`)."""
        key = theta.tobytes()
        got = self._frame_terms.get(key)
        loop = self.params.loop
        with_data = data and scene.samples_w is not None and loop.vote_data_weight > 0.0
        if got is None:
            verts = self.all_model.skin(theta)
            fit, unexplained = hypothesis_terms(
                verts[self.corr_ids],
                verts,
                scene.extrema_w,
                scene.tree,
                scene.occlusion if loop.vote_occlusion else None,
                samples_w=scene.samples_w if with_data else None,
                data_cutoff_m=loop.vote_data_cutoff_m,
            )
            got = (fit, unexplained, verts)
            self._frame_terms[key] = got
        elif with_data and math.isnan(got[1]):
            assert scene.samples_w is not None
            unexplained = data_to_mesh(scene.samples_w, got[2], loop.vote_data_cutoff_m)
            got = (got[0], unexplained, got[2])
            self._frame_terms[key] = got
        return got[0], got[1]

    def _fit(self, theta: FloatArray, scene: _Scene) -> float:
        """Eq. 4 + eq. 5 of a pose: a lower bound of its :meth:`_score` without the
        temporal term (the data term is >= 0), which decides some comparisons without
        the data term's search."""
        return self._terms(theta, scene, data=False)[0]

    def _db_hypothesis(
        self, scene: _Scene, heading: float, clock: _StageClock
    ) -> FloatArray | None:
        """θ^DB_t: one lookup under eq. 1's permutations, refined (§3.3).

        When the features were chosen by the prediction (``feature_gate_m``) and differ
        from the first five extrema, the first five are looked up as well, which do not
        depend on a track that may be wrong; if the two lookups give different poses,
        both are refined (``dual_screen_iterations`` iterations each, then the better
        one in full from its database pose), and the better by eq. 4 + eq. 5 is θ^DB_t.
        Refining only the one that scores better as it is (one refinement instead of
        two, in about 80 % of the frames) measured worse: eq. 7 seeds 0-1 / 2-3 43.5 /
        43.9 against 43.0 / 42.8 mm, frames over 100 mm 3.9 / 4.2 % against 3.4 /
        3.3 %.
        """
        found = self._lookup(scene, heading, previous=True, n=1)
        if found and not np.array_equal(scene.features_w, scene.extrema_w[:5]):
            first5 = replace(scene, features_w=scene.extrema_w[:5])
            other = self._lookup(first5, heading, previous=True, n=1)
            clock.lap("lookup")
            if other and other[0].index != found[0].index:
                starts = [c[0].theta_w for c in (found, other)]
                screen = self.dual_screen_localopt
                if screen is not None:  # the better after a few iterations goes on alone
                    first = [self._refine(t, scene, screen) for t in starts]
                    clock.lap("local_opt")
                    pick = int(np.argmin([self._score(t, scene, temporal=False) for t in first]))
                    clock.lap("voting")
                    starts = [starts[pick]]
                thetas = [self._refine(t, scene, self.db_localopt) for t in starts]
                clock.lap("local_opt")
                if len(thetas) == 1:
                    return thetas[0]
                scores = [self._score(t, scene, temporal=False) for t in thetas]
                clock.lap("voting")
                return thetas[int(np.argmin(scores))]
        clock.lap("lookup")
        if not found:
            return None
        theta = self._refine(found[0].theta_w, scene, self.db_localopt)
        clock.lap("local_opt")
        return theta

    def _candidates(
        self, scene: _Scene, heading: float, *, both_signs: bool, with_previous: bool
    ) -> list[LookupResult]:
        """Database poses to refine when the tracker (re-)initialises.

        The best ``restart_candidates`` poses by eq. 2 with the neutral prior (the
        first-frame lookup), under one or both heading signs; with ``with_previous``
        (re-initialisation) under this frame's unsmoothed plane heading as well, and
        the best ``restart_candidates`` of the ordinary lookup (eq. 3 with the previous
        pose), which can still hold the right pose when the track is off.
        """
        prm = self.params
        headings = [heading]
        raw = scene.raw_heading_rad
        if with_previous and math.isfinite(raw) and abs(wrap_angle(raw - heading)) > _SAME_HEADING:
            # the smoothed heading has followed the (wrong) track: this frame's own fit too
            headings.append(raw)
        if both_signs:
            headings += [wrap_angle(h + math.pi) for h in headings]
        out: list[LookupResult] = []
        for h in headings:
            out.extend(self._lookup(scene, h, previous=False, n=prm.loop.restart_candidates))
        if with_previous and self.prev_theta is not None:
            seen = {c.index for c in out}
            prev = self._lookup(scene, heading, previous=True, n=prm.loop.restart_candidates)
            out.extend(c for c in prev if c.index not in seen)
        return out

    def _lookup(
        self, scene: _Scene, heading: float, *, previous: bool, n: int
    ) -> list[LookupResult]:
        """The ``n`` best database poses: eq. 3 with the previous pose, or (not
        ``previous``) the first-frame lookup with the neutral prior."""
        prev = self.prev_theta if previous else None
        return lookup_candidates(
            self.index,
            scene.features_w if previous else scene.extrema_w[:5],
            scene.centroid_w,
            heading,
            self.params.lookup,
            prev_theta_w=prev,
            prev_effectors_w=None if prev is None else self.ee_model.skin(prev),
            prev_extrema_w=None if prev is None else self.prev_extrema,
            model=self.skeleton,
            n_candidates=n,
        )

    def _best_candidate(
        self,
        scene: _Scene,
        heading: float,
        clock: _StageClock,
        *,
        both_signs: bool,
        with_previous: bool = False,
    ) -> tuple[float, FloatArray] | None:
        """The best refined (re-)initialisation candidate by eq. 4 + eq. 5: (score, θ)."""
        cands = self._candidates(scene, heading, both_signs=both_signs, with_previous=with_previous)
        clock.lap("lookup")
        if not cands:
            return None
        starts = [c.theta_w for c in cands]
        screen = self.screen_localopt
        if screen is not None and len(starts) > self.params.loop.restart_refine_top:
            # a few iterations each, then the full refinement of the best few only
            starts = [self._refine(t, scene, screen) for t in starts]
            clock.lap("local_opt")
            first = [self._score(t, scene, temporal=False) for t in starts]
            clock.lap("voting")
            keep = np.argsort(first, kind="stable")[: self.params.loop.restart_refine_top]
            starts = [starts[i] for i in keep]
        refined = [self._refine(t, scene, self.db_localopt) for t in starts]
        clock.lap("local_opt")
        scores = [self._score(t, scene, temporal=False) for t in refined]
        b = int(np.argmin(scores))
        return scores[b], refined[b]

    def _refine(self, theta: FloatArray, scene: _Scene, params: LocalOptParams) -> FloatArray:
        """Local optimisation of one pose against this frame's cloud (§3.1)."""
        return self._refine_on(theta, scene.tree, params, scene.occlusion)

    def _refine_on(
        self,
        theta: FloatArray,
        tree: CloudGrid,
        params: LocalOptParams,
        occlusion: OcclusionMap | None,
    ) -> FloatArray:
        """The local optimisation of ``theta`` against the cloud of ``tree``
        (:func:`~posetrack.tracking.localopt.refine_pose`), counting the iterations
        spent."""
        self._iterations += params.iterations
        occ = occlusion if self.params.loop.refine_occlusion else None
        return refine_pose(theta, tree, self.corr_model, params, occ)

    def _vote_frame(
        self, scene: _Scene, heading: float, theta_loc: FloatArray | None, clock: _StageClock
    ) -> tuple[int, FloatArray, tuple[float, float]]:
        """The two hypotheses of a tracked frame and the vote (eq. 6): winner, θ*, sums."""
        prm = self.params
        theta_db = None if prm.loop.mode == "local" else self._db_hypothesis(scene, heading, clock)
        if theta_loc is None and theta_db is None:
            assert self.prev_theta is not None
            theta_loc = self.prev_theta
        if theta_loc is None or theta_db is None:
            only = theta_db if theta_db is not None else theta_loc
            assert only is not None
            return (1 if theta_db is not None else 0), only, (float("nan"), float("nan"))
        s_loc = self._score(theta_loc, scene, temporal=True)
        s_db = self._score(theta_db, scene, temporal=True)
        winner, final = (1, theta_db) if s_db < s_loc else (0, theta_loc)
        raw_best = min(s_loc, s_db)
        if prm.loop.temporal_weight > 0.0:
            raw_best = min(
                self._score(theta_loc, scene, temporal=False),
                self._score(theta_db, scene, temporal=False),
            )
        voted = final
        level_m = self._threshold_score(final, raw_best, scene)
        if prm.loop.mode == "hybrid" and self._needs_reinit(level_m):
            clock.lap("voting")
            # the heading is known here (continuous through the turn): one sign
            found = self._best_candidate(
                scene, heading, clock, both_signs=False, with_previous=True
            )
            if found is not None and found[0] < raw_best:
                winner, final, raw_best = 1, found[1], found[0]
        if prm.loop.mode == "hybrid" and prm.loop.repair_limbs:
            clock.lap("voting")
            final, raw_best = self._repair(final, raw_best, scene)
            clock.lap("local_opt")
        if prm.loop.mode == "hybrid" and prm.loop.swap_legs:
            clock.lap("voting")
            final, raw_best = self._swap_legs(final, raw_best, scene)
            clock.lap("local_opt")
        if final is not voted:  # re-initialised, repaired or legs exchanged
            level_m = self._threshold_score(final, raw_best, scene)
        self._track_level(level_m)
        return winner, final, (s_loc, s_db)

    def _repair(self, theta: FloatArray, score_m: float, scene: _Scene) -> tuple[FloatArray, float]:
        """Limb repair (:mod:`posetrack.tracking.repair`): the best refined swing of a limb
        towards unexplained data, when it scores better than ``theta`` (eq. 4 + eq. 5)."""
        loop = self.params.loop
        targets = unexplained_targets(
            self.all_model.skin(theta),
            scene.extrema_w,
            scene.cloud_w,
            extremum_m=loop.repair_extremum_m,
            cloud_m=loop.repair_cloud_m,
            max_targets=loop.repair_targets,
        )
        if targets.shape[0] == 0:
            return theta, score_m
        best, best_m = theta, score_m
        starts = swings(
            self.corr_model, theta, targets, self.limbs, loop.repair_swings, scene.extrema_w
        )
        for start in starts:
            cand = self._refine(start, scene, self.params.localopt)
            bound = min(best_m, score_m - loop.repair_margin_m)
            if self._fit(cand, scene) >= bound:
                continue  # its score is no lower
            s = self._score(cand, scene, temporal=False)
            if s < bound:
                best, best_m = cand, s
        return best, best_m

    def _swap_legs(
        self, theta: FloatArray, score_m: float, scene: _Scene
    ) -> tuple[FloatArray, float]:
        """The legs exchanged (``swap_legs``): of the two exchanges of
        :func:`~posetrack.tracking.repair.leg_exchanges` the one that scores better as it
        is is refined, unless it scores more than ``swap_screen_m`` worse than ``theta``,
        and kept when it then beats ``theta`` by ``repair_margin_m``."""
        starts = leg_exchanges(self.corr_model, theta, self.limbs, self.theta_lo, self.theta_hi)
        screen = score_m + self.params.loop.swap_screen_m
        if min(self._fit(t, scene) for t in starts) > screen:
            return theta, score_m  # their scores are higher still
        first = [self._score(t, scene, temporal=False) for t in starts]
        if min(first) > screen:
            return theta, score_m  # the legs as they are explain the cloud far better
        cand = self._refine(starts[int(np.argmin(first))], scene, self.params.localopt)
        keep = score_m - self.params.loop.repair_margin_m
        if self._fit(cand, scene) >= keep:
            return theta, score_m
        s = self._score(cand, scene, temporal=False)
        if s < keep:
            return cand, s
        return theta, score_m

    def _threshold_score(self, theta: FloatArray, score_m: float, scene: _Scene) -> float:
        """The score the re-initialisation thresholds judge: ``score_m`` (the vote's,
        without the temporal term) unless the vote has its data term, which shifts
        every score; then eq. 4 + eq. 5 of ``theta`` alone (``reinit_*`` keep their
        meaning)."""
        if self.params.loop.vote_data_weight <= 0.0:
            return score_m
        return self._score(theta, scene, temporal=False, data=False)

    def _needs_reinit(self, best_m: float) -> bool:
        """Whether the better hypothesis explains the cloud badly (``reinit_*``)."""
        prm = self.params
        if prm.loop.reinit_vote_m > 0.0 and best_m > prm.loop.reinit_vote_m:
            return True
        level = self.score_level
        return (
            prm.loop.reinit_margin_m > 0.0
            and level is not None
            and best_m > level + prm.loop.reinit_margin_m
        )

    def _track_level(self, score_m: float) -> None:
        """The running level of the final pose's eq. 4 + eq. 5 score in this sequence."""
        if self.score_level is None:
            self.score_level = score_m
        else:
            self.score_level += _LEVEL_RATE * (score_m - self.score_level)


def _frames(reader: SequenceReader, chunk: int) -> Iterator[NDArray[np.float32]]:
    for _, block in reader.iter_depth(chunk):
        yield from block


def _extent_m(cloud_w: FloatArray) -> float:
    y = cloud_w[:, 1]
    return float(np.percentile(y, 99) - np.percentile(y, 1))


def estimate_cloud_scale(reader: SequenceReader, db: PoseDatabase, params: TrackerParams) -> float:
    """The cloud scale that matches the actor's height to the model's (``auto_scale``).

    For each sampled frame, the body model in a neutral standing pose is rendered into
    the same camera, over the same background, at the frame's cloud centroid, and
    prepared the same way; the ratio of its vertical extent to the frame's is that
    frame's scale (so the camera's view, the erosion and the percentiles affect both
    alike), both prepared with the one-pixel erosion.  The median over the frames is
    returned, clipped to [0.8, 1.25].
    """
    seq = reader.sequence
    cam = seq.camera
    f = int(seq.frame_times_s.shape[0])
    picks = np.unique(np.linspace(0, f - 1, min(f, params.loop.scale_frames)).round().astype(int))
    # the one-pixel erosion, whatever the tracker's contour step: it trims raised hands
    # (thin) from both extents, which a waving actor's would otherwise stretch
    prep = replace(params.prep, cloud_scale=1.0, resolution="full", contour="erode")
    mesh = build_mesh(db.skeleton)
    neutral = neutral_pose()
    rest_w = SkinModel.build(db.skeleton, mesh, np.arange(mesh.n_vertices)).skin(neutral)
    bg = seq.background_m.astype(np.float64)
    bg_z = np.where(bg > 0, radial_to_z(bg, cam) if cam.depth_kind == "radial" else bg, np.inf)
    ratios = []
    for k in picks:
        frame = prepare(reader.read_frame(int(k)), seq.background_m, cam, prep)
        if frame.cloud_w.shape[0] < params.loop.min_points:
            continue
        verts_w = rest_w - rest_w.mean(axis=0) + frame.centroid_w
        z, _ = rasterize(world_to_cam(verts_w), mesh.faces, cam, zbuf=bg_z)
        model_depth = zbuffer_to_depth(z, cam).astype(np.float32)
        model = prepare(model_depth, seq.background_m, cam, prep)
        if model.cloud_w.shape[0] < params.loop.min_points:
            continue
        ratios.append(_extent_m(model.cloud_w) / _extent_m(frame.cloud_w))
    if not ratios:
        return 1.0
    return float(np.clip(np.median(ratios), 0.8, 1.25))


def track_sequence(
    sequence_path: str | Path,
    db: PoseDatabase,
    params: TrackerParams,
    *,
    progress: Progress | None = None,
    provenance: dict[str, Any] | None = None,
    config: dict[str, Any] | None = None,
    warm_up: bool = True,
) -> TrackResult:
    """Track every frame of a sequence file (streamed) and return the result.

    Parameters
    ----------
    sequence_path : str or Path
    db : PoseDatabase
    params : TrackerParams
    progress : Progress, optional
        Stage ``"tracking <name>"`` over frames.
    provenance, config : dict, optional
        Recorded in the result.
    warm_up : bool
        Run :meth:`Tracker.warm_up` on the first frame before tracking, so that no
        frame's ``timing_ms`` includes numba's compilation (the poses are the same
        either way).
    """
    with SequenceReader(sequence_path) as reader:
        seq = reader.sequence
        scale = 1.0
        if params.loop.auto_scale:
            scale = estimate_cloud_scale(reader, db, params)
            params = replace(params, prep=replace(params.prep, cloud_scale=scale))
        tracker = Tracker(db, params)
        outs = track_frames(tracker, reader, warm_up=warm_up, progress=progress)
    return _assemble(
        seq,
        outs,
        tracker,
        scale,
        sequence_path=Path(sequence_path),
        provenance=provenance or {},
        config=config or {},
    )


def track_frames(
    tracker: Tracker,
    reader: SequenceReader,
    *,
    warm_up: bool = True,
    progress: Progress | None = None,
) -> list[FrameOutput]:
    """Run ``tracker`` over every frame of an open sequence, streamed in blocks.

    Parameters
    ----------
    tracker : Tracker
        Fresh (or :meth:`Tracker.reset`) for a new sequence.
    reader : SequenceReader
    warm_up : bool
        :meth:`Tracker.warm_up` on the first frame first (see :func:`track_sequence`).
    progress : Progress, optional
        Stage ``"tracking <name>"`` over frames.

    Returns
    -------
    list of FrameOutput
        One per frame, in order.
    """
    seq = reader.sequence
    f = reader.n_frames
    # as every frame computes with it (float64): converted once, not once a frame
    background = np.ascontiguousarray(seq.background_m, dtype=np.float64)
    if warm_up and f > 0:
        tracker.warm_up(reader.read_frame(0), background, seq.camera)
    outs: list[FrameOutput] = []
    name = f"tracking {seq.name}"
    for i, depth in enumerate(_frames(reader, 32)):
        outs.append(tracker.step(depth, background, seq.camera))
        if i % 10 == 9 or i == f - 1:
            report(progress, name, i + 1, f)
    return outs


def _filled_theta(outs: list[FrameOutput]) -> FloatArray:
    """θ per frame (F, 42); frames before the first tracked one, which have no pose, take
    the first tracked pose so that outputs stay finite (their ``tracked`` stays false)."""
    theta = np.array([o.theta for o in outs], dtype=np.float64).reshape(len(outs), N_DOF)
    bad = np.isnan(theta).any(axis=1)
    if bad.any():
        good = np.flatnonzero(~bad)
        theta[bad] = theta[good[0]] if good.size else np.zeros(N_DOF)
    return theta


def _filled_centroids(outs: list[FrameOutput]) -> FloatArray:
    """The cloud centroid per frame (F, 3): an untracked frame takes the last one seen;
    before the first, the mean of those seen (zeros when no frame has a person)."""
    cent = np.array([o.centroid_w for o in outs], dtype=np.float64).reshape(len(outs), 3)
    seen = np.asarray(np.isfinite(cent).all(axis=1), dtype=bool)
    first = cent[seen].mean(axis=0) if seen.any() else np.zeros(3)
    for i in range(cent.shape[0]):
        if not seen[i]:
            cent[i] = cent[i - 1] if i > 0 else first
    return cent


def _skin_markers(seq: Sequence, tracker: Tracker, theta: FloatArray) -> FloatArray:
    """The tracked mesh's vertices at the sequence's ``marker_vertex`` (F, M, 3), frame W;
    NaN for markers without a vertex."""
    f = theta.shape[0]
    if seq.marker_vertex is None:
        return np.zeros((f, 0, 3))
    mv = np.asarray(seq.marker_vertex)
    ok = mv >= 0
    markers_w = np.full((f, mv.size, 3), np.nan)
    model = SkinModel.build(tracker.skeleton, tracker.mesh, np.where(ok, mv, 0))
    for i in range(f):
        markers_w[i] = model.skin(theta[i])
    markers_w[:, ~ok] = np.nan
    return markers_w


def _recorded_sha256(provenance: Mapping[str, Any], path: Path) -> str | None:
    """The SHA-256 that ``provenance`` already holds for input ``path`` (no second read)."""
    inputs = provenance.get("inputs")
    for entry in inputs if isinstance(inputs, list) else ():
        if isinstance(entry, dict) and entry.get("path") == str(path):
            sha = entry.get("sha256")
            return sha if isinstance(sha, str) else None
    return None


def _assemble(
    seq: Sequence,
    outs: list[FrameOutput],
    tracker: Tracker,
    scale: float,
    *,
    sequence_path: Path,
    provenance: dict[str, Any],
    config: dict[str, Any],
) -> TrackResult:
    """The result of a sequence from its frames' outputs: poses, joints, markers and
    extrema in the camera frame (the cloud scaling undone about each frame's centroid)."""
    f = len(outs)
    params = tracker.params
    theta = _filled_theta(outs)
    cent = _filled_centroids(outs)

    def unscale(p: FloatArray) -> FloatArray:
        c = cent.reshape(f, *([1] * (p.ndim - 2)), 3)
        out: FloatArray = c + (p - c) / scale
        return out

    joints_w, _ = forward_kinematics(theta, tracker.skeleton)
    return TrackResult(
        sequence_name=seq.name,
        sequence_file=str(sequence_path),
        sequence_sha256=_recorded_sha256(provenance, sequence_path) or file_sha256(sequence_path),
        mode=params.loop.mode,
        resolution=params.loop.resolution,
        theta=theta,
        joints_cam=world_to_cam(unscale(joints_w)),
        markers_cam=world_to_cam(unscale(_skin_markers(seq, tracker, theta))),
        winner=np.array([o.winner for o in outs], dtype=np.int8),
        vote_m=np.array([o.vote_m for o in outs], dtype=np.float64),
        extrema_cam=world_to_cam(unscale(np.array([o.extrema_w for o in outs]))),
        tracked=np.array([o.tracked for o in outs], dtype=bool),
        timing_ms=np.array([[o.timing_ms[k] for k in STAGES] for o in outs], dtype=np.float64),
        extra={
            "n_points": np.array([o.n_points for o in outs], dtype=np.int64),
            "heading_rad": np.array([o.heading_rad for o in outs], dtype=np.float64),
            "cloud_scale": np.full(f, scale),
            "localopt_iterations": np.array([o.iterations for o in outs], dtype=np.int64),
            "feature_index": np.array([o.feature_index for o in outs], dtype=np.int64),
        },
        config=config,
        provenance=provenance,
    )
