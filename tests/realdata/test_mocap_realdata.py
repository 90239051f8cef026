"""The readers on the CMU files: every file loads, and the formats agree with each other.

Cross-format findings (see ``datasets/MOCAP.md``):

* ``bvh/01_01.bvh`` (cgspeed MotionBuilder) vs ``train/01/01_01.amc``: after dropping the
  T-pose frame the frame counts are equal; pelvis, spine and legs agree to far below
  1 cm, but the conversion gives the ASF ``thorax`` and ``lwrist``/``rwrist`` bones zero
  length, so neck, head and arms are off by exactly those bones (11.7 cm for the thorax,
  plus 9.7-9.8 cm at the wrists and hands).  With those three ASF bones set to length 0,
  all 20 joints agree to 0.01 mm over all 2751 frames.
* ``bvh/16_15.bvh`` (IMUSim) vs ``heldout/16/16_15.amc``: IMUSim passes the motion through
  its own sampled body model; trunk, head, shoulders and hips agree exactly, the limb
  joints to a median of 1-3 mm, but not at every frame (up to 44 cm where the AMC's left
  humerus drops to 0 0 0 in frames 1-2, and 1-2 cm near the end of the trial).
"""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from posetrack.body.skeleton import JOINT_INDEX, JOINT_NAMES, PARENTS
from posetrack.mocap import SourceMotion, read_source
from posetrack.mocap.amc import asf_forward_kinematics, read_amc
from posetrack.mocap.asf import read_asf
from posetrack.mocap.bvh import bvh_forward_kinematics, is_tpose_frame, read_bvh
from posetrack.mocap.jointmaps import FLAVOURS

pytestmark = pytest.mark.realdata

J = JOINT_INDEX
TORSO = (
    "pelvis",
    "spine",
    "neck",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_hip",
    "right_hip",
)
LOWER = ("pelvis", "spine", "left_hip", "left_knee", "left_ankle", "left_foot",
         "right_hip", "right_knee", "right_ankle", "right_foot")  # fmt: skip
RIGID = ("elbow", "wrist", "hip", "knee", "ankle")
SIDES = ("shoulder", "elbow", "wrist", "hand", "hip", "knee", "ankle", "foot")
BONES = {  # (from, to): plausible length range in metres
    ("left_hip", "left_knee"): (0.30, 0.55),
    ("left_knee", "left_ankle"): (0.30, 0.55),
    ("left_ankle", "left_foot"): (0.08, 0.30),
    ("left_shoulder", "left_elbow"): (0.20, 0.40),
    ("left_elbow", "left_wrist"): (0.15, 0.40),
    ("left_wrist", "left_hand"): (0.03, 0.25),
    ("left_hip", "right_hip"): (0.10, 0.40),
    ("left_shoulder", "right_shoulder"): (0.20, 0.45),
    ("pelvis", "neck"): (0.30, 0.65),
    ("neck", "head"): (0.12, 0.40),
}


def _manifest(cmu_dir: Path) -> dict[str, int]:
    with (cmu_dir / "MANIFEST.tsv").open(newline="") as fh:
        rows = list(csv.DictReader(fh, delimiter="\t"))
    return {r["path"]: int(r["frames"]) for r in rows if r["frames"]}


def _motion_files(cmu_dir: Path) -> list[str]:
    return sorted(_manifest(cmu_dir))


def _err_cm(a: SourceMotion, b: SourceMotion) -> np.ndarray:
    assert a.joints_m.shape == b.joints_m.shape
    return np.linalg.norm(a.joints_m - b.joints_m, axis=-1) * 100.0


# --------------------------------------------------------------------------- every file
@pytest.fixture(scope="module")
def loaded(cmu_dir: Path) -> dict[str, SourceMotion]:
    return {rel: read_source(cmu_dir / rel) for rel in _motion_files(cmu_dir)}


def test_manifest_lists_all_files(cmu_dir: Path) -> None:
    files = _motion_files(cmu_dir)
    assert len(files) == 22
    on_disk = sorted(
        str(p.relative_to(cmu_dir)) for p in cmu_dir.rglob("*") if p.suffix in (".amc", ".bvh")
    )
    assert files == on_disk


