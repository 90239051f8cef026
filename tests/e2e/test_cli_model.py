"""``posetrack model``: OBJ and PNG output, shape options, posing by a mocap frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from posetrack_cli.main import cli

from posetrack.body.mesh import build_mesh
from posetrack.body.preview import preview_figure
from posetrack.body.skeleton import BodyShape, default_skeleton
from posetrack.body.skinning import skin
from posetrack.io.obj import read_obj

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def test_rest_pose_obj_and_png(runner: CliRunner, tmp_path: Path) -> None:
    obj = tmp_path / "x.obj"
    png = tmp_path / "x.png"
    res = runner.invoke(cli, ["model", "--out", str(obj), "--png", str(png)])
    assert res.exit_code == 0, res.output
    mesh = build_mesh(default_skeleton())
    assert res.output.count("\n") == 1
    assert f"{mesh.n_vertices} vertices" in res.output and f"{mesh.n_faces} faces" in res.output
    assert str(obj) in res.output and str(png) in res.output
    v, f = read_obj(obj)
    np.testing.assert_allclose(v, mesh.rest_vertices_m, atol=5e-7)
    np.testing.assert_array_equal(f, mesh.faces)
    data = png.read_bytes()
    assert data[:8] == PNG_SIGNATURE and len(data) > 10_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.obj", "x.png"]


def test_the_preview_has_its_axes_in_metres() -> None:
    """Issue 12: both views are labelled, in metres, at the mesh's own coordinates."""
    mesh = build_mesh(default_skeleton())
    v = mesh.rest_vertices_m
    fig = preview_figure(v, mesh.faces, title="rest pose")
    front, side = fig.axes
    assert front.get_xlabel() == "x, to the body's left (m)"
    assert front.get_ylabel() == "y, up (m)"
    assert side.get_xlabel() == "z, to the front (m)"
    # the limits are the vertices' extents in metres (5 % padding), not pixels
    span_x, span_y = np.ptp(v[:, 0]), np.ptp(v[:, 1])
    pad = 0.05 * max(span_x, span_y)
    assert front.get_xlim() == pytest.approx((v[:, 0].min() - pad, v[:, 0].max() + pad))
    assert front.get_ylim() == pytest.approx((v[:, 1].min() - pad, v[:, 1].max() + pad))
    assert side.get_ylim() == pytest.approx(front.get_ylim(), abs=0.05)
    # the side view looks from +X: its right is -Z, so its ticks show z itself
    assert side.get_xlim()[0] == pytest.approx(-v[:, 2].max() - 0.05 * max(np.ptp(v[:, 2]),
                                                                          span_y))  # fmt: skip
    assert side.xaxis.get_major_formatter()(-0.2, 0) == "0.2"
    assert fig.texts[0].get_text() == "rest pose"


def test_shape_options_reshape_the_mesh(runner: CliRunner, tmp_path: Path) -> None:
    obj = tmp_path / "tall.obj"
    args = ["model", "--out", str(obj), "--height-scale", "1.1", "--girth-scale", "0.9"]
    res = runner.invoke(cli, [*args, "--leg-length", "1.05"])
    assert res.exit_code == 0, res.output
    assert not (tmp_path / "tall.png").exists()
    v, _ = read_obj(obj)
    want = build_mesh(
        default_skeleton(BodyShape(height_scale=1.1, girth_scale=0.9, leg_length=1.05))
    )
    np.testing.assert_allclose(v, want.rest_vertices_m, atol=5e-7)
    default_height = np.ptp(build_mesh(default_skeleton()).rest_vertices_m[:, 1])
    assert np.ptp(v[:, 1]) > 1.1 * default_height


@pytest.mark.parametrize(
    "args",
    [["--height-scale", "5"], ["--girth-scale", "0.1"], ["--arm-length", "2.5"]],
)
def test_bad_shape_value_is_one_line(runner: CliRunner, tmp_path: Path, args: list[str]) -> None:
    obj = tmp_path / "x.obj"
    res = runner.invoke(cli, ["model", "--out", str(obj), *args])
    assert res.exit_code == 2
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1, res.output
    assert args[0] in lines[0] and "[0.5, 2.0]" in lines[0]
    assert not obj.exists()


def test_frame_needs_motion(runner: CliRunner, tmp_path: Path) -> None:
    res = runner.invoke(cli, ["model", "--out", str(tmp_path / "x.obj"), "--frame", "3"])
    assert res.exit_code == 2
    assert "--frame needs --motion" in res.output


def test_out_is_required(runner: CliRunner) -> None:
    res = runner.invoke(cli, ["model"])
    assert res.exit_code == 2 and "--out" in res.output


@pytest.mark.realdata
def test_pose_by_a_mocap_frame(runner: CliRunner, tmp_path: Path, cmu_dir: Path) -> None:
    load = pytest.importorskip(
        "posetrack.mocap.load",
        reason="posetrack.mocap.load cannot be imported (the mocap loader is not in yet)",
        exc_type=ImportError,
    )
    load_motion = load.load_motion
    amc = cmu_dir / "train" / "07" / "07_05.amc"
    motion = load_motion(amc)
    numbers = np.asarray(motion.source.frame_numbers)
    frame = int(numbers[len(numbers) // 2])
    obj = tmp_path / "posed.obj"
    png = tmp_path / "posed.png"
    res = runner.invoke(
        cli,
        [
            "model",
            "--out",
            str(obj),
            "--png",
            str(png),
            "--motion",
            str(amc),
            "--frame",
            str(frame),
        ],
    )
    assert res.exit_code == 0, res.output
    assert f"frame {frame}" in res.output
    sk = default_skeleton()
    mesh = build_mesh(sk)
    want = skin(motion.theta[int(np.flatnonzero(numbers == frame)[0])], sk, mesh)
    v, _ = read_obj(obj)
    np.testing.assert_allclose(v, want, atol=5e-7)
    assert not np.allclose(v, mesh.rest_vertices_m, atol=0.05)  # it is posed
    assert png.read_bytes()[:8] == PNG_SIGNATURE
    # a frame number the file does not have: a usage error naming the valid range
    bad = int(numbers.max()) + 1000
    res = runner.invoke(
        cli, ["model", "--out", str(tmp_path / "b.obj"), "--motion", str(amc), "--frame", str(bad)]
    )
    assert res.exit_code == 2
    assert f"{int(numbers.min())} to {int(numbers.max())}" in res.output
    assert not (tmp_path / "b.obj").exists()
