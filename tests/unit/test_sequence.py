"""The benchmark-sequence file: round trip, streaming, deterministic bytes, validation."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

from posetrack.body.skeleton import N_DOF, BodyShape
from posetrack.camera import Camera
from posetrack.errors import SequenceError
from posetrack.io.sequence import (
    Sequence,
    SequenceReader,
    SequenceWriter,
    iter_depth,
    read_sequence,
    write_sequence,
)

CAM = Camera(8, 6, 10.0, 11.0, 3.5, 2.5, 30.0, "radial", "tiny")
F, M = 5, 3


def _rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _seq(origin: str = "synthetic", seed: int = 0, gt: bool = True) -> Sequence:
    rng = np.random.default_rng(seed)
    depth = rng.uniform(0.5, 4.0, size=(F, 6, 8)).astype(np.float32)
    depth[:, 0, 0] = 0.0  # no return
    kw: dict[str, Any] = {}
    if gt:
        visible = rng.random((F, M)) > 0.3
        markers = rng.normal(size=(F, M, 3))
        kw = {
            "markers_cam": markers,
            "marker_visible": visible,
            "marker_vertex": np.array([5, -1, 17]),
            "marker_names": ("LFHD", "RFHD", "C7"),
            "joints_cam": rng.normal(size=(F, 20, 3)),
            "theta": rng.normal(size=(F, N_DOF)),
            "camera_rotation": _rot_x(np.pi),
            "camera_translation_m": np.array([0.1, 1.0, 3.0]),
        }
    return Sequence(
        name="walk_01",
        camera=CAM,
        depth_m=depth,
        background_m=np.full((6, 8), 4.5, dtype=np.float32),
        frame_times_s=np.arange(F) / 30.0,
        source_files=("walk.bvh",),
        source_frame=np.arange(F, dtype=np.int64) + 10,
        origin=origin,  # type: ignore[arg-type]
        body_shape=BodyShape(girth_scale=1.1) if origin == "synthetic" else None,
        synth_config={"seed": 7, "noise_m": 0.01},
        provenance={"command": "posetrack synth x", "inputs": []},
        **kw,
    )


def test_round_trip_synthetic(tmp_path: Path) -> None:
    seq = _seq()
    p = tmp_path / "seq.h5"
    write_sequence(seq, p)
    back = read_sequence(p)
    assert back.depth_m is not None and back.depth_m.dtype == np.float32
    for name in (
        "depth_m",
        "background_m",
        "frame_times_s",
        "source_frame",
        "source_file_index",
        "markers_cam",
        "marker_visible",
        "marker_vertex",
        "joints_cam",
        "theta",
        "camera_rotation",
        "camera_translation_m",
    ):
        np.testing.assert_array_equal(getattr(back, name), getattr(seq, name), err_msg=name)
    assert back.camera == CAM
    assert back.marker_names == ("LFHD", "RFHD", "C7")
    assert back.source_files == ("walk.bvh",)
    assert back.body_shape == BodyShape(girth_scale=1.1)
    assert back.synth_config == {"seed": 7, "noise_m": 0.01}
    assert back.provenance["command"] == "posetrack synth x"
    assert back.has_ground_truth and back.origin == "synthetic"
    assert back.n_frames == F and back.n_markers == M and back.depth_kind == "radial"
    with h5py.File(p) as h5:
        assert h5.attrs["kind"] == "posetrack-sequence"
        assert h5.attrs["schema_version"] == 1
        assert h5.attrs["depth_kind"] == "radial"
        assert "y down" in h5.attrs["camera_frame"]
        assert h5["depth"].chunks == (1, 6, 8)
        assert h5["depth"].compression == "gzip" and h5["depth"].shuffle
        assert h5["marker_visible"].dtype == np.bool_
    assert sorted(x.name for x in tmp_path.iterdir()) == ["seq.h5"]


def test_round_trip_imported_without_ground_truth(tmp_path: Path) -> None:
    seq = _seq("imported", gt=False)
    assert not seq.has_ground_truth and seq.n_markers == 0
    p = tmp_path / "imp.h5"
    write_sequence(seq, p)
    back = read_sequence(p)
    assert back.origin == "imported" and not back.has_ground_truth
    assert back.markers_cam is None and back.joints_cam is None and back.theta is None
    assert back.camera_rotation is None and back.body_shape is None
    with h5py.File(p) as h5:
        assert "markers" not in h5 and "joints" not in h5


def test_lazy_reading_and_streaming(tmp_path: Path) -> None:
    seq = _seq()
    assert seq.depth_m is not None
    p = tmp_path / "seq.h5"
    write_sequence(seq, p)
    meta = read_sequence(p, load_depth=False)
    assert meta.depth_m is None and meta.n_frames == F
    np.testing.assert_array_equal(meta.joints_cam, seq.joints_cam)
    blocks = list(iter_depth(p, chunk=2))
    assert [s for s, _ in blocks] == [0, 2, 4]
    assert [b.shape[0] for _, b in blocks] == [2, 2, 1]
    np.testing.assert_array_equal(np.concatenate([b for _, b in blocks]), seq.depth_m)
    with SequenceReader(p) as r:
        np.testing.assert_array_equal(r.read_frame(3), seq.depth_m[3])
        np.testing.assert_array_equal(r.read_depth(1, 3), seq.depth_m[1:3])


def test_streaming_writer_equals_whole_writer(tmp_path: Path) -> None:
    seq = _seq()
    assert seq.depth_m is not None
    header = dataclasses.replace(seq, depth_m=None)
    with SequenceWriter(tmp_path / "s.h5", header) as w:
        for k in range(F):
            w.write_depth(k, seq.depth_m[k])
    np.testing.assert_array_equal(read_sequence(tmp_path / "s.h5").depth_m, seq.depth_m)


def test_writes_are_deterministic(tmp_path: Path) -> None:
    a, b, c = tmp_path / "a.h5", tmp_path / "b.h5", tmp_path / "c.h5"
    write_sequence(_seq(), a)
    write_sequence(_seq(), b)  # an equal sequence, built again
    assert a.read_bytes() == b.read_bytes()
    write_sequence(read_sequence(a), c)  # read back and written again
    assert a.read_bytes() == c.read_bytes()
    write_sequence(_seq(seed=1), b)
    assert a.read_bytes() != b.read_bytes()


def test_missing_junk_and_truncated_files(tmp_path: Path) -> None:
    with pytest.raises(SequenceError, match="no such sequence file"):
        read_sequence(tmp_path / "none.h5")
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5 at all")
    with pytest.raises(SequenceError, match="not a readable HDF5 file"):
        read_sequence(junk)
    p = tmp_path / "seq.h5"
    write_sequence(_seq(), p)
    data = p.read_bytes()
    cut = tmp_path / "cut.h5"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(SequenceError) as ei:
        read_sequence(cut)
    msg = str(ei.value)
    assert msg.startswith(f"{cut}: not a readable HDF5 file: truncated")
    assert "\n" not in msg and ei.value.path == str(cut)


def test_nan_in_depth_names_the_frame(tmp_path: Path) -> None:
    p = tmp_path / "seq.h5"
    write_sequence(_seq(), p)
    with h5py.File(p, "a") as h5:
        h5["depth"][3, 2, 4] = np.nan
    with pytest.raises(SequenceError, match=r"\(frame 3\): depth has NaN or inf") as ei:
        read_sequence(p)
    assert ei.value.frame == 3 and "u=4, v=2" in str(ei.value)
    # metadata alone reads fine; streaming fails at the block that holds frame 3
    assert read_sequence(p, load_depth=False).n_frames == F
    it = iter_depth(p, chunk=2)
    assert next(it)[0] == 0
    with pytest.raises(SequenceError, match="frame 3"):
        next(it)


def test_negative_depth_names_the_frame(tmp_path: Path) -> None:
    p = tmp_path / "seq.h5"
    write_sequence(_seq(), p)
    with h5py.File(p, "a") as h5:
        h5["depth"][1, 0, 1] = -0.5
    with pytest.raises(SequenceError, match=r"\(frame 1\): depth has a negative value"):
        read_sequence(p)


def _set_attr(name: str, value: Any) -> Callable[[h5py.File], None]:
    def f(h5: h5py.File) -> None:
        h5.attrs[name] = value

    return f


def _del(name: str) -> Callable[[h5py.File], None]:
    def f(h5: h5py.File) -> None:
        del h5[name]

    return f


def _replace(name: str, data: Any) -> Callable[[h5py.File], None]:
    def f(h5: h5py.File) -> None:
        del h5[name]
        h5.create_dataset(name, data=data)

    return f


def _poke(name: str, index: tuple[int, ...], value: Any) -> Callable[[h5py.File], None]:
    def f(h5: h5py.File) -> None:
        h5[name][index] = value

    return f


@pytest.mark.parametrize(
    ("mutate", "match"),
    [
        (_set_attr("kind", "posetrack-pose-database"), "not a posetrack sequence"),
        (_set_attr("schema_version", 9), "schema_version 9 is not supported"),
        (_set_attr("depth_kind", "disparity"), "attribute 'depth_kind'"),
        (_set_attr("width", 9), "camera attributes say 9x6 but the depth frames are 8x6"),
        (_set_attr("fx", -1.0), "camera attributes: camera focal lengths must be > 0"),
        (_set_attr("fps", "fast"), "attribute 'fps' is not a number"),
        (_set_attr("provenance", "{not json"), "attribute 'provenance' is not valid JSON"),
        (_del("background"), "missing dataset 'background'"),
        (_del("joints"), "missing dataset 'joints' \\(required in a synthetic sequence\\)"),
        (_del("marker_names"), "missing dataset 'marker_names'"),
        (
            _replace("depth", np.ones((5, 6, 8))),
            "dataset 'depth' has dtype float64, expected float32",
        ),
        (_replace("background", np.ones((6, 7), np.float32)), "dataset 'background' has shape"),
        (_replace("marker_visible", np.ones((5, 3), np.int8)), "'marker_visible' has dtype int8"),
        (_replace("markers", np.zeros((4, 3, 3))), "dataset 'markers' has shape \\(4, 3, 3\\)"),
        (_replace("camera_rotation", 2 * np.eye(3)), "not a rotation matrix"),
        (_poke("background", (1, 1), np.inf), "background has NaN or inf"),
        (_poke("joints", (2, 0, 0), np.nan), "\\(frame 2\\): joints has NaN or inf"),
        # found by tests/fuzz/test_fuzz_hdf5.py: values the tracker or the evaluation
        # cannot use, and names that are not file names
        (_set_attr("name", "../up"), "attribute 'name' '../up' is not a file name"),
        (_set_attr("name", ""), "attribute 'name' is empty"),
        (_set_attr("fx", 1e-300), "camera fx = 1e-300 px is outside"),
        (_set_attr("cy", -1e9), "camera cy = -1e\\+09 px is more than the image size"),
        (_set_attr("fps", 1e300), "camera fps = 1e\\+300 is outside"),
        (_set_attr("joint_names", "5"), "joint_names differ"),
        (_poke("markers", (1, 2, 0), 3e38), "\\(frame 1\\): marker 'C7' has a coordinate"),
        (_poke("marker_vertex", (0,), 5000), "names a vertex beyond the body mesh"),
        (_poke("theta", (1, 3), 1e300), "\\(frame 1\\): theta has a value beyond 1000"),
        (_poke("camera_translation", (2,), -1e300), "camera_translation has a value beyond"),
    ],
)
def test_validation_errors(tmp_path: Path, mutate: Callable[[h5py.File], None], match: str) -> None:
    p = tmp_path / "seq.h5"
    write_sequence(_seq(), p)
    with h5py.File(p, "a") as h5:
        mutate(h5)
    with pytest.raises(SequenceError, match=match) as ei:
        read_sequence(p, load_depth=False)
    msg = str(ei.value)
    assert msg.startswith(str(p)) and "\n" not in msg


def test_visible_marker_without_position(tmp_path: Path) -> None:
    seq = _seq()
    assert seq.marker_visible is not None
    k, j = map(int, np.argwhere(seq.marker_visible)[0])
    p = tmp_path / "seq.h5"
    write_sequence(seq, p)
    with h5py.File(p, "a") as h5:
        h5["markers"][k, j, 0] = np.nan
    with pytest.raises(SequenceError, match=rf"\(frame {k}\): visible marker"):
        read_sequence(p)
    # an invisible marker may have an unknown position
    with h5py.File(p, "a") as h5:
        h5["marker_visible"][k, j] = False
    back = read_sequence(p)
    assert back.markers_cam is not None and np.isnan(back.markers_cam[k, j, 0])


def test_construction_and_writer_refuse_bad_sequences(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="synthetic sequence needs all ground truth"):
        _seq("synthetic", gt=False)
    with pytest.raises(ValueError, match="depth_m has shape"):
        dataclasses.replace(_seq(), depth_m=np.zeros((F, 6, 7), np.float32))
    with pytest.raises(ValueError, match="go together"):
        dataclasses.replace(_seq(), marker_names=None)
    bad = _seq()
    assert bad.depth_m is not None
    bad.depth_m[2, 1, 1] = np.nan
    with pytest.raises(ValueError, match="frame 2: depth has NaN"):
        write_sequence(bad, tmp_path / "bad.h5")
    header = dataclasses.replace(_seq(), depth_m=None)
    with pytest.raises(ValueError, match="no depth frames loaded"):
        write_sequence(header, tmp_path / "bad.h5")
    with (
        pytest.raises(ValueError, match="3 depth frames were not written"),
        SequenceWriter(tmp_path / "bad.h5", header) as w,
    ):
        w.write_depth(0, np.zeros((2, 6, 8)))
    assert list(tmp_path.iterdir()) == []


def test_damaged_depth_chunk_is_one_line(tmp_path: Path) -> None:
    p = tmp_path / "seq.h5"
    write_sequence(_seq(), p)
    with h5py.File(p) as h5:
        info = h5["depth"].id.get_chunk_info(2)
    data = bytearray(p.read_bytes())
    data[info.byte_offset : info.byte_offset + info.size] = bytes(info.size)
    p.write_bytes(bytes(data))
    assert read_sequence(p, load_depth=False).n_frames == F
    with (
        pytest.raises(SequenceError, match=r"\(frame 2\): cannot read the depth frame") as ei,
        SequenceReader(p) as r,
    ):
        r.read_frame(2)
    assert "\n" not in str(ei.value)
    with pytest.raises(SequenceError, match=r"cannot read depth frames 0\.\.4 \(") as ei:
        read_sequence(p, chunk=5)
    assert "\n" not in str(ei.value)


def test_depth_beyond_the_range_names_the_frame(tmp_path: Path) -> None:
    p = tmp_path / "seq.h5"
    write_sequence(_seq(), p)
    with h5py.File(p, "a") as h5:
        h5["depth"][3, 2, 5] = 1e30
    with pytest.raises(SequenceError, match=r"\(frame 3\): depth has a value beyond 1000 m"):
        read_sequence(p)


def test_a_name_that_is_not_a_file_name_is_refused() -> None:
    for name in ("a/b", "..", "c\\d"):
        with pytest.raises(ValueError, match="file name"):
            dataclasses.replace(_seq(), name=name)
