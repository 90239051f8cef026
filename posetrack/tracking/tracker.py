"""The per-frame tracker (paper §3, SPEC "Per frame") and its run over a sequence.

Per frame: prepare the point cloud (background subtraction, contour deletion, median),
estimate the viewing direction, extract 20 geodesic extrema, look up a database pose
from the first five under label permutations and refine it (θ^DB), refine the previous
pose (θ^LocOpt), and keep the hypothesis that wins the sparse Hausdorff vote.  The
first frame, and the first frame after a frame without a usable person, start from the
database alone.  A frame with no foreground, too few points or bad values never stops a
run: the previous pose is kept and the frame is marked as not tracked.

Modes (the paper's ablations, Fig. 5): ``hybrid`` as above; ``local``: local
optimisation from the previous pose only (the database initialises the first frame);
``db``: the refined database pose only, no local hypothesis.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from posetrack.body.mesh import build_mesh
from posetrack.body.skeleton import N_DOF, forward_kinematics
from posetrack.body.vertex_sets import correspondence_vertices, end_effector_vertices
from posetrack.camera import Camera
from posetrack.database.store import PoseDatabase
from posetrack.errors import ConfigError
from posetrack.io.result import TrackResult
from posetrack.io.sequence import SequenceReader
from posetrack.progress import Progress, report
from posetrack.tracking.extrema import ExtremaParams, geodesic_extrema
from posetrack.tracking.frames import world_to_cam
from posetrack.tracking.kinematics import SkinModel
from posetrack.tracking.localopt import LocalOptParams, refine
from posetrack.tracking.lookup import LookupIndex, LookupParams, lookup
from posetrack.tracking.prepare import PrepParams, prepare
from posetrack.tracking.viewdir import ViewDirectionFilter, ViewDirParams
from posetrack.tracking.voting import vote

FloatArray = NDArray[np.float64]
Mode = Literal["hybrid", "local", "db"]

__all__ = ["FrameOutput", "Tracker", "TrackerLoopParams", "TrackerParams", "track_sequence"]

N_EXTREMA = 20


@dataclass(frozen=True)
class TrackerLoopParams:
    """The tracker loop's own parameters (the ``[tracker]`` table of a config file).

    Attributes
    ----------
    mode : {"hybrid", "local", "db"}
    resolution : {"full", "half"}
    min_points : int
        Fewer foreground points than this: the frame is not tracked.
    """

    mode: Mode = "hybrid"
    resolution: Literal["full", "half"] = "full"
    min_points: int = 150

    def __post_init__(self) -> None:
        TrackerParams(mode=self.mode, resolution=self.resolution, min_points=self.min_points)


@dataclass(frozen=True)
class TrackerParams:
    """Parameters of the tracker loop and all its stages.

    Attributes
    ----------
    mode : {"hybrid", "local", "db"}
    resolution : {"full", "half"}
        Works on the depth image as it is or at half resolution.
    min_points : int
        Fewer foreground points than this: the frame is not tracked.
    prep, viewdir, extrema, lookup, localopt : stage parameters
    """

    mode: Mode = "hybrid"
    resolution: Literal["full", "half"] = "full"
    min_points: int = 150
    prep: PrepParams = field(default_factory=PrepParams)
    viewdir: ViewDirParams = field(default_factory=ViewDirParams)
    extrema: ExtremaParams = field(default_factory=ExtremaParams)
    lookup: LookupParams = field(default_factory=LookupParams)
    localopt: LocalOptParams = field(default_factory=LocalOptParams)

    def __post_init__(self) -> None:
        if self.mode not in ("hybrid", "local", "db"):
            raise ConfigError(f"tracker mode must be hybrid, local or db, got {self.mode!r}")
        if self.resolution not in ("full", "half"):
            raise ConfigError(f"tracker resolution must be full or half, got {self.resolution!r}")
        if self.min_points < 10:
            raise ConfigError(f"tracker min_points must be >= 10, got {self.min_points}")


@dataclass(frozen=True)
class FrameOutput:
    """What the tracker produced for one frame (tracker world frame W)."""

    theta: FloatArray
    tracked: bool
    winner: int
    vote_m: tuple[float, float]
    extrema_w: FloatArray  # (20, 3), NaN rows where fewer were found
    timing_ms: tuple[float, float, float, float, float]
    n_points: int
    heading_rad: float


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
        self.index = LookupIndex.build(db, self.mesh)
        self.all_model = SkinModel.build(self.skeleton, self.mesh, np.arange(self.mesh.n_vertices))
        self.corr_model = SkinModel.build(self.skeleton, self.mesh, self.corr_ids)
        self.ee_model = SkinModel.build(self.skeleton, self.mesh, self.ee_ids)
        self.view = ViewDirectionFilter(params.viewdir)
        self.prep = replace(params.prep, resolution=params.resolution)
        self.prev_theta: FloatArray | None = None
        self.prev_extrema: FloatArray | None = None
        self.prev_tracked = False

    def reset(self) -> None:
        """Forget the previous frame (the next frame initialises from the database)."""
        self.view.reset()
        self.prev_theta = None
        self.prev_extrema = None
        self.prev_tracked = False

    def _untracked(self, t_prep: float, n: int) -> FrameOutput:
        self.prev_tracked = False
        theta = self.prev_theta if self.prev_theta is not None else np.full(N_DOF, np.nan)
        return FrameOutput(
            theta=theta.copy(),
            tracked=False,
            winner=-1,
            vote_m=(np.nan, np.nan),
            extrema_w=np.full((N_EXTREMA, 3), np.nan),
            timing_ms=(t_prep, 0.0, 0.0, 0.0, 0.0),
            n_points=n,
            heading_rad=float("nan"),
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
        prm = self.params
        t0 = time.perf_counter()
        frame = prepare(depth_m, background_m, camera, self.prep)
        n = int(frame.cloud_w.shape[0])
        if n < prm.min_points:
            return self._untracked((time.perf_counter() - t0) * 1e3, n)
        cloud = frame.cloud_w
        tree = cKDTree(cloud)
        heading = self.view.update(cloud).heading_rad
        t1 = time.perf_counter()
        ext = geodesic_extrema(cloud, frame.pixel_index, frame.mask.shape, prm.extrema)
        ext_w = np.full((N_EXTREMA, 3), np.nan)
        k = min(N_EXTREMA, ext.points_w.shape[0])
        ext_w[:k] = ext.points_w[:k]
        t2 = time.perf_counter()
        if k < 5:
            return self._untracked((t1 - t0) * 1e3, n)
        restart = self.prev_theta is None or not self.prev_tracked
        use_db = prm.mode != "local" or restart
        theta_db_raw = None
        if use_db:
            prev = None if restart else self.prev_theta
            prev_ee = None if prev is None else self.ee_model.skin(prev)
            found = lookup(
                self.index,
                ext_w[:5],
                frame.centroid_w,
                heading,
                prm.lookup,
                prev_theta_w=prev,
                prev_effectors_w=prev_ee,
                prev_extrema_w=None if restart else self.prev_extrema,
                model=self.skeleton,
            )
            theta_db_raw = None if found is None else found.theta_w
        t3 = time.perf_counter()
        theta_loc = None
        if not restart and prm.mode != "db":
            assert self.prev_theta is not None
            theta_loc = refine(self.prev_theta, tree, cloud, self.corr_model, prm.localopt).theta
        theta_db = None
        if theta_db_raw is not None:
            theta_db = refine(theta_db_raw, tree, cloud, self.corr_model, prm.localopt).theta
        t4 = time.perf_counter()
        vote_m = (float("nan"), float("nan"))
        if theta_loc is not None and theta_db is not None:
            v = vote(
                local_corr_w=self.corr_model.skin(theta_loc),
                local_vertices_w=self.all_model.skin(theta_loc),
                db_corr_w=self.corr_model.skin(theta_db),
                db_vertices_w=self.all_model.skin(theta_db),
                extrema_w=ext_w[:k],
                cloud_tree=tree,
            )
            vote_m = (v.local_m, v.db_m)
            winner = v.winner
            final = theta_db if winner == 1 else theta_loc
        elif theta_db is not None:
            winner, final = 1, theta_db
        elif theta_loc is not None:
            winner, final = 0, theta_loc
        else:
            return self._untracked((t1 - t0) * 1e3, n)
        t5 = time.perf_counter()
        self.prev_theta = final
        self.prev_extrema = ext_w[:5].copy()
        self.prev_tracked = True
        return FrameOutput(
            theta=final.copy(),
            tracked=True,
            winner=winner,
            vote_m=vote_m,
            extrema_w=ext_w,
            timing_ms=(
                (t1 - t0) * 1e3,
                (t4 - t3) * 1e3,
                (t2 - t1) * 1e3,
                (t3 - t2) * 1e3,
                (t5 - t4) * 1e3,
            ),
            n_points=n,
            heading_rad=float(heading),
        )


def _frames(reader: SequenceReader, chunk: int) -> Iterator[NDArray[np.float32]]:
    for _, block in reader.iter_depth(chunk):
        yield from block


def track_sequence(
    sequence_path: str | Path,
    db: PoseDatabase,
    params: TrackerParams,
    *,
    progress: Progress | None = None,
    provenance: dict[str, Any] | None = None,
    config: dict[str, Any] | None = None,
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
    """
    tracker = Tracker(db, params)
    with SequenceReader(sequence_path) as reader:
        seq = reader.sequence
        cam = seq.camera
        bg = seq.background_m
        outs: list[FrameOutput] = []
        f = int(seq.frame_times_s.shape[0])
        name = f"tracking {seq.name}"
        for i, depth in enumerate(_frames(reader, 32)):
            outs.append(tracker.step(depth, bg, cam))
            if i % 10 == 9 or i == f - 1:
                report(progress, name, i + 1, f)
    theta = np.array([o.theta for o in outs])
    # frames before the first tracked one have no pose: use the first tracked pose's
    # position so that outputs stay finite, and keep tracked = False there
    tracked = np.array([o.tracked for o in outs])
    if np.isnan(theta).any():
        good = np.flatnonzero(~np.isnan(theta).any(axis=1))
        fill = theta[good[0]] if good.size else np.zeros(N_DOF)
        theta[np.isnan(theta).any(axis=1)] = fill
    joints_w, _ = forward_kinematics(theta, tracker.skeleton)
    if seq.marker_vertex is not None:
        mv = np.asarray(seq.marker_vertex)
        ok = mv >= 0
        markers_w = np.full((f, mv.size, 3), np.nan)
        model = SkinModel.build(tracker.skeleton, tracker.mesh, np.where(ok, mv, 0))
        for i in range(f):
            markers_w[i] = model.skin(theta[i])
        markers_w[:, ~ok] = np.nan
    else:
        markers_w = np.zeros((f, 0, 3))
    return TrackResult(
        sequence_name=seq.name,
        sequence_file=str(sequence_path),
        mode=params.mode,
        resolution=params.resolution,
        theta=theta,
        joints_cam=world_to_cam(joints_w),
        markers_cam=world_to_cam(markers_w),
        winner=np.array([o.winner for o in outs], dtype=np.int8),
        vote_m=np.array([o.vote_m for o in outs], dtype=np.float64),
        extrema_cam=world_to_cam(np.array([o.extrema_w for o in outs])),
        tracked=tracked,
        timing_ms=np.array([o.timing_ms for o in outs], dtype=np.float64),
        extra={
            "n_points": np.array([o.n_points for o in outs], dtype=np.int64),
            "heading_rad": np.array([o.heading_rad for o in outs], dtype=np.float64),
        },
        config=config or {},
        provenance=provenance or {},
    )
