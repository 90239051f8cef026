"""``posetrack import`` of a TUM RGB-D folder (``depth.txt`` + 16-bit PNGs × 5000) and of
NumPy stacks (``.npy``, ``.npz``): exact depth, frame order, times and rate, and a
one-line error (file, line or frame, what is wrong) with exit 2 and nothing written for
each bad input."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner, Result
from PIL import Image
from posetrack_cli.main import cli

from posetrack.errors import ConfigError
from posetrack.io.depth_import import (
    DepthImportError,
    ImportParams,
    detect_layout,
    import_depth,
    open_depth_stack,
    read_tum_depth_list,
)
from posetrack.io.sequence import read_sequence

H, W = 6, 8
T0 = 1305031102.160407
#: Offsets of the test recording's timestamps: intervals 0.032, 0.034, 0.034, 0.1 s, so
#: the median interval is 0.034 s (29.41 fps) while the mean is 0.05 s (20 fps).
OFFSETS = (0.0, 0.032, 0.066, 0.1, 0.2)
TUM_HEADER = "# depth maps\n# file: 'rgbd_dataset_freiburg1_xyz.bag'\n# timestamp filename\n"


def _png16(path: Path, values: np.ndarray) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.asarray(values, dtype=np.uint16)).save(path)
    return path


def _intrinsics(path: Path, **over: Any) -> Path:
    doc: dict[str, Any] = {"fx": 10.0, "fy": 11.0, "cx": 3.5, "cy": 2.5, "width": W, "height": H}
    doc.update(over)
    path.write_text(json.dumps({k: v for k, v in doc.items() if v is not None}))
    return path


def _depth_mm(n: int) -> list[np.ndarray]:
    """``n`` frames of millimetres (0 = no return), with 1234 mm at pixel (1, 1)."""
    rng = np.random.default_rng(7)
    out = []
    for _ in range(n):
        a = rng.integers(400, 13000, size=(H, W)).astype(np.uint16)
        a[0, 0] = 0
        a[1, 1] = 1234
        out.append(a)
    return out


def _tum(folder: Path, raw: list[np.ndarray], names: list[str] | None = None) -> list[str]:
    """A TUM folder of ``raw`` (TUM units); the stamps as written in depth.txt."""
    names = names or [f"depth/{T0 + d:.6f}.png" for d in OFFSETS[: len(raw)]]
    stamps = [f"{T0 + d:.6f}" for d in OFFSETS[: len(raw)]]
    for name, a in zip(names, raw, strict=True):
        _png16(folder / name, a)
    lines = [f"{s} {n}" for s, n in zip(stamps, names, strict=True)]
    (folder / "depth.txt").write_text(TUM_HEADER + "\n".join(lines) + "\n")
    return stamps


def _run(runner: CliRunner, *args: str) -> Result:
    return runner.invoke(cli, ["import", *args, "-q"])


def _one_line_error(r: Result, out: Path) -> str:
    """The command failed with exit 2, one line on stderr, and left nothing in out's folder."""
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in r.output, r.output
    assert lines[0].startswith("posetrack: error: ")
    assert not out.exists()
    assert [p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}")] == []
    return lines[0].removeprefix("posetrack: error: ")


# --------------------------------------------------------------------------- TUM RGB-D


