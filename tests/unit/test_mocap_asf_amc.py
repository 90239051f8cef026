"""ASF and AMC parsing and the ASF forward kinematics, on small hand-written files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from posetrack.mocap.amc import asf_forward_kinematics, asf_rest_pose, read_amc
from posetrack.mocap.asf import AsfSkeleton, euler_rotation, read_asf

MOCAP = Path(__file__).resolve().parents[1] / "data" / "mocap"


@pytest.fixture(scope="module")
def chain() -> AsfSkeleton:
    return read_asf(MOCAP / "chain.asf")


# --------------------------------------------------------------------------- ASF
def test_asf_fields(chain: AsfSkeleton) -> None:
    assert chain.name == "chain"
    assert chain.units.length == 0.0254
    assert chain.units.angle == "deg"
    assert chain.m_per_unit == pytest.approx(1.0)
    assert chain.root.order == ("TX", "TY", "TZ", "RX", "RY", "RZ")
    assert chain.root.axis_order == "XYZ"
    assert chain.bone_names == ("b1", "b2", "b3")  # depth first: b1, its child b2, then b3
    assert chain.parents == {"b1": "root", "b2": "b1", "b3": "root"}
    assert chain.children("root") == ("b1", "b3")
    b2 = chain.bone("b2")
    assert b2.id == 2
    np.testing.assert_array_equal(b2.direction, [1.0, 0.0, 0.0])
    assert b2.length_m == pytest.approx(1.0)
    np.testing.assert_array_equal(b2.axis_deg, [0.0, 0.0, 90.0])
    assert b2.dof == ("rx",)
    assert b2.limits_deg == ((-np.inf, np.inf),)
    assert chain.bone("b1").limits_deg == ((-180.0, 180.0),)
    assert chain.bone("b3").dof == ()
    assert chain.bone("b1").line == 18  # its "name" line


def test_asf_cmu_units(tmp_path: Path) -> None:
    """CMU's ``length 0.45``: one unit is (1 / 0.45) * 0.0254 = 0.056444 m."""
    text = (MOCAP / "chain.asf").read_text().replace("length 0.0254", "length 0.45")
    p = tmp_path / "cmu.asf"
    p.write_text(text)
    sk = read_asf(p)
    assert sk.m_per_unit == pytest.approx(0.056444, abs=1e-6)
    assert sk.bone("b3").length_m == pytest.approx(2 * 0.0254 / 0.45)
    over = read_asf(p, units_m=0.5)
    assert over.m_per_unit == 0.5
    assert over.bone("b3").length_m == 1.0


def test_asf_angle_rad(tmp_path: Path) -> None:
    text = (MOCAP / "chain.asf").read_text()
    text = text.replace("angle deg", "angle rad").replace(
        "axis 0 0 90 XYZ", "axis 0 0 1.5707963267948966 XYZ"
    )
    text = text.replace("limits (-180.0 180.0)", "limits (-3.141592653589793 3.141592653589793)")
    p = tmp_path / "rad.asf"
    p.write_text(text)
    sk = read_asf(p)
    assert sk.units.angle == "rad"
    np.testing.assert_allclose(sk.bone("b2").axis_deg, [0.0, 0.0, 90.0])
    lo, hi = sk.bone("b1").limits_deg[0]
    assert (lo, hi) == (pytest.approx(-180.0), pytest.approx(180.0))


def test_asf_crlf_equals_lf(chain: AsfSkeleton) -> None:
    crlf = read_asf(MOCAP / "chain_crlf.asf")
    assert (MOCAP / "chain_crlf.asf").read_bytes().count(b"\r\n") > 10
    assert crlf.bone_names == chain.bone_names
    for a, b in zip(crlf.bones, chain.bones, strict=True):
        np.testing.assert_array_equal(a.offset_m, b.offset_m)
        np.testing.assert_array_equal(a.axis_deg, b.axis_deg)
        assert a.dof == b.dof


