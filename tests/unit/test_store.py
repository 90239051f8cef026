"""The database file: round trip, kd-tree = brute force, validation errors."""

from __future__ import annotations

import dataclasses
from pathlib import Path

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
