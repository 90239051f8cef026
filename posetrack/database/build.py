"""Building a pose database from motion-capture files (paper §2, SPEC "Pose database")."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from posetrack.body.ik import IKParams
from posetrack.body.mesh import build_mesh
from posetrack.body.mirror import mirror_theta
from posetrack.body.skeleton import END_EFFECTORS, BodyShape, default_skeleton, forward_kinematics
from posetrack.body.skinning import skin
from posetrack.body.vertex_sets import end_effector_vertices
from posetrack.database.normalize import normalize_theta
from posetrack.database.sampling import farthest_point_sampling
from posetrack.database.store import PoseDatabase
from posetrack.errors import ConfigError
from posetrack.mocap.load import find_motion_files, load_motion
from posetrack.progress import Progress, report
from posetrack.provenance import make_provenance

FloatArray = NDArray[np.float64]

__all__ = [
    "BuildStats",
    "DatabaseParams",
    "InputPoses",
    "build_database",
    "database_from_poses",
    "poses_from_motions",
]


@dataclass(frozen=True)
class DatabaseParams:
    """Parameters of the pose database (paper §2, "Pose database").

    Attributes
    ----------
    threshold_m : float
        Greedy sampling stops when the largest distance of an input pose to the selected
        set falls below this (mean joint distance, metres; the paper's 1.8 cm).
    start_index : int
        Index (in input order) of the pose the greedy selection starts from.
    frame_step : int
        Use every ``frame_step``-th frame of each input motion (1 = all frames).
    mirror : bool
        Add the left–right mirrored pose of every input pose to the input set before the
        greedy selection (:mod:`posetrack.body.mirror`; a step beyond the paper, on by
        default; ``False`` is the paper's database).
    """

    threshold_m: float = 0.018
    start_index: int = 0
    frame_step: int = 1
    mirror: bool = True

    def __post_init__(self) -> None:
        if not self.threshold_m > 0:
            raise ConfigError(f"database.threshold_m must be > 0, got {self.threshold_m}")
        if self.frame_step < 1:
            raise ConfigError(f"database.frame_step must be >= 1, got {self.frame_step}")
        if self.start_index < 0:
            raise ConfigError(f"database.start_index must be >= 0, got {self.start_index}")
        if not isinstance(self.mirror, bool):
            raise ConfigError(f"database.mirror must be true or false, got {self.mirror!r}")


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
    *,
    params: DatabaseParams | None = None,
    shape: BodyShape | None = None,
    ik: IKParams | None = None,
    progress: Progress | None = None,
) -> InputPoses:
    """Read motions, fit θ, normalise, and pose the model (the database's input set).

    With ``params.mirror`` the left–right mirrored pose of every pose read
    (:func:`posetrack.body.mirror.mirror_theta`, exact on θ) follows the poses read.
    Mirroring commutes with the normalisation (it negates the root's x and yaw, which
    the normalisation sets to zero); the mirrored θ are normalised like the others.

    Parameters
    ----------
    paths : iterable of paths
        Motion files or folders (searched recursively for ``.amc`` and ``.bvh``).
    params : DatabaseParams, optional
        ``frame_step`` is the frame subsampling, ``mirror`` whether to add mirrored
        poses (default: ``DatabaseParams()``).
    shape : BodyShape, optional
        The body model (default: ``BodyShape()``, the default skeleton).
    ik : IKParams, optional
        The θ fit of each frame (default: ``IKParams()``).
    progress : Progress, optional
        Reports stage ``"reading"`` per file.
    """
    params = params if params is not None else DatabaseParams()
    ik = ik if ik is not None else IKParams()
    files = find_motion_files(paths)
    model = default_skeleton(shape if shape is not None else BodyShape())
    thetas: list[FloatArray] = []
    src_file: list[str] = []
    src_frame: list[NDArray[np.int64]] = []
    inputs: list[Path] = []
    worst = 0.0
    step = params.frame_step
    for i, f in enumerate(files):
        report(progress, "reading", i, len(files))
        m = load_motion(f, ik=ik)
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
    if params.mirror:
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
    *,
    params: DatabaseParams | None = None,
    shape: BodyShape | None = None,
    ik: IKParams | None = None,
    command: str | None = None,
    progress: Progress | None = None,
) -> tuple[PoseDatabase, BuildStats]:
    """Build a pose database.

    Steps: read every motion and fit θ on the 20-joint chain; add the mirrored poses
    (``params.mirror``); normalise each pose (root at the origin, heading removed); pose
    the body model by it; select poses greedily until every input pose is within
    ``params.threshold_m`` (mean joint distance) of a selected one; compute the
    end-effector features E⁵ (tip vertices of the posed mesh) of the selected poses.
    The kd-tree is built when the database is first queried.

    Parameters
    ----------
    paths : iterable of paths
        Motion files or folders.
    params : DatabaseParams, optional
        The database's parameters (the ``[database]`` table; default
        ``DatabaseParams()``).
    shape : BodyShape, optional
        The body model whose features are stored (``[model]``; default ``BodyShape()``).
    ik : IKParams, optional
        The θ fit of each input frame (``[ik]``; default ``IKParams()``).
    command : str, optional
        The command line, recorded in the provenance.
    progress : Progress, optional
        Stages ``"reading"`` (files) and ``"sampling"`` (input poses covered).

    Returns
    -------
    db : PoseDatabase
    stats : BuildStats
    """
    params = params if params is not None else DatabaseParams()
    shape = shape if shape is not None else BodyShape()
    ik = ik if ik is not None else IKParams()
    t0 = time.perf_counter()
    poses = poses_from_motions(paths, params=params, shape=shape, ik=ik, progress=progress)
    db, stats = database_from_poses(
        poses, params=params, shape=shape, ik=ik, command=command, progress=progress
    )
    rest = sum(stats.seconds.values())
    stats.seconds = {"read_fit": time.perf_counter() - t0 - rest, **stats.seconds}
    return db, stats


def database_from_poses(
    poses: InputPoses,
    *,
    params: DatabaseParams | None = None,
    shape: BodyShape | None = None,
    ik: IKParams | None = None,
    command: str | None = None,
    progress: Progress | None = None,
) -> tuple[PoseDatabase, BuildStats]:
    """The second half of :func:`build_database`: sampling and features of read poses.

    Parameters
    ----------
    poses : InputPoses
        From :func:`poses_from_motions` with the same ``params``, ``shape`` and ``ik``
        (so that a caller that needs the input poses reads the files once).
    params, shape, ik, command, progress
        As in :func:`build_database` (``ik`` is only recorded in the provenance).

    Returns
    -------
    db : PoseDatabase
    stats : BuildStats
        Its ``seconds`` has ``sampling`` and ``features`` (``read_fit`` is added by
        :func:`build_database`).
    """
    params = params if params is not None else DatabaseParams()
    shape = shape if shape is not None else BodyShape()
    ik = ik if ik is not None else IKParams()
    stats = BuildStats()
    t1 = time.perf_counter()
    n = poses.theta.shape[0]

    def on_sampling(done: int, total: int) -> None:
        report(progress, "sampling", done, total)

    sel, sel_dist, min_dist = farthest_point_sampling(
        poses.joints_m,
        params.threshold_m,
        start=min(params.start_index, n - 1),
        progress=on_sampling,
    )
    t2 = time.perf_counter()
    model = default_skeleton(shape)
    mesh = build_mesh(model)
    ee = np.asarray(end_effector_vertices(mesh), dtype=np.int64)
    theta_sel = poses.theta[sel]
    tips = skin(theta_sel, model, mesh, vertex_ids=ee)
    features = np.asarray(tips, dtype=np.float64).reshape(sel.size, 3 * len(END_EFFECTORS))
    t3 = time.perf_counter()
    prov = make_provenance(
        command=command,
        config={
            "model": dataclasses.asdict(shape),
            "ik": dataclasses.asdict(ik),
            "database": dataclasses.asdict(params),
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
        threshold_m=float(params.threshold_m),
        model_bone_lengths_m=model.bone_lengths_m.copy(),
        body_shape=shape,
        end_effector_vertices=ee,
        n_input_poses=n,
        coverage_m=float(min_dist.max()),
        mirror=bool(params.mirror),
        n_input_mirrored=poses.n_mirrored,
        provenance=prov,
    )
    stats.n_files = len({str(f) for f in poses.source_file})
    stats.n_input_poses = n
    stats.n_input_mirrored = poses.n_mirrored
    stats.n_selected = int(sel.size)
    stats.n_selected_mirrored = db.n_mirrored
    stats.max_fit_error_m = poses.max_fit_error_m
    stats.seconds = {"sampling": t2 - t1, "features": t3 - t2}
    return db, stats