def test_euler_rotation_order() -> None:
    """``XYZ`` applies X first: R = Rz @ Ry @ Rx (scipy's extrinsic 'xyz')."""
    ang = np.deg2rad([10.0, 20.0, 30.0])
    r = euler_rotation(ang, "XYZ")
    ref = Rotation.from_euler("xyz", ang).as_matrix()
    np.testing.assert_allclose(r, ref, atol=1e-12)
    r2 = euler_rotation(ang, "ZXY")
    ref2 = Rotation.from_euler("zxy", ang).as_matrix()
    np.testing.assert_allclose(r2, ref2, atol=1e-12)


# --------------------------------------------------------------------------- AMC
def test_amc_values(chain: AsfSkeleton) -> None:
    m = read_amc(MOCAP / "chain.amc", chain)
    assert m.n_frames == 2
    np.testing.assert_array_equal(m.frame_numbers, [1, 2])
    assert m.degrees is True
    assert set(m.values) == {"root", "b1", "b2"}  # b3 has no dof
    np.testing.assert_array_equal(m.values["root"], [[0, 0, 0, 0, 0, 0], [1, 2, 3, 0, 90, 0]])
    np.testing.assert_array_equal(m.values["b1"], [[0.0], [90.0]])


def test_amc_crlf_and_exponents(chain: AsfSkeleton) -> None:
    """CRLF endings, another bone order and numbers like ``-1.68967e-015``."""
    assert b"\r\n" in (MOCAP / "chain_crlf.amc").read_bytes()
    m = read_amc(MOCAP / "chain_crlf.amc", read_asf(MOCAP / "chain_crlf.asf"))
    np.testing.assert_array_equal(m.values["b2"], [[-1.68967e-15], [90.0]])
    np.testing.assert_array_equal(m.values["b1"], [[3.64024e-15], [90.0]])
    lf = read_amc(MOCAP / "chain.amc", chain)
    for b in lf.values:
        np.testing.assert_allclose(m.values[b], lf.values[b], atol=1e-14)


def test_fk_golden(chain: AsfSkeleton) -> None:
    """Bone ends of the two test frames, worked out by hand.

    Frame 1 (all zero): the rest pose, b1 ends at (1, 0, 0), b2 at (2, 0, 0), b3 at (0, 2, 0).

    Frame 2: the root is at (1, 2, 3), turned ry = 90 deg, so G_root = Ry(90) (x -> -z,
    z -> x).  b1 (axis 0, rz = 90): G1 = Ry90 Rz90, G1 (1,0,0) = Ry90 (0,1,0) = (0,1,0),
    end (1, 3, 3).  b2 has axis (0, 0, 90): its local x is global y, so rx = 90 is a
    turn about y: L2 = C Rx90 C^T = Ry90.  G2 (1,0,0) = Ry90 Rz90 Ry90 (1,0,0)
    = Ry90 Rz90 (0,0,-1) = Ry90 (0,0,-1) = (-1,0,0), end (0, 3, 3).  b3 (no dof):
    Ry90 (0,2,0) = (0,2,0), end (1, 4, 3).
    """
    m = read_amc(MOCAP / "chain.amc", chain)
    pose = asf_forward_kinematics(chain, m.values, degrees=m.degrees)
    expected_ends = np.array(
        [
            [[1, 0, 0], [2, 0, 0], [0, 2, 0]],
            [[1, 3, 3], [0, 3, 3], [1, 4, 3]],
        ],
        dtype=float,
    )
    np.testing.assert_allclose(pose.ends_m, expected_ends, atol=1e-12)
    np.testing.assert_allclose(pose.root_m, [[0, 0, 0], [1, 2, 3]], atol=1e-12)
    np.testing.assert_allclose(pose.start("b2"), pose.end("b1"))
    np.testing.assert_allclose(pose.start("b3"), pose.root_m)


def test_fk_radians(chain: AsfSkeleton) -> None:
    m = read_amc(MOCAP / "chain.amc", chain)
    rad = {k: v.copy() for k, v in m.values.items()}
    for k in rad:
        cols = slice(3, 6) if k == "root" else slice(None)
        rad[k][:, cols] = np.deg2rad(rad[k][:, cols])
    a = asf_forward_kinematics(chain, m.values, degrees=True)
    b = asf_forward_kinematics(chain, rad, degrees=False)
    np.testing.assert_allclose(a.ends_m, b.ends_m, atol=1e-12)


