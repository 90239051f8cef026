"""Building a pose database from motion-capture files (paper §2, SPEC "Pose database")."""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from posetrack.body.mesh import build_mesh
from posetrack.body.mirror import mirror_theta
from posetrack.body.skeleton import END_EFFECTORS, default_skeleton, forward_kinematics
from posetrack.body.skinning import skin
from posetrack.body.vertex_sets import end_effector_vertices
from posetrack.config import Config, to_dict
from posetrack.database.normalize import normalize_theta
from posetrack.database.sampling import farthest_point_sampling
from posetrack.database.store import PoseDatabase
from posetrack.mocap.load import find_motion_files, load_motion
from posetrack.progress import Progress, report
from posetrack.provenance import make_provenance

FloatArray = NDArray[np.float64]

__all__ = ["BuildStats", "build_database", "poses_from_motions"]


@dataclass
class BuildStats:
    """What a build did and how long each part took (seconds)."""

    n_files: int = 0
    n_input_poses: int = 0
    n_input_mirrored: int = 0
    n_selected: int = 0
    n_selected_mirrored: int = 0
    max_fit_error_m: float = 0.0
    seconds: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class InputPoses:
    """Normalised input poses with their origin.

    Attributes
    ----------
    theta : (N, N_DOF) float64
        Normalised poses (root translation and yaw zero): the poses read, then (when
        mirroring) their mirrored poses in the same order.
    joints_m : (N, 20, 3) float64
        The body model posed by ``theta``, metres, normalised frame.
    source_file : (N,) str
        The motion file of each pose (a mirrored pose names its original's file).
    source_frame : (N,) int64
        The frame number in that file.
    mirrored : (N,) bool
        Whether the pose is the mirror image of the read pose of that file and frame.
    input_files : tuple of Path
        Every file read (motions and ASF skeletons), once each.
    max_fit_error_m : float
        Largest joint distance of a θ fit to its source joints, metres.
    """

    theta: FloatArray
    joints_m: FloatArray
    source_file: NDArray[np.str_]
    source_frame: NDArray[np.int64]
    mirrored: NDArray[np.bool_]
    input_files: tuple[Path, ...]
    max_fit_error_m: float

    @property
    def n_mirrored(self) -> int:
        """Number of mirrored poses in the set."""
        return int(np.count_nonzero(self.mirrored))


def poses_from_motions(
    paths: Iterable[str | Path],
    config: Config,
    *,
    progress: Progress | None = None,
) -> InputPoses:
    """Read motions, fit θ, normalise, and pose the model (the database's input set).

    With ``config.database.mirror`` the left–right mirrored pose of every pose read
    (:func:`posetrack.body.mirror.mirror_theta`, exact on θ) follows the poses read.
    Mirroring commutes with the normalisation (it negates the root's x and yaw, which
    the normalisation sets to zero); the mirrored θ are normalised like the others.

    Parameters
    ----------
    paths : iterable of paths
        Motion files or folders (searched recursively for ``.amc`` and ``.bvh``).
    config : Config
        ``config.model`` is the body model, ``config.ik`` the θ fit,
        ``config.database.frame_step`` the frame subsampling, ``config.database.mirror``
        whether to add mirrored poses.
    progress : Progress, optional
        Reports stage ``"reading"`` per file.
    """
    files = find_motion_files(paths)
    model = default_skeleton(config.model)
    thetas: list[FloatArray] = []
    src_file: list[str] = []
    src_frame: list[NDArray[np.int64]] = []
    inputs: list[Path] = []
    worst = 0.0
    step = config.database.frame_step
    for i, f in enumerate(files):
        report(progress, "reading", i, len(files))
        m = load_motion(f, ik=config.ik)
        th = m.theta[::step]
        thetas.append(th)
        src_file.extend([str(f)] * th.shape[0])
        src_frame.append(m.source.frame_numbers[::step].astype(np.int64))
        inputs.append(m.source.path)
        if m.source.skeleton_path is not None:
            inputs.append(m.source.skeleton_path)
        worst = max(worst, float(m.fit_error_m.max(initial=0.0)))
    report(progress, "reading", len(files), len(files))
    read = np.concatenate(thetas, axis=0)
    files_arr = np.array(src_file, dtype=np.str_)
    frames_arr = np.concatenate(src_frame)
    n_read = read.shape[0]
    if config.database.mirror:
        read = np.concatenate([read, mirror_theta(read)], axis=0)
        files_arr = np.concatenate([files_arr, files_arr])
        frames_arr = np.concatenate([frames_arr, frames_arr])
    mirrored = np.arange(read.shape[0]) >= n_read
    theta = normalize_theta(read)
    joints, _ = forward_kinematics(theta, model)
    uniq = tuple(dict.fromkeys(inputs))
    return InputPoses(
        theta=theta,
        joints_m=joints,
        source_file=files_arr,
        source_frame=frames_arr,
        mirrored=mirrored,
        input_files=uniq,
        max_fit_error_m=worst,
    )