def test_tum_folder_depth_order_times_and_rate(tmp_path: Path, runner: CliRunner) -> None:
    mm = _depth_mm(5)
    tum_units = [a * 5 for a in mm]  # TUM stores depth x 5000 (1234 mm -> 6170)
    rec = tmp_path / "rgbd_dataset_freiburg1_xyz"
    # listed out of name order: the list's order is the frames' order
    names = [f"depth/{c}.png" for c in "edcba"]
    stamps = _tum(rec, tum_units, names)
    cam = _intrinsics(tmp_path / "tum.json")
    out = tmp_path / "tum.h5"
    r = _run(runner, str(rec), "--intrinsics", str(cam), "--out", str(out))
    assert r.exit_code == 0, r.output
    assert "5 frames 8x6 at 29.41" in r.stdout  # 1 / 0.034 s, to the timestamps' microsecond
    assert "fps (z depth) from a TUM RGB-D depth.txt" in r.stdout
    seq = read_sequence(out)
    assert seq.depth_m is not None and seq.depth_m.dtype == np.float32
    # exactly value / 5000 in float32, frame by frame in the list's order
    np.testing.assert_array_equal(seq.depth_m, (np.stack(tum_units) / 5000.0).astype(np.float32))
    assert seq.depth_m[3, 1, 1] == np.float32(1.234) and seq.depth_m[3, 0, 0] == 0
    np.testing.assert_array_equal(seq.source_frame, [0, 1, 2, 3, 4])
    # frame times are the timestamps from the first; the rate is the median interval's
    np.testing.assert_array_equal(
        seq.frame_times_s, np.array([float(s) for s in stamps]) - float(stamps[0])
    )
    np.testing.assert_allclose(seq.frame_times_s, OFFSETS, atol=1e-6)
    assert seq.camera.fps == pytest.approx(1 / 0.034, rel=1e-4)
    assert seq.name == "rgbd_dataset_freiburg1_xyz" and seq.origin == "imported"
    assert seq.synth_config["layout"] == "tum"
    assert seq.synth_config["depth_units_per_metre"] == 5000.0
    assert seq.synth_config["first_timestamp_s"] == float(stamps[0])
    frames = seq.provenance["frames"]
    assert (frames["count"], frames["first"], frames["last"]) == (5, names[0], names[-1])
    assert sorted(Path(i["path"]).name for i in seq.provenance["inputs"]) == [
        "depth.txt",
        "tum.json",
    ]
    want_bg = np.max(np.stack(tum_units), axis=0) / 5000.0
    np.testing.assert_array_equal(seq.background_m, want_bg.astype(np.float32))


def test_png_folder_and_tum_folder_of_the_same_frames_agree(tmp_path: Path) -> None:
    mm = _depth_mm(3)
    for k, a in enumerate(mm):
        _png16(tmp_path / "png" / f"depth_{k}.png", a)
    _tum(tmp_path / "tum", [a * 5 for a in mm])
    cam = _intrinsics(tmp_path / "cam.json", fps=30)
    import_depth(tmp_path / "png", cam, tmp_path / "png.h5")
    import_depth(tmp_path / "tum", cam, tmp_path / "tum.h5")
    a, b = read_sequence(tmp_path / "png.h5"), read_sequence(tmp_path / "tum.h5")
    assert a.depth_m is not None and b.depth_m is not None
    np.testing.assert_array_equal(a.depth_m, b.depth_m)
    np.testing.assert_array_equal(a.background_m, b.background_m)
    assert a.synth_config["layout"] == "png" and b.synth_config["layout"] == "tum"


def test_depth_scale_and_fps_settings(tmp_path: Path, runner: CliRunner) -> None:
    raw = _depth_mm(3)
    _tum(tmp_path / "t", raw)
    cam = _intrinsics(tmp_path / "cam.json")
    out = tmp_path / "s.h5"
    base = ["--intrinsics", str(cam), "--out", str(out)]
    r = _run(runner, str(tmp_path / "t"), *base, "--depth-scale", "1000", "--fps", "15")
    assert r.exit_code == 0, r.output
    seq = read_sequence(out)
    np.testing.assert_array_equal(seq.depth_m, (np.stack(raw) / 1000.0).astype(np.float32))
    assert seq.camera.fps == 15.0  # the flag beats the timestamps...
    np.testing.assert_allclose(seq.frame_times_s, OFFSETS[:3], atol=1e-6)  # ...not their times
    # the intrinsics' fps beats the timestamps too
    import_depth(tmp_path / "t", _intrinsics(tmp_path / "c25.json", fps=25), out)
    assert read_sequence(out, load_depth=False).camera.fps == 25.0
    # a PNG folder with another scale
    for k, a in enumerate(raw):
        _png16(tmp_path / "p" / f"f{k}.png", a)
    r = _run(runner, str(tmp_path / "p"), *base, "--depth-scale", "5000")
    assert r.exit_code == 0, r.output
    seq = read_sequence(out)
    np.testing.assert_array_equal(seq.depth_m, (np.stack(raw) / 5000.0).astype(np.float32))
    assert seq.camera.fps == 30.0 and seq.synth_config["depth_units_per_metre"] == 5000.0


