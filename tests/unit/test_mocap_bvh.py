"""BVH parsing and forward kinematics, joint maps and :func:`read_source`, on small files."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from posetrack.body.skeleton import JOINT_INDEX, JOINT_NAMES
from posetrack.errors import MocapFormatError, SkeletonMapError
from posetrack.mocap import SourceMotion, read_source
from posetrack.mocap.bvh import (
    bvh_forward_kinematics,
    bvh_rest_pose,
    is_tpose_frame,
    read_bvh,
)
from posetrack.mocap.jointmaps import FLAVOURS, detect_bvh_flavour

MOCAP = Path(__file__).resolve().parents[1] / "data" / "mocap"


# --------------------------------------------------------------------------- parsing
def test_bvh_structure() -> None:
    b = read_bvh(MOCAP / "tiny.bvh")
    assert b.joint_names == ("r", "a", "b")
    assert [j.parent for j in b.joints] == [-1, 0, 0]
    assert b.joints[0].channels == (
        "Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation",
    )  # fmt: skip
    assert b.joints[2].channels == ("Xrotation", "Yrotation", "Zrotation")
    assert [j.first_column for j in b.joints] == [0, 6, 9]
    assert [e.parent for e in b.end_sites] == [1, 2]
    np.testing.assert_array_equal(b.joints[0].offset, [5, 5, 5])
    assert b.n_frames == 2
    assert b.n_channels == 12
    assert b.frame_time == 0.1
    assert b.first_frame_line == 28
    assert b.joints[1].line == 6


def test_bvh_fk_golden() -> None:
    """Positions of the two test frames, worked out by hand (units: 1 m per unit).

    Frame 1: all channels zero.  The root position channels *replace* its OFFSET (5 5 5),
    so the root is at the origin; a = (1, 0, 0), its End Site (1, 1, 0); b = (0, -1, 0),
    its End Site (1, -1, 0).

    Frame 2: root at (1, 2, 3), ``Zrotation Yrotation Xrotation`` = 90 0 0, G_r = Rz90.
    a = root + Rz90 (1,0,0) = (1, 3, 3); a's channels (Z Y X) = 90 0 90, R_a = Rz90 Rx90,
    End Site = a + Rz90 Rz90 Rx90 (0,1,0) = a + Rz180 (0,0,1) = (1, 3, 4).
    b = root + Rz90 (0,-1,0) = (2, 2, 3); b's channels are listed X Y Z = 90 0 90, so
    R_b = Rx90 Rz90; End Site = b + Rz90 Rx90 Rz90 (1,0,0) = b + Rz90 Rx90 (0,1,0)
    = b + Rz90 (0,0,1) = (2, 2, 4).  (The other order would put it at (1, 2, 3).)
    """
    b = read_bvh(MOCAP / "tiny.bvh")
    pose = bvh_forward_kinematics(b, 1.0)
    np.testing.assert_allclose(
        pose.joints_m, [[[0, 0, 0], [1, 0, 0], [0, -1, 0]], [[1, 2, 3], [1, 3, 3], [2, 2, 3]]],
        atol=1e-12,
    )  # fmt: skip
    np.testing.assert_allclose(
        pose.end_sites_m, [[[1, 1, 0], [1, -1, 0]], [[1, 3, 4], [2, 2, 4]]], atol=1e-12
    )
    np.testing.assert_allclose(pose.end_site("b"), pose.end_sites_m[:, 1])
    # the other reading of the root OFFSET adds it to the channels
    alt = bvh_forward_kinematics(b, 1.0, add_root_offset=True)
    np.testing.assert_allclose(alt.joints_m[:, 0], [[5, 5, 5], [6, 7, 8]])
    # units and frame selection
    cm = bvh_forward_kinematics(b, 0.01, frames=slice(1, None))
    np.testing.assert_allclose(cm.joints_m[0], pose.joints_m[1] * 0.01, atol=1e-14)


def test_bvh_matches_scipy_reference() -> None:
    b = read_bvh(MOCAP / "tiny.bvh")
    rng = np.random.default_rng(0)
    motion = rng.uniform(-180, 180, size=(5, b.n_channels))
    pose = bvh_forward_kinematics(b, 1.0, motion=motion)
    for t in range(5):
        g_r = Rotation.from_euler("ZYX", motion[t, 3:6], degrees=True).as_matrix()
        g_a = g_r @ Rotation.from_euler("ZYX", motion[t, 6:9], degrees=True).as_matrix()
        g_b = g_r @ Rotation.from_euler("XYZ", motion[t, 9:12], degrees=True).as_matrix()
        root = motion[t, :3]
        np.testing.assert_allclose(pose.joints_m[t, 0], root, atol=1e-9)
        np.testing.assert_allclose(pose.joint("a")[t], root + g_r @ [1, 0, 0], atol=1e-9)
        np.testing.assert_allclose(
            pose.end_site("a")[t], root + g_r @ [1, 0, 0] + g_a @ [0, 1, 0], atol=1e-9
        )
        np.testing.assert_allclose(
            pose.end_site("b")[t], root + g_r @ [0, -1, 0] + g_b @ [1, 0, 0], atol=1e-9
        )


def test_bvh_crlf_and_exponents() -> None:
    assert b"\r\n" in (MOCAP / "tiny_crlf.bvh").read_bytes()
    a = read_bvh(MOCAP / "tiny.bvh")
    c = read_bvh(MOCAP / "tiny_crlf.bvh")
    assert c.joint_names == a.joint_names
    assert c.motion[0, 3] == -1.68967e-15
    assert c.motion[0, 11] == 3.64024e-15
    np.testing.assert_allclose(c.motion, a.motion, atol=1e-14)


def test_bvh_rest_pose() -> None:
    b = read_bvh(MOCAP / "tiny.bvh")
    rest = bvh_rest_pose(b, 2.0)
    np.testing.assert_allclose(rest.joints_m[0], [[0, 0, 0], [2, 0, 0], [0, -2, 0]])
    np.testing.assert_allclose(rest.end_sites_m[0], [[2, 2, 0], [2, -2, 0]])


def test_tpose_rule() -> None:
    b = read_bvh(MOCAP / "tiny.bvh")
    assert is_tpose_frame(b, 0)  # all zero
    assert not is_tpose_frame(b, 1)
    assert not is_tpose_frame(b, 5)


# --------------------------------------------------------------------------- properties
_val = st.floats(-1e6, 1e6, allow_nan=False, width=64)


@settings(max_examples=50, deadline=None)
@given(
    rows=st.lists(st.lists(_val, min_size=12, max_size=12), min_size=1, max_size=6),
    crlf=st.booleans(),
)
def test_bvh_round_trip(
    tmp_path_factory: pytest.TempPathFactory, rows: list[list[float]], crlf: bool
) -> None:
    """The parser returns exactly the values written."""
    head = (MOCAP / "tiny.bvh").read_text().split("MOTION")[0]
    body = [f"Frames: {len(rows)}", "Frame Time: 0.0083333"]
    body += [" ".join(repr(v) for v in r) for r in rows]
    text = head + "MOTION\n" + "\n".join(body) + "\n"
    if crlf:
        text = text.replace("\n", "\r\n")
    p = tmp_path_factory.mktemp("bvh") / "r.bvh"
    p.write_bytes(text.encode())
    b = read_bvh(p)
    np.testing.assert_array_equal(b.motion, np.array(rows))
    assert b.frame_time == 0.0083333


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 8))
def test_bvh_zero_pose_is_offsets(
    tmp_path_factory: pytest.TempPathFactory, seed: int, n: int
) -> None:
    """With all rotations zero, every joint is its parent plus its OFFSET."""
    rnd = random.Random(seed)
    parents = [-1] + [rnd.randrange(k) for k in range(1, n)]
    offsets = [[rnd.uniform(-10, 10) for _ in range(3)] for _ in range(n)]
    orders = [
        "Zrotation Yrotation Xrotation",
        "Zrotation Xrotation Yrotation",
        "Xrotation Yrotation Zrotation",
    ]

    def block(k: int, depth: int) -> list[str]:
        ind = "  " * depth
        kw = "ROOT" if k == 0 else "JOINT"
        ch = "6 Xposition Yposition Zposition " if k == 0 else "3 "
        out = [
            f"{ind}{kw} j{k}",
            f"{ind}{{",
            f"{ind}  OFFSET {' '.join(repr(v) for v in offsets[k])}",
        ]
        out.append(f"{ind}  CHANNELS {ch}{rnd.choice(orders)}")
        kids = [c for c in range(n) if parents[c] == k]
        for c in kids:
            out += block(c, depth + 1)
        if not kids:
            out += [f"{ind}  End Site", f"{ind}  {{", f"{ind}    OFFSET 0 0 1", f"{ind}  }}"]
        out.append(f"{ind}}}")
        return out

    n_ch = 6 + 3 * (n - 1)
    root_pos = [rnd.uniform(-100, 100) for _ in range(3)]
    lines = ["HIERARCHY", *block(0, 0), "MOTION", "Frames: 1", "Frame Time: 0.01"]
    lines.append(" ".join(repr(v) for v in root_pos + [0.0] * (n_ch - 3)))
    p = tmp_path_factory.mktemp("bvhz") / "z.bvh"
    p.write_text("\n".join(lines) + "\n")
    b = read_bvh(p)
    pose = bvh_forward_kinematics(b, 0.5)
    # joints are written depth first, so file order differs from index order: use names
    for j in b.joints:
        k = int(j.name[1:])
        want = (
            np.array(root_pos) * 0.5
            if k == 0
            else pose.joint(f"j{parents[k]}")[0] + np.array(offsets[k]) * 0.5
        )
        np.testing.assert_allclose(pose.joint(j.name)[0], want, atol=1e-9)
    rest = bvh_rest_pose(b, 0.5)
    np.testing.assert_allclose(rest.joints_m[0], pose.joints_m[0] - pose.joints_m[0, 0], atol=1e-9)


# --------------------------------------------------------------------------- joint maps
def test_flavour_maps_are_complete() -> None:
    for name, m in FLAVOURS.items():
        assert m.flavour == name
        assert len(m.points) == len(JOINT_NAMES)
        assert m.required <= m.known | {m.root}


def test_detect_flavour() -> None:
    mb = ["Hips", *sorted(FLAVOURS["bvh-cmu-motionbuilder"].known - {"Hips"})]
    assert detect_bvh_flavour(mb, "x.bvh").flavour == "bvh-cmu-motionbuilder"
    assert (
        detect_bvh_flavour(
            [
                "root",
                "lfemur",
                "ltibia",
                "lfoot",
                "ltoes",
                "lowerback",
                "upperback",
                "thorax",
                "lowerneck",
                "head",
                "lhumerus",
                "lradius",
                "lhand",
                "lfingers",
                "rfemur",
                "rtibia",
                "rfoot",
                "rtoes",
                "rhumerus",
                "rradius",
                "rhand",
                "rfingers",
            ],
            "x.bvh",
        ).flavour
        == "bvh-asf-names"
    )
    assert detect_bvh_flavour(sorted(FLAVOURS["bvh-daz"].known), "x.bvh").flavour == "bvh-daz"
    with pytest.raises(SkeletonMapError) as ei:
        detect_bvh_flavour(["r", "a", "b"], "x.bvh")
    msg = str(ei.value)
    assert "match no known BVH flavour" in msg
    assert "LeftFingerBase" in msg and "lThigh" in msg and "upperback" in msg


# --------------------------------------------------------------------------- read_source
_CMU_DIRECTIONS = {
    # bone: (direction, length in ASF units, axis, dof) -- a plain CMU-like skeleton
    "lhipjoint": ((0.6, -0.7, 0.3), 2.4, (0, 0, 0), ""),
    "lfemur": ((0.34202, -0.939693, 0), 7.0, (0, 0, 20), "rx ry rz"),
    "ltibia": ((0.34202, -0.939693, 0), 7.5, (0, 0, 20), "rx"),
    "lfoot": ((0.07, -0.18, 0.98), 2.3, (-90, 0, 20), "rx rz"),
    "ltoes": ((0, 0, 1), 1.2, (-90, 0, 20), "rx"),
    "lowerback": ((0, 1, 0), 2.0, (0, 0, 0), "rx ry rz"),
    "upperback": ((0, 1, 0), 2.0, (0, 0, 0), "rx ry rz"),
    "thorax": ((0, 1, 0), 2.0, (0, 0, 0), "rx ry rz"),
    "lowerneck": ((0, 1, 0), 1.7, (0, 0, 0), "rx ry rz"),
    "upperneck": ((0, 1, 0), 1.7, (0, 0, 0), "rx ry rz"),
    "head": ((0, 1, 0), 1.7, (0, 0, 0), "rx ry rz"),
    "lclavicle": ((0.94, 0.33, -0.09), 3.5, (0, 0, 0), "ry rz"),
    "lhumerus": ((1, 0, 0), 5.0, (180, -30, -90), "rx ry rz"),
    "lradius": ((1, 0, 0), 3.5, (180, -30, -90), "rx"),
    "lwrist": ((1, 0, 0), 1.7, (0, 90, 90), "ry"),
    "lhand": ((1, 0, 0), 0.7, (0, 90, 90), "rx rz"),
    "lfingers": ((1, 0, 0), 0.6, (0, 90, 90), "rx"),
    "lthumb": ((0.707107, 0, 0.707107), 0.8, (-90, 45, 0), "rx rz"),
}
_CMU_HIERARCHY = [
    "root lhipjoint rhipjoint lowerback",
    "lhipjoint lfemur", "lfemur ltibia", "ltibia lfoot", "lfoot ltoes",
    "rhipjoint rfemur", "rfemur rtibia", "rtibia rfoot", "rfoot rtoes",
    "lowerback upperback", "upperback thorax", "thorax lowerneck lclavicle rclavicle",
    "lowerneck upperneck", "upperneck head",
    "lclavicle lhumerus", "lhumerus lradius", "lradius lwrist", "lwrist lhand lthumb",
    "lhand lfingers",
    "rclavicle rhumerus", "rhumerus rradius", "rradius rwrist", "rwrist rhand rthumb",
    "rhand rfingers",
]  # fmt: skip


def _cmu_bones() -> dict[
    str, tuple[tuple[float, float, float], float, tuple[float, float, float], str]
]:
    bones = {}
    for name, (d, ln, ax, dof) in _CMU_DIRECTIONS.items():
        bones[name] = (d, ln, ax, dof)
        if name[0] == "l" and name != "lowerback" and name != "lowerneck":
            bones["r" + name[1:]] = ((-d[0], d[1], d[2]), ln, (ax[0], -ax[1], -ax[2]), dof)
    return bones


def write_cmu_asf(path: Path, *, drop: str = "", extra: str = "", length: str = "0.45") -> Path:
    """A CMU-like 30-bone ASF (optionally without one bone or with an extra one)."""
    lines = [":version 1.10", ":name VICON", ":units", "  mass 1.0", f"  length {length}",
             "  angle deg", ":root", "   order TX TY TZ RX RY RZ", "   axis XYZ",
             "   position 0 0 0", "   orientation 0 0 0", ":bonedata"]  # fmt: skip
    bones = _cmu_bones()
    if extra:
        bones[extra] = ((0, 0, -1), 1.0, (0, 0, 0), "")
    for k, (name, (d, ln, ax, dof)) in enumerate(bones.items()):
        if name == drop:
            continue
        lines += ["  begin", f"     id {k + 1}", f"     name {name}",
                  f"     direction {d[0]} {d[1]} {d[2]}", f"     length {ln}",
                  f"     axis {ax[0]} {ax[1]} {ax[2]} XYZ"]  # fmt: skip
        if dof:
            lines.append(f"    dof {dof}")
        lines.append("  end")
    lines += [":hierarchy", "  begin"]
    for h in _CMU_HIERARCHY:
        toks = [t for t in h.split() if t != drop]
        if drop and toks[0] != h.split()[0]:
            continue
        if len(toks) > 1:
            lines.append("    " + " ".join(toks))
    if extra:
        lines.append(f"    root {extra}")
    lines.append("  end")
    path.write_text("\n".join(lines) + "\n")
    return path


def write_zero_amc(path: Path, asf: Path, n_frames: int = 3) -> Path:
    from posetrack.mocap.asf import read_asf

    sk = read_asf(asf)
    lines = ["#!OML:ASF D:\\somewhere\\else.asf", ":FULLY-SPECIFIED", ":DEGREES"]
    for f in range(1, n_frames + 1):
        lines.append(str(f))
        lines.append(f"root {f} 17 {-f} 0 0 0")
        lines += [f"{b.name} " + " ".join(["0"] * len(b.dof)) for b in sk.bones if b.dof]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_read_source_amc(tmp_path: Path) -> None:
    asf = write_cmu_asf(tmp_path / "07.asf")
    amc = write_zero_amc(tmp_path / "07_02.amc", asf)
    s = read_source(amc)
    assert isinstance(s, SourceMotion)
    assert s.flavour == "cmu-asf"
    assert s.skeleton_path == asf
    assert s.path == amc
    assert s.fps == 120.0
    assert s.n_frames == 3
    np.testing.assert_array_equal(s.frame_numbers, [1, 2, 3])
    assert s.joints_m.shape == (3, 20, 3)
    assert s.rest_joints_m.shape == (20, 3)
    u = 0.0254 / 0.45
    # zero angles: every frame is the rest pose moved by the root translation
    for f in range(3):
        np.testing.assert_allclose(
            s.joints_m[f] - s.rest_joints_m,
            np.broadcast_to(np.array([f + 1, 17, -(f + 1)]) * u, (20, 3)),
            atol=1e-12,
        )
    r = s.rest_joints_m
    # hand-checkable points: pelvis is the mean of the two hip joints, spine 2 units up
    np.testing.assert_allclose(
        r[JOINT_INDEX["left_hip"]],
        np.array([0.6, -0.7, 0.3]) / np.linalg.norm([0.6, -0.7, 0.3]) * 2.4 * u,
        atol=1e-12,
    )
    np.testing.assert_allclose(
        r[JOINT_INDEX["pelvis"]],
        [0.0, r[JOINT_INDEX["left_hip"], 1], r[JOINT_INDEX["left_hip"], 2]],
        atol=1e-12,
    )
    np.testing.assert_allclose(r[JOINT_INDEX["spine"]], [0, 2 * u, 0], atol=1e-12)
    np.testing.assert_allclose(r[JOINT_INDEX["head"]], [0, 11.1 * u, 0], atol=1e-12)
    assert r[JOINT_INDEX["left_hand"], 0] > 0 > r[JOINT_INDEX["right_hand"], 0]
    # units override
    s2 = read_source(amc, units_m=1.0)
    np.testing.assert_allclose(s2.rest_joints_m, s.rest_joints_m / u, atol=1e-9)


def test_read_source_finds_asf(tmp_path: Path) -> None:
    # the subject's ASF, whatever the #!OML:ASF header says
    asf = write_cmu_asf(tmp_path / "07.asf")
    write_cmu_asf(tmp_path / "other.asf")
    amc = write_zero_amc(tmp_path / "07_02.amc", asf)
    assert read_source(amc).skeleton_path == asf
    # explicit asf_path wins
    assert read_source(amc, asf_path=tmp_path / "other.asf").skeleton_path == tmp_path / "other.asf"
    # else the only ASF in the folder
    d = tmp_path / "only"
    d.mkdir()
    only = write_cmu_asf(d / "skeleton.asf")
    amc2 = write_zero_amc(d / "walk.amc", only)
    assert read_source(amc2).skeleton_path == only
    # none
    e = tmp_path / "none"
    e.mkdir()
    amc3 = write_zero_amc(e / "05_01.amc", asf)
    with pytest.raises(MocapFormatError, match="no ASF skeleton"):
        read_source(amc3)
    # several, none named after the subject
    write_cmu_asf(d / "second.asf")
    with pytest.raises(MocapFormatError, match="give asf_path"):
        read_source(amc2)


def test_read_source_refuses(tmp_path: Path) -> None:
    asf = write_cmu_asf(tmp_path / "07.asf")
    with pytest.raises(MocapFormatError, match="an ASF holds no motion") as ei:
        read_source(asf)
    assert ei.value.path == str(asf)
    (tmp_path / "x.c3d").write_text("")
    with pytest.raises(MocapFormatError, match="unknown motion file type"):
        read_source(tmp_path / "x.c3d")
    with pytest.raises(MocapFormatError, match="no such file"):
        read_source(tmp_path / "missing.bvh")
    with pytest.raises(MocapFormatError, match="units_m"):
        read_source(tmp_path / "missing.bvh", units_m=-1.0)


# a MotionBuilder-flavoured BVH: (name, parent, offset); End Sites on the listed joints
_MB = [
    ("Hips", None, (0, 0, 0)),
    ("LHipJoint", "Hips", (0, 0, 0)), ("LeftUpLeg", "LHipJoint", (1.4, -1.8, 0.8)),
    ("LeftLeg", "LeftUpLeg", (2.4, -6.7, 0)), ("LeftFoot", "LeftLeg", (2.6, -7.0, 0)),
    ("LeftToeBase", "LeftFoot", (0.2, -0.4, 2.3)),
    ("RHipJoint", "Hips", (0, 0, 0)), ("RightUpLeg", "RHipJoint", (-1.3, -1.8, 0.8)),
    ("RightLeg", "RightUpLeg", (-2.5, -7.0, 0)), ("RightFoot", "RightLeg", (-2.6, -7.1, 0)),
    ("RightToeBase", "RightFoot", (-0.2, -0.5, 2.4)),
    ("LowerBack", "Hips", (0, 0, 0)), ("Spine", "LowerBack", (0, 2, -0.2)),
    ("Spine1", "Spine", (0, 2, 0)), ("Neck", "Spine1", (0, 0, 0)), ("Neck1", "Neck", (0, 1.7, 0.2)),
    ("Head", "Neck1", (0.1, 1.8, -0.1)),
    ("LeftShoulder", "Spine1", (0, 0, 0)), ("LeftArm", "LeftShoulder", (3.4, 1.2, -0.3)),
    ("LeftForeArm", "LeftArm", (5, 0, 0)), ("LeftHand", "LeftForeArm", (3.5, 0, 0)),
    ("LeftFingerBase", "LeftHand", (0, 0, 0)), ("LFingers", "LeftFingerBase", (0.7, 0, 0)),
    ("LThumb", "LeftHand", (0, 0, 0)),
    ("RightShoulder", "Spine1", (0, 0, 0)), ("RightArm", "RightShoulder", (-3.1, 1.4, -0.4)),
    ("RightForeArm", "RightArm", (-5.2, 0, 0)), ("RightHand", "RightForeArm", (-3.4, 0, 0)),
    ("RightFingerBase", "RightHand", (0, 0, 0)), ("RFingers", "RightFingerBase", (-0.6, 0, 0)),
    ("RThumb", "RightHand", (0, 0, 0)),
]  # fmt: skip
_MB_ENDS = {"LeftToeBase": (0, 0, 1.2), "RightToeBase": (0, 0, 1.2), "Head": (0, 1.8, 0),
            "LFingers": (0.6, 0, 0), "RFingers": (-0.5, 0, 0), "LThumb": (0.6, 0, 0.6),
            "RThumb": (-0.5, 0, 0.5)}  # fmt: skip


def write_bvh(
    path: Path,
    joints: list[tuple[str, str | None, tuple[float, float, float]]],
    ends: dict[str, tuple[float, float, float]],
    frames: list[list[float]] | None = None,
) -> Path:
    """A BVH with the given tree; every joint has Z Y X rotations, the root positions."""

    def block(name: str, depth: int) -> list[str]:
        ind = "\t" * depth
        parent, off = next((p, o) for n, p, o in joints if n == name)
        kw = "ROOT" if parent is None else "JOINT"
        ch = "6 Xposition Yposition Zposition" if parent is None else "3"
        out = [f"{ind}{kw} {name}", f"{ind}{{", f"{ind}\tOFFSET {off[0]} {off[1]} {off[2]}",
               f"{ind}\tCHANNELS {ch} Zrotation Yrotation Xrotation"]  # fmt: skip
        for n, p, _ in joints:
            if p == name:
                out += block(n, depth + 1)
        if name in ends:
            e = ends[name]
            out += [f"{ind}\tEnd Site", f"{ind}\t{{", f"{ind}\t\tOFFSET {e[0]} {e[1]} {e[2]}",
                    f"{ind}\t}}"]  # fmt: skip
        out.append(f"{ind}}}")
        return out

    n_ch = 6 + 3 * (len(joints) - 1)
    if frames is None:
        frames = [[0.0] * n_ch, [1.0, 2.0, 3.0] + [5.0] * (n_ch - 3)]
    lines = ["HIERARCHY", *block(joints[0][0], 0), "MOTION", f"Frames: {len(frames)}",
             "Frame Time: 0.0083333"]  # fmt: skip
    lines += [" ".join(str(v) for v in f) for f in frames]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_read_source_bvh_motionbuilder(tmp_path: Path) -> None:
    p = write_bvh(tmp_path / "mb.bvh", _MB, _MB_ENDS)
    s = read_source(p)
    assert s.flavour == "bvh-cmu-motionbuilder"
    assert s.skeleton_path is None
    assert s.n_frames == 1  # frame 1 (all zero) is a T-pose and is dropped
    np.testing.assert_array_equal(s.frame_numbers, [2])
    assert s.fps == pytest.approx(1 / 0.0083333)
    u = 0.0254 / 0.45
    r = s.rest_joints_m
    np.testing.assert_allclose(
        r[JOINT_INDEX["left_hip"]], np.array([1.4, -1.8, 0.8]) * u, atol=1e-12
    )
    # LeftFingerBase: Spine1 (0, 4, -0.2) + LeftArm + LeftForeArm + LeftHand offsets
    np.testing.assert_allclose(
        r[JOINT_INDEX["left_wrist"]], np.array([11.9, 5.2, -0.5]) * u, atol=1e-12
    )
    # spine = the Spine joint (2 units up, 0.2 back), head = End Site of Head
    np.testing.assert_allclose(r[JOINT_INDEX["spine"]], np.array([0, 2, -0.2]) * u, atol=1e-12)
    np.testing.assert_allclose(
        r[JOINT_INDEX["head"]],
        np.array([0.1, 4 + 1.7 + 1.8 + 1.8, -0.2 + 0.2 - 0.1]) * u,
        atol=1e-12,
    )
    np.testing.assert_allclose(
        r[JOINT_INDEX["left_hand"]],
        np.array([3.4 + 5 + 3.5 + 0.7 + 0.6, 4 + 1.2, -0.2 - 0.3]) * u,
        atol=1e-12,
    )
    s_cm = read_source(p, units_m=0.01)
    np.testing.assert_allclose(s_cm.rest_joints_m, r / u * 0.01, atol=1e-12)


def test_tpose_kept_when_not_a_tpose(tmp_path: Path) -> None:
    n_ch = 6 + 3 * (len(_MB) - 1)
    f1 = [0.0] * n_ch
    f1[3] = 0.5  # the root is turned: not the converter's T-pose
    p = write_bvh(tmp_path / "mb.bvh", _MB, _MB_ENDS, frames=[f1, [0.0] * n_ch])
    s = read_source(p)
    assert s.n_frames == 2
    np.testing.assert_array_equal(s.frame_numbers, [1, 2])


def test_asf_names_flavour_keeps_frame_1(tmp_path: Path) -> None:
    names = {
        "root": None, "lowerback": "root", "upperback": "lowerback", "thorax": "upperback",
        "lowerneck": "thorax", "upperneck": "lowerneck", "head": "upperneck",
        "lclavicle": "thorax", "lhumerus": "lclavicle", "lradius": "lhumerus", "lwrist": "lradius",
        "lhand": "lwrist", "lfingers": "lhand",
        "rclavicle": "thorax", "rhumerus": "rclavicle", "rradius": "rhumerus", "rwrist": "rradius",
        "rhand": "rwrist", "rfingers": "rhand",
        "lfemur": "root", "ltibia": "lfemur", "lfoot": "ltibia", "ltoes": "lfoot",
        "rfemur": "root", "rtibia": "rfemur", "rfoot": "rtibia", "rtoes": "rfoot",
    }  # fmt: skip

    def offset(n: str) -> tuple[float, float, float]:
        if n == "root":
            return (0.0, 0.0, 0.0)
        if n in ("lowerback", "lowerneck"):
            return (0.0, 10.0, 0.0)
        return {"l": (1.0, 10.0, 0.0), "r": (-1.0, 10.0, 0.0)}.get(n[0], (0.0, 10.0, 0.0))

    joints = [(n, p, offset(n)) for n, p in names.items()]
    ends = {
        "head": (0, 10, 0),
        "lfingers": (2, 0, 0),
        "rfingers": (-2, 0, 0),
        "ltoes": (0, 0, 5),
        "rtoes": (0, 0, 5),
    }
    p = write_bvh(tmp_path / "an.bvh", joints, ends)
    s = read_source(p)
    assert s.flavour == "bvh-asf-names"
    assert s.n_frames == 2  # no T-pose rule for this converter
    np.testing.assert_array_equal(s.frame_numbers, [1, 2])
    np.testing.assert_allclose(s.rest_joints_m[JOINT_INDEX["head"]], [0, 0.7, 0], atol=1e-12)


def test_read_source_tiny_bvh_no_flavour() -> None:
    with pytest.raises(SkeletonMapError) as ei:
        read_source(MOCAP / "tiny.bvh")
    assert ei.value.path.endswith("tiny.bvh")
    assert "match no known BVH flavour" in str(ei.value)


def test_posetrack_flavour_round_trip(tmp_path: Path) -> None:
    """A BVH written by posetrack's own writer reads back onto the same 20 joints."""
    bvh_write = pytest.importorskip("posetrack.mocap.bvh_write")
    from posetrack.body.skeleton import N_DOF, default_skeleton, forward_kinematics, theta_limits

    rng = np.random.default_rng(1)
    lo, hi = theta_limits()
    lo = np.where(np.isfinite(lo), lo, -1.0)
    hi = np.where(np.isfinite(hi), hi, 1.0)
    theta = rng.uniform(lo * 0.5, hi * 0.5, size=(6, N_DOF))
    sk = default_skeleton()
    p = tmp_path / "pt.bvh"
    bvh_write.write_bvh(p, theta, sk, 30.0)
    s = read_source(p)
    assert s.flavour == "bvh-posetrack"
    assert s.n_frames == 6  # no T-pose rule
    joints, _ = forward_kinematics(theta, sk)
    np.testing.assert_allclose(s.joints_m, joints, atol=1e-5)
    np.testing.assert_allclose(s.rest_joints_m, sk.rest_joints(), atol=1e-6)
