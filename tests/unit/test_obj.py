"""Wavefront OBJ: writing, reading back, and errors that name the line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from posetrack.body.mesh import build_mesh
from posetrack.body.skeleton import default_skeleton
from posetrack.errors import InputFileError, PosetrackError
from posetrack.io.obj import read_obj, write_obj


def test_round_trip_of_the_body_mesh(tmp_path: Path) -> None:
    mesh = build_mesh(default_skeleton())
    out = tmp_path / "body.obj"
    assert write_obj(out, mesh.rest_vertices_m, mesh.faces, comment="rest pose\nsecond line") == out
    v, f = read_obj(out)
    assert v.shape == (mesh.n_vertices, 3) and f.shape == (mesh.n_faces, 3)
    assert f.dtype == np.int32
    np.testing.assert_allclose(v, mesh.rest_vertices_m, atol=5e-7)  # six decimals
    np.testing.assert_array_equal(f, mesh.faces)
    lines = out.read_text().splitlines()
    assert lines[0].startswith("# written by posetrack")
    assert "# rest pose" in lines and "# second line" in lines
    assert sum(line.startswith("v ") for line in lines) == mesh.n_vertices
    faces = [line for line in lines if line.startswith("f ")]
    assert len(faces) == mesh.n_faces
    # 1-based in the file
    assert min(int(t) for line in faces for t in line.split()[1:]) == 1
    assert [p.name for p in tmp_path.iterdir()] == ["body.obj"]  # no temporary file left


def test_hand_written_file_with_quads_negatives_and_extras(tmp_path: Path) -> None:
    text = (
        "# a unit square and a triangle\n"
        "mtllib x.mtl\n"
        "o square\n"
        "v 0 0 0\n"
        "v 1 0 0\n"
        "v 1 1 0 1.0\n"
        "v 0 1 0\n"
        "vt 0 0\n"
        "vn 0 0 1\n"
        "s off\n"
        "f 1/1/1 2/1/1 3/1/1 4/1/1\n"
        "v 0 0 1  # trailing comment\n"
        "f -1 1//1 -4\n"
        "\n"
    )
    p = tmp_path / "hand.obj"
    p.write_text(text)
    v, f = read_obj(p)
    np.testing.assert_array_equal(v[:, 2], [0, 0, 0, 0, 1])
    # the quad becomes the fan (1,2,3), (1,3,4); "-1" is the latest vertex, "-4" the 2nd
    np.testing.assert_array_equal(f, [[0, 1, 2], [0, 2, 3], [4, 0, 1]])


@pytest.mark.parametrize(
    ("body", "line", "what"),
    [
        ("v 0 0 0\nv 1 0\n", 2, "3 coordinates"),
        ("v 0 0 0\nv 1 0 x\n", 2, "bad number"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n", 4, "at least 3"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", 4, "vertex 4"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n", 4, "1-based"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 a/1\n", 4, "bad vertex reference"),
        ("# header\n\nv 0 0 0\nbogus 1 2\n", 4, "unknown OBJ statement"),
        ("v 0 0 nan\n", 1, "non-finite"),
    ],
)
def test_malformed_line_names_its_number(tmp_path: Path, body: str, line: int, what: str) -> None:
    p = tmp_path / "bad.obj"
    p.write_text(body)
    with pytest.raises(InputFileError, match=what) as info:
        read_obj(p)
    assert info.value.line == line
    assert str(info.value).startswith(f"{p}:{line}: ")
    assert isinstance(info.value, PosetrackError)


def test_missing_file_is_an_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputFileError, match="cannot read"):
        read_obj(tmp_path / "nope.obj")


def test_write_rejects_bad_arrays(tmp_path: Path) -> None:
    v = np.zeros((3, 3))
    f = np.array([[0, 1, 2]])
    out = tmp_path / "x.obj"
    with pytest.raises(ValueError, match="vertices"):
        write_obj(out, np.zeros((3, 2)), f)
    with pytest.raises(ValueError, match="faces"):
        write_obj(out, v, np.array([[0.0, 1.0, 2.0]]))
    with pytest.raises(ValueError, match="outside"):
        write_obj(out, v, np.array([[0, 1, 3]]))
    with pytest.raises(ValueError, match="finite"):
        write_obj(out, np.full((3, 3), np.inf), f)
    assert not out.exists()
    # empty mesh is allowed and reads back empty
    write_obj(out, np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int32))
    v2, f2 = read_obj(out)
    assert v2.shape == (0, 3) and f2.shape == (0, 3)