@pytest.mark.slow
def test_frame_counts(cmu_dir: Path, loaded: dict[str, SourceMotion]) -> None:
    for rel, frames in _manifest(cmu_dir).items():
        s = loaded[rel]
        dropped = s.flavour in ("bvh-cmu-motionbuilder", "bvh-daz")
        assert s.n_frames == frames - (1 if dropped else 0), rel
        assert s.joints_m.shape == (s.n_frames, 20, 3)
        assert s.frame_numbers[0] == (2 if dropped else 1), rel
        np.testing.assert_array_equal(np.diff(s.frame_numbers), 1)
        assert s.fps == pytest.approx(120.0, rel=1e-4), rel


def test_flavours(loaded: dict[str, SourceMotion]) -> None:
    for rel, s in loaded.items():
        if rel.endswith(".amc"):
            assert s.flavour == "cmu-asf"
            assert s.skeleton_path is not None
            assert s.skeleton_path.name == rel.split("/")[-1].split("_")[0] + ".asf"
    assert loaded["bvh/01_01.bvh"].flavour == "bvh-cmu-motionbuilder"
    assert loaded["bvh/16_15.bvh"].flavour == "bvh-asf-names"
    for n in ("141_01", "141_04", "49_06"):
        assert loaded[f"bvh/{n}.bvh"].flavour == "bvh-daz"


def test_tpose_frames(cmu_dir: Path) -> None:
    for n in ("01_01", "141_01", "141_04", "49_06"):
        b = read_bvh(cmu_dir / "bvh" / f"{n}.bvh")
        assert is_tpose_frame(b, 0), n
        assert not any(is_tpose_frame(b, k) for k in range(1, b.n_frames)), n
    b = read_bvh(cmu_dir / "bvh" / "16_15.bvh")
    assert not any(is_tpose_frame(b, k) for k in range(b.n_frames))


def test_positions_plausible(loaded: dict[str, SourceMotion]) -> None:
    for rel, s in loaded.items():
        assert np.all(np.isfinite(s.joints_m)), rel
        r = s.rest_joints_m
        assert np.all(np.isfinite(r)), rel
        height = r[:, 1].max() - r[:, 1].min()
        assert 1.4 <= height <= 2.1, (rel, height)
        assert r[J["head"], 1] > r[J["neck"], 1] > r[J["spine"], 1] > r[J["pelvis"], 1], rel
        assert r[J["pelvis"], 1] > r[J["left_knee"], 1] > r[J["left_ankle"], 1], rel
        assert r[J["pelvis"], 1] > r[J["right_knee"], 1] > r[J["right_ankle"], 1], rel
        for part in SIDES:
            assert r[J[f"left_{part}"], 0] > 0.03 > -0.03 > r[J[f"right_{part}"], 0], (rel, part)
        for (a, b), (lo, hi) in BONES.items():
            pairs = {(a, b), (a.replace("left", "right"), b.replace("left", "right"))}
            for side_a, side_b in pairs if "right" not in b else {(a, b)}:
                d = float(np.linalg.norm(r[J[side_a]] - r[J[side_b]]))
                assert lo <= d <= hi, (rel, side_a, side_b, d)
        # rigid limbs: upper arm, forearm, thigh, shin and half pelvis keep their rest
        # length in every frame (spine, neck, head and feet bend inside the source)
        for j in (J[f"{s_}_{part}"] for s_ in ("left", "right") for part in RIGID):
            p = PARENTS[j]
            seg = np.linalg.norm(s.joints_m[:, j] - s.joints_m[:, p], axis=-1)
            rest = np.linalg.norm(r[j] - r[p])
            assert np.abs(seg - rest).max() < 1e-6, (rel, JOINT_NAMES[j])
        # upright on average (these are all standing-up motions except the cartwheel)
        if "49_06" not in rel:
            assert np.median(s.joints_m[:, J["head"], 1] - s.joints_m[:, J["pelvis"], 1]) > 0.3, rel


@pytest.mark.slow
def test_reading_train_gives_every_frame(cmu_dir: Path) -> None:
    """All of train/: 13 AMC, 14,532 frames (its speed is measured by benchmarks/run.py)."""
    amcs = sorted((cmu_dir / "train").rglob("*.amc"))
    assert len(amcs) == 13
    assert sum(read_source(p).n_frames for p in amcs) == 14532


