"""``--out`` under a regular file, or where nothing can be written: one line, exit 2.

Every command that writes reports such an output path as one line naming the path and
the reason (no traceback), exits with status 2 and leaves nothing behind.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image
from posetrack_cli.main import cli

from posetrack.camera import camera_profile
from posetrack.database.build import DatabaseParams, build_database
from posetrack.database.store import write_database
from posetrack.errors import OutputError
from posetrack.io.atomic import atomic_path, check_output_path, ensure_folder, output_folder
from posetrack.io.sequence import write_sequence
from posetrack.mocap.procedural import ProceduralParams, write_procedural_set
from posetrack.synth.scene import SceneParams
from posetrack.synth.sensor import SensorParams
from posetrack.synth.suites import procedural_as_motion
from posetrack.synth.synthesize import SynthParams, synthesize


@dataclasses.dataclass(frozen=True)
class Inputs:
    motions: Path
    db: Path
    sequence: Path
    frames: Path
    intrinsics: Path
    scratch: Path


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> Inputs:
    root = tmp_path_factory.mktemp("out_errors")
    motions = root / "motions"
    write_procedural_set(motions, ProceduralParams(seconds=0.5), names=["walk"])
    db, _ = build_database([motions], params=DatabaseParams(threshold_m=0.05))
    write_database(db, root / "db.h5")
    seq = synthesize(
        procedural_as_motion("walk"),
        camera_profile("sr4000"),
        SynthParams(max_seconds=0.2),
        SensorParams().clean(),
        SceneParams(),
        name="walk",
    )
    write_sequence(seq, root / "walk.h5")
    frames = root / "frames"
    frames.mkdir()
    for k in range(2):
        Image.fromarray(np.full((6, 8), 1500 + k, dtype=np.uint16)).save(frames / f"d_{k}.png")
    cam = root / "cam.json"
    cam.write_text(
        json.dumps({"fx": 10.0, "fy": 10.0, "cx": 3.5, "cy": 2.5, "width": 8, "height": 6})
    )
    return Inputs(motions, root / "db.h5", root / "walk.h5", frames, cam, root)


#: command → its arguments, given the inputs and the folder to write under
COMMANDS: dict[str, Callable[[Inputs, Path], list[str]]] = {
    "build-db": lambda i, o: ["build-db", str(i.motions), "--out", str(o / "db.h5"), "-q"],
    "synth": lambda i, o: ["synth", str(i.motions / "walk.bvh"), "--out", str(o / "seq"), "-q"],
    "track": lambda i, o: [
        "track", str(i.sequence), "--db", str(i.db), "--out", str(o / "res"), "-q"
    ],
    "import": lambda i, o: [
        "import", str(i.frames), "--intrinsics", str(i.intrinsics), "--out", str(o / "s.h5"), "-q"
    ],
    "model": lambda i, o: ["model", "--out", str(o / "m.obj")],
    "model-png": lambda i, o: [
        "model", "--out", str(i.scratch / "ok.obj"), "--png", str(o / "p.png")
    ],
    "make-motions": lambda i, o: ["make-motions", "--out", str(o / "mot"), "--seconds", "0.5"],
    "bench-extrema": lambda i, o: [
        "bench-extrema", str(i.sequence), "--out", str(o / "e.json"), "--frames", "1",
        "--repeats", "1",
    ],
}  # fmt: skip


def _unwritable_folder(tmp_path: Path) -> Iterator[Path]:
    if os.geteuid() != 0:
        folder = tmp_path / "locked"
        folder.mkdir()
        folder.chmod(0o555)
        try:
            yield folder
        finally:
            folder.chmod(0o755)
        return
    # root may write anywhere on a normal file system; sysfs refuses new files even to root
    try:
        fd, name = tempfile.mkstemp(dir="/sys")
    except OSError:
        yield Path("/sys")
        return
    os.close(fd)
    os.unlink(name)
    pytest.skip("no folder this user cannot write to")


@pytest.fixture()
def unwritable(tmp_path: Path) -> Iterator[Path]:
    yield from _unwritable_folder(tmp_path)


def _one_line(output: str) -> str:
    lines = [ln for ln in output.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in output, output
    assert lines[0].startswith("posetrack: error: "), output
    return lines[0]


def _given_out(args: list[str]) -> str:
    return args[args.index("--png") + 1] if "--png" in args else args[args.index("--out") + 1]


def _names_the_output(line: str, given: str) -> bool:
    """Whether ``line`` names the output, or the folder of it that could not be made."""
    p = Path(given)
    return any(str(q) in line for q in (p, *p.parents) if not q.exists())


@pytest.mark.parametrize("command", list(COMMANDS))
def test_out_under_a_regular_file(
    runner: CliRunner, inputs: Inputs, tmp_path: Path, command: str
) -> None:
    blocker = tmp_path / "afile"
    blocker.write_text("not a folder\n")
    args = COMMANDS[command](inputs, blocker / "sub")
    r = runner.invoke(cli, args)
    assert r.exit_code == 2, r.output
    line = _one_line(r.output)
    assert _given_out(args) in line and f"{blocker} is a file, not a folder" in line, line
    assert blocker.read_text() == "not a folder\n"


@pytest.mark.parametrize("command", list(COMMANDS))
def test_out_where_nothing_can_be_written(
    runner: CliRunner, inputs: Inputs, unwritable: Path, command: str
) -> None:
    before = sorted(os.listdir(unwritable))
    args = COMMANDS[command](inputs, unwritable / f"posetrack-test-{os.getpid()}")
    r = runner.invoke(cli, args)
    assert r.exit_code == 2, r.output
    line = _one_line(r.output)
    assert _names_the_output(line, _given_out(args)), line
    assert re.search(r"permission denied|not permitted|read-only", line), line
    assert sorted(os.listdir(unwritable)) == before


# ---------------------------------------------------------------- the library


def test_atomic_path_names_the_target_and_the_blocking_file(tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("x")
    target = tmp_path / "afile" / "x" / "db.h5"
    with pytest.raises(OutputError) as info, atomic_path(target):
        pytest.fail("no temporary file can exist there")
    assert (
        str(info.value) == f"{target}: cannot write: {tmp_path / 'afile'} is a file, not a folder"
    )
    with pytest.raises(OutputError, match="it is a folder"), atomic_path(tmp_path) as tmp:
        tmp.write_text("y")
    assert [p.name for p in tmp_path.iterdir()] == ["afile"]


def test_check_output_path(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    check_output_path(tmp_path / "new" / "deeper" / "a.h5")
    check_output_path(tmp_path / "new", folder=True)
    with pytest.raises(OutputError, match="it is a file, not a folder"):
        check_output_path(tmp_path / "f", folder=True)
    with pytest.raises(OutputError, match="it is a folder"):
        check_output_path(tmp_path)
    with pytest.raises(OutputError, match="f is a file, not a folder"):
        check_output_path(tmp_path / "f" / "a.h5")
    assert [p.name for p in tmp_path.iterdir()] == ["f"]


def test_output_folder_removes_only_the_empty_folders_it_made(tmp_path: Path) -> None:
    (tmp_path / "kept").mkdir()
    with pytest.raises(RuntimeError), output_folder(tmp_path / "kept"):
        raise RuntimeError
    assert (tmp_path / "kept").is_dir()
    with pytest.raises(RuntimeError), output_folder(tmp_path / "a" / "b" / "c"):
        raise RuntimeError
    assert not (tmp_path / "a").exists()
    with pytest.raises(KeyboardInterrupt), output_folder(tmp_path / "a" / "b") as out:
        (out / "done.h5").write_text("complete")
        raise KeyboardInterrupt
    assert (tmp_path / "a" / "b" / "done.h5").exists()
    assert ensure_folder(tmp_path / "a" / "b") == []
    assert ensure_folder(tmp_path / "n" / "m") == [tmp_path / "n", tmp_path / "n" / "m"]