def test_amc_radians_keyword(tmp_path: Path, chain: AsfSkeleton) -> None:
    text = (MOCAP / "chain.amc").read_text().replace(":DEGREES", ":RADIANS")
    p = tmp_path / "rad.amc"
    p.write_text(text)
    assert read_amc(p, chain).degrees is False


def test_rest_pose(chain: AsfSkeleton) -> None:
    rest = asf_rest_pose(chain)
    np.testing.assert_allclose(rest.ends_m[0], [[1, 0, 0], [2, 0, 0], [0, 2, 0]], atol=1e-12)
    np.testing.assert_array_equal(rest.root_m[0], [0, 0, 0])


def test_fk_value_shapes(chain: AsfSkeleton) -> None:
    with pytest.raises(ValueError, match="frame counts"):
        asf_forward_kinematics(chain, {"b1": np.zeros((2, 1)), "b2": np.zeros((3, 1))})
    with pytest.raises(ValueError, match="shape"):
        asf_forward_kinematics(chain, {"b1": np.zeros((2, 2))})


# --------------------------------------------------------------------------- properties
_AXES3 = st.sampled_from(["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"])
_DOFS = st.sampled_from(["", "rx", "ry", "rz", "rx rz", "rz rx", "rx ry rz", "rz ry rx", "ry"])
_angle = st.floats(-180.0, 180.0, allow_nan=False, width=32)


@st.composite
def skeletons(draw: st.DrawFn) -> str:
    """ASF text of a random tree of 1-6 bones."""
    n = draw(st.integers(1, 6))
    lines = [
        ":version 1.10",
        ":name random",
        ":units",
        "  mass 1.0",
        f"  length {draw(st.sampled_from(['0.45', '1.0', '0.0254']))}",
        "  angle deg",
        ":root",
        "  order TX TY TZ RX RY RZ",
        "  axis XYZ",
        "  position 0 0 0",
        "  orientation 0 0 0",
        ":bonedata",
    ]
    parents = []
    for k in range(n):
        d = draw(
            st.tuples(*[st.floats(-1, 1, allow_nan=False, width=32)] * 3).filter(
                lambda v: sum(x * x for x in v) > 0.01
            )
        )
        ln = draw(st.floats(0.125, 10.0, width=32))
        ax = [draw(_angle) for _ in range(3)]
        dof = draw(_DOFS)
        lines += [
            "  begin",
            f"    id {k + 1}",
            f"    name bone{k}",
            f"    direction {d[0]!r} {d[1]!r} {d[2]!r}",
            f"    length {ln!r}",
            f"    axis {ax[0]!r} {ax[1]!r} {ax[2]!r} {draw(_AXES3)}",
        ]
        if dof:
            lines.append(f"    dof {dof}")
        lines.append("  end")
        parents.append(
            "root" if k == 0 else draw(st.sampled_from(["root"] + [f"bone{j}" for j in range(k)]))
        )
    lines += [":hierarchy", "  begin"]
    kids: dict[str, list[str]] = {}
    for k, p in enumerate(parents):
        kids.setdefault(p, []).append(f"bone{k}")
    lines += [f"    {p} {' '.join(c)}" for p, c in kids.items()]
    lines.append("  end")
    return "\n".join(lines) + "\n"


def _reference_fk(sk: AsfSkeleton, values: dict[str, np.ndarray]) -> np.ndarray:
    """Per-frame loop with scipy rotations, independent of the vectorised FK."""
    f = values["root"].shape[0]
    out = np.zeros((f, len(sk.bones), 3))
    for t in range(f):
        r = values["root"][t]
        g_root = Rotation.from_euler("xyz", r[3:6], degrees=True).as_matrix()
        pos = {"root": r[:3] * sk.m_per_unit}
        glob = {"root": g_root}
        for k, b in enumerate(sk.bones):
            par = sk.parents[b.name]
            c = Rotation.from_euler(b.axis_order.lower(), b.axis_deg, degrees=True).as_matrix()
            if b.dof:
                seq = "".join(d[1] for d in b.dof).lower()
                m = Rotation.from_euler(seq, values[b.name][t], degrees=True).as_matrix()
            else:
                m = np.eye(3)
            g = glob[par] @ c @ m @ c.T
            glob[b.name] = g
            pos[b.name] = pos[par] + g @ (b.direction * b.length_m)
            out[t, k] = pos[b.name]
    return out