def test_one_tum_frame_has_the_default_rate_and_markers_name_list_positions(
    tmp_path: Path,
) -> None:
    raw = _depth_mm(3)
    _tum(tmp_path / "t", raw[:1])
    one = import_depth(tmp_path / "t", _intrinsics(tmp_path / "c.json"), tmp_path / "1.h5")
    assert one.camera.fps == 30.0 and one.n_frames == 1
    _tum(tmp_path / "t3", raw)
    csv = tmp_path / "m.csv"
    csv.write_text("frame,marker,x,y,z\n0,A,0.1,0.2,1.5\n2,A,0.1,0.2,1.6\n")
    seq = import_depth(
        tmp_path / "t3", _intrinsics(tmp_path / "c.json"), tmp_path / "3.h5", markers_path=csv
    )
    assert seq.marker_visible is not None and seq.markers_cam is not None
    np.testing.assert_array_equal(seq.marker_visible[:, 0], [True, False, True])
    assert seq.markers_cam[2, 0, 2] == 1.6


def test_tum_list_reader(tmp_path: Path) -> None:
    _png16(tmp_path / "depth" / "a.png", np.zeros((2, 2)))
    _png16(tmp_path / "depth" / "b.png", np.zeros((2, 2)))
    (tmp_path / "depth.txt").write_bytes(
        b"\xef\xbb\xbf# c\r\n\r\n  1.5\tdepth/a.png  \r\n# more\n2.25 depth/b.png"
    )
    frames = read_tum_depth_list(tmp_path)
    assert [(f.line, f.timestamp_s, f.name) for f in frames] == [
        (3, 1.5, "depth/a.png"),
        (5, 2.25, "depth/b.png"),
    ]
    assert frames[1].path == tmp_path / "depth" / "b.png"
    assert detect_layout(tmp_path) == "tum"
    (tmp_path / "depth.txt").unlink()
    assert detect_layout(tmp_path) == "png"