# --------------------------------------------------------------------------- cross-format
def test_cross_format_01_01(cmu_dir: Path) -> None:
    amc = read_source(cmu_dir / "train" / "01" / "01_01.amc")
    bvh = read_source(cmu_dir / "bvh" / "01_01.bvh")
    assert bvh.n_frames == amc.n_frames == 2751
    np.testing.assert_array_equal(bvh.frame_numbers, amc.frame_numbers + 1)
    err = _err_cm(amc, bvh)
    lower = [J[n] for n in LOWER]
    assert err[:, lower].max() < 1.0, err[:, lower].max()
    # neck, head, shoulders, elbows are off by exactly the thorax bone cgspeed leaves out
    sk = read_asf(cmu_dir / "train" / "01" / "01.asf")
    thorax_cm = sk.bone("thorax").length_m * 100
    for n in ("neck", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow"):
        np.testing.assert_allclose(err[:, J[n]], thorax_cm, atol=0.01)


def test_cross_format_01_01_fk_conventions(cmu_dir: Path) -> None:
    """With the ASF shaped like the cgspeed skeleton, all 20 joints agree in every frame.

    This checks the FK conventions of both readers (ASF ``C M C^-1`` with ``rx ry rz`` as
    ``Rz Ry Rx``, BVH channel order, the T-pose drop) on every joint, the arms included.
    """
    sk = read_asf(cmu_dir / "train" / "01" / "01.asf")
    bones = tuple(
        dataclasses.replace(b, length_m=0.0) if b.name in ("thorax", "lwrist", "rwrist") else b
        for b in sk.bones
    )
    sk0 = dataclasses.replace(sk, bones=bones)
    m = read_amc(cmu_dir / "train" / "01" / "01_01.amc", sk0)
    pose = asf_forward_kinematics(sk0, m.values)
    a = FLAVOURS["cmu-asf"].apply(
        lambda p: pose.end(p.name) if p.kind == "end" else pose.start(p.name)
    )
    b = read_source(cmu_dir / "bvh" / "01_01.bvh").joints_m
    err = np.linalg.norm(a - b, axis=-1) * 100
    assert err.max() < 1.0, err.max()
    assert err.max() < 0.01  # measured: 0.0005 cm


def test_cross_format_16_15(cmu_dir: Path) -> None:
    amc = read_source(cmu_dir / "heldout" / "16" / "16_15.amc")
    bvh = read_source(cmu_dir / "bvh" / "16_15.bvh")
    assert bvh.n_frames == amc.n_frames == 471
    np.testing.assert_array_equal(bvh.frame_numbers, amc.frame_numbers)
    err = _err_cm(amc, bvh)
    torso = [J[n] for n in TORSO]
    assert err[:, torso].max() < 0.01, err[:, torso].max()  # exact up to print precision
    # limbs: IMUSim's own resampling; close in almost every frame, not in all
    assert np.median(err) < 0.1
    for j in range(20):
        assert np.median(err[:, j]) < 0.3, JOINT_NAMES[j]
        assert np.mean(err[:, j] < 1.0) > 0.95, JOINT_NAMES[j]
    # the worst frames are the AMC's left-humerus dropout (frames 1-2 give 0 0 0)
    worst_frame = int(amc.frame_numbers[np.argmax(err.max(axis=1))])
    assert worst_frame in (2, 3, 4)
    ok = err.max(axis=1) < 1.0
    assert ok.mean() > 0.93


def test_root_offset_finding(cmu_dir: Path) -> None:
    """Root position channels replace the ROOT OFFSET; adding it misplaces 16_15 by 1.8 m."""
    b = read_bvh(cmu_dir / "bvh" / "16_15.bvh")
    np.testing.assert_allclose(b.joints[0].offset, b.motion[0, :3])
    sk = read_asf(cmu_dir / "heldout" / "16" / "16.asf")
    m = read_amc(cmu_dir / "heldout" / "16" / "16_15.amc", sk)
    root_amc = asf_forward_kinematics(sk, m.values).root_m
    replaced = bvh_forward_kinematics(b, 0.01).joints_m[:, 0]
    added = bvh_forward_kinematics(b, 0.01, add_root_offset=True).joints_m[:, 0]
    assert np.abs(replaced - root_amc).max() < 1e-4
    assert np.linalg.norm(added - root_amc, axis=-1).min() > 1.5