def build_database(
    paths: Iterable[str | Path],
    config: Config | None = None,
    *,
    command: str | None = None,
    progress: Progress | None = None,
) -> tuple[PoseDatabase, BuildStats]:
    """Build a pose database.

    Steps: read every motion and fit θ on the 20-joint chain; add the mirrored poses
    (``config.database.mirror``); normalise each pose (root at the origin, heading
    removed); pose the body model by it; select poses greedily
    until every input pose is within ``config.database.threshold_m`` (mean joint
    distance) of a selected one; compute the end-effector features E⁵ (tip vertices of
    the posed mesh) of the selected poses.  The kd-tree is built when the database is
    first queried.

    Parameters
    ----------
    paths : iterable of paths
        Motion files or folders.
    config : Config, optional
    command : str, optional
        The command line, recorded in the provenance.
    progress : Progress, optional
        Stages ``"reading"`` (files) and ``"sampling"`` (input poses covered).

    Returns
    -------
    db : PoseDatabase
    stats : BuildStats
    """
    cfg = config if config is not None else Config()
    stats = BuildStats()
    t0 = time.perf_counter()
    poses = poses_from_motions(paths, cfg, progress=progress)
    t1 = time.perf_counter()
    n = poses.theta.shape[0]

    def on_sampling(done: int, total: int) -> None:
        report(progress, "sampling", done, total)

    sel, sel_dist, min_dist = farthest_point_sampling(
        poses.joints_m,
        cfg.database.threshold_m,
        start=min(cfg.database.start_index, n - 1),
        progress=on_sampling,
    )
    t2 = time.perf_counter()
    model = default_skeleton(cfg.model)
    mesh = build_mesh(model)
    ee = np.asarray(end_effector_vertices(mesh), dtype=np.int64)
    theta_sel = poses.theta[sel]
    tips = skin(theta_sel, model, mesh, vertex_ids=ee)
    features = np.asarray(tips, dtype=np.float64).reshape(sel.size, 3 * len(END_EFFECTORS))
    t3 = time.perf_counter()
    prov = make_provenance(
        command=command,
        config={
            "model": to_dict(cfg.model),
            "ik": to_dict(cfg.ik),
            "database": to_dict(cfg.database),
        },
        inputs=poses.input_files,
    )
    db = PoseDatabase(
        joints_m=poses.joints_m[sel],
        features_m=features,
        theta=theta_sel,
        source_file=poses.source_file[sel],
        source_frame=poses.source_frame[sel],
        mirrored=poses.mirrored[sel],
        select_dist_m=sel_dist,
        threshold_m=float(cfg.database.threshold_m),
        model_bone_lengths_m=model.bone_lengths_m.copy(),
        body_shape=cfg.model,
        end_effector_vertices=ee,
        n_input_poses=n,
        coverage_m=float(min_dist.max()),
        mirror=bool(cfg.database.mirror),
        n_input_mirrored=poses.n_mirrored,
        provenance=prov,
    )
    stats.n_files = len({str(f) for f in poses.source_file})
    stats.n_input_poses = n
    stats.n_input_mirrored = poses.n_mirrored
    stats.n_selected = int(sel.size)
    stats.n_selected_mirrored = db.n_mirrored
    stats.max_fit_error_m = poses.max_fit_error_m
    stats.seconds = {"read_fit": t1 - t0, "sampling": t2 - t1, "features": t3 - t2}
    return db, stats
