"""Exporting a result's motion (:mod:`posetrack.export`) and the BVH writer's units.

The results here are written by :func:`posetrack.io.result.write_result` from poses
chosen in the test: joints ``world_to_cam(c + (FK(θ, skeleton) − c) / s)`` as the
tracker reports them (cloud scale ``s``, centroid ``c``), with a body that is not the
default one, so that a writer that took the database's bone lengths or θ's root
translation, forgot the frame turn or the units, would be off by centimetres.  The BVH
is read back by posetrack's reader (``bvh-posetrack``) and by the independent ``bvhio``.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from pyglm import glm

from posetrack import __version__
from posetrack.body.rotations import rotx, roty, rotz
from posetrack.body.skeleton import (
    JOINT_NAMES,
    N_DOF,
    N_JOINTS,
    BodyShape,
    default_skeleton,
    forward_kinematics,
    theta_limits,
)
from posetrack.errors import ConfigError, OutputError, ResultError
from posetrack.export import (
    CSV_COLUMNS,
    UNITS_M,
    ExportParams,
    bvh_motion,
    export_format,
    export_result,
    hold_missing_poses,
)
from posetrack.io.result import STAGES, TrackResult, write_result
from posetrack.mocap import read_source
from posetrack.mocap.bvh_write import _zxy_deg, bvh_text
from posetrack.provenance import file_sha256
from posetrack.tracking.frames import cam_to_world, world_to_cam

with warnings.catch_warnings():
    # bvhio imports PyGLM as ``glm``, a name PyGLM 2.8 says it will deprecate
    warnings.filterwarnings("ignore", "Importing PyGLM", PendingDeprecationWarning)
    import bvhio

F = 7
FPS = 25.0
SCALE = 1.25  # the tracker's cloud scale: joints are FK / 1.25 about the centroid
SKELETON = default_skeleton(BodyShape(height_scale=1.1, arm_length=0.95, leg_length=1.05))
#: posetrack joints that are BVH End Sites, and the BVH joint that holds each
END_SITE_OF = {
    "head": "neck_head_pivot",
    "left_hand": "left_wrist",
    "right_hand": "right_wrist",
    "left_foot": "left_ankle",
    "right_foot": "right_ankle",
}


def _poses(rng: np.random.Generator) -> np.ndarray:
    """θ (F, N_DOF) in the tracker's world frame: a person 3 m in front of the camera."""
    lo, hi = theta_limits()
    lo = np.where(np.isfinite(lo), lo, -np.pi)
    hi = np.where(np.isfinite(hi), hi, np.pi)
    theta = rng.uniform(0.5 * lo, 0.5 * hi, size=(F, N_DOF))
    theta[:, 0:3] = rng.normal([0.2, -0.1, -3.0], 0.1, size=(F, 3))
    return theta


def _result(
    path: Path,
    *,
    untracked: tuple[int, ...] = (),
    no_pose: tuple[int, ...] = (),
    seed: int = 3,
) -> TrackResult:
    """A result file as the tracker writes it; ``untracked`` frames keep the previous
    pose, ``no_pose`` frames (untracked too) hold NaN."""
    rng = np.random.default_rng(seed)
    theta = _poses(rng)
    tracked = np.ones(F, dtype=bool)
    for k in (*untracked, *no_pose):
        tracked[k] = False
    for k in untracked:
        theta[k] = theta[k - 1]
    centroid = theta[:, None, 0:3] + rng.normal(0.0, 0.05, size=(F, 1, 3))
    joints_w, _ = forward_kinematics(theta, SKELETON)
    joints_cam = world_to_cam(centroid + (joints_w - centroid) / SCALE)
    for k in no_pose:
        theta[k] = np.nan
        joints_cam[k] = np.nan
    res = TrackResult(
        sequence_name="synthetic",
        sequence_file="synthetic.h5",
        mode="hybrid",
        resolution="full",
        theta=theta,
        joints_cam=joints_cam,
        markers_cam=np.zeros((F, 0, 3)),
        winner=np.where(tracked, 0, -1).astype(np.int8),
        vote_m=np.full((F, 2), np.nan),
        extrema_cam=np.full((F, 20, 3), np.nan),
        tracked=tracked,
        timing_ms=np.zeros((F, len(STAGES))),
        extra={"cloud_scale": np.full(F, SCALE)},
    )
    write_result(res, path)
    return res


