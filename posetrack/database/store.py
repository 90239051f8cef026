"""The pose database: its in-memory form, its HDF5 file, and its kd-tree index.

The file layout is documented in ``datasets/FORMAT.md`` ("Pose database").
"""

from __future__ import annotations

import json
import math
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
from posetrack.io.files import not_a_file
from posetrack.io.sequence import body_mesh_vertex_count, one_line, open_failure

FloatArray = NDArray[np.float64]

__all__ = [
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


#: Largest magnitude of a stored joint position or feature (metres, normalised frame:
#: the pelvis at the origin) or θ value.
MAX_ABS_VALUE = 1e3
#: Longest bone of the stored body model, metres.
MAX_BONE_M = 10.0

_FLOAT64 = ("f", 8)
_INT64 = ("i", 8)


class _Reader:
    """Typed access to a database file's attributes and datasets, each failure one line."""

    def __init__(self, h5: h5py.File, path: Path) -> None:
        self.h5 = h5
        self.path = path

    def fail(self, message: str) -> DatabaseError:
        return DatabaseError(self.path, message)

    def attr(self, name: str) -> Any:
        if name not in self.h5.attrs:
            raise self.fail(f"missing attribute '{name}'")
        value = self.h5.attrs[name]
        if isinstance(value, np.ndarray) and value.shape == ():
            value = value[()]
        if isinstance(value, bytes):
            value = value.decode("utf-8")
        return value

    def text(self, name: str) -> str:
        value = self.attr(name)
        if not isinstance(value, str):
            raise self.fail(f"attribute '{name}' is not a string")
        return value

    def number(self, name: str, default: float | None = None) -> float:
        if default is not None and name not in self.h5.attrs:
            return default
        value = self.attr(name)
        if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.number):
            raise self.fail(f"attribute '{name}' is not a number")
        out = float(value)
        if not math.isfinite(out):
            raise self.fail(f"attribute '{name}' is not finite")
        return out

    def integer(self, name: str, default: int | None = None) -> int:
        value = self.number(name, None if default is None else float(default))
        if value != int(value):
            raise self.fail(f"attribute '{name}' is not an integer")
        return int(value)

    def flag(self, name: str, default: bool) -> bool:
        if name not in self.h5.attrs:
            return default
        value = self.attr(name)
        if isinstance(value, bool | np.bool_) or (
            isinstance(value, int | np.integer) and value in (0, 1)
        ):
            return bool(value)
        raise self.fail(f"attribute '{name}' is not a boolean")

    def json(self, name: str) -> Any:
        text = self.text(name)
        try:
            return json.loads(text)
        except json.JSONDecodeError as exc:
            raise self.fail(f"attribute '{name}' is not valid JSON ({exc.msg})") from exc
        except RecursionError as exc:
            raise self.fail(f"attribute '{name}' is not valid JSON (nested too deeply)") from exc

    def dataset(
        self, name: str, shape: tuple[int | None, ...], kinds: tuple[tuple[str, int], ...]
    ) -> NDArray[Any]:
        """The values of a dataset of the given shape (None: any) and dtype (kind, size)."""
        if name not in self.h5:
            raise self.fail(f"missing dataset '{name}'")
        ds = self.h5[name]
        if not isinstance(ds, h5py.Dataset):
            raise self.fail(f"'{name}' is not a dataset")
        if len(ds.shape) != len(shape) or any(
            want is not None and got != want for got, want in zip(ds.shape, shape, strict=True)
        ):
            want_s = "(" + ", ".join("S" if w is None else str(w) for w in shape) + ")"
            raise self.fail(f"dataset '{name}' has shape {ds.shape}, expected {want_s}")
        if kinds == (("str", 0),):
            if h5py.check_string_dtype(ds.dtype) is None:
                raise self.fail(f"dataset '{name}' has dtype {ds.dtype}, expected UTF-8 strings")
            return np.asarray(ds.asstr()[()], dtype=object)
        if (ds.dtype.kind, ds.dtype.itemsize) not in kinds:
            want = " or ".join(f"{np.dtype(f'{k}{n}')}" for k, n in kinds)
            raise self.fail(f"dataset '{name}' has dtype {ds.dtype}, expected {want}")
        data: NDArray[Any] = ds[()]
        return data


def _bounded(r: _Reader, name: str, arr: FloatArray, what: str) -> None:
    bad = ~np.isfinite(arr)
    if bad.any():
        row = int(np.argwhere(bad)[0][0])
        raise r.fail(f"dataset '{name}' has a non-finite value in pose {row}")
    big = np.abs(arr) > MAX_ABS_VALUE
    if big.any():
        row = int(np.argwhere(big)[0][0])
        raise r.fail(f"dataset '{name}' has a value beyond {MAX_ABS_VALUE:g} {what} in pose {row}")


def _list_attr(r: _Reader, name: str, want: list[str], what: str, *, required: bool) -> None:
    if not required and name not in r.h5.attrs:
        return
    if r.json(name) != want:
        raise r.fail(f"{name} differ from this posetrack's {what}")


