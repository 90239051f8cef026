"""The layout declarations and the one validator of posetrack's HDF5 files.

Hand-made layouts and files of a few bytes; then the three real layouts against what
their writers write.
"""

from __future__ import annotations

import doctest
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

import posetrack.io.schema as schema
import posetrack.provenance
from posetrack.body.skeleton import N_DOF, BodyShape, default_skeleton
from posetrack.camera import Camera
from posetrack.database.store import DATABASE_LAYOUT, PoseDatabase, write_database
from posetrack.errors import InputFileError, SequenceError
from posetrack.io.result import RESULT_LAYOUT, STAGES, TrackResult, write_result
from posetrack.io.schema import (
    Dim,
    Layout,
    OpenGroup,
    attribute,
    coerce,
    dataset,
    file_error,
    first_bad_value,
    first_true,
    missing_partner,
    shape_problem,
    validate,
    value_error,
)
from posetrack.io.sequence import SEQUENCE_LAYOUT, Sequence, write_sequence

LAYOUT = Layout(
    kind="test-file",
    title="test file",
    schema_version=2,
    dims=(Dim("F", "frames"), Dim("M", "markers", minimum=0), Dim("E", "extrema", minimum=3)),
    open_groups=(OpenGroup("extra", accept=("number",)),),
    fields=(
        attribute("kind", "str"),
        attribute("schema_version", "int"),
        attribute("name", "str"),
        attribute("scale", "float", unit="m"),
        attribute("flag", "bool", required=False, default=False),
        attribute("count", "int", required=False, default=7),
        attribute("config", "JSON object"),
        attribute("names", "JSON list", required=False),
        attribute("note", "str", read=False),
        dataset("a", ("F", 3), "float64"),
        dataset("b", ("F", "M"), "bool", required=False),
        dataset("c", ("M",), "str", together_with="b"),
        dataset("e", ("F", "E"), "float32", accept=("number",), required=False),
        dataset("extra/n", ("F",), "int64", accept=("integer",), required=False),
    ),
)


def _file(path: Path, **changes: Any) -> Path:
    """A valid file of :data:`LAYOUT` (F = 4, M = 2), with ``changes`` (None deletes)."""
    with h5py.File(path, "w") as h5:
        h5.attrs.update(
            {"kind": "test-file", "schema_version": 2, "name": "x", "scale": 1.5,
             "config": '{"k": 1}', "names": '["p"]'}
        )  # fmt: skip
        h5["a"] = np.zeros((4, 3))
        h5["b"] = np.ones((4, 2), dtype=bool)
        h5.create_dataset("c", data=["u", "v"], dtype=h5py.string_dtype("utf-8"))
        h5["extra/n"] = np.arange(4)
        h5["extra/other"] = np.zeros((2, 5), dtype=np.float32)
        for name, value in changes.items():
            target = h5.attrs if name in h5.attrs or not name.startswith("ds:") else h5
            key = name.removeprefix("ds:")
            if key in target:
                del target[key]
            if value is not None:
                target[key] = value
    return path


def _check(path: Path, layout: Layout = LAYOUT) -> schema.CheckedFile:
    with h5py.File(path, "r") as h5:
        return validate(h5, layout, file_error(SequenceError, path))


def _refused(path: Path) -> str:
    with pytest.raises(SequenceError) as ei:
        _check(path)
    msg = str(ei.value)
    assert msg.startswith(f"{path}: ") and "\n" not in msg
    return msg.removeprefix(f"{path}: ")