def bvhio_joints(path: Path, units_m: float) -> tuple[np.ndarray, float]:
    """posetrack's 20 joints (F, 20, 3), metres, and the frame time, read by ``bvhio``.

    bvhio drops End Sites and turns the rest frame of every joint so that its bone
    (towards its child, or its End Site for a leaf) lies along +Y: an End Site is at
    ``(0, |OFFSET|, 0)`` in its joint's frame.
    """
    container = bvhio.readAsBvh(str(path))
    root = bvhio.readAsHierarchy(str(path))
    ends = {j.Name: glm.length(j.EndSite) for j, _, _ in container.Root.layout() if not j.Children}
    by_name = {j.Name: j for j, _, _ in root.layout()}
    out = np.empty((container.FrameCount, N_JOINTS, 3))
    for f in range(container.FrameCount):
        root.loadPose(f)
        for i, name in enumerate(JOINT_NAMES):
            if name in END_SITE_OF:
                holder = END_SITE_OF[name]
                p = by_name[holder].pointToWorld(glm.vec3(0.0, ends[holder], 0.0))
            else:
                p = by_name[name].PositionWorld
            out[f, i] = np.array(p) * units_m
    return out, float(container.FrameTime)


def _held(joints_cam: np.ndarray, no_pose: tuple[int, ...]) -> np.ndarray:
    """The joints with each frame of ``no_pose`` taking the last earlier frame with a pose
    (the first frame with one, for leading frames)."""
    out = joints_cam.copy()
    ok = [k for k in range(F) if k not in no_pose]
    for k in range(F):
        if k in no_pose:
            earlier = [i for i in ok if i < k]
            out[k] = joints_cam[earlier[-1] if earlier else ok[0]]
    return out


# --------------------------------------------------------------------------- BVH


@pytest.mark.parametrize("units", ["cm", "m"])
def test_bvh_joints_are_the_results_in_the_y_up_frame(tmp_path: Path, units: str) -> None:
    """Both readers put every joint of every frame within 1 mm of the result's, turned
    into the tracker's world frame (x, -y, -z); frames without a pose hold the last."""
    no_pose = (0, 4)
    res = _result(tmp_path / "r.h5", untracked=(2,), no_pose=no_pose)
    out = tmp_path / f"walk_{units}.bvh"
    summary = export_result(tmp_path / "r.h5", out, ExportParams(units=units, fps=FPS))  # type: ignore[arg-type]
    assert (summary.format, summary.units, summary.n_frames, summary.n_tracked) == (
        "bvh", units, F, F - 3,
    )  # fmt: skip
    assert summary.max_joint_error_m is not None and summary.max_joint_error_m < 1e-9
    want = cam_to_world(_held(res.joints_cam, no_pose))
    mine = read_source(out, units_m=UNITS_M[units])
    assert mine.flavour == "bvh-posetrack" and mine.fps == pytest.approx(FPS, rel=1e-7)
    assert np.abs(mine.joints_m - want).max() < 1e-3
    theirs, frame_time = bvhio_joints(out, UNITS_M[units])
    assert frame_time == pytest.approx(1.0 / FPS, rel=1e-7)
    assert np.abs(theirs - want).max() < 1e-3
    # the rounding of the file is far below the bound: 1e-5 degrees, 1e-7 m
    assert np.abs(mine.joints_m - want).max() < 2e-6


def test_bvh_is_y_up_with_the_root_at_the_reported_pelvis(tmp_path: Path) -> None:
    """Hand-made: a person 3 m in front of the camera, 0.2 m below its axis, 0.1 m to the
    right; no rotation.  In W (Y up, Z towards the camera) the pelvis is at (0.1, -0.2,
    -3.0): the first frame line starts ``10.00000 -20.00000 -300.00000`` (cm), and the
    spine is 0.225 m *above* the pelvis (+Y), which is -y in the camera frame."""
    theta = np.zeros((1, N_DOF))
    theta[0, 0:3] = (0.1, -0.2, -3.0)
    sk = default_skeleton()
    joints_w, _ = forward_kinematics(theta, sk)
    joints_cam = world_to_cam(joints_w)
    np.testing.assert_allclose(joints_cam[0, 0], (0.1, 0.2, 3.0))
    m = bvh_motion(theta, joints_cam)
    text = bvh_text(m.theta_w, m.skeleton, 30.0)
    first = text.splitlines()[text.splitlines().index("Frame Time: 0.03333333") + 1]
    assert first.split()[:6] == ["10.00000", "-20.00000", "-300.00000", *["0.00000"] * 3]
    assert "      OFFSET 0.000000 22.500000 0.000000" in text.splitlines()
    text_m = bvh_text(m.theta_w, m.skeleton, 30.0, units_m=1.0)
    first_m = text_m.splitlines()[-1].split()
    assert first_m[:3] == ["0.1000000", "-0.2000000", "-3.0000000"]


