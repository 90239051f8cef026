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
from posetrack.camera import Camera, radial_to_z
from posetrack.database.store import PoseDatabase
from posetrack.errors import ConfigError
from posetrack.io.result import TrackResult
from posetrack.io.sequence import SequenceReader
from posetrack.progress import Progress, report
from posetrack.synth.raster import rasterize, zbuffer_to_depth
from posetrack.tracking.extrema import ExtremaParams, geodesic_extrema
from posetrack.tracking.frames import world_to_cam
from posetrack.tracking.kinematics import SkinModel
from posetrack.tracking.localopt import LocalOptParams, refine
from posetrack.tracking.lookup import LookupIndex, LookupParams, lookup, neutral_pose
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
    mode, resolution, min_points, auto_scale, scale_frames, db_extra_iterations
        As in :class:`TrackerParams`.
    """

    mode: Mode = "hybrid"
    resolution: Literal["full", "half"] = "full"
    min_points: int = 150
    auto_scale: bool = False
    scale_frames: int = 30
    db_extra_iterations: int = 8

    def __post_init__(self) -> None:
        TrackerParams(
            mode=self.mode,
            resolution=self.resolution,
            min_points=self.min_points,
            auto_scale=self.auto_scale,
            scale_frames=self.scale_frames,
            db_extra_iterations=self.db_extra_iterations,
        )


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
    prep, viewdir, extrema, lookup, localopt : stage parameters
    """

    mode: Mode = "hybrid"
    resolution: Literal["full", "half"] = "full"
    min_points: int = 150
    auto_scale: bool = False
    scale_frames: int = 30
    db_extra_iterations: int = 8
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
        if self.scale_frames < 1:
            raise ConfigError(f"tracker scale_frames must be >= 1, got {self.scale_frames}")
        if self.db_extra_iterations < 0:
            raise ConfigError("tracker db_extra_iterations must be >= 0")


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
    centroid_w: FloatArray  # (3,) the cloud's centroid (the centre of the cloud scaling)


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
        self.db_localopt = replace(
            params.localopt, iterations=params.localopt.iterations + params.db_extra_iterations
        )
        rest = self.mesh.rest_vertices_m
        self.model_height_m = float(rest[:, 1].max() - rest[:, 1].min())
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
            centroid_w=np.full(3, np.nan),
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
            theta_db = refine(theta_db_raw, tree, cloud, self.corr_model, self.db_localopt).theta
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
            centroid_w=np.asarray(frame.centroid_w, dtype=np.float64).copy(),
        )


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
    alike).  The median over the frames is returned, clipped to [0.8, 1.25].
    """
    seq = reader.sequence
    cam = seq.camera
    f = int(seq.frame_times_s.shape[0])
    picks = np.unique(np.linspace(0, f - 1, min(f, params.scale_frames)).round().astype(int))
    prep = replace(params.prep, cloud_scale=1.0, resolution="full")
    mesh = build_mesh(db.skeleton)
    neutral = neutral_pose()
    rest_w = SkinModel.build(db.skeleton, mesh, np.arange(mesh.n_vertices)).skin(neutral)
    bg = seq.background_m.astype(np.float64)
    bg_z = np.where(bg > 0, radial_to_z(bg, cam) if cam.depth_kind == "radial" else bg, np.inf)
    ratios = []
    for k in picks:
        frame = prepare(reader.read_frame(int(k)), seq.background_m, cam, prep)
        if frame.cloud_w.shape[0] < params.min_points:
            continue
        verts_w = rest_w - rest_w.mean(axis=0) + frame.centroid_w
        z, _ = rasterize(world_to_cam(verts_w), mesh.faces, cam, zbuf=bg_z)
        model_depth = zbuffer_to_depth(z, cam).astype(np.float32)
        model = prepare(model_depth, seq.background_m, cam, prep)
        if model.cloud_w.shape[0] < params.min_points:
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
    with SequenceReader(sequence_path) as reader:
        seq = reader.sequence
        cam = seq.camera
        bg = seq.background_m
        scale = 1.0
        if params.auto_scale:
            scale = estimate_cloud_scale(reader, db, params)
            params = replace(params, prep=replace(params.prep, cloud_scale=scale))
        tracker = Tracker(db, params)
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
    cent = np.array([o.centroid_w for o in outs])
    # frames without a centroid (not tracked) use the last one seen
    for i in range(f):
        if not np.isfinite(cent[i]).all():
            cent[i] = cent[i - 1] if i > 0 else np.nanmean(cent, axis=0)
    cent = np.nan_to_num(cent)

    def unscale(p: FloatArray) -> FloatArray:
        c = cent.reshape(f, *([1] * (p.ndim - 2)), 3)
        out: FloatArray = c + (p - c) / scale
        return out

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
        joints_cam=world_to_cam(unscale(joints_w)),
        markers_cam=world_to_cam(unscale(markers_w)),
        winner=np.array([o.winner for o in outs], dtype=np.int8),
        vote_m=np.array([o.vote_m for o in outs], dtype=np.float64),
        extrema_cam=world_to_cam(unscale(np.array([o.extrema_w for o in outs]))),
        tracked=tracked,
        timing_ms=np.array([o.timing_ms for o in outs], dtype=np.float64),
        extra={
            "n_points": np.array([o.n_points for o in outs], dtype=np.int64),
            "heading_rad": np.array([o.heading_rad for o in outs], dtype=np.float64),
            "cloud_scale": np.full(f, scale),
        },
        config=config or {},
        provenance=provenance or {},
    )