def _read(r: _Reader) -> PoseDatabase:
    h5 = r.h5
    kind = h5.attrs.get("kind")
    if isinstance(kind, bytes):
        kind = kind.decode("utf-8", "replace")
    if kind != KIND:
        what = "missing" if kind is None else f"is {kind!r}"[:60]
        raise r.fail(f"not a posetrack pose database (attribute 'kind' {what})")
    ver = r.integer("schema_version")
    if ver != SCHEMA_VERSION:
        raise r.fail(
            f"schema_version {ver} is not supported (this posetrack reads {SCHEMA_VERSION})"
        )
    _list_attr(r, "joint_names", list(JOINT_NAMES), "20-joint model", required=True)
    _list_attr(r, "end_effectors", list(END_EFFECTORS), "end effectors", required=False)
    _list_attr(r, "dof_names", list(dof_names()), "pose vector", required=False)

    joints = r.dataset("joints", (None, N_JOINTS, 3), (_FLOAT64,))
    s = joints.shape[0]
    if s == 0:
        raise r.fail("database holds no poses")
    features = r.dataset("features", (s, 3 * len(END_EFFECTORS)), (_FLOAT64,))
    theta = r.dataset("theta", (s, N_DOF), (_FLOAT64,))
    src = r.dataset("source_file", (s,), (("str", 0),))
    frames = r.dataset("source_frame", (s,), (_INT64,))
    # added within schema 1: files written before mirroring have no mirrored poses
    if "mirrored" in h5:
        flags = r.dataset("mirrored", (s,), (("u", 1), ("b", 1), ("i", 8)))
        if not np.isin(flags, (0, 1)).all():
            raise r.fail("dataset 'mirrored' holds a value other than 0 and 1")
        mirrored = flags.astype(np.bool_)
    else:
        mirrored = np.zeros(s, dtype=np.bool_)
    sel = r.dataset("select_dist", (s,), (_FLOAT64,))
    bones = r.dataset("model_bone_lengths", (N_JOINTS,), (_FLOAT64,))
    ee = r.dataset("end_effector_vertices", (len(END_EFFECTORS),), (_INT64,))
    for name, arr, what in (
        ("joints", joints, "m"),
        ("features", features, "m"),
        ("theta", theta, "(rad or m)"),
    ):
        _bounded(r, name, arr, what)
    if np.isnan(sel).any() or (sel < 0).any():
        raise r.fail("dataset 'select_dist' has a NaN or negative value")
    if not (np.isfinite(bones[1:]).all() and (bones[1:] > 0).all()):
        raise r.fail("dataset 'model_bone_lengths' has a bone that is not finite and positive")
    if (bones[1:] > MAX_BONE_M).any():
        raise r.fail(f"dataset 'model_bone_lengths' has a bone longer than {MAX_BONE_M:g} m")
    n_vertices = body_mesh_vertex_count()
    if (ee < 0).any() or (ee >= n_vertices).any():
        raise r.fail(
            f"dataset 'end_effector_vertices' is outside the body mesh (0 to {n_vertices - 1})"
        )

    threshold = r.number("threshold_m")
    if not threshold > 0:
        raise r.fail(f"attribute 'threshold_m' must be > 0, got {threshold:g}")
    coverage = r.number("coverage_m")
    if coverage < 0:
        raise r.fail(f"attribute 'coverage_m' must be >= 0, got {coverage:g}")
    n_input = r.integer("n_input_poses")
    if n_input < s:
        raise r.fail(f"attribute 'n_input_poses' is {n_input}, fewer than the {s} poses held")
    mirror = r.flag("mirror", False)
    n_input_mirrored = r.integer("n_input_mirrored", 0)
    if not 0 <= n_input_mirrored <= n_input:
        raise r.fail(f"attribute 'n_input_mirrored' ({n_input_mirrored}) is outside 0..{n_input}")
    shape_doc = r.json("body_shape")
    if not isinstance(shape_doc, dict):
        raise r.fail("attribute 'body_shape' is not a JSON object")
    try:
        shape = BodyShape(**shape_doc)
    except (TypeError, ValueError) as exc:
        raise r.fail(f"attribute 'body_shape' is not a body shape ({one_line(exc)})") from exc
    provenance = r.json("provenance")
    if not isinstance(provenance, dict):
        raise r.fail("attribute 'provenance' is not a JSON object")
    return PoseDatabase(
        joints_m=joints.astype(np.float64),
        features_m=features.astype(np.float64),
        theta=theta.astype(np.float64),
        source_file=np.array([str(x) for x in src], dtype=np.str_),
        source_frame=frames.astype(np.int64),
        select_dist_m=sel.astype(np.float64),
        threshold_m=threshold,
        model_bone_lengths_m=bones.astype(np.float64),
        body_shape=shape,
        end_effector_vertices=ee.astype(np.int64),
        n_input_poses=n_input,
        coverage_m=coverage,
        mirror=mirror,
        n_input_mirrored=n_input_mirrored,
        mirrored=mirrored,
        provenance=provenance,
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
    problem = not_a_file(p, "database file")
    if problem:
        raise DatabaseError(p, problem)
    try:
        h5 = h5py.File(p, "r")
    except OSError as exc:
        raise DatabaseError(p, open_failure(exc)) from exc
    with h5:
        try:
            return _read(_Reader(h5, p))
        except DatabaseError:
            raise
        except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
            # h5py's errors on a damaged file (a chunk that does not decompress, a
            # corrupt object header, an undecodable string)
            raise DatabaseError(p, f"damaged file ({one_line(exc)})") from exc
