"""The pose database: its in-memory form, its HDF5 file, and its kd-tree index.

The file layout is documented in ``datasets/FORMAT.md`` ("Pose database").
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import h5py
import numpy as np
from numpy.typing import NDArray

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
from posetrack.io.schema import (
    CheckedFile,
    Dim,
    Fail,
    Layout,
    attribute,
    damaged_as,
    dataset,
    file_error,
    first_bad_value,
    open_h5,
    validate,
)
from posetrack.io.sequence import body_mesh_vertex_count, body_shape_from_json
from posetrack.provenance import to_json

if TYPE_CHECKING:  # scipy.spatial costs 0.3 s to import; the tracker needs no kd-tree
    from scipy.spatial import cKDTree

FloatArray = NDArray[np.float64]

__all__ = [
    "DATABASE_LAYOUT",
    "MAX_ABS_VALUE",
    "MAX_BONE_M",
    "SCHEMA_VERSION",
    "PoseDatabase",
    "read_database",
    "write_database",
]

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
            from scipy.spatial import cKDTree  # here: its import costs 0.3 s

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
        h5.attrs["provenance"] = to_json(db.provenance, indent=None)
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


#: Largest magnitude of a stored joint position or feature (metres, normalised frame:
#: the pelvis at the origin) or θ value.
MAX_ABS_VALUE = 1e3
#: Longest bone of the stored body model, metres.
MAX_BONE_M = 10.0

_N_EE = len(END_EFFECTORS)
#: The database file, as data (``datasets/FORMAT.md``, "Pose database").
DATABASE_LAYOUT = Layout(
    kind=KIND,
    title="posetrack pose database",
    schema_version=SCHEMA_VERSION,
    dims=(Dim("S", "poses"),),
    fields=(
        attribute("kind", "str"),
        attribute("schema_version", "int"),
        attribute("threshold_m", "float", unit="m"),
        attribute("joint_names", "JSON list"),
        attribute("end_effectors", "JSON list", required=False),
        attribute("dof_names", "JSON list", required=False),
        attribute("n_input_poses", "int"),
        attribute("coverage_m", "float", unit="m"),
        # added within schema 1: files written before mirroring have no mirrored poses
        attribute("mirror", "bool", required=False, default=False),
        attribute("n_input_mirrored", "int", required=False, default=0),
        attribute("n_mirrored", "int", read=False),
        attribute("body_shape", "JSON object"),
        attribute("frame", "str", read=False),
        attribute("provenance", "JSON object"),
        # joints fixes S
        dataset("joints", ("S", N_JOINTS, 3), "float64", unit="m"),
        dataset("features", ("S", 3 * _N_EE), "float64", unit="m"),
        dataset("theta", ("S", N_DOF), "float64", unit="m, rad"),
        dataset("source_file", ("S",), "str"),
        dataset("source_frame", ("S",), "int64"),
        dataset("mirrored", ("S",), "uint8", required=False, accept=("uint8", "bool", "int64")),
        dataset("select_dist", ("S",), "float64", unit="m"),
        dataset("model_bone_lengths", (N_JOINTS,), "float64", unit="m"),
        dataset("end_effector_vertices", (_N_EE,), "int64"),
    ),
)


def _bounded(fail: Fail, name: str, arr: FloatArray, what: str) -> None:
    bad = first_bad_value(arr, max_abs=MAX_ABS_VALUE)
    if bad is None:
        return
    if bad.what == "non-finite":
        raise fail(f"dataset '{name}' has a non-finite value in pose {bad.index[0]}")
    raise fail(
        f"dataset '{name}' has a value beyond {MAX_ABS_VALUE:g} {what} in pose {bad.index[0]}"
    )


def _check_names(chk: CheckedFile, fail: Fail) -> None:
    """The joint, end-effector and θ names (when present) are this posetrack's."""
    for name, want, what in (
        ("joint_names", list(JOINT_NAMES), "20-joint model"),
        ("end_effectors", list(END_EFFECTORS), "end effectors"),
        ("dof_names", list(dof_names()), "pose vector"),
    ):
        if chk.has(name) and chk.json(name) != want:
            raise fail(f"{name} differ from this posetrack's {what}")