def test_bvh_bone_lengths_are_the_reported_ones_not_the_databases(tmp_path: Path) -> None:
    """With cloud scale 1.25 the BVH bones are the skeleton's / 1.25 (thigh 0.41 * 1.1 *
    1.05 / 1.25 m = 37.884 cm)."""
    _result(tmp_path / "r.h5")
    out = tmp_path / "w.bvh"
    export_result(tmp_path / "r.h5", out, ExportParams(fps=FPS))
    lines = out.read_text().splitlines()
    knee = lines.index(next(ln for ln in lines if ln.strip() == "JOINT left_knee"))
    offset = [float(v) for v in lines[knee + 2].split()[1:]]
    assert offset == pytest.approx([0.0, -0.41 * 1.1 * 1.05 / SCALE * 100, 0.0], abs=1e-6)
    assert offset[1] == pytest.approx(-37.884, abs=1e-6)


def test_joints_that_are_not_the_fk_of_theta_are_refused_for_bvh(tmp_path: Path) -> None:
    res = _result(tmp_path / "r.h5")
    bad = res.joints_cam.copy()
    bad[5, JOINT_NAMES.index("left_elbow")] += (0.0, 0.0, 0.004)  # 4 mm
    broken = TrackResult(**{**res.__dict__, "joints_cam": bad})
    write_result(broken, tmp_path / "bad.h5")
    with pytest.raises(ResultError) as ei:
        export_result(tmp_path / "bad.h5", tmp_path / "w.bvh", ExportParams(fps=FPS))
    assert ei.value.frame == 5 and ei.value.path == str(tmp_path / "bad.h5")
    assert "not the forward kinematics" in ei.value.reason and "left_elbow" in ei.value.reason
    assert not (tmp_path / "w.bvh").exists()
    # a looser bound lets it through; the CSV needs no θ at all
    export_result(
        tmp_path / "bad.h5", tmp_path / "w.bvh", ExportParams(fps=FPS, max_joint_error_m=0.01)
    )
    export_result(tmp_path / "bad.h5", tmp_path / "w.csv", ExportParams(fps=FPS))


def test_a_result_without_any_pose_is_refused(tmp_path: Path) -> None:
    _result(tmp_path / "r.h5", no_pose=tuple(range(F)))
    with pytest.raises(ResultError, match="no frame holds a pose"):
        export_result(tmp_path / "r.h5", tmp_path / "w.bvh", ExportParams(fps=FPS))


def test_hold_missing_poses() -> None:
    th = np.arange(5 * N_DOF, dtype=float).reshape(5, N_DOF)
    j = np.zeros((5, N_JOINTS, 3))
    th[0, 3] = np.nan
    j[3, 7, 1] = np.nan
    filled, joints, had = hold_missing_poses(th, j)
    assert had.tolist() == [False, True, True, False, True]
    np.testing.assert_array_equal(filled, th[[1, 1, 2, 2, 4]])
    assert np.isfinite(joints).all()
    with pytest.raises(ValueError, match="no frame has a pose"):
        hold_missing_poses(np.full((2, N_DOF), np.nan), np.zeros((2, N_JOINTS, 3)))


def test_zxy_angles_in_gimbal_lock_still_give_the_rotation() -> None:
    """At x = ±90° only z ± y is defined: the old formula gave z = y = 0 there."""
    a, b = np.deg2rad([30.0, 50.0])
    r = np.stack([rotz(np.array(a)) @ rotx(np.array(s * np.pi / 2)) @ roty(np.array(b))
                  for s in (1.0, -1.0)])  # fmt: skip
    z, x, y = np.deg2rad(_zxy_deg(r)).T
    back = rotz(z) @ rotx(x) @ roty(y)
    np.testing.assert_allclose(back, r, atol=1e-12)
    np.testing.assert_allclose(np.rad2deg(x), [90.0, -90.0])


