"""The pose database: its in-memory form, its HDF5 file, and its kd-tree index.

The file layout is documented in ``datasets/FORMAT.md`` ("Pose database").
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from posetrack.body.skeleton import (
    END_EFFECTORS,
    JOINT_NAMES,
    N_DOF,
    N_JOINTS,
    BodyShape,
    Skeleton,
    dof_names,
)
from posetrack.errors import DatabaseError
from posetrack.io.atomic import atomic_path

FloatArray = NDArray[np.float64]

__all__ = ["SCHEMA_VERSION", "PoseDatabase", "read_database", "write_database"]

SCHEMA_VERSION = 1
KIND = "posetrack-pose-database"


@dataclass(frozen=True, eq=False)
class PoseDatabase:
    """Selected, normalised poses and their end-effector features.

    Attributes
    ----------
    joints_m : (S, 20, 3) float64
        Joint positions of the model posed by each normalised θ, metres, normalised frame
        (pelvis at the origin, facing +Z, Y up).
    features_m : (S, 15) float64
        The stacked end-effector vertex positions E⁵ (``END_EFFECTORS`` order, x y z each),
        metres, normalised frame.
    theta : (S, N_DOF) float64
        Normalised poses (root translation and yaw zero).
    source_file : (S,) str
        The motion file each pose came from (as given on the command line).
    source_frame : (S,) int64
        The frame number in that file.
    select_dist_m : (S,) float64
        Distance to the earlier selection when the pose was selected (``inf`` first).
    threshold_m : float
        The sampling threshold.
    model_bone_lengths_m : (20,) float64
        Bone lengths of the body model the poses are expressed on.
    body_shape : BodyShape
        The model's shape parameters.
    end_effector_vertices : (5,) int64
        Mesh vertex of each end effector.
    n_input_poses : int
        Number of poses the selection was made from.
    coverage_m : float
        Largest distance of an input pose to its nearest selected pose (< threshold).
    mirror : bool
        Whether the input set held the left–right mirrored poses of the poses read.
    n_input_mirrored : int
        How many of the ``n_input_poses`` were mirrored poses (0 without mirroring).
    mirrored : (S,) bool
        Whether each selected pose is the mirror image of the pose of its
        ``source_file`` and ``source_frame``; all ``False`` when not given.
    provenance : dict
        Command line, configuration, version and input hashes.
    """

    joints_m: FloatArray
    features_m: FloatArray
    theta: FloatArray
    source_file: NDArray[np.str_]
    source_frame: NDArray[np.int64]
    select_dist_m: FloatArray
    threshold_m: float
    model_bone_lengths_m: FloatArray
    body_shape: BodyShape
    end_effector_vertices: NDArray[np.int64]
    n_input_poses: int
    coverage_m: float
    mirror: bool = False
    n_input_mirrored: int = 0
    mirrored: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=np.bool_))
    provenance: dict[str, Any] = field(default_factory=dict)
    _tree: list[cKDTree] = field(default_factory=list, repr=False)

    def __post_init__(self) -> None:
        m = np.asarray(self.mirrored, dtype=np.bool_)
        if m.size == 0:
            m = np.zeros(self.size, dtype=np.bool_)
        if m.shape != (self.size,):
            raise ValueError(f"mirrored must have shape ({self.size},), got {m.shape}")
        object.__setattr__(self, "mirrored", m)

    @property
    def n_mirrored(self) -> int:
        """Number of selected poses that are mirrored poses."""
        return int(np.count_nonzero(self.mirrored))

    @property
    def size(self) -> int:
        """Number of poses S."""
        return int(self.joints_m.shape[0])

    @property
    def skeleton(self) -> Skeleton:
        """The body model's skeleton."""
        return Skeleton(self.model_bone_lengths_m, self.body_shape)

    @property
    def tree(self) -> cKDTree:
        """kd-tree on :attr:`features_m` (built on first use)."""
        if not self._tree:
            self._tree.append(cKDTree(self.features_m))
        return self._tree[0]

    def query(
        self, features_m: NDArray[np.floating], k: int
    ) -> tuple[FloatArray, NDArray[np.int64]]:
        """The ``k`` poses whose features are nearest (Euclidean in 15-D).

        Parameters
        ----------
        features_m : (Q, 15) or (15,) float
            Stacked end-effector positions in the normalised frame, metres.
        k : int

        Returns
        -------
        dist_m : (Q, k) float64
            ``||E_db − E_query||``; eq. 2's δ is this divided by 5.
        index : (Q, k) int64
        """
        q = np.atleast_2d(np.asarray(features_m, dtype=np.float64))
        kk = min(int(k), self.size)
        d, i = self.tree.query(q, k=kk)
        d = np.asarray(d, dtype=np.float64).reshape(q.shape[0], kk)
        i = np.asarray(i, dtype=np.int64).reshape(q.shape[0], kk)
        return d, i


