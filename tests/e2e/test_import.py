"""``posetrack import``: 16-bit PNG frames, intrinsics JSON and marker CSV → sequence file."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image
from posetrack_cli.main import cli

from posetrack.errors import ConfigError, PosetrackError
from posetrack.io.depth_import import (
    DepthImportError,
    ImportParams,
    find_depth_frames,
    import_depth,
    read_depth_png,
    read_intrinsics,
    read_marker_csv,
)
from posetrack.io.sequence import read_sequence

H, W = 6, 8


def _png16(path: Path, values: np.ndarray) -> Path:
    im = Image.fromarray(np.asarray(values, dtype=np.uint16))
    assert im.mode == "I;16"
    im.save(path)
    return path


def _frames(folder: Path, n: int = 3, names: str = "depth_{:d}.png") -> list[np.ndarray]:
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    out = []
    for k in range(n):
        a = rng.integers(500, 4000, size=(H, W)).astype(np.uint16)
        a[0, 0] = 0  # no return
        a[1, 1] = 1234
        _png16(folder / names.format(k + 1), a)
        out.append(a)
    return out


def _intrinsics(path: Path, **over: Any) -> Path:
    doc: dict[str, Any] = {"fx": 10.0, "fy": 11.0, "cx": 3.5, "cy": 2.5, "width": W, "height": H}
    doc.update(over)
    path.write_text(json.dumps({k: v for k, v in doc.items() if v is not None}))
    return path


def test_png_values_are_exact(tmp_path: Path) -> None:
    vals = np.array([[0, 1, 1234, 65535, 32768], [40000, 2, 3, 4, 5]], dtype=np.uint16)
    back = read_depth_png(_png16(tmp_path / "a.png", vals))
    assert back.dtype == np.uint16 and back.shape == (2, 5)
    np.testing.assert_array_equal(back, vals)


def test_millimetres_to_metres_is_correctly_rounded(tmp_path: Path) -> None:
    folder = tmp_path / "f"
    raw = _frames(folder, n=2)
    out = tmp_path / "s.h5"
    import_depth(folder, _intrinsics(tmp_path / "cam.json"), out)
    seq = read_sequence(out)
    assert seq.depth_m is not None and seq.depth_m.dtype == np.float32
    assert seq.depth_m[0, 1, 1] == np.float32(1.234)
    assert seq.depth_m[0, 0, 0] == 0.0
    np.testing.assert_array_equal(seq.depth_m, (np.stack(raw) / 1000.0).astype(np.float32))
    every = np.arange(65536, dtype=np.float64)
    from posetrack.io.depth_import import _to_metres

    np.testing.assert_array_equal(
        _to_metres(every.astype(np.uint16)), (every / 1000.0).astype(np.float32)
    )


def test_frames_are_in_natural_order(tmp_path: Path) -> None:
    for n in (10, 9, 100, 0, 2):
        _png16(tmp_path / f"cam1_depth_{n}.png", np.zeros((2, 2)))
    (tmp_path / "notes.txt").write_text("x")
    frames = find_depth_frames(tmp_path)
    assert [f.number for f in frames] == [0, 2, 9, 10, 100]
    assert frames[0].path.name == "cam1_depth_0.png"
    _png16(tmp_path / "cam1_depth_0009.png", np.zeros((2, 2)))
    with pytest.raises(DepthImportError, match="frame number 9 is also the number of"):
        find_depth_frames(tmp_path)
    other = tmp_path / "o"
    other.mkdir()
    with pytest.raises(DepthImportError, match="no files matching"):
        find_depth_frames(other)
    _png16(other / "background.png", np.zeros((2, 2)))
    with pytest.raises(DepthImportError, match=r"background\.png: file name has no frame number"):
        find_depth_frames(other)


def test_import_with_background_and_markers(tmp_path: Path) -> None:
    folder = tmp_path / "rec"
    raw = _frames(folder, n=3, names="frame_{:04d}.png")
    bg = _png16(tmp_path / "bg.png", np.full((H, W), 4500))
    csv = tmp_path / "markers.csv"
    csv.write_text(
        "# exported by a mocap tool\n"
        "frame,marker,x,y,z,visible,vertex\n"
        "1,LFHD,0.1,-0.2,2.5,1,17\n"
        "1,RFHD,0.2,-0.2,2.5,1,-1\n"
        "\n"
        "2,LFHD,0.1,-0.1,2.4,1,17\n"
        "3,LFHD,,,,0,17\n"
    )
    out = tmp_path / "seq.h5"
    calls: list[tuple[str, int, int]] = []
    header = import_depth(
        folder,
        _intrinsics(tmp_path / "cam.json", fps=15, depth_kind="radial"),
        out,
        background_path=bg,
        markers_path=csv,
        params=ImportParams(name="lab"),
        command="posetrack import rec",
        progress=lambda s, d, t: calls.append((s, d, t)),
    )
    assert calls[-1] == ("import depth frames", 3, 3) and len(calls) == 3
    seq = read_sequence(out)
    assert header.n_frames == seq.n_frames == 3 and header.depth_m is None
    assert seq.name == "lab" and seq.origin == "imported"
    assert seq.camera.fps == 15 and seq.camera.depth_kind == "radial"
    assert (seq.camera.fx, seq.camera.fy, seq.camera.cx, seq.camera.cy) == (10, 11, 3.5, 2.5)
    np.testing.assert_array_equal(seq.source_frame, [1, 2, 3])
    np.testing.assert_allclose(seq.frame_times_s, [0, 1 / 15, 2 / 15])
    assert np.all(seq.background_m == np.float32(4.5))
    assert seq.depth_m is not None
    np.testing.assert_array_equal(seq.depth_m[2], raw[2].astype(np.float32) / np.float32(1000))
    assert seq.has_ground_truth and seq.marker_names == ("LFHD", "RFHD")
    assert seq.markers_cam is not None and seq.marker_visible is not None
    np.testing.assert_array_equal(seq.marker_vertex, [17, -1])
    np.testing.assert_array_equal(seq.markers_cam[0, 1], [0.2, -0.2, 2.5])
    np.testing.assert_array_equal(seq.marker_visible, [[True, True], [True, False], [False, False]])
    assert np.isnan(seq.markers_cam[2]).all()
    assert seq.joints_cam is None and seq.theta is None and seq.camera_rotation is None
    prov = seq.provenance
    assert prov["command"] == "posetrack import rec"
    assert prov["frames"]["count"] == 3 and prov["frames"]["first"] == "frame_0001.png"
    assert sorted(Path(i["path"]).name for i in prov["inputs"]) == [
        "bg.png",
        "cam.json",
        "markers.csv",
    ]
    assert seq.synth_config["background"] == {"method": "file", "file": str(bg)}


def test_background_is_the_maximum_of_the_first_frames(tmp_path: Path) -> None:
    folder = tmp_path / "rec"
    raw = _frames(folder, n=4)
    out = tmp_path / "seq.h5"
    import_depth(
        folder, _intrinsics(tmp_path / "c.json"), out, params=ImportParams(background_frames=2)
    )
    seq = read_sequence(out, load_depth=False)
    want = np.maximum(raw[0], raw[1]).astype(np.float32) / np.float32(1000)
    np.testing.assert_array_equal(seq.background_m, want)
    assert seq.synth_config["background"]["frames"] == 2
    assert not seq.has_ground_truth and seq.name == "rec" and seq.camera.fps == 30.0


def test_intrinsics_keys(tmp_path: Path) -> None:
    rs = tmp_path / "rs.json"
    rs.write_text(
        json.dumps(
            {
                "intrinsics": {
                    "width": W,
                    "height": H,
                    "ppx": 3.25,
                    "ppy": 2.75,
                    "fx": 9.0,
                    "fy": 9.5,
                    "model": "brown_conrady",
                    "coeffs": [0, 0, 0, 0, 0],
                },
                "fps": 60,
            }
        )
    )
    cam = read_intrinsics(rs)
    assert (cam.cx, cam.cy, cam.fps, cam.depth_kind) == (3.25, 2.75, 60.0, "z")
    cam = read_intrinsics(rs, fps=25.0, depth_kind="radial")
    assert (cam.fps, cam.depth_kind) == (25.0, "radial")


@pytest.mark.parametrize(
    ("over", "match"),
    [
        ({"fy": None, "cy": None}, "missing key 'fy', 'cy'"),
        ({"focal": 3}, "unknown key 'focal'"),
        ({"fx": "ten"}, "'fx' must be a finite number"),
        ({"width": 8.5}, "'width' must be an integer"),
        ({"fx": -1.0}, "focal lengths must be > 0"),
        ({"depth_kind": "disparity"}, "depth_kind must be 'radial' or 'z'"),
        ({"ppx": 3.0}, "key 'cx' is given twice"),
    ],
)
def test_intrinsics_errors(tmp_path: Path, over: dict[str, Any], match: str) -> None:
    p = _intrinsics(tmp_path / "cam.json", **over)
    with pytest.raises(DepthImportError, match=match) as ei:
        read_intrinsics(p)
    assert str(ei.value).startswith(f"{p}: ")


def test_intrinsics_not_json(tmp_path: Path) -> None:
    p = tmp_path / "cam.json"
    p.write_text("fx = 10")
    with pytest.raises(DepthImportError, match=r"cam\.json:1: not valid JSON"):
        read_intrinsics(p)


def test_png_errors(tmp_path: Path) -> None:
    eight = tmp_path / "eight.png"
    Image.fromarray(np.zeros((H, W), np.uint8)).save(eight)
    with pytest.raises(DepthImportError, match=r"eight\.png: 8-bit grayscale PNG; depth frames"):
        read_depth_png(eight)
    rgb = tmp_path / "rgb.png"
    Image.fromarray(np.zeros((H, W, 3), np.uint8)).save(rgb)
    with pytest.raises(DepthImportError, match="8-bit RGB PNG"):
        read_depth_png(rgb)
    text = tmp_path / "text.png"
    text.write_text("hello")
    with pytest.raises(DepthImportError, match=r"text\.png: not a PNG file"):
        read_depth_png(text)
    good = _png16(tmp_path / "good.png", np.arange(H * W).reshape(H, W))
    cut = tmp_path / "cut.png"
    data = good.read_bytes()
    for keep in (len(data) - 20, len(data) // 2, 40):
        cut.write_bytes(data[:keep])
        with pytest.raises(DepthImportError, match=r"cut\.png: unreadable PNG") as ei:
            read_depth_png(cut)
        assert "\n" not in str(ei.value)
    # damaged image data with an intact end
    bad = bytearray(data)
    bad[45:60] = bytes(15)
    cut.write_bytes(bytes(bad))
    with pytest.raises(DepthImportError, match=r"cut\.png: unreadable PNG"):
        read_depth_png(cut)


def _import_error(tmp_path: Path, **kw: Any) -> str:
    with pytest.raises(DepthImportError) as ei:
        import_depth(tmp_path / "rec", _intrinsics(tmp_path / "cam.json"), tmp_path / "s.h5", **kw)
    assert not (tmp_path / "s.h5").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".s.h5")] == []
    msg = str(ei.value)
    assert "\n" not in msg
    return msg


def test_folder_errors(tmp_path: Path) -> None:
    rec = tmp_path / "rec"
    _frames(rec, n=3)
    _png16(rec / "depth_9.png", np.zeros((H, W + 1)))
    msg = _import_error(tmp_path)
    assert "depth_9.png: frame size 9x6 differs from 8x6 of depth_1.png" in msg
    _png16(rec / "depth_9.png", np.zeros((H, W)))
    Image.fromarray(np.zeros((H, W), np.uint8)).save(rec / "depth_10.png")
    assert "depth_10.png: 8-bit grayscale PNG" in _import_error(tmp_path)
    (rec / "depth_10.png").unlink()
    _png16(tmp_path / "bg.png", np.zeros((H + 1, W)))
    msg = _import_error(tmp_path, background_path=tmp_path / "bg.png")
    assert "bg.png: frame size 8x7 does not match the intrinsics' 8x6" in msg


def test_frame_size_must_match_intrinsics(tmp_path: Path) -> None:
    _frames(tmp_path / "rec", n=2)
    with pytest.raises(DepthImportError, match=r"depth_1\.png: frame size 8x6 does not match"):
        import_depth(
            tmp_path / "rec", _intrinsics(tmp_path / "c.json", width=16), tmp_path / "s.h5"
        )


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("frame,marker,x,y,z\n1,A,0,0,zero\n", r"m.csv:2: z 'zero' is not a number"),
        ("frame,marker,x,y,z\n1,A,0,0,1\n7,A,0,0,1\n", r"m.csv:3: frame 7 is not among"),
        ("frame,marker,x,y\n", r"m.csv:1: header lacks column\(s\) z"),
        ("frame,marker,x,y,z,w\n", r"m.csv:1: unknown column 'w'"),
        ("frame,marker,x,y,z\n1,A,0,0,1\n\n1,A,0,0,2\n", r"m.csv:4: marker 'A' in frame 1 again"),
        ("frame,marker,x,y,z\n1,A,0,0\n", r"m.csv:2: 4 fields, expected 5"),
        (
            "frame,marker,x,y,z,vertex\n1,A,0,0,1,3\n2,A,0,0,1,4\n",
            r"m.csv:3: marker 'A' has vertex",
        ),
        ("frame,marker,x,y,z,visible\n1,A,0,0,1,maybe\n", r"m.csv:2: visible 'maybe'"),
        ("frame,marker,x,y,z\n1,A,,0,1\n", r"m.csv:2: x '' is not a number"),
        ("frame,marker,x,y,z\none,A,0,0,1\n", r"m.csv:2: frame 'one' is not an integer"),
        ("frame,marker,x,y,z\n1,A,nan,0,1\n", r"m.csv:2: a visible marker needs finite"),
        ("frame,marker,x,y,z\n", r"m.csv: no marker rows"),
        ("", r"m.csv: empty file"),
    ],
)
def test_marker_csv_errors(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "m.csv"
    p.write_text(text)
    with pytest.raises(DepthImportError, match=match):
        read_marker_csv(p, [1, 2, 3])


def test_marker_csv_column_order_and_defaults(tmp_path: Path) -> None:
    p = tmp_path / "m.csv"
    p.write_text("Marker, Frame, Z, Y, X\nA,2,3.0,2.0,1.0\n")
    track = read_marker_csv(p, [1, 2])
    np.testing.assert_array_equal(track.positions_cam[1, 0], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(track.visible, [[False], [True]])
    assert track.vertex.tolist() == [-1] and track.names == ("A",)


def test_errors_are_posetrack_errors() -> None:
    assert issubclass(DepthImportError, PosetrackError)


def test_cli_import(runner: CliRunner, tmp_path: Path) -> None:
    rec = tmp_path / "rec"
    _frames(rec, n=3)
    cam = _intrinsics(tmp_path / "cam.json")
    out = tmp_path / "seq.h5"
    args = ["import", str(rec), "--intrinsics", str(cam), "--out", str(out), "--fps", "25"]
    r = runner.invoke(cli, [*args, "--name", "lab", "-q"])
    assert r.exit_code == 0, r.output
    assert "wrote" in r.output and "3 frames 8x6 at 25 fps (z depth)" in r.output
    assert "no ground truth" in r.output
    seq = read_sequence(out)
    assert seq.name == "lab" and seq.camera.fps == 25
    assert seq.provenance["command"].startswith("posetrack import ")
    assert "--fps 25" in seq.provenance["command"]
    first = out.read_bytes()
    r = runner.invoke(cli, [*args, "--name", "lab", "-q"])
    assert r.exit_code == 0, r.output
    assert out.read_bytes() == first  # same inputs, same command: same bytes
    r = runner.invoke(cli, [*args, "--depth-kind", "radial", "--background-frames", "1"])
    assert r.exit_code == 0, r.output
    assert read_sequence(out, load_depth=False).camera.depth_kind == "radial"


def test_cli_import_error_is_one_line(runner: CliRunner, tmp_path: Path) -> None:
    rec = tmp_path / "rec"
    _frames(rec, n=2)
    Image.fromarray(np.zeros((H, W), np.uint8)).save(rec / "depth_3.png")
    out = tmp_path / "seq.h5"
    r = runner.invoke(
        cli,
        [
            "import",
            str(rec),
            "--intrinsics",
            str(_intrinsics(tmp_path / "c.json")),
            "--out",
            str(out),
        ],
    )
    assert r.exit_code == 2
    lines = [line for line in r.output.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in r.output, r.output
    assert lines[0].startswith("posetrack: error: ") and "depth_3.png: 8-bit" in lines[0]
    assert not out.exists()


# --------------------------------------------------------------------------- fuzz finds
@pytest.mark.parametrize(
    ("text", "match"),
    [
        # an integer beyond the float range was an OverflowError (a traceback)
        ('"fps": 1' + "0" * 400, r"'fps' must be a finite number, got 1000"),
        # a frame rate whose frame times overflow was a RuntimeWarning in the import
        ('"fps": 1e-320', r"camera fps = 9\.99989e-321 is outside"),
        ('"fps": 1e300', r"camera fps = 1e\+300 is outside"),
        ('"fx": 1e-320', r"camera fx = 9\.99989e-321 px is outside"),
        ('"cx": -1e308', r"camera cx = -1e\+308 px is more than the image size"),
        ('"width": 1e9', r"camera size 1000000000x6 is larger than"),
        # JSON keeps the last of two equal keys without a word
        ('"fx": 12.0', r"key 'fx' is given twice"),
        ('"depth_kind": 3', r"'depth_kind' must be \"z\" or \"radial\", got 3"),
    ],
)
def test_intrinsics_values_out_of_range(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "cam.json"
    base = {"fx": 10.0, "fy": 11.0, "cx": 3.5, "cy": 2.5, "width": W, "height": H}
    key = text.split('"')[1]
    if "twice" not in match:
        base.pop(key, None)
    p.write_text(json.dumps(base)[:-1] + ", " + text + "}")
    with pytest.raises(DepthImportError, match=match) as ei:
        read_intrinsics(p)
    assert str(ei.value).startswith(f"{p}: ") and "\n" not in str(ei.value)


def test_intrinsics_not_utf8_and_deeply_nested(tmp_path: Path) -> None:
    p = tmp_path / "cam.json"
    p.write_bytes(b'{"fx": 1\xe9}')
    with pytest.raises(DepthImportError, match=r"cam\.json: not UTF-8 text \(.* at byte 8\)"):
        read_intrinsics(p)
    p.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(DepthImportError, match="nested too deeply"):
        read_intrinsics(p)


def test_png_header_methods_are_checked(tmp_path: Path) -> None:
    import struct
    import zlib

    data = bytearray(_png16(tmp_path / "a.png", np.ones((H, W))).read_bytes())
    for offset, value, words in ((26, 1, "compression 1"), (28, 9, "interlace 9")):
        bad = bytearray(data)
        bad[offset] = value
        bad[29:33] = struct.pack(">I", zlib.crc32(bytes(bad[12:29])))  # a valid CRC
        p = tmp_path / "b.png"
        p.write_bytes(bytes(bad))
        with pytest.raises(DepthImportError, match=words):
            read_depth_png(p)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("frame,marker,x,y,z\n1,A,0,0,1e308\n", r"m.csv:2: z 1e308 is out of range"),
        ("frame,marker,x,y,z\n1_0,A,0,0,1\n", r"m.csv:2: frame '1_0' is not an integer"),
        ("frame,marker,x,y,z\n1,A,0,\u0661,1\n", r"m.csv:2: y '\u0661' is not a number"),
        (
            "frame,marker,x,y,z,vertex\n1,A,0,0,1," + "9" * 30 + "\n",
            r"m.csv:2: vertex '9999.*' has more than 18 digits",
        ),
        ("frame,marker,x,y,z,vertex\n1,A,0,0,1,5000\n", r"m.csv:2: vertex 5000 is not a vertex"),
        # lines are counted at "\n" only, as an editor counts them
        ("frame,marker,x,y,z\n1,A,0,0,1\x1c\n2,A,0,0,zero\n", r"m.csv:3: z 'zero' is not"),
    ],
)
def test_marker_csv_values(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "m.csv"
    p.write_text(text)
    with pytest.raises(DepthImportError, match=match) as ei:
        read_marker_csv(p, [1, 2, 3])
    assert "\n" not in str(ei.value)


def test_sequence_name_must_be_a_file_name() -> None:
    with pytest.raises(ConfigError, match="not a file name"):
        ImportParams(name="../elsewhere")