def test_a_valid_file_reads_typed_values_and_arrays(tmp_path: Path) -> None:
    chk = _check(_file(tmp_path / "f.h5"))
    assert chk.text("name") == "x" and chk.number("scale") == 1.5
    assert chk.flag("flag") is False and chk.integer("count") == 7  # the defaults
    assert chk.json_object("config") == {"k": 1} and chk.json("names") == ["p"]
    assert chk.dims == {"F": 4, "M": 2}
    np.testing.assert_array_equal(chk.array("a"), np.zeros((4, 3)))
    assert chk.array("c").tolist() == ["u", "v"]
    assert chk.get_array("e") is None and not chk.has("e") and chk.has("b")
    assert sorted(chk.group("extra")) == ["n", "other"]
    with pytest.raises(TypeError, match="declared str"):
        chk.number("name")  # a programming error: the layout says otherwise


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"kind": None}, "not a test file (attribute 'kind' missing)"),
        ({"kind": "other"}, "not a test file (attribute 'kind' is 'other')"),
        ({"schema_version": 1}, "schema_version 1 is not supported (this posetrack reads 2)"),
        ({"schema_version": 2.5}, "attribute 'schema_version' is not an integer"),
        ({"name": None}, "missing attribute 'name'"),
        ({"name": 3}, "attribute 'name' is not a string"),
        ({"name": np.bytes_(b"\xff")}, "attribute 'name' is not UTF-8 text"),
        ({"scale": "big"}, "attribute 'scale' is not a number"),
        ({"scale": np.inf}, "attribute 'scale' is not finite"),
        ({"scale": True}, "attribute 'scale' is not a number"),
        ({"flag": 2}, "attribute 'flag' is not a boolean"),
        ({"config": "[1]"}, "attribute 'config' is not a JSON object"),
        ({"config": "{"}, "attribute 'config' is not valid JSON (Expecting"),
        ({"config": "[" * 100_000}, "attribute 'config' is not valid JSON (nested too deeply)"),
        ({"ds:a": None}, "missing dataset 'a'"),
        ({"ds:c": None}, "missing dataset 'c' ('c' and 'b' go together)"),
        ({"ds:b": None}, "missing dataset 'b' ('b' and 'c' go together)"),
        ({"ds:a": np.zeros((4, 2))}, "dataset 'a' has shape (4, 2), expected (F, 3)"),
        ({"ds:a": np.zeros((0, 3))}, "dataset 'a' holds no frames (F = 0)"),
        ({"ds:a": np.zeros((4, 3), np.float32)}, "dataset 'a' has dtype float32, expected float64"),
        ({"ds:b": np.ones((5, 2), bool)}, "dataset 'b' has shape (5, 2), expected (4, M)"),
        ({"ds:c": np.zeros(2)}, "dataset 'c' has dtype float64, expected UTF-8 strings"),
        ({"ds:e": np.zeros((4, 2))}, "dataset 'e' holds 2 extrema (E = 2), at least 3 needed"),
        ({"ds:e": np.zeros((4, 3), bool)}, "dataset 'e' has dtype bool, expected numbers"),
        ({"ds:extra/n": np.zeros(4)}, "dataset 'extra/n' has dtype float64, expected integers"),
        ({"ds:extra/x": np.array(["s"], dtype=object)}, "dataset 'extra/x' has dtype object"),
    ],
)
def test_each_problem_is_one_line_of_the_callers_class(
    tmp_path: Path, changes: dict[str, Any], message: str
) -> None:
    assert _refused(_file(tmp_path / "f.h5", **changes)).startswith(message)


def test_open_groups_and_fields_not_read(tmp_path: Path) -> None:
    p = _file(tmp_path / "f.h5", note=np.zeros(3))  # "note" is never read: any value
    assert _check(p).text("name") == "x"
    p = _file(tmp_path / "g.h5", **{"ds:extra": None, "ds:extra/n": None})
    with h5py.File(p, "a") as h5:
        h5["extra"] = np.zeros(3)
    assert _refused(p) == "'extra' is not a group"


def test_plain_text_and_json_constants(tmp_path: Path) -> None:
    strict = Layout(
        "test-file", "test file", 2, LAYOUT.fields, LAYOUT.dims, LAYOUT.open_groups,
        plain_text=True, json_constants=False,
    )  # fmt: skip
    lenient = _file(tmp_path / "a.h5", name="x\ny", config='{"v": NaN}')
    assert _check(lenient).text("name") == "x\ny"
    assert np.isnan(_check(lenient).json_object("config")["v"])
    with pytest.raises(SequenceError, match="attribute 'name' holds control characters"):
        _check(lenient, strict)
    with pytest.raises(SequenceError, match=r"'config' is not valid JSON \(NaN is not a number"):
        _check(_file(tmp_path / "b.h5", config='{"v": NaN}'), strict)


