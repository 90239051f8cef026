"""The database file: round trip, kd-tree = brute force, validation errors."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

from posetrack.body.skeleton import N_DOF, BodyShape, default_skeleton
from posetrack.database.store import PoseDatabase, read_database, write_database
from posetrack.errors import DatabaseError


def _db(n: int = 40, seed: int = 0) -> PoseDatabase:
    rng = np.random.default_rng(seed)
    return PoseDatabase(
        joints_m=rng.normal(size=(n, 20, 3)),
        features_m=rng.normal(size=(n, 15)),
        theta=rng.normal(size=(n, N_DOF)),
        source_file=np.array([f"m{i % 3}.amc" for i in range(n)]),
        source_frame=np.arange(n, dtype=np.int64) + 1,
        select_dist_m=np.linspace(1.0, 0.1, n),
        threshold_m=0.05,
        model_bone_lengths_m=default_skeleton().bone_lengths_m,
        body_shape=BodyShape(girth_scale=1.1),
        end_effector_vertices=np.arange(5, dtype=np.int64),
        n_input_poses=10 * n,
        coverage_m=0.049,
        provenance={"command": "posetrack build-db x", "inputs": []},
    )


def test_round_trip(tmp_path: Path) -> None:
    db = _db()
    p = tmp_path / "db.h5"
    write_database(db, p)
    back = read_database(p)
    for name in ("joints_m", "features_m", "theta", "source_frame", "select_dist_m"):
        np.testing.assert_array_equal(getattr(back, name), getattr(db, name))
    assert back.source_file.tolist() == db.source_file.tolist()
    assert back.body_shape == db.body_shape
    assert back.threshold_m == 0.05 and back.n_input_poses == 400
    assert back.provenance["command"] == "posetrack build-db x"
    with h5py.File(p) as h5:
        assert h5.attrs["schema_version"] == 1
        assert h5["joints"].shape == (40, 20, 3)
        assert h5["features"].shape == (40, 15)
    # no temporary files left behind
    assert sorted(x.name for x in tmp_path.iterdir()) == ["db.h5"]


def test_kdtree_equals_brute_force() -> None:
    db = _db(300, seed=1)
    q = np.random.default_rng(2).normal(size=(25, 15))
    d, i = db.query(q, k=7)
    brute = np.linalg.norm(db.features_m[None] - q[:, None], axis=-1)
    order = np.argsort(brute, axis=1)[:, :7]
    np.testing.assert_array_equal(i, order)
    np.testing.assert_allclose(d, np.take_along_axis(brute, order, axis=1))
    d1, i1 = db.query(q[0], k=1)
    assert d1.shape == (1, 1) and i1[0, 0] == order[0, 0]


def test_errors(tmp_path: Path) -> None:
    with pytest.raises(DatabaseError, match="no such database file"):
        read_database(tmp_path / "none.h5")
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5 at all")
    with pytest.raises(DatabaseError, match="not a readable HDF5"):
        read_database(junk)
    p = tmp_path / "db.h5"
    write_database(_db(), p)
    with h5py.File(p, "a") as h5:
        del h5["features"]
    with pytest.raises(DatabaseError, match="missing dataset 'features'"):
        read_database(p)
    write_database(_db(), p)
    with h5py.File(p, "a") as h5:
        h5.attrs["schema_version"] = 99
    with pytest.raises(DatabaseError, match="schema_version 99"):
        read_database(p)
    bad = _db()
    bad.theta[3, 7] = np.nan
    write_database(bad, p)
    with pytest.raises(DatabaseError, match="'theta' has a non-finite value in pose 3"):
        read_database(p)


def test_failed_write_keeps_old_file(tmp_path: Path) -> None:
    p = tmp_path / "db.h5"
    write_database(_db(), p)
    before = p.read_bytes()
    broken = _db()
    object.__setattr__(broken, "source_frame", None)  # makes the write fail midway
    with pytest.raises(AttributeError):
        write_database(broken, p)
    assert p.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["db.h5"]


def _mirrored(db: PoseDatabase, flags: np.ndarray) -> PoseDatabase:
    return dataclasses.replace(db, mirror=True, n_input_mirrored=30, mirrored=flags, _tree=[])


def test_mirror_record_and_files_written_before_it(tmp_path: Path) -> None:
    db = _db(6)
    assert not db.mirror and db.n_mirrored == 0 and db.mirrored.shape == (6,)
    flags = np.array([False, True, True, False, False, True])
    m = _mirrored(db, flags)
    p = tmp_path / "db.h5"
    write_database(m, p)
    back = read_database(p)
    assert back.mirror and back.n_input_mirrored == 30 and back.n_mirrored == 3
    np.testing.assert_array_equal(back.mirrored, flags)
    # a file of schema 1 written before mirroring existed: no flags, no mirrored poses
    with h5py.File(p, "a") as h5:
        del h5["mirrored"]
        for name in ("mirror", "n_input_mirrored", "n_mirrored"):
            del h5.attrs[name]
    old = read_database(p)
    assert not old.mirror and old.n_input_mirrored == 0
    np.testing.assert_array_equal(old.mirrored, np.zeros(6, dtype=bool))
    with h5py.File(p, "a") as h5:
        h5.create_dataset("mirrored", data=np.zeros(5, dtype=np.uint8))
    with pytest.raises(DatabaseError, match=r"'mirrored' has shape \(5,\), expected \(6\)"):
        read_database(p)
    with pytest.raises(ValueError, match="mirrored must have shape"):
        _mirrored(db, flags[:4])


# --------------------------------------------------------------------------- fuzz finds
def _attr(name: str, value: Any) -> Callable[[h5py.File], None]:
    def f(h5: h5py.File) -> None:
        h5.attrs[name] = value

    return f


def _del_attr(name: str) -> Callable[[h5py.File], None]:
    def f(h5: h5py.File) -> None:
        del h5.attrs[name]

    return f


def _dataset(name: str, data: Any) -> Callable[[h5py.File], None]:
    def f(h5: h5py.File) -> None:
        del h5[name]
        h5.create_dataset(name, data=data)

    return f


def _value(name: str, index: tuple[int, ...], value: Any) -> Callable[[h5py.File], None]:
    def f(h5: h5py.File) -> None:
        h5[name][index] = value

    return f


# each was a traceback (TypeError, ValueError, KeyError) before
# tests/fuzz/test_fuzz_hdf5.py found it
@pytest.mark.parametrize(
    ("mutate", "match"),
    [
        (_attr("body_shape", np.int8(-3)), "attribute 'body_shape' is not a string"),
        (_attr("body_shape", '{"height_scale": 9}'), "attribute 'body_shape' is not a body shape"),
        (_attr("body_shape", "[1]"), "attribute 'body_shape' is not a JSON object"),
        (_attr("provenance", np.inf), "attribute 'provenance' is not a string"),
        (_del_attr("provenance"), "missing attribute 'provenance'"),
        (_attr("schema_version", np.nan), "attribute 'schema_version' is not finite"),
        (_attr("n_input_poses", "[1, 2]"), "attribute 'n_input_poses' is not a number"),
        (_attr("n_input_poses", 3), "'n_input_poses' is 3, fewer than the 40 poses held"),
        (_attr("coverage_m", "{}"), "attribute 'coverage_m' is not a number"),
        (_attr("threshold_m", 0.0), "attribute 'threshold_m' must be > 0"),
        (_attr("joint_names", np.array([1.0, 2.0])), "attribute 'joint_names' is not a string"),
        (_attr("joint_names", "{"), "attribute 'joint_names' is not valid JSON"),
        (_attr("end_effectors", '["head"]'), "end_effectors differ"),
        (_attr("mirror", "yes"), "attribute 'mirror' is not a boolean"),
        (_dataset("features", np.full((40, 15), "x", dtype=object)), "'features' has dtype"),
        (_dataset("joints", np.zeros((40, 20, 3), np.float32)), "'joints' has dtype float32"),
        (_dataset("source_frame", np.zeros(40)), "'source_frame' has dtype float64"),
        (_dataset("source_file", np.zeros(40)), "'source_file' has dtype float64, expected UTF-8"),
        (_dataset("model_bone_lengths", np.zeros(20)), "'model_bone_lengths' has a bone that"),
        (_dataset("end_effector_vertices", np.full(5, 99999)), "outside the body mesh"),
        (_dataset("mirrored", np.full(40, 2, np.uint8)), "'mirrored' holds a value other than"),
        (_value("features", (7, 2), 1e300), "'features' has a value beyond 1000 m in pose 7"),
        (_value("select_dist", (3,), np.nan), "'select_dist' has a NaN or negative value"),
    ],
)
def test_damaged_database_is_one_line(
    tmp_path: Path, mutate: Callable[[h5py.File], None], match: str
) -> None:
    p = tmp_path / "db.h5"
    write_database(_db(), p)
    with h5py.File(p, "a") as h5:
        mutate(h5)
    with pytest.raises(DatabaseError, match=match) as ei:
        read_database(p)
    assert str(ei.value).startswith(f"{p}: ") and "\n" not in str(ei.value)


def test_damaged_chunk_and_truncation_are_one_line(tmp_path: Path) -> None:
    p = tmp_path / "db.h5"
    write_database(_db(), p)
    with h5py.File(p) as h5:
        info = h5["theta"].id.get_chunk_info(0)
    data = bytearray(p.read_bytes())
    data[info.byte_offset : info.byte_offset + info.size] = bytes(info.size)
    p.write_bytes(bytes(data))
    with pytest.raises(DatabaseError, match="damaged file") as ei:
        read_database(p)
    assert "\n" not in str(ei.value)
    p.write_bytes(bytes(data[: len(data) // 2]))
    with pytest.raises(DatabaseError, match="not a readable HDF5 file: truncated"):
        read_database(p)
