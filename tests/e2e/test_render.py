"""``posetrack render``: PNG frames and animated GIFs of a tracking result."""

from __future__ import annotations

import dataclasses
import os
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image
from posetrack_cli.main import cli

from posetrack.camera import camera_profile
from posetrack.database.build import DatabaseParams, build_database
from posetrack.database.store import read_database, write_database
from posetrack.io.result import read_result, write_result
from posetrack.io.sequence import SequenceReader, read_sequence, write_sequence
from posetrack.mocap.procedural import ProceduralParams, write_procedural_set
from posetrack.provenance import file_sha256, make_provenance
from posetrack.render import (
    BodyModel,
    FrameRangeError,
    database_from_provenance,
    output_kind,
    parse_frames,
    render_frame,
    render_result,
)
from posetrack.synth.scene import SceneParams
from posetrack.synth.sensor import SensorParams
from posetrack.synth.suites import procedural_as_motion
from posetrack.synth.synthesize import SynthParams, synthesize
from posetrack.tracking.prepare import prepare
from posetrack.tracking.tracker import TrackerParams, track_sequence

N_FRAMES = 4
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def tracked(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(result file, database file) of a short tracked procedural sequence."""
    folder = tmp_path_factory.mktemp("render")
    motions = folder / "motions"
    write_procedural_set(motions, ProceduralParams(seconds=2.0))
    db, _ = build_database([motions], params=DatabaseParams(threshold_m=0.05))
    db_path = folder / "db.h5"
    write_database(db, db_path)
    prm = SynthParams(actor_height_scale=1.0, actor_girth_scale=1.0, max_seconds=1.0)
    seq = synthesize(
        procedural_as_motion("wave"),
        camera_profile("sr4000"),
        prm,
        SensorParams().clean(),
        SceneParams(),
        name="wave",
    )
    seq = dataclasses.replace(
        seq,
        depth_m=seq.depth_m[:N_FRAMES],  # type: ignore[index]
        frame_times_s=seq.frame_times_s[:N_FRAMES],
        source_frame=seq.source_frame[:N_FRAMES],
        source_file_index=None,
        markers_cam=None if seq.markers_cam is None else seq.markers_cam[:N_FRAMES],
        marker_visible=None if seq.marker_visible is None else seq.marker_visible[:N_FRAMES],
        joints_cam=None if seq.joints_cam is None else seq.joints_cam[:N_FRAMES],
        theta=None if seq.theta is None else seq.theta[:N_FRAMES],
    )
    seq_path = folder / "wave.h5"
    write_sequence(seq, seq_path)
    prov = make_provenance(command="test", config={}, inputs=[seq_path, db_path])
    res = track_sequence(seq_path, read_database(db_path), TrackerParams(), provenance=prov)
    res_path = folder / "wave.hybrid.h5"
    write_result(res, res_path)
    return res_path, db_path


def test_parse_frames() -> None:
    assert parse_frames("1:3", 4) == range(1, 3)
    assert parse_frames(":", 4) == range(0, 4)
    assert parse_frames("2:", 4) == range(2, 4)
    assert parse_frames(":2", 4) == range(0, 2)
    assert parse_frames("3", 4) == range(3, 4)
    for bad in ("3:2", "0:5", "4", "a:b", "", "1:2:3", "-1:2", "2:2"):
        with pytest.raises(FrameRangeError, match=r"0 <= A < B <= 4"):
            parse_frames(bad, 4)


def test_output_kind() -> None:
    assert output_kind("a/b.GIF") == "gif"
    assert output_kind("a/f_{frame:04d}.png") == "pattern"
    assert output_kind("a/out") == "dir"
    assert output_kind("a/one.PNG") == "png"


def test_render_out_png_writes_that_file_not_a_folder(
    tracked: tuple[Path, Path], tmp_path: Path, runner: CliRunner
) -> None:
    """Issue 9.14: ``--out x.png`` used to create a folder named x.png."""
    res_path, _ = tracked
    out = tmp_path / "x.png"
    r = runner.invoke(cli, ["render", str(res_path), "--frames", "2", "--out", str(out), "-q"])
    assert r.exit_code == 0, r.output
    assert out.is_file() and out.read_bytes()[:8] == PNG_SIGNATURE
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.png"]
    # several frames into one PNG, or another image format: one line, exit 2, nothing
    for args, needle in (
        (["--frames", "0:3", "--out", str(tmp_path / "y.png")], "one PNG file holds one frame"),
        (["--frames", "1", "--out", str(tmp_path / "z.jpg")], "render writes PNG or GIF"),
    ):
        r = runner.invoke(cli, ["render", str(res_path), *args, "-q"])
        assert r.exit_code == 2, r.output
        lines = [ln for ln in r.output.splitlines() if ln.strip()]
        assert len(lines) == 1 and needle in lines[0], r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.png"]


@pytest.mark.parametrize("command", ["render", "evaluate", "track", "db-info", "compare"])
def test_a_fifo_input_is_refused_not_waited_on(
    command: str, tmp_path: Path, runner: CliRunner
) -> None:
    """Issue 9.14: a FIFO with an input's name made readers wait forever."""
    fifo = tmp_path / "x.h5"
    os.mkfifo(fifo)
    args = {
        "render": ["render", str(fifo), "--out", str(tmp_path / "o")],
        "evaluate": ["evaluate", str(fifo), "--out", str(tmp_path / "r")],
        "track": ["track", str(fifo), "--db", str(fifo), "--out", str(tmp_path / "t")],
        "db-info": ["db-info", str(fifo)],
        "compare": ["compare", str(fifo), str(fifo)],
    }[command]
    r = runner.invoke(cli, args)
    assert r.exit_code == 2, r.output
    assert "is a FIFO (named pipe), not a" in r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.h5"]


def test_pngs_into_a_folder(tracked: tuple[Path, Path], tmp_path: Path, runner: CliRunner) -> None:
    res_path, _ = tracked
    out = tmp_path / "frames"
    r = runner.invoke(cli, ["render", str(res_path), "--frames", "1:3", "--out", str(out), "-q"])
    assert r.exit_code == 0, r.output
    assert "warning" not in r.output  # the database was found through the provenance
    files = sorted(out.iterdir())
    assert [p.name for p in files] == ["wave_00001.png", "wave_00002.png"]
    for p in files:
        assert p.read_bytes()[:8] == PNG_SIGNATURE
        with Image.open(p) as im:
            assert im.size == (800, 360)


def test_pngs_with_a_pattern_and_no_database(tracked: tuple[Path, Path], tmp_path: Path) -> None:
    res_path, _ = tracked
    res = read_result(res_path)
    out = render_result(res, [0, 3], tmp_path / "x_{frame:03d}.png", dpi=40)
    assert [p.name for p in out.paths] == ["x_000.png", "x_003.png"]
    assert all(p.read_bytes()[:8] == PNG_SIGNATURE for p in out.paths)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_gif(tracked: tuple[Path, Path], tmp_path: Path, runner: CliRunner) -> None:
    res_path, db_path = tracked
    out = tmp_path / "anim.gif"
    r = runner.invoke(
        cli,
        ["render", str(res_path), "--frames", "0:4", "--out", str(out), "--db", str(db_path), "-q"],
    )
    assert r.exit_code == 0, r.output
    assert out.read_bytes()[:6] == b"GIF89a"
    with Image.open(out) as im:
        assert im.n_frames == N_FRAMES
        assert im.is_animated
    assert sorted(p.name for p in tmp_path.iterdir()) == ["anim.gif"]


def test_database_from_provenance_and_body_model(tracked: tuple[Path, Path]) -> None:
    res_path, db_path = tracked
    res = read_result(res_path)
    assert database_from_provenance(res) == db_path
    body = BodyModel.from_database(read_database(db_path))
    v = body.vertices_cam(res.theta[0])
    # the posed mesh surrounds the estimated joints, in front of the camera
    assert np.all(v[:, 2] > 0.5)
    lo, hi = v.min(axis=0), v.max(axis=0)
    assert np.all(res.joints_cam[0] >= lo - 0.05) and np.all(res.joints_cam[0] <= hi + 0.05)


def test_bad_range_exits_2(tracked: tuple[Path, Path], tmp_path: Path, runner: CliRunner) -> None:
    res_path, _ = tracked
    r = runner.invoke(
        cli, ["render", str(res_path), "--frames", "2:9", "--out", str(tmp_path / "o")]
    )
    assert r.exit_code == 2
    errors = [ln for ln in r.output.splitlines() if "Error" in ln]
    assert len(errors) == 1, r.output
    assert "--frames" in errors[0] and "0 <= A < B <= 4" in errors[0]
    assert not (tmp_path / "o").exists()


def _moved_copy(res_path: Path, moved: Path, gone: Path) -> None:
    """A copy of the result whose sequence is recorded at ``gone`` (and by its SHA-256)."""
    moved.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(res_path, moved)
    with h5py.File(moved, "a") as h5:
        sha = file_sha256(h5.attrs["sequence_file"])
        h5.attrs["sequence_file"] = str(gone)
        h5.attrs["sequence_sha256"] = sha
        if "sequence_file_rel" in h5.attrs:
            del h5.attrs["sequence_file_rel"]


def test_a_moved_sequence_is_found_with_sequences_dir(
    tracked: tuple[Path, Path], tmp_path: Path, runner: CliRunner
) -> None:
    res_path, _ = tracked
    res = read_result(res_path)
    moved = tmp_path / "r" / "wave.hybrid.h5"  # as if the sequence had gone elsewhere
    gone = tmp_path / "gone" / "wave.h5"
    _moved_copy(res_path, moved, gone)
    seqs = tmp_path / "s"
    seqs.mkdir()
    shutil.copy(res.sequence_file, seqs / "renamed.h5")
    r = runner.invoke(cli, ["render", str(moved), "--frames", "0", "--out", str(tmp_path / "o")])
    assert r.exit_code == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and str(gone) in lines[0]
    r = runner.invoke(
        cli,
        ["render", str(moved), "--frames", "0", "--out", str(tmp_path / "o"),
         "--sequences", str(seqs), "-q"],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    assert [p.name for p in (tmp_path / "o").iterdir()] == ["wave_00000.png"]


def test_a_changed_sequence_is_refused_unless_given(
    tracked: tuple[Path, Path], tmp_path: Path, runner: CliRunner
) -> None:
    res_path, _ = tracked
    res = read_result(res_path)
    seq = read_sequence(res.sequence_file)
    assert seq.depth_m is not None
    changed = tmp_path / "s" / "wave.h5"
    write_sequence(dataclasses.replace(seq, depth_m=seq.depth_m * 1.01), changed)
    moved = tmp_path / "r" / "wave.hybrid.h5"
    _moved_copy(res_path, moved, tmp_path / "gone.h5")
    out = tmp_path / "o"
    r = runner.invoke(
        cli, ["render", str(moved), "--frames", "0", "--out", str(out), "--sequences",
              str(changed.parent)],
    )  # fmt: skip
    assert r.exit_code == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and str(moved) in lines[0] and str(changed) in lines[0]
    assert "SHA-256" in lines[0] and not out.exists()
    r = runner.invoke(
        cli, ["render", str(moved), "--frames", "0", "--out", str(out), "--sequence",
              str(changed), "-q"],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    assert "is not the sequence" in r.stderr


def test_the_depth_panel_has_a_colour_bar_in_metres(tracked: tuple[Path, Path]) -> None:
    """Issue 12: a colour bar says what the depth colours mean, in metres."""
    res_path, _ = tracked
    res = read_result(res_path)
    with SequenceReader(res.sequence_file) as reader:
        seq = reader.sequence
        depth = reader.read_frame(1)
        fig = render_frame(res, seq, 1, depth)
    assert len(fig.axes) == 3  # depth, its colour bar, the 3-D view (in that order)
    depth_ax = fig.axes[0]
    (im,) = depth_ax.images
    assert im.colorbar is not None and im.colorbar.ax is fig.axes[1]
    label = im.colorbar.ax.get_ylabel()
    want = {"radial": "distance along the ray (m)", "z": "depth (m)"}
    assert label == want[seq.camera.depth_kind]
    valid = np.asarray(depth)[np.asarray(depth) > 0]
    assert im.get_clim() == pytest.approx((valid.min(), valid.max()))  # metres, not mm
    assert 0.5 < valid.min() < valid.max() < 15.0
    # the 3-D panel shows the cloud the tracker prepares, not the background's noise
    prep = prepare(depth, seq.background_m, seq.camera)
    cloud = fig.axes[2].collections[0]
    assert len(cloud.get_offsets()) == min(int(prep.mask.sum()), 4000)