def test_lazy_datasets_are_checked_but_not_read(tmp_path: Path) -> None:
    p = _file(tmp_path / "f.h5")
    with h5py.File(p, "r") as h5:
        chk = validate(h5, LAYOUT, file_error(SequenceError, p), lazy=("a",))
        assert chk.has("a") and chk.get_array("a") is None and chk.dims["F"] == 4


def test_shape_problem_binds_symbols_once() -> None:
    dims: dict[str, int] = {}
    assert shape_problem("x", (4, 2, 3), ("F", "M", 3), dims, LAYOUT) is None
    assert dims == {"F": 4, "M": 2}
    assert (
        shape_problem("y", (4, 3), ("F", "M"), dims, LAYOUT)
        == "y has shape (4, 3), expected (4, 2)"
    )
    assert shape_problem("z", (4,), ("F", 3), dims, LAYOUT) == "z has shape (4,), expected (4, 3)"
    assert shape_problem("m", (1, 0), ("F", "M"), {}, LAYOUT) is None  # M may be 0


def test_coerce_converts_and_checks_in_memory_arrays() -> None:
    dims = {"F": 2}
    out = coerce(LAYOUT.field("a"), [[1, 2, 3], [4, 5, 6]], dims, LAYOUT, value_error, "T.a")
    assert out.dtype == np.float64 and out.flags.c_contiguous and out.shape == (2, 3)
    with pytest.raises(ValueError, match=r"^T\.a has shape \(3, 3\), expected \(2, 3\)$"):
        coerce(LAYOUT.field("a"), np.zeros((3, 3)), dims, LAYOUT, value_error, "T.a")
    names = coerce(LAYOUT.field("c"), ("p", "q"), dims, LAYOUT, value_error, "T.c")
    assert names.dtype == object and dims["M"] == 2


def test_missing_partner() -> None:
    assert missing_partner({"a", "b", "c"}, LAYOUT) is None
    assert missing_partner({"a"}, LAYOUT) is None
    assert missing_partner({"a", "c"}, LAYOUT) == ("b", "c")


def test_fail_factories() -> None:
    err = file_error(SequenceError, "s.h5")("bad", frame=3)
    assert isinstance(err, SequenceError) and isinstance(err, InputFileError)
    assert str(err) == "s.h5 (frame 3): bad" and err.frame == 3
    assert str(value_error("bad", frame=3)) == "frame 3: bad" and str(value_error("x")) == "x"


def test_first_true_and_first_bad_value() -> None:
    assert first_true(np.zeros((2, 2), bool)) is None
    assert first_true(np.array([[False, False], [False, True]])) == (1, 1)
    a = np.array([[1.0, np.inf], [np.nan, 2e3]])
    assert first_bad_value(a, max_abs=1e3) == schema.BadValue("non-finite", (0, 1))
    assert first_bad_value(np.array([[np.nan, 2e3]]), max_abs=1e3, allow_nan=True) == (
        schema.BadValue("beyond", (0, 1))
    )
    assert first_bad_value(np.array([np.nan]), max_abs=None, allow_nan=True) is None


def test_declarations_are_checked() -> None:
    with pytest.raises(ValueError, match="unknown dataset type 'float16'"):
        dataset("x", ("F",), "float16")
    with pytest.raises(ValueError, match="required, yet"):
        attribute("x", "int", required=True, default=3)
    base = (attribute("kind", "str"), attribute("schema_version", "int"))
    with pytest.raises(ValueError, match="undeclared symbol"):
        Layout("k", "k", 1, (*base, dataset("x", ("Q",), "int64")))
    with pytest.raises(ValueError, match="kind, schema_version first"):
        Layout("k", "k", 1, base[::-1])
    assert dataset("x", ("F",), "int64", together_with="y").required is False