def _check_arrays(chk: CheckedFile, fail: Fail) -> None:
    """Poses finite and bounded, distances not NaN, bones positive, vertices of the mesh."""
    for name, what in (("joints", "m"), ("features", "m"), ("theta", "(rad or m)")):
        _bounded(fail, name, chk.array(name), what)
    sel, bones, ee = (chk.array(x) for x in ("select_dist", "model_bone_lengths",
                                             "end_effector_vertices"))  # fmt: skip
    if np.isnan(sel).any() or (sel < 0).any():
        raise fail("dataset 'select_dist' has a NaN or negative value")
    if not (np.isfinite(bones[1:]).all() and (bones[1:] > 0).all()):
        raise fail("dataset 'model_bone_lengths' has a bone that is not finite and positive")
    if (bones[1:] > MAX_BONE_M).any():
        raise fail(f"dataset 'model_bone_lengths' has a bone longer than {MAX_BONE_M:g} m")
    n_vertices = body_mesh_vertex_count()
    if (ee < 0).any() or (ee >= n_vertices).any():
        raise fail(
            f"dataset 'end_effector_vertices' is outside the body mesh (0 to {n_vertices - 1})"
        )


def _read(chk: CheckedFile, fail: Fail) -> PoseDatabase:
    _check_names(chk, fail)
    _check_arrays(chk, fail)
    s = chk.dims["S"]
    flags = chk.get_array("mirrored")
    if flags is not None and not np.isin(flags, (0, 1)).all():
        raise fail("dataset 'mirrored' holds a value other than 0 and 1")
    threshold, coverage = chk.number("threshold_m"), chk.number("coverage_m")
    if not threshold > 0:
        raise fail(f"attribute 'threshold_m' must be > 0, got {threshold:g}")
    if coverage < 0:
        raise fail(f"attribute 'coverage_m' must be >= 0, got {coverage:g}")
    n_input, n_input_mirrored = chk.integer("n_input_poses"), chk.integer("n_input_mirrored")
    if n_input < s:
        raise fail(f"attribute 'n_input_poses' is {n_input}, fewer than the {s} poses held")
    if not 0 <= n_input_mirrored <= n_input:
        raise fail(f"attribute 'n_input_mirrored' ({n_input_mirrored}) is outside 0..{n_input}")
    return PoseDatabase(
        joints_m=chk.array("joints").astype(np.float64),
        features_m=chk.array("features").astype(np.float64),
        theta=chk.array("theta").astype(np.float64),
        source_file=np.array([str(x) for x in chk.array("source_file")], dtype=np.str_),
        source_frame=chk.array("source_frame").astype(np.int64),
        select_dist_m=chk.array("select_dist").astype(np.float64),
        threshold_m=threshold,
        model_bone_lengths_m=chk.array("model_bone_lengths").astype(np.float64),
        body_shape=body_shape_from_json(chk.json_object("body_shape"), fail),
        end_effector_vertices=chk.array("end_effector_vertices").astype(np.int64),
        n_input_poses=n_input,
        coverage_m=coverage,
        mirror=chk.flag("mirror"),
        n_input_mirrored=n_input_mirrored,
        mirrored=np.zeros(s, np.bool_) if flags is None else flags.astype(np.bool_),
        provenance=chk.json_object("provenance"),
    )


def read_database(path: str | Path) -> PoseDatabase:
    """Read and validate a pose database file.

    Raises
    ------
    DatabaseError
        Missing file, not HDF5 (or truncated, or damaged), another kind of file, an
        unknown schema version, a missing or ill-typed attribute, a missing, misshapen
        or ill-typed dataset, or values out of range (``datasets/FORMAT.md`` lists the
        checks); the message is one line naming the file and what is wrong.
    """
    p = Path(path)
    fail = file_error(DatabaseError, p)
    with open_h5(p, "database file", DatabaseError) as h5, damaged_as(DatabaseError, p):
        return _read(validate(h5, DATABASE_LAYOUT, fail), fail)