@pytest.mark.parametrize(
    ("lines", "match"),
    [
        (["1.0 depth/a.png extra"], r"depth\.txt:4: expected 'timestamp filename', got 3 fields"),
        (["1.0"], r"depth\.txt:4: expected 'timestamp filename', got 1 fields"),
        (["one depth/a.png"], r"depth\.txt:4: timestamp 'one' is not a number"),
        (["nan depth/a.png"], r"depth\.txt:4: timestamp 'nan' is not a finite number"),
        (["1e300 depth/a.png"], r"depth\.txt:4: timestamp '1e300' is not a finite number"),
        (["1.0 depth/a.png", "2.0 depth/gone.png"], r"depth\.txt:5: depth/gone\.png: no such file"),
        (["1.0 depth"], r"depth\.txt:4: depth: is a folder, not a file"),
        (
            ["2.0 depth/a.png", "1.5 depth/b.png"],
            r"depth\.txt:5: timestamp 1\.5 is not after 2\.0 \(line 4\); the timestamps must",
        ),
        (
            ["2.0 depth/a.png", "", "2.000 depth/b.png"],
            r"depth\.txt:6: timestamp 2\.000 is not after 2\.0 \(line 4\)",
        ),
        (
            ["1.0 depth/a.png", "2.0 ./depth/a.png"],
            r"depth\.txt:5: \./depth/a\.png is listed again \(first on line 4\)",
        ),
        (["# only comments"], r"depth\.txt: lists no depth frames"),
        (
            ["1.0 depth/a.png", "2.0 depth/eight.png"],
            r"depth/eight\.png \(frame 1\): 8-bit grayscale PNG; depth frames must be "
            r"single-channel 16-bit PNGs \(5000 per metre\)",
        ),
        (
            ["1.0 depth/wide.png", "2.0 depth/a.png"],
            r"depth/wide\.png \(frame 0\): frame size 9x6 does not match the intrinsics' 8x6",
        ),
        (
            ["1.0 depth/a.png", "2.0 depth/wide.png"],
            r"depth/wide\.png \(frame 1\): frame size 9x6 differs from 8x6 of depth/a\.png",
        ),
        (["1.0 depth/a.png", "1.0000000001 depth/b.png", "1.0000000002 depth/c.png"], None),
        (
            # increasing, but (9e11 + 1e-4) - (-9e11) rounds to 1.8e12 in float64
            ["-9e11 depth/a.png", "9e11 depth/b.png", "900000000000.0001 depth/c.png"],
            r"depth\.txt:6: timestamp too close to the one before to be told apart",
        ),
        (
            ["1.0 depth/a.png", "2001.0 depth/b.png"],
            r"depth\.txt: the median interval between timestamps, 2000 s, is 0\.0005 frames "
            r"per second, outside \[0\.001, 100000\]",
        ),
    ],
)
def test_tum_errors(tmp_path: Path, runner: CliRunner, lines: list[str], match: str | None) -> None:
    rec = tmp_path / "rec"
    for name in "abc":
        _png16(rec / "depth" / f"{name}.png", np.full((H, W), 5000))
    _png16(rec / "depth" / "wide.png", np.full((H, W + 1), 5000))
    Image.fromarray(np.zeros((H, W), np.uint8)).save(rec / "depth" / "eight.png")
    (rec / "depth.txt").write_text(TUM_HEADER + "\n".join(lines) + "\n")
    out = tmp_path / "out" / "s.h5"
    out.parent.mkdir()
    r = _run(
        runner, str(rec), "--intrinsics", str(_intrinsics(tmp_path / "c.json")), "--out", str(out)
    )
    if match is None:  # timestamps 1e-10 s apart are increasing, and ~1e10 fps
        match = r"depth\.txt: the median interval .* outside \[0\.001, 100000\]"
    msg = _one_line_error(r, out)
    assert re.search(match, msg), msg
    assert msg.startswith(str(rec))


def test_tum_folder_errors_of_its_own(tmp_path: Path, runner: CliRunner) -> None:
    rec = tmp_path / "rec"
    _tum(rec, _depth_mm(2))
    cam = str(_intrinsics(tmp_path / "c.json"))
    out = tmp_path / "o" / "s.h5"
    out.parent.mkdir()
    base = ["--intrinsics", cam, "--out", str(out)]
    msg = _one_line_error(_run(runner, str(rec), *base, "--pattern", "*.PNG"), out)
    assert (
        msg
        == f"{rec}: --pattern is for PNG folders; a TUM RGB-D folder lists its frames in depth.txt"
    )
    msg = _one_line_error(_run(runner, str(rec), *base, "--npy-units", "m"), out)
    assert msg == f"{rec}: --npy-units is for NumPy stacks, and this is a TUM RGB-D folder"
    (rec / "depth.txt").write_bytes(b"1.0 depth/\xff.png\n")
    msg = _one_line_error(_run(runner, str(rec), *base), out)
    assert msg == f"{rec / 'depth.txt'}: not UTF-8 text (invalid start byte at byte 10)"
    (rec / "depth.txt").unlink()
    msg = _one_line_error(_run(runner, str(rec), *base, "--layout", "tum"), out)
    assert msg == (
        f"{rec / 'depth.txt'}: no such file (a TUM RGB-D folder lists its depth frames in "
        "depth.txt)"
    )


# --------------------------------------------------------------------------- NumPy stacks