@settings(max_examples=40, deadline=None)
@given(text=skeletons(), data=st.data())
def test_fk_property(
    tmp_path_factory: pytest.TempPathFactory, text: str, data: st.DataObject
) -> None:
    """Zero angles give the rest pose; any angles match a per-frame reference FK."""
    p = tmp_path_factory.mktemp("asf") / "r.asf"
    p.write_text(text)
    sk = read_asf(p)
    f = data.draw(st.integers(1, 4))
    # zero pose = cumulative offsets
    zero = {"root": np.zeros((f, 6))} | {
        b.name: np.zeros((f, len(b.dof))) for b in sk.bones if b.dof
    }
    pose = asf_forward_kinematics(sk, zero)
    for k, b in enumerate(sk.bones):
        par = sk.parents[b.name]
        start = np.zeros(3) if par == "root" else pose.ends_m[0, sk.bone_names.index(par)]
        np.testing.assert_allclose(
            pose.ends_m[:, k], np.broadcast_to(start + b.offset_m, (f, 3)), atol=1e-9
        )
    np.testing.assert_allclose(asf_rest_pose(sk).ends_m[0], pose.ends_m[0], atol=1e-12)
    # random angles against the reference
    vals = {
        "root": np.array(
            [
                [data.draw(st.floats(-50, 50, width=32)) for _ in range(3)]
                + [data.draw(_angle) for _ in range(3)]
                for _ in range(f)
            ]
        )
    }
    for b in sk.bones:
        if b.dof:
            vals[b.name] = np.array([[data.draw(_angle) for _ in b.dof] for _ in range(f)])
    got = asf_forward_kinematics(sk, vals).ends_m
    np.testing.assert_allclose(got, _reference_fk(sk, vals), atol=1e-9)
    # rigid: bone lengths are kept
    lens = np.linalg.norm(got - asf_forward_kinematics(sk, vals).starts_m, axis=-1)
    np.testing.assert_allclose(
        lens, np.broadcast_to([b.length_m for b in sk.bones], lens.shape), atol=1e-9
    )


_value = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=60, deadline=None)
@given(
    frames=st.lists(
        st.tuples(st.lists(_value, min_size=6, max_size=6), _value, _value), min_size=1, max_size=5
    ),
    crlf=st.booleans(),
    shuffle=st.randoms(use_true_random=False),
    first=st.integers(0, 1000),
)
def test_amc_round_trip(
    tmp_path_factory: pytest.TempPathFactory,
    chain: AsfSkeleton,
    frames: list[tuple[list[float], float, float]],
    crlf: bool,
    shuffle: object,
    first: int,
) -> None:
    """The parser returns exactly the values it is given (any bone order, LF or CRLF)."""
    import random

    assert isinstance(shuffle, random.Random)
    lines = [":FULLY-SPECIFIED", ":DEGREES"]
    for k, (root, b1, b2) in enumerate(frames):
        lines.append(str(first + k))
        bone_lines = [
            "root " + " ".join(repr(v) for v in root),
            f"b1 {b1!r}",
            f"b2 {b2!r}",
        ]
        shuffle.shuffle(bone_lines)
        lines += bone_lines
    text = ("\r\n" if crlf else "\n").join(lines) + "\n"
    p = tmp_path_factory.mktemp("amc") / "r.amc"
    p.write_bytes(text.encode())
    m = read_amc(p, chain)
    np.testing.assert_array_equal(m.frame_numbers, np.arange(first, first + len(frames)))
    np.testing.assert_array_equal(m.values["root"], np.array([f[0] for f in frames]))
    np.testing.assert_array_equal(m.values["b1"][:, 0], [f[1] for f in frames])
    np.testing.assert_array_equal(m.values["b2"][:, 0], [f[2] for f in frames])
