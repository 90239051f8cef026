"""``posetrack synth``: resampling, placement, marker visibility, whole sequences."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from posetrack_cli.main import cli

from posetrack.body.mesh import PART_INDEX, build_mesh
from posetrack.body.skeleton import N_DOF, default_skeleton, group_slice, root_rotation
from posetrack.body.skinning import skin
from posetrack.camera import camera_profile, project
from posetrack.io.sequence import read_sequence
from posetrack.synth.resample import resample_theta, resample_times
from posetrack.synth.scene import SceneParams
from posetrack.synth.sensor import SensorParams, sensor_profile
from posetrack.synth.suites import SUITES, procedural_as_motion
from posetrack.synth.synthesize import (
    MocapRing,
    SynthParams,
    place_motion,
    synthesize,
)


def test_resample_times() -> None:
    np.testing.assert_allclose(resample_times(121, 120.0, 30.0), np.arange(31) / 30.0)
    assert resample_times(1, 120.0, 30.0).tolist() == [0.0]


def test_resample_every_fourth_frame_exactly() -> None:
    rng = np.random.default_rng(0)
    th = np.cumsum(rng.normal(scale=0.02, size=(121, N_DOF)), axis=0)
    out, idx = resample_theta(th, 120.0, 30.0)
    assert out.shape == (31, N_DOF)
    np.testing.assert_allclose(idx, np.arange(0, 121, 4))
    # at the input frames the rotations are the input's (values may differ in
    # representation, e.g. yaw by 2π, but not in the rotation they stand for)
    np.testing.assert_allclose(root_rotation(out), root_rotation(th[::4]), atol=1e-9)
    sl = group_slice("left_knee")
    np.testing.assert_allclose(out[:, sl], th[::4, sl], atol=1e-12)


def test_resample_interpolates_rotation_midway() -> None:
    th = np.zeros((2, N_DOF))
    th[1, 3] = 0.8  # yaw
    sl = group_slice("left_shoulder")
    th[1, sl] = [0.0, 0.0, 1.2]
    out, _ = resample_theta(th, 1.0, 2.0)
    assert out.shape[0] == 3
    assert out[1, 3] == pytest.approx(0.4)
    np.testing.assert_allclose(out[1, sl], [0.0, 0.0, 0.6], atol=1e-12)


def test_place_motion_floor_heading_centre() -> None:
    skel = default_skeleton()
    mesh = build_mesh(skel)
    m = procedural_as_motion("walk")
    placed = place_motion(m.theta, skel, mesh, heading_deg=25.0)
    heading = np.angle(np.mean(np.exp(1j * placed[:, 3])))
    assert heading == pytest.approx(np.deg2rad(25.0), abs=1e-9)
    np.testing.assert_allclose(placed[:, [0, 2]].mean(axis=0), 0.0, atol=1e-12)
    feet = np.flatnonzero(
        np.isin(mesh.part_of_vertex, [PART_INDEX["left_foot"], PART_INDEX["right_foot"]])
    )
    low = skin(placed, skel, mesh, vertex_ids=feet)[..., 1].min(axis=1)
    assert abs(np.median(low)) < 0.01
    # the walk's direction turned with it: the path runs along its heading
    step = placed[-1, [0, 2]] - placed[0, [0, 2]]
    assert np.arctan2(step[0], step[1]) == pytest.approx(np.deg2rad(25.0), abs=0.05)


def test_mocap_ring_sees_free_points_and_not_hidden_ones() -> None:
    ring = MocapRing.from_params(SynthParams(), floor_to_root_m=1.0)
    # a closed box (12 triangles) around the origin, and markers inside and outside it
    c = np.array([[x, y, z] for x in (-0.2, 0.2) for y in (-0.2, 0.2) for z in (-0.2, 0.2)])
    faces = np.array(
        [
            [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
            [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],
        ]
    )  # fmt: skip
    verts = np.vstack([c, [[0.0, 0.0, 0.0], [0.0, 0.0, 0.6], [0.0, 0.6, 0.0]]])
    up = np.array([0, 1.0, 0])
    vis = ring.visible(verts + up, faces, np.array([8, 9, 10]), up)
    assert vis.tolist() == [False, True, True]
    # corners of the box itself are on its surface: seen
    vis = ring.visible(verts + up, faces, np.arange(8), up)
    assert vis.all()


@pytest.fixture(scope="module")
def wave_seq() -> object:
    m = procedural_as_motion("jacks")
    cam = camera_profile("sr4000")
    prm = SynthParams(max_seconds=1.5, seed=3)
    return synthesize(m, cam, prm, sensor_profile("sr4000"), SceneParams(), name="jacks")


def test_sequence_contents(wave_seq: object) -> None:
    seq = wave_seq
    f = seq.frame_times_s.shape[0]  # type: ignore[attr-defined]
    assert f == 45
    assert seq.depth_m.shape == (f, 144, 176)  # type: ignore[attr-defined]
    assert seq.markers_cam.shape == (f, 39, 3)  # type: ignore[attr-defined]
    assert seq.marker_visible.mean() > 0.9  # type: ignore[attr-defined]
    # the actor stands 2-4 m in front of the camera, on the camera's axis
    z = seq.joints_cam[:, 0, 2]  # type: ignore[attr-defined]
    assert z.min() >= 2.0 and z.max() <= 4.0
    d = seq.depth_m  # type: ignore[attr-defined]
    assert (d > 0).mean() > 0.95 and np.isfinite(d).all()
    # a person's worth of pixels is nearer than the background
    bg = seq.background_m  # type: ignore[attr-defined]
    fg = (bg - d) > 0.2
    assert 800 < fg[0].sum() < 6000


def test_visible_front_markers_lie_on_the_rendered_surface() -> None:
    m = procedural_as_motion("wave")
    cam = camera_profile("sr4000")
    sensor = dataclasses.replace(
        SensorParams().only("noise", "bias"), noise_sigma_at_2m_m=0.01, bias_m=0.01
    )
    seq = synthesize(m, cam, SynthParams(max_seconds=1.0), sensor, SceneParams(), name="w")
    uv, d_marker = project(seq.markers_cam, cam)
    u = np.rint(uv[..., 0]).astype(int)
    v = np.rint(uv[..., 1]).astype(int)
    # markers on the front (camera side) of a frontal actor; lateral ones (LTHI, LKNE...)
    # sit on the silhouette, where the pixel may see past the body
    names = ("LFHD", "RFHD", "CLAV", "STRN", "LFWT", "RFWT", "LSHN", "RSHN", "LTOE", "RTOE")
    front = [i for i, n in enumerate(seq.marker_names) if n in names]
    err = []
    for k in range(d_marker.shape[0]):
        for i in front:
            if seq.marker_visible[k, i]:
                err.append(seq.depth_m[k, v[k, i], u[k, i]] - d_marker[k, i])
    e = np.array(err)
    assert e.size > 100
    sigma = 0.01 * (np.median(d_marker) / 2.0) ** 2
    # within the noise (plus the bias and the pixel's footprint on a curved surface)
    assert abs(np.median(e) - 0.01) < 0.01
    assert np.percentile(np.abs(e - 0.01), 90) < 3 * sigma + 0.02


def test_deterministic_and_seeded(wave_seq: object) -> None:
    m = procedural_as_motion("jacks")
    cam = camera_profile("sr4000")
    again = synthesize(
        m,
        cam,
        SynthParams(max_seconds=1.5, seed=3),
        sensor_profile("sr4000"),
        SceneParams(),
        name="jacks",
    )
    np.testing.assert_array_equal(again.depth_m, wave_seq.depth_m)  # type: ignore[attr-defined]
    other = synthesize(
        m,
        cam,
        SynthParams(max_seconds=1.5, seed=4),
        sensor_profile("sr4000"),
        SceneParams(),
        name="jacks",
    )
    assert not np.array_equal(other.depth_m, wave_seq.depth_m)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(other.markers_cam, wave_seq.markers_cam)  # type: ignore[attr-defined]


def test_suites_are_as_documented() -> None:
    std = SUITES["standard"]
    assert len(std) >= 8
    assert {e.camera for e in std} >= {"sr4000", "kinect1"}
    heldout = {e.motion for e in std if e.motion.startswith("heldout/")}
    assert heldout == {
        "heldout/11/11_01.amc", "heldout/16/16_15.amc",
        "heldout/141/141_01.amc", "heldout/141/141_04.amc",
    }  # fmt: skip
    assert any(abs(e.params.heading_deg) >= 30 for e in std)
    assert any(e.params.actor != SynthParams().actor for e in std)
    assert len(SUITES["quick"]) == 2


@pytest.mark.slow
def test_cli_synth_procedural_suite(runner: CliRunner, tmp_path: Path) -> None:
    out = tmp_path / "seq"
    r = runner.invoke(cli, ["synth", "--suite", "procedural", "--out", str(out), "-q"])
    assert r.exit_code == 0, r.output
    man = json.loads((out / "suite.json").read_text())
    assert [s["name"] for s in man["sequences"]] == [e.name for e in SUITES["procedural"]]
    seq = read_sequence(out / "p_jacks_kinect1.h5", load_depth=False)
    assert seq.camera.name == "kinect1" and seq.camera.depth_kind == "z"
    assert seq.provenance["command"].startswith("posetrack synth --suite procedural")
    assert seq.synth_config["sensor"]["quantize"] is True


def test_cli_synth_motion_files(runner: CliRunner, tmp_path: Path) -> None:
    mot = tmp_path / "m"
    runner.invoke(cli, ["make-motions", "--out", str(mot), "--seconds", "2", "--motion", "kick"])
    cfg = tmp_path / "c.toml"
    cfg.write_text("[sensor]\nnoise_sigma_at_2m_m = 0.0\n[synth]\nheading_deg = 10.0\n")
    out = tmp_path / "s"
    r = runner.invoke(
        cli,
        ["synth", str(mot / "kick.bvh"), "--out", str(out), "--camera", "camcube2", "--seed", "7",
         "--config", str(cfg), "-q"],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    seq = read_sequence(out / "kick_camcube2.h5")
    assert seq.depth_m.shape[1:] == (204, 204)
    assert seq.synth_config["sensor"]["noise_sigma_at_2m_m"] == 0.0
    assert seq.synth_config["synth"]["heading_deg"] == 10.0
    assert seq.synth_config["synth"]["seed"] == 7
    r = runner.invoke(cli, ["synth", "--out", str(out)])
    assert r.exit_code != 0 and "either MOTION files or --suite" in r.output
    r = runner.invoke(
        cli, ["synth", str(mot / "kick.bvh"), "--out", str(out), "--heading-deg", "80"]
    )
    assert r.exit_code == 2 and "heading_deg must be within" in r.output


@pytest.mark.slow
def test_cli_synth_same_seed_same_bytes(runner: CliRunner, tmp_path: Path) -> None:
    out = tmp_path / "s"
    args = ["synth", "--suite", "procedural", "--out", str(out), "--seed", "5", "-q"]
    assert runner.invoke(cli, args).exit_code == 0
    first = {p.name: p.read_bytes() for p in out.glob("*.h5")}
    assert runner.invoke(cli, args).exit_code == 0
    assert {p.name: p.read_bytes() for p in out.glob("*.h5")} == first
    assert runner.invoke(cli, [*args[:-3], "--seed", "6", "-q"]).exit_code == 0
    assert (out / "p_walk_sr4000.h5").read_bytes() != first["p_walk_sr4000.h5"]