def test_npy_stack_in_metres_is_taken_exactly(tmp_path: Path, runner: CliRunner) -> None:
    rng = np.random.default_rng(3)
    depth = rng.uniform(0.4, 6.0, size=(4, H, W)).astype(np.float32)
    depth[:, 0, 0] = 0.0
    depth[2, 1, 1] = np.float32(1.234)
    stack = tmp_path / "walk.npy"
    np.save(stack, depth)
    out = tmp_path / "s.h5"
    cam = str(_intrinsics(tmp_path / "c.json", fps=15))
    r = _run(runner, str(stack), "--npy-units", "m", "--intrinsics", cam, "--out", str(out))
    assert r.exit_code == 0, r.output
    assert "4 frames 8x6 at 15 fps (z depth) from a NumPy stack" in r.stdout
    seq = read_sequence(out)
    np.testing.assert_array_equal(seq.depth_m, depth)
    np.testing.assert_array_equal(seq.source_frame, [0, 1, 2, 3])
    np.testing.assert_array_equal(seq.frame_times_s, np.arange(4) / 15.0)
    np.testing.assert_array_equal(seq.background_m, depth.max(axis=0))
    assert seq.name == "walk" and seq.synth_config["layout"] == "npy"
    assert seq.provenance["frames"]["shape"] == [4, H, W]
    assert seq.provenance["frames"]["dtype"] == "float32"
    assert [Path(i["path"]).name for i in seq.provenance["inputs"]] == ["c.json", "walk.npy"]
    # float64 metres become their float32 nearest
    np.save(stack, depth.astype(np.float64) + 1e-9)
    import_depth(stack, cam, out, params=ImportParams(npy_units="m"))
    np.testing.assert_array_equal(
        read_sequence(out).depth_m, (depth.astype(np.float64) + 1e-9).astype(np.float32)
    )


def test_npy_stack_in_millimetres_matches_the_png_folder(tmp_path: Path) -> None:
    mm = _depth_mm(3)
    for k, a in enumerate(mm):
        _png16(tmp_path / "png" / f"depth_{k}.png", a)
    np.save(tmp_path / "mm.npy", np.stack(mm))  # uint16 millimetres
    cam = _intrinsics(tmp_path / "cam.json")
    import_depth(tmp_path / "png", cam, tmp_path / "png.h5")
    import_depth(tmp_path / "mm.npy", cam, tmp_path / "npy.h5", params=ImportParams(npy_units="mm"))
    a, b = read_sequence(tmp_path / "png.h5"), read_sequence(tmp_path / "npy.h5")
    assert b.depth_m is not None
    np.testing.assert_array_equal(b.depth_m, (np.stack(mm) / 1000.0).astype(np.float32))
    np.testing.assert_array_equal(a.depth_m, b.depth_m)
    assert b.depth_m[1, 1, 1] == np.float32(1.234)
    # float millimetres the same
    np.save(tmp_path / "mm.npy", np.stack(mm).astype(np.float64))
    import_depth(tmp_path / "mm.npy", cam, tmp_path / "npy.h5", params=ImportParams(npy_units="mm"))
    np.testing.assert_array_equal(read_sequence(tmp_path / "npy.h5").depth_m, a.depth_m)


def test_npy_is_memory_mapped_and_npz_is_loaded(tmp_path: Path) -> None:
    np.save(tmp_path / "a.npy", np.ones((2, H, W), np.float32))
    arr, key = open_depth_stack(tmp_path / "a.npy")
    assert isinstance(arr, np.memmap) and arr.mode == "r" and key is None
    np.savez(tmp_path / "b.npz", depth=np.ones((2, H, W), np.uint16))
    arr, key = open_depth_stack(tmp_path / "b.npz")
    assert key == "depth" and arr.shape == (2, H, W) and arr.dtype == np.uint16