def test_bvh_text_units_scale_lengths_only() -> None:
    """Metres: every length is the centimetre file's / 100, angles are the same."""
    rng = np.random.default_rng(0)
    theta = _poses(rng)
    cm = bvh_text(theta, SKELETON, FPS).split("MOTION")
    m = bvh_text(theta, SKELETON, FPS, units_m=1.0).split("MOTION")
    rows_cm = np.array([ln.split() for ln in cm[1].splitlines()[3:]], dtype=float)
    rows_m = np.array([ln.split() for ln in m[1].splitlines()[3:]], dtype=float)
    np.testing.assert_allclose(rows_m[:, :3] * 100, rows_cm[:, :3], atol=1e-5)
    np.testing.assert_array_equal(rows_m[:, 3:], rows_cm[:, 3:])
    off = [ln.split() for ln in cm[0].splitlines() if "OFFSET" in ln]
    off_m = [ln.split() for ln in m[0].splitlines() if "OFFSET" in ln]
    np.testing.assert_allclose(np.array(off_m)[:, 1:].astype(float) * 100,
                               np.array(off)[:, 1:].astype(float), atol=1e-6)  # fmt: skip
    with pytest.raises(ValueError, match="units_m"):
        bvh_text(theta, SKELETON, FPS, units_m=0.0)


# --------------------------------------------------------------------------- CSV


def test_csv_reads_back_as_the_results_joints_exactly(tmp_path: Path) -> None:
    no_pose = (3,)
    res = _result(tmp_path / "r.h5", untracked=(1,), no_pose=no_pose)
    out = tmp_path / "walk.csv"
    summary = export_result(tmp_path / "r.h5", out, ExportParams(fps=FPS), command="posetrack x")
    assert (summary.format, summary.units, summary.max_joint_error_m) == ("csv", "m", None)
    df = pd.read_csv(out, comment="#")
    assert tuple(df.columns) == CSV_COLUMNS and len(df) == F * N_JOINTS
    np.testing.assert_array_equal(df["frame"], np.repeat(np.arange(F), N_JOINTS))
    assert (df["time_s"].to_numpy() == df["frame"].to_numpy() / FPS).all()
    assert df["joint"].tolist() == list(JOINT_NAMES) * F
    xyz = df[["x", "y", "z"]].to_numpy().reshape(F, N_JOINTS, 3)
    np.testing.assert_array_equal(xyz, res.joints_cam)  # bit for bit; NaN where no pose
    assert np.isnan(xyz[3]).all() and not np.isnan(np.delete(xyz, 3, axis=0)).any()
    assert df["tracked"].dtype == bool
    np.testing.assert_array_equal(df["tracked"], np.repeat(res.tracked, N_JOINTS))
    assert res.tracked.tolist() == [True, False, True, False, True, True, True]
    comments = [ln for ln in out.read_text().splitlines() if ln.startswith("#")]
    text = "\n".join(comments)
    assert "x right, y down, z forward" in text and "metres" in text
    assert f"source: {tmp_path / 'r.h5'} (sha256 {file_sha256(tmp_path / 'r.h5')})" in text
    assert f"posetrack version: {__version__}" in text
    assert f"fps: {FPS!r}" in text and "regenerate: posetrack x" in text


def test_csv_is_always_metres(tmp_path: Path) -> None:
    _result(tmp_path / "r.h5")
    with pytest.raises(ConfigError, match="always in metres"):
        export_result(tmp_path / "r.h5", tmp_path / "w.csv", ExportParams(units="cm", fps=FPS))
    with pytest.raises(ConfigError, match="always in metres"):
        ExportParams(format="csv", units="cm")


# --------------------------------------------------------------------------- the rest


def test_format_from_the_suffix_or_the_parameter(tmp_path: Path) -> None:
    assert export_format(tmp_path / "a.Bvh") == "bvh"
    assert export_format(tmp_path / "a.csv") == "csv"
    assert export_format(tmp_path / "a.txt", "bvh") == "bvh"
    with pytest.raises(OutputError) as ei:
        export_format(tmp_path / "a.txt")
    assert str(ei.value).startswith(f"{tmp_path / 'a.txt'}: cannot write: unknown export format")
    with pytest.raises(OutputError, match="no suffix"):
        export_format(tmp_path / "a")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"format": "fbx"}, "format 'fbx'"),
        ({"units": "mm"}, "units 'mm'"),
        ({"fps": 0.0}, "fps = 0 is outside"),
        ({"fps": math.inf}, "fps = inf is outside"),
        ({"max_joint_error_m": -1.0}, "max_joint_error_m"),
    ],
)
def test_bad_parameters_are_config_errors(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        ExportParams(**kwargs)  # type: ignore[arg-type]


def test_without_its_sequence_the_frame_rate_must_be_given(tmp_path: Path) -> None:
    _result(tmp_path / "r.h5")
    with pytest.raises(ResultError) as ei:
        export_result(tmp_path / "r.h5", tmp_path / "w.bvh")
    assert "'synthetic.h5' does not exist" in ei.value.reason and "--fps" in ei.value.reason
    assert not (tmp_path / "w.bvh").exists()
