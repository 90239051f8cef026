"""Malformed motion-capture files: the right exception, line, frame and message."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_mocap_bvh import _MB, _MB_ENDS, write_bvh, write_cmu_asf, write_zero_amc

from posetrack.errors import MocapFormatError, PosetrackError, SkeletonMapError
from posetrack.mocap import read_source
from posetrack.mocap.amc import read_amc
from posetrack.mocap.asf import AsfSkeleton, read_asf
from posetrack.mocap.bvh import read_bvh

DATA = Path(__file__).resolve().parents[1] / "data"
BAD = DATA / "bad"
MOCAP = DATA / "mocap"


@pytest.fixture(scope="module")
def chain() -> AsfSkeleton:
    return read_asf(MOCAP / "chain.asf")


# (file, line, frame, words the message must contain)
AMC_CASES = [
    ("amc_truncated.amc", 9, 2, ["'root' has 5 values", "6 values", "truncated"]),
    ("amc_truncated_frame.amc", 8, 2, ["lacks bone(s) b2", "truncated"]),
    ("amc_missing_bone.amc", 4, 1, ["frame 1 lacks bone(s) b1"]),
    ("amc_unknown_bone.amc", 8, 1, ["unknown bone 'b9'", "chain.asf"]),
    ("amc_wrong_count.amc", 10, 2, ["'b1' has 2 values", "1 dof (rz)"]),
    ("amc_not_number.amc", 6, 1, ["'abc' is not a number"]),
    ("amc_nan.amc", 10, 2, ["'nan' is not a finite number"]),
    ("amc_nan_crlf.amc", 10, 2, ["'nan' is not a finite number"]),
    ("amc_inf.amc", 7, 1, ["'-inf' is not a finite number"]),
    ("amc_other_skeleton.amc", 7, 1, ["'b2' has 3 values", "the ASF gives it 1 dof (rx)"]),
    ("amc_nodof_bone.amc", 8, 1, ["'b3' has no dof in the ASF"]),
    ("amc_frame_order.amc", 8, 1, ["frame numbers must increase"]),
]


@pytest.mark.parametrize(("name", "line", "frame", "words"), AMC_CASES)
def test_bad_amc(chain: AsfSkeleton, name: str, line: int, frame: int, words: list[str]) -> None:
    path = BAD / name
    with pytest.raises(MocapFormatError) as ei:
        read_amc(path, chain)
    e = ei.value
    assert e.line == line
    assert e.frame == frame
    assert e.path == str(path)
    for w in words:
        assert w in e.reason
    text = str(e)
    assert text.startswith(f"{path}:{line} (frame {frame}): ")
    assert "\n" not in text


ASF_CASES = [
    ("asf_undefined_bone.asf", 44, ["hierarchy names an undefined bone 'b4'"]),
    ("asf_bad_number.asf", 20, ["length", "'1.O' is not a number"]),
    ("asf_nan.asf", 19, ["direction", "'nan' is not a finite number"]),
    ("asf_truncated.asf", 30, ["ends inside a bone block", "truncated"]),
]


@pytest.mark.parametrize(("name", "line", "words"), ASF_CASES)
def test_bad_asf(name: str, line: int, words: list[str]) -> None:
    path = BAD / name
    with pytest.raises(MocapFormatError) as ei:
        read_asf(path)
    e = ei.value
    assert e.line == line
    assert e.frame is None
    for w in words:
        assert w in e.reason
    assert str(e).startswith(f"{path}:{line}: ")


BVH_CASES = [
    ("bvh_unbalanced.bvh", 24, None, ["unbalanced braces", "not closed before MOTION", "'r'"]),
    ("bvh_extra_brace.bvh", 25, None, ["unbalanced braces", "closes nothing"]),
    ("bvh_truncated.bvh", 26, None, ["'Frames: 3'", "only 2 frame lines", "truncated"]),
    ("bvh_truncated_crlf.bvh", 26, None, ["'Frames: 3'", "only 2 frame lines"]),
    ("bvh_wrong_count.bvh", 29, 2, ["11 values", "12 channels"]),
    ("bvh_not_number.bvh", 28, 1, ["'x' is not a number"]),
    ("bvh_nan.bvh", 29, 2, ["'nan' is not a finite number"]),
    ("bvh_inf.bvh", 28, 1, ["'inf' is not a finite number"]),
    ("bvh_bad_channel.bvh", 9, None, ["'Wrotation' is not a channel name"]),
    ("bvh_bad_offset.bvh", 8, None, ["OFFSET of a", "'nan' is not a finite number"]),
]


@pytest.mark.parametrize(("name", "line", "frame", "words"), BVH_CASES)
def test_bad_bvh(name: str, line: int, frame: int | None, words: list[str]) -> None:
    path = BAD / name
    with pytest.raises(MocapFormatError) as ei:
        read_bvh(path)
    e = ei.value
    assert e.line == line
    assert e.frame == frame
    for w in words:
        assert w in e.reason
    # read_source reports the same
    with pytest.raises(MocapFormatError) as ei2:
        read_source(path)
    assert ei2.value.line == line


def test_every_bad_file_is_tested() -> None:
    tested = {c[0] for c in AMC_CASES} | {c[0] for c in ASF_CASES} | {c[0] for c in BVH_CASES}
    ours = {p.name for p in BAD.iterdir() if p.name.split("_")[0] in ("amc", "asf", "bvh")}
    assert ours == tested


def test_bvh_header_errors(tmp_path: Path) -> None:
    good = (MOCAP / "tiny.bvh").read_text()
    cases = [
        (good.replace("HIERARCHY", "HIERARCH"), 1, "does not start with HIERARCHY"),
        (good.replace("MOTION", "MOTIONS"), 29, "no MOTION section"),
        (good.replace("Frames: 2", "Frames: two"), 26, "not a frame count"),
        (good.replace("Frame Time: 0.1", "Frame Time: 0"), 27, "must be positive"),
        (good.replace("Frame Time: 0.1", "FrameTime 0.1"), 27, "expected 'Frame Time: ...'"),
        (good.replace("JOINT b", "JOINT a"), 15, "defined twice"),
        (good.replace("CHANNELS 3 Xrotation", "CHANNELS x Xrotation"), 18, "not a channel count"),
        (good + "0 0 0 0 0 0 0 0 0 0 0 0\n", 30, "more frame lines"),
        (good.replace("\t\tOFFSET 1 0 0\n", ""), 8, "expected 'OFFSET'"),
    ]
    for k, (text, line, words) in enumerate(cases):
        p = tmp_path / f"h{k}.bvh"
        p.write_text(text)
        with pytest.raises(MocapFormatError) as ei:
            read_bvh(p)
        assert ei.value.line == line, (k, str(ei.value))
        assert words in ei.value.reason, (k, str(ei.value))


def test_asf_other_errors(tmp_path: Path) -> None:
    good = (MOCAP / "chain.asf").read_text()
    cases = [
        (good.replace("angle deg", "angle grad"), 7, "'deg' or 'rad'"),
        (good.replace("length 0.0254", "length 0"), 6, "must be positive"),
        (good.replace("name b2", "name b1"), 27, "defined twice"),
        (good.replace("    dof rz\n", "    dof rz tx\n"), 22, "not supported"),
        (
            good.replace("limits (-180.0 180.0)", "limits (-180.0 180.0) (0 1)"),
            24,
            "2 limits for 1 dof",
        ),
        (good.replace("limits (-180.0 180.0)", "limits (180.0 -180.0)"), 23, "is above upper"),
        (good.replace("axis 0 0 0 XYZ", "axis 0 0 0 XYY", 1), 21, "permutation of XYZ"),
        (good.replace("     direction 0 1 0\n", ""), 39, "has no 'direction'"),
        (good.replace("    root b1 b3\n", "    root b1\n"), 36, "'b3' is not in the :hierarchy"),
        (good.replace("    b1 b2\n", "    b1 b2\n    b3 b2\n"), 45, "two parents"),
        (good.replace("     id 2\n", "     colour red\n"), 26, "unknown bone field"),
        (good.split(":hierarchy")[0], 40, "no :hierarchy"),
    ]
    for k, (text, line, words) in enumerate(cases):
        p = tmp_path / f"a{k}.asf"
        p.write_text(text)
        with pytest.raises(MocapFormatError) as ei:
            read_asf(p)
        assert ei.value.line == line, (k, str(ei.value))
        assert words in ei.value.reason, (k, str(ei.value))


def test_amc_other_errors(tmp_path: Path, chain: AsfSkeleton) -> None:
    good = (MOCAP / "chain.amc").read_text()
    cases = [
        (good.replace("1\nroot", "root", 1), 4, "before the first frame number"),
        (good.replace("b2 0\n", "b2 0\nb2 0\n"), 8, "appears twice"),
        (good.replace("\n2\n", "\n2.5\n"), 8, "expected a frame number alone"),
        (good.replace("\n2\n", "\n:SAMPLES\n"), 8, "after the first frame"),
        (":FULLY-SPECIFIED\n:DEGREES\n", 2, "no frames"),
    ]
    for k, (text, line, words) in enumerate(cases):
        p = tmp_path / f"m{k}.amc"
        p.write_text(text)
        with pytest.raises(MocapFormatError) as ei:
            read_amc(p, chain)
        assert ei.value.line == line, (k, str(ei.value))
        assert words in ei.value.reason, (k, str(ei.value))


# --------------------------------------------------------------------------- mapping errors
def test_asf_missing_bone_is_a_map_error(tmp_path: Path) -> None:
    asf = write_cmu_asf(tmp_path / "07.asf", drop="lfingers")
    amc = write_zero_amc(tmp_path / "07_01.amc", asf)
    with pytest.raises(SkeletonMapError) as ei:
        read_source(amc)
    assert ei.value.path == str(asf)
    assert "bone 'lfingers' is missing" in ei.value.reason
    assert "left_hand" in ei.value.reason


def test_asf_unknown_bone_is_a_map_error(tmp_path: Path) -> None:
    asf = write_cmu_asf(tmp_path / "07.asf", extra="tail")
    amc = write_zero_amc(tmp_path / "07_01.amc", asf)
    with pytest.raises(SkeletonMapError) as ei:
        read_source(amc)
    assert "unknown bone 'tail'" in ei.value.reason
    assert ei.value.line is not None
    lines = asf.read_text().splitlines()
    assert lines[ei.value.line - 1].split() == ["name", "tail"]


def test_amc_with_a_chain_asf_is_a_map_error() -> None:
    with pytest.raises(SkeletonMapError, match="unknown bone 'b1' for flavour cmu-asf"):
        read_source(MOCAP / "chain.amc", asf_path=MOCAP / "chain.asf")


def test_bvh_missing_joint(tmp_path: Path) -> None:
    joints = [j for j in _MB if j[0] != "LFingers"]
    ends = dict(_MB_ENDS)
    ends["LeftFingerBase"] = ends.pop("LFingers")
    p = write_bvh(tmp_path / "m.bvh", joints, ends)
    with pytest.raises(SkeletonMapError) as ei:
        read_source(p)
    assert "joint 'LFingers' is missing" in ei.value.reason
    assert "bvh-cmu-motionbuilder" in ei.value.reason


def test_bvh_unknown_joint(tmp_path: Path) -> None:
    joints = [*_MB, ("Tail", "Hips", (0.0, -1.0, -1.0))]
    p = write_bvh(tmp_path / "u.bvh", joints, {**_MB_ENDS, "Tail": (0, 0, -1)})
    with pytest.raises(SkeletonMapError) as ei:
        read_source(p)
    assert "unknown joint 'Tail'" in ei.value.reason
    assert ei.value.line is not None
    assert p.read_text().splitlines()[ei.value.line - 1].split() == ["JOINT", "Tail"]


def test_bvh_missing_end_site(tmp_path: Path) -> None:
    ends = {k: v for k, v in _MB_ENDS.items() if k != "Head"}
    p = write_bvh(tmp_path / "e.bvh", _MB, ends)
    with pytest.raises(SkeletonMapError) as ei:
        read_source(p)
    assert "'Head' has 0 End Sites" in ei.value.reason
    assert "head" in ei.value.reason


# --------------------------------------------------------------------------- fuzzing
_JUNK = st.sampled_from(
    ["nan", "x", "", "1e999", "-", "root", "b9", "3", "{", "}", "JOINT", "End", ":", "(", "inf",
     "0", "\u00b2", "-0", "1_0", "Frames:", "MOTION", "begin", "end", "CHANNELS", "OFFSET"]
)  # fmt: skip


@st.composite
def mutations(draw: st.DrawFn, lines: list[str]) -> str:
    out = list(lines)
    for _ in range(draw(st.integers(1, 3))):
        if not out:
            break
        k = draw(st.integers(0, len(out) - 1))
        op = draw(st.sampled_from(["delete", "duplicate", "token", "cut"]))
        if op == "delete":
            del out[k]
        elif op == "duplicate":
            out.insert(k, out[k])
        elif op == "token":
            toks = out[k].split() or [""]
            toks[draw(st.integers(0, len(toks) - 1))] = draw(_JUNK)
            out[k] = " ".join(toks)
        else:
            out = out[: k + 1]
            out[k] = out[k][: draw(st.integers(0, len(out[k])))]
    sep = draw(st.sampled_from(["\n", "\r\n"]))
    return sep.join(out)


def _fuzz(tmp: Path, name: str, text: str, chain: AsfSkeleton) -> None:
    p = tmp / name
    p.write_bytes(text.encode())
    try:
        if name.endswith(".amc"):
            read_amc(p, chain)
        elif name.endswith(".asf"):
            read_asf(p)
        else:
            read_bvh(p)
    except PosetrackError as e:
        assert isinstance(e, MocapFormatError)
        assert e.line is not None or "units_m" in str(e)
        assert "\n" not in str(e)


_SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@_SETTINGS
@given(text=mutations((MOCAP / "chain.amc").read_text().splitlines()))
def test_fuzz_amc(tmp_path_factory: pytest.TempPathFactory, chain: AsfSkeleton, text: str) -> None:
    """Damaged AMC files raise MocapFormatError with a line, never a bare error."""
    _fuzz(tmp_path_factory.mktemp("f"), "x.amc", text, chain)


@_SETTINGS
@given(text=mutations((MOCAP / "chain.asf").read_text().splitlines()))
def test_fuzz_asf(tmp_path_factory: pytest.TempPathFactory, chain: AsfSkeleton, text: str) -> None:
    _fuzz(tmp_path_factory.mktemp("f"), "x.asf", text, chain)


@_SETTINGS
@given(text=mutations((MOCAP / "tiny.bvh").read_text().splitlines()))
def test_fuzz_bvh(tmp_path_factory: pytest.TempPathFactory, chain: AsfSkeleton, text: str) -> None:
    _fuzz(tmp_path_factory.mktemp("f"), "x.bvh", text, chain)


# --------------------------------------------------------------------------- issue 9
def test_bvh_without_frames_is_one_line(tmp_path: Path) -> None:
    """``Frames: 0`` is refused at its line (it used to fail in the θ fit, a traceback)."""
    head = (MOCAP / "tiny.bvh").read_text().split("Frames:")[0]
    p = tmp_path / "zero.bvh"
    p.write_text(head + "Frames: 0\nFrame Time: 0.1\n")
    with pytest.raises(MocapFormatError) as ei:
        read_bvh(p)
    assert ei.value.line == 26 and "'Frames: 0'" in ei.value.reason
    assert "\n" not in str(ei.value)


def test_one_frame_bvh_is_a_motion_of_one_frame(tmp_path: Path) -> None:
    n_ch = 6 + 3 * (len(_MB) - 1)
    # a leading-T-pose flavour whose only frame is the zero pose: kept, not dropped
    p = write_bvh(tmp_path / "one.bvh", _MB, _MB_ENDS, frames=[[0.0] * n_ch])
    s = read_source(p)
    assert s.n_frames == 1 and s.frame_numbers.tolist() == [1]


@pytest.mark.parametrize("suffix", [".bvh", ".amc", ".asf"])
def test_bytes_that_are_not_utf8_name_line_and_column(
    tmp_path: Path, chain: AsfSkeleton, suffix: str
) -> None:
    src = {".bvh": "tiny.bvh", ".amc": "chain.amc", ".asf": "chain.asf"}[suffix]
    lines = (MOCAP / src).read_bytes().split(b"\n")
    lines[4] = lines[4][:3] + b"\xe9" + lines[4][3:]  # Latin-1 e-acute
    p = tmp_path / f"x{suffix}"
    p.write_bytes(b"\n".join(lines))
    with pytest.raises(MocapFormatError) as ei:
        if suffix == ".amc":
            read_amc(p, chain)
        elif suffix == ".asf":
            read_asf(p)
        else:
            read_bvh(p)
    assert ei.value.line == 5
    assert ei.value.reason == "not UTF-8 text: byte 0xe9 at column 4"


def test_utf8_byte_order_mark_is_skipped(tmp_path: Path) -> None:
    p = tmp_path / "bom.bvh"
    p.write_bytes(b"\xef\xbb\xbf" + (MOCAP / "tiny.bvh").read_bytes())
    np.testing.assert_array_equal(read_bvh(p).motion, read_bvh(MOCAP / "tiny.bvh").motion)


@pytest.mark.parametrize("token", ["1_0", "\u0661", "\uff11"])
def test_numbers_python_reads_but_a_file_does_not_hold(
    tmp_path: Path, chain: AsfSkeleton, token: str
) -> None:
    """``float`` reads ``1_0`` as 10 and non-ASCII digits as digits; a motion file holds
    neither."""
    bvh = (MOCAP / "tiny.bvh").read_text().splitlines()
    bvh[28] = bvh[28].replace("1 2 3", f"1 {token} 3", 1)
    p = tmp_path / "n.bvh"
    p.write_text("\n".join(bvh) + "\n", encoding="utf-8")
    with pytest.raises(MocapFormatError, match="is not a number") as ei:
        read_bvh(p)
    assert (ei.value.line, ei.value.frame) == (29, 2)
    amc = (MOCAP / "chain.amc").read_text().replace("b1 90", f"b1 {token}")
    q = tmp_path / "n.amc"
    q.write_text(amc, encoding="utf-8")
    with pytest.raises(MocapFormatError, match="is not a number"):
        read_amc(q, chain)
    asf = (MOCAP / "chain.asf").read_text().replace("length 2", f"length {token}")
    r = tmp_path / "n.asf"
    r.write_text(asf, encoding="utf-8")
    with pytest.raises(MocapFormatError, match="is not a number"):
        read_asf(r)


def test_hierarchy_values_and_frame_time_are_bounded(tmp_path: Path) -> None:
    good = (MOCAP / "tiny.bvh").read_text()
    cases = [
        (good.replace("OFFSET 1 0 0", "OFFSET 1e300 0 0"), 8, "out of range"),
        (good.replace("Frame Time: 0.1", "Frame Time: 1e-320"), 27, "is outside"),
        (good.replace("Frame Time: 0.1", "Frame Time: 1e9"), 27, "is outside"),
    ]
    for k, (text, line, words) in enumerate(cases):
        p = tmp_path / f"b{k}.bvh"
        p.write_text(text)
        with pytest.raises(MocapFormatError) as ei:
            read_bvh(p)
        assert ei.value.line == line and words in ei.value.reason, (k, str(ei.value))
    asf = (MOCAP / "chain.asf").read_text()
    for k, (old, new, line) in enumerate(
        [
            ("  length 0.0254\n", "  length 1e-300\n", 6),
            ("direction 1 0 0", "direction 1e308 0 0", 19),
        ]
    ):
        p = tmp_path / f"a{k}.asf"
        p.write_text(asf.replace(old, new, 1))
        with pytest.raises(MocapFormatError) as ei:
            read_asf(p)
        assert ei.value.line == line, str(ei.value)
    # motion values are read as written, however large (the AMC round trip is exact)
    big = good.replace("1 2 3 90", "1 2 3 1e300")
    p = tmp_path / "big.bvh"
    p.write_text(big)
    assert read_bvh(p).motion[1, 3] == 1e300


def test_huge_translation_names_the_frame(tmp_path: Path) -> None:
    """A finite root translation that overflows the kinematics is refused by frame."""
    n_ch = 6 + 3 * (len(_MB) - 1)
    frames = [[0.0] * n_ch, [1.0] * n_ch, [1e305, 0.0, 0.0] + [1.0] * (n_ch - 3)]
    p = write_bvh(tmp_path / "far.bvh", _MB, _MB_ENDS, frames=frames)
    with pytest.raises(MocapFormatError) as ei:
        read_source(p)
    assert ei.value.frame == 3 and ei.value.line == p.read_text().count("\n")
    assert "beyond 10000 m" in ei.value.reason


def test_zero_length_bone_names_the_asf_line(tmp_path: Path) -> None:
    from posetrack.mocap.load import load_motion

    asf = write_cmu_asf(tmp_path / "07.asf")
    amc = write_zero_amc(tmp_path / "07_01.amc", asf)
    lines = asf.read_text().splitlines()
    k = lines.index("     name lfemur")
    assert lines[k + 2].startswith("     length")
    lines[k + 2] = "     length 0"
    asf.write_text("\n".join(lines) + "\n")
    with pytest.raises(MocapFormatError) as ei:
        load_motion(amc)
    e = ei.value
    assert e.path == str(asf) and e.line == k + 1
    assert "segment left_hip-left_knee" in e.reason and "0 mm" in e.reason


def test_degenerate_hips_name_the_frame(tmp_path: Path) -> None:
    """Hips that coincide leave the θ fit without a frame: NaN, refused by frame."""
    from posetrack.body.skeleton import default_skeleton
    from posetrack.mocap.bvh_write import write_bvh as write_posetrack_bvh
    from posetrack.mocap.load import load_motion
    from posetrack.mocap.procedural import ProceduralParams, procedural_motion

    p = tmp_path / "walk.bvh"
    write_posetrack_bvh(p, procedural_motion("walk", ProceduralParams(seconds=0.05)),
                        default_skeleton(), 120.0)  # fmt: skip
    lines = p.read_text().splitlines()
    left = lines.index("  JOINT left_hip") + 2
    right = lines.index("  JOINT right_hip") + 2
    lines[right] = lines[left]
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(MocapFormatError) as ei:
        load_motion(p)
    assert ei.value.frame == 1 and "cannot be fitted" in ei.value.reason


@pytest.mark.parametrize("command", ["model", "build-db", "synth"])
def test_cli_bvh_without_frames_is_one_line(tmp_path: Path, command: str) -> None:
    """Issue 9, point 10: ``Frames: 0`` was a 44-line traceback and RuntimeWarnings."""
    from click.testing import CliRunner
    from posetrack_cli.main import cli

    from posetrack.body.skeleton import default_skeleton
    from posetrack.mocap.bvh_write import bvh_text
    from posetrack.mocap.procedural import ProceduralParams, procedural_motion

    theta = procedural_motion("walk", ProceduralParams(seconds=0.05))
    head = bvh_text(theta, default_skeleton(), 120.0).split("Frames:")[0]
    p = tmp_path / "zero.bvh"
    p.write_text(head + "Frames: 0\nFrame Time: 0.0083333\n")
    out = tmp_path / "out"
    args = {
        "model": ["--motion", str(p), "--out", str(out / "m.obj")],
        "build-db": [str(p), "--out", str(out / "db.h5"), "-q"],
        "synth": [str(p), "--out", str(out), "-q"],
    }[command]
    result = CliRunner().invoke(cli, [command, *args])
    assert result.exit_code == 2, result.output
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert lines == [f"posetrack: error: {p}:{head.count(chr(10)) + 1}: 'Frames: 0': the file "
                     "holds no motion (at least one frame)"], result.stderr  # fmt: skip
    assert not out.exists() or not any(out.iterdir())