def test_npz_key(tmp_path: Path, runner: CliRunner) -> None:
    depth = np.full((2, H, W), 1500, np.uint16)
    depth[1] = 2500
    npz = tmp_path / "rec.npz"
    np.savez_compressed(npz, depth=depth, ir=np.zeros((2, H, W), np.uint16))
    out = tmp_path / "o" / "s.h5"
    out.parent.mkdir()
    base = [str(npz), "--npy-units", "mm", "--intrinsics", str(_intrinsics(tmp_path / "c.json"))]
    msg = _one_line_error(_run(runner, *base, "--out", str(out)), out)
    assert msg == f"{npz}: holds 2 arrays (depth, ir); choose one with --npz-key"
    msg = _one_line_error(_run(runner, *base, "--out", str(out), "--npz-key", "rgb"), out)
    assert msg == f"{npz}: holds no array 'rgb' (arrays: depth, ir)"
    r = _run(runner, *base, "--out", str(out), "--npz-key", "depth")
    assert r.exit_code == 0, r.output
    seq = read_sequence(out)
    assert seq.depth_m is not None and seq.depth_m[1, 0, 0] == np.float32(2.5)
    assert seq.synth_config["npz_key"] == "depth" and seq.provenance["frames"]["key"] == "depth"


def test_npy_background_file(tmp_path: Path) -> None:
    np.save(tmp_path / "s.npy", np.full((2, H, W), 1.5, np.float32))
    np.save(tmp_path / "bg.npy", np.full((H, W), 4.25, np.float32))
    cam = _intrinsics(tmp_path / "c.json")
    seq = import_depth(
        tmp_path / "s.npy",
        cam,
        tmp_path / "o.h5",
        background_path=tmp_path / "bg.npy",
        params=ImportParams(npy_units="m"),
    )
    assert np.all(seq.background_m == np.float32(4.25))
    _png16(tmp_path / "bg.png", np.full((H, W), 4250))
    with pytest.raises(DepthImportError, match=r"bg\.png: the background of a NumPy stack must"):
        import_depth(
            tmp_path / "s.npy",
            cam,
            tmp_path / "o2.h5",
            background_path=tmp_path / "bg.png",
            params=ImportParams(npy_units="m"),
        )
    assert not (tmp_path / "o2.h5").exists()


def _nan_at_frame_2() -> np.ndarray:
    a = np.ones((3, H, W), np.float32)
    a[2, 1, 3] = np.nan
    return a


def _negative() -> np.ndarray:
    a = np.ones((3, H, W), np.float64)
    a[1, 4, 2] = -0.5
    return a


def _metres_as_mm() -> np.ndarray:
    a = np.full((2, H, W), 1000, np.uint16)
    a[0, 1, 1] = 1234
    return a


@pytest.mark.parametrize(
    ("array", "units", "match"),
    [
        (np.ones((H, W), np.float32), "m", r"array of shape \(6, 8\): depth stacks are \(frames, "
         r"height, width\); a single frame is a stack of shape \(1, H, W\)"),
        (np.ones((2, 1, H, W), np.float32), "m", r"array of shape \(2, 1, 6, 8\): depth stacks"),
        (np.ones((0, H, W), np.float32), "m", r"the stack holds no frame \(shape \(0, 6, 8\)\)"),
        (np.ones((2, H, W), bool), "m", r"depth of dtype bool is not numeric"),
        (np.ones((2, H, W), np.complex64), "m", r"depth of dtype complex64 is not numeric"),
        (np.ones((2, H - 1, W), np.float32), "m",
         r"frame size 8x5 does not match the intrinsics' 8x6 \(.*c\.json\)$"),
        (np.ones((2, W, H), np.float32), "m",
         r"frame size 6x8 does not match the intrinsics' 8x6 \(.*c\.json\) \(is the stack "
         r"\(F, W, H\)\? it must be \(F, H, W\)\)"),
        (_nan_at_frame_2(), "m",
         r"s\.npy \(frame 2\): depth nan at pixel \(u=3, v=1\) is not a finite number"),
        (_negative(), "m", r"s\.npy \(frame 1\): negative depth -0\.5 m at pixel \(u=2, v=4\)"),
        (_metres_as_mm(), "m",
         r"s\.npy \(frame 0\): depth 1000 m at pixel \(u=0, v=0\) is more than 20 m: is the "
         r"stack in millimetres \(--npy-units mm\)\?"),
        (np.full((2, H, W), 4.5, np.float32), "mm",
         r"s\.npy: the largest depth of the stack is 4\.5 mm: is it in metres \(--npy-units m\)\?"),
        (np.full((2, H, W), 2e6, np.float32), "mm",
         r"s\.npy \(frame 0\): depth 2e\+06 mm at pixel \(u=0, v=0\) is more than 1000 m"),
        (np.ones((2, H, W), np.float32), None,
         r"s\.npy: a NumPy stack needs the units of its values: --npy-units m or mm"),
    ],
)  # fmt: skip
def test_npy_errors(
    tmp_path: Path, runner: CliRunner, array: np.ndarray, units: str | None, match: str
) -> None:
    stack = tmp_path / "s.npy"
    np.save(stack, array)
    out = tmp_path / "o" / "s.h5"
    out.parent.mkdir()
    args = [str(stack), "--intrinsics", str(_intrinsics(tmp_path / "c.json"))]
    args += ["--out", str(out), "--background-frames", "1"]
    r = _run(runner, *args, *(["--npy-units", units] if units else []))
    msg = _one_line_error(r, out)
    assert re.search(match, msg), msg
    assert msg.startswith(str(stack))