def write_database(db: PoseDatabase, path: str | Path) -> None:
    """Write ``db`` to an HDF5 file atomically (temporary file, then rename)."""
    with atomic_path(path, suffix=".h5.tmp") as tmp, h5py.File(tmp, "w") as h5:
        h5.attrs["kind"] = KIND
        h5.attrs["schema_version"] = SCHEMA_VERSION
        h5.attrs["threshold_m"] = float(db.threshold_m)
        h5.attrs["joint_names"] = json.dumps(list(JOINT_NAMES))
        h5.attrs["end_effectors"] = json.dumps(list(END_EFFECTORS))
        h5.attrs["dof_names"] = json.dumps(list(dof_names()))
        h5.attrs["n_input_poses"] = int(db.n_input_poses)
        h5.attrs["coverage_m"] = float(db.coverage_m)
        h5.attrs["mirror"] = bool(db.mirror)
        h5.attrs["n_input_mirrored"] = int(db.n_input_mirrored)
        h5.attrs["n_mirrored"] = db.n_mirrored
        h5.attrs["body_shape"] = json.dumps(db.body_shape.__dict__)
        h5.attrs["provenance"] = json.dumps(db.provenance, sort_keys=True, default=str)
        h5.attrs["frame"] = "normalised: pelvis at origin, facing +Z, Y up, metres"
        h5.create_dataset("joints", data=db.joints_m, compression="gzip", shuffle=True)
        h5.create_dataset("features", data=db.features_m, compression="gzip", shuffle=True)
        h5.create_dataset("theta", data=db.theta, compression="gzip", shuffle=True)
        h5.create_dataset(
            "source_file",
            data=np.asarray(db.source_file, dtype=object),
            dtype=h5py.string_dtype("utf-8"),
            compression="gzip",
        )
        h5.create_dataset("source_frame", data=db.source_frame.astype(np.int64))
        h5.create_dataset("mirrored", data=db.mirrored.astype(np.uint8))
        h5.create_dataset("select_dist", data=db.select_dist_m)
        h5.create_dataset("model_bone_lengths", data=db.model_bone_lengths_m)
        h5.create_dataset("end_effector_vertices", data=db.end_effector_vertices.astype(np.int64))


def _dataset(h5: h5py.File, path: Path, name: str, shape: tuple[int | None, ...]) -> NDArray[Any]:
    if name not in h5:
        raise DatabaseError(path, f"missing dataset '{name}'")
    ds = h5[name]
    if not isinstance(ds, h5py.Dataset):
        raise DatabaseError(path, f"'{name}' is not a dataset")
    if len(ds.shape) != len(shape) or any(
        want is not None and got != want for got, want in zip(ds.shape, shape, strict=True)
    ):
        want_s = "(" + ", ".join("S" if w is None else str(w) for w in shape) + ")"
        raise DatabaseError(path, f"dataset '{name}' has shape {ds.shape}, expected {want_s}")
    data: NDArray[Any] = ds[()]
    return data


def read_database(path: str | Path) -> PoseDatabase:
    """Read and validate a pose database file.

    Raises
    ------
    DatabaseError
        Missing file, not HDF5, another kind of file, an unknown schema version, a missing
        or misshapen dataset, or non-finite values; the message names the file and what.
    """
    p = Path(path)
    if not p.is_file():
        raise DatabaseError(p, "no such database file")
    try:
        h5 = h5py.File(p, "r")
    except OSError as exc:
        raise DatabaseError(p, f"not a readable HDF5 file ({exc})") from exc
    with h5:
        if h5.attrs.get("kind") != KIND:
            raise DatabaseError(p, "not a posetrack pose database (attribute 'kind' missing)")
        ver = int(h5.attrs.get("schema_version", -1))
        if ver != SCHEMA_VERSION:
            raise DatabaseError(
                p, f"schema_version {ver} is not supported (this posetrack reads {SCHEMA_VERSION})"
            )
        names = json.loads(h5.attrs["joint_names"])
        if list(names) != list(JOINT_NAMES):
            raise DatabaseError(p, "joint_names differ from this posetrack's 20-joint model")
        joints = _dataset(h5, p, "joints", (None, N_JOINTS, 3)).astype(np.float64)
        s = joints.shape[0]
        features = _dataset(h5, p, "features", (s, 3 * len(END_EFFECTORS))).astype(np.float64)
        theta = _dataset(h5, p, "theta", (s, N_DOF)).astype(np.float64)
        src = _dataset(h5, p, "source_file", (s,))
        frames = _dataset(h5, p, "source_frame", (s,)).astype(np.int64)
        # added within schema 1: files written before mirroring have no mirrored poses
        if "mirrored" in h5:
            mirrored = _dataset(h5, p, "mirrored", (s,)).astype(np.bool_)
        else:
            mirrored = np.zeros(s, dtype=np.bool_)
        sel = _dataset(h5, p, "select_dist", (s,)).astype(np.float64)
        bones = _dataset(h5, p, "model_bone_lengths", (N_JOINTS,)).astype(np.float64)
        ee = _dataset(h5, p, "end_effector_vertices", (len(END_EFFECTORS),)).astype(np.int64)
        if s == 0:
            raise DatabaseError(p, "database holds no poses")
        for name, arr in (("joints", joints), ("features", features), ("theta", theta)):
            bad = ~np.isfinite(arr)
            if bad.any():
                row = int(np.argwhere(bad)[0][0])
                raise DatabaseError(p, f"dataset '{name}' has a non-finite value in pose {row}")
        shape = BodyShape(**json.loads(h5.attrs["body_shape"]))
        source = np.array(
            [x.decode("utf-8") if isinstance(x, bytes) else str(x) for x in src], dtype=np.str_
        )
        return PoseDatabase(
            joints_m=joints,
            features_m=features,
            theta=theta,
            source_file=source,
            source_frame=frames,
            select_dist_m=sel,
            threshold_m=float(h5.attrs["threshold_m"]),
            model_bone_lengths_m=bones,
            body_shape=shape,
            end_effector_vertices=ee,
            n_input_poses=int(h5.attrs["n_input_poses"]),
            coverage_m=float(h5.attrs["coverage_m"]),
            mirror=bool(h5.attrs.get("mirror", False)),
            n_input_mirrored=int(h5.attrs.get("n_input_mirrored", 0)),
            mirrored=mirrored,
            provenance=json.loads(h5.attrs["provenance"]),
        )