def test_docstring_examples() -> None:
    for module in (schema, posetrack.provenance):
        failed, _ = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
        assert failed == 0, module.__name__


# --------------------------------------------------------------------------- the writers


def _written(path: Path) -> tuple[set[str], set[str]]:
    """The root attributes and the datasets of a file."""
    datasets: set[str] = set()
    with h5py.File(path, "r") as h5:
        h5.visititems(
            lambda name, obj: datasets.add(name) if isinstance(obj, h5py.Dataset) else None
        )
        return set(h5.attrs), datasets


def _declared(layout: Layout) -> tuple[set[str], set[str]]:
    return {f.name for f in layout.attributes}, {f.name for f in layout.datasets}


def test_the_sequence_writer_writes_the_layout(tmp_path: Path) -> None:
    f, m = 3, 2
    cam = Camera(8, 6, 10.0, 11.0, 3.5, 2.5, 30.0, "radial", "tiny")
    seq = Sequence(
        name="s", camera=cam, depth_m=np.ones((f, 6, 8), np.float32),
        background_m=np.full((6, 8), 4.0, np.float32), frame_times_s=np.arange(f) / 30.0,
        source_files=("m.bvh",), source_frame=np.arange(f), body_shape=BodyShape(),
        markers_cam=np.zeros((f, m, 3)), marker_visible=np.ones((f, m), bool),
        marker_vertex=np.array([1, -1]), marker_names=("A", "B"),
        joints_cam=np.zeros((f, 20, 3)), theta=np.zeros((f, N_DOF)),
        camera_rotation=np.eye(3), camera_translation_m=np.zeros(3),
    )  # fmt: skip
    write_sequence(seq, tmp_path / "s.h5")
    assert _written(tmp_path / "s.h5") == _declared(SEQUENCE_LAYOUT)
    with h5py.File(tmp_path / "s.h5", "r") as h5:
        chk = validate(h5, SEQUENCE_LAYOUT, file_error(SequenceError, tmp_path / "s.h5"))
        assert chk.dims == {"F": f, "H": 6, "W": 8, "M": m}


def test_the_database_writer_writes_the_layout(tmp_path: Path) -> None:
    s = 4
    db = PoseDatabase(
        joints_m=np.zeros((s, 20, 3)), features_m=np.zeros((s, 15)), theta=np.zeros((s, N_DOF)),
        source_file=np.array(["a.bvh"] * s), source_frame=np.arange(s),
        select_dist_m=np.linspace(1, 0, s), threshold_m=0.1,
        model_bone_lengths_m=default_skeleton().bone_lengths_m, body_shape=BodyShape(),
        end_effector_vertices=np.arange(5), n_input_poses=s, coverage_m=0.0,
    )  # fmt: skip
    write_database(db, tmp_path / "db.h5")
    assert _written(tmp_path / "db.h5") == _declared(DATABASE_LAYOUT)


def test_the_result_writer_writes_the_layout(tmp_path: Path) -> None:
    f = 3
    res = TrackResult(
        sequence_name="s", sequence_file="s.h5", mode="hybrid", resolution="full",
        theta=np.zeros((f, N_DOF)), joints_cam=np.zeros((f, 20, 3)),
        markers_cam=np.zeros((f, 2, 3)), winner=np.zeros(f, np.int8), vote_m=np.zeros((f, 2)),
        extrema_cam=np.zeros((f, 20, 3)), tracked=np.ones(f, bool),
        timing_ms=np.zeros((f, len(STAGES))),
        extra={"n_points": np.zeros(f, np.int64), "heading_rad": np.zeros(f),
               "cloud_scale": np.ones(f), "localopt_iterations": np.zeros(f, np.int64),
               "feature_index": np.tile(np.arange(5), (f, 1))},
        sequence_sha256="0" * 64,
    )  # fmt: skip
    write_result(res, tmp_path / "r.h5")
    assert _written(tmp_path / "r.h5") == _declared(RESULT_LAYOUT)