def test_npy_files_that_do_not_load(tmp_path: Path, runner: CliRunner) -> None:
    out = tmp_path / "o" / "s.h5"
    out.parent.mkdir()
    cam = str(_intrinsics(tmp_path / "c.json"))

    def error(path: Path, *extra: str) -> str:
        r = _run(
            runner, str(path), "--npy-units", "m", "--intrinsics", cam, "--out", str(out), *extra
        )
        return _one_line_error(r, out)

    text = tmp_path / "t.npy"
    text.write_text("0 1 2\n")
    assert error(text) == f"{text}: not a NumPy .npy or .npz file"
    good = tmp_path / "g.npy"
    np.save(good, np.ones((3, H, W), np.float32))
    cut = tmp_path / "cut.npy"
    cut.write_bytes(good.read_bytes()[:-10])
    assert error(cut).startswith(f"{cut}: unreadable .npy file (")
    pickled = tmp_path / "p.npy"
    np.save(pickled, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    assert error(pickled).startswith(f"{pickled}: unreadable .npy file (")
    assert error(good, "--npz-key", "depth") == (
        f"{good}: a .npy file holds one array; an npz key ('depth') is for .npz files"
    )
    assert error(good, "--depth-scale", "1000") == (
        f"{good}: --depth-scale is for PNG frames; a NumPy stack's units are --npy-units"
    )
    empty = tmp_path / "e.npz"
    np.savez(empty)
    assert error(empty) == f"{empty}: holds no array"
    other = tmp_path / "x.dat"
    np.save(tmp_path / "x.npy", np.ones((1, H, W), np.float32))
    (tmp_path / "x.npy").rename(other)
    msg = error(other)
    assert msg.startswith(f"{other}: not a folder of depth frames nor a .npy/.npz stack")
    msg = error(tmp_path / "o", "--layout", "npy")
    assert msg == f"{tmp_path / 'o'}: a folder, not a .npy/.npz stack"
    # the npy layout reads a stack of another name by its content
    ok = tmp_path / "ok.h5"
    r = _run(runner, str(other), "--layout", "npy", "--npy-units", "m", "--intrinsics", cam,
             "--out", str(ok))  # fmt: skip
    assert r.exit_code == 0, r.output
    assert read_sequence(ok, load_depth=False).name == "x"


def test_import_params_are_checked() -> None:
    with pytest.raises(
        ConfigError, match=r"depth_scale must be a finite number .* at least 65\.535"
    ):
        ImportParams(depth_scale=1.0)
    with pytest.raises(ConfigError, match="layout must be one of png, tum, npy"):
        ImportParams(layout="bag")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="npy_units must be 'm' or 'mm'"):
        ImportParams(npy_units="cm")  # type: ignore[arg-type]
    assert ImportParams(depth_scale=65.535).depth_scale == 65.535
