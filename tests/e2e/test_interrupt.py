"""Ctrl-C stops every command cleanly: one line, exit status 130, no temporary files.

The first tests run the real ``posetrack`` executable and send it SIGINT once it has
started working (its first progress line on standard error); the others check the
mechanism (:mod:`posetrack_cli.interrupt`) in-process.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from click.testing import CliRunner
from posetrack_cli import interrupt
from posetrack_cli.main import cli

from posetrack.camera import camera_profile
from posetrack.database.build import DatabaseParams, build_database
from posetrack.database.store import write_database
from posetrack.errors import Interrupted
from posetrack.io.sequence import read_sequence, write_sequence
from posetrack.mocap.procedural import ProceduralParams, write_procedural_set
from posetrack.synth.scene import SceneParams
from posetrack.synth.sensor import SensorParams
from posetrack.synth.suites import procedural_as_motion
from posetrack.synth.synthesize import SynthParams, synthesize

POSETRACK = Path(sys.executable).with_name("posetrack")
# a guard against a hung child, not a speed measurement: the child stops well within
# a few seconds, but the machine running the tests may be loaded
HANG_S = 30.0

pytestmark = pytest.mark.skipif(
    os.name == "nt" or not POSETRACK.exists(), reason="needs POSIX signals and the posetrack script"
)


def _temp_files(folder: Path) -> list[str]:
    if not folder.exists():
        return []
    return [p.name for p in folder.rglob("*") if p.name.startswith(".") or "tmp" in p.name]


def _interrupt_when(args: list[str], ready: str, cwd: Path) -> tuple[int, str]:
    """Run ``posetrack ARGS``, send SIGINT once ``ready`` appears on its standard error,
    and return its exit status and standard error."""
    chunks: list[bytes] = []
    seen = threading.Event()
    with subprocess.Popen(
        [str(POSETRACK), *args], cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    ) as proc:
        assert proc.stderr is not None
        fd = proc.stderr.fileno()

        def read_stderr() -> None:
            while data := os.read(fd, 4096):
                chunks.append(data)
                if ready.encode() in b"".join(chunks):
                    seen.set()
            seen.set()

        reader = threading.Thread(target=read_stderr, daemon=True)
        reader.start()
        try:
            assert seen.wait(120), "the command never started working"
            assert proc.poll() is None, "the command ended before it could be interrupted"
            time.sleep(0.3)
            proc.send_signal(signal.SIGINT)
            code = proc.wait(timeout=HANG_S)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        reader.join(5)
    return code, b"".join(chunks).decode("utf-8", "replace")


def _check_one_line(stderr: str) -> str:
    assert "Traceback" not in stderr and "Exception ignored" not in stderr, stderr
    assert "Aborted" not in stderr, stderr
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    said = [ln for ln in lines if ln.startswith("interrupted")]
    assert len(said) == 1 and lines[-1] == said[0], stderr
    return said[0]


@pytest.mark.slow
def test_ctrl_c_stops_synth(tmp_path: Path) -> None:
    motions = tmp_path / "motions"
    write_procedural_set(motions, ProceduralParams(seconds=4.0), names=["kick", "walk"])
    out = tmp_path / "seq"
    code, err = _interrupt_when(["synth", str(motions), "--out", str(out)], "rendering", tmp_path)
    assert code == 130, err
    line = _check_one_line(err)
    assert _temp_files(out) == []
    files = sorted(out.glob("*.h5")) if out.exists() else []
    if files:
        assert line == f"interrupted; {len(files)} of 2 sequences written to {out}"
        for f in files:  # each one complete
            assert read_sequence(f, load_depth=False).n_frames > 0
        assert not (out / "suite.json").exists()
    else:
        assert line == "interrupted; nothing written"
        assert not out.exists()  # the command made the folder, and removed it again


@pytest.fixture(scope="module")
def db_and_sequence(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("interrupt")
    motions = root / "motions"
    write_procedural_set(motions, ProceduralParams(seconds=1.0), names=["walk", "kick"])
    db, _ = build_database([motions], params=DatabaseParams(threshold_m=0.05))
    db_path = root / "db.h5"
    write_database(db, db_path)
    seq = synthesize(
        procedural_as_motion("kick"),
        camera_profile("sr4000"),
        SynthParams(max_seconds=3.0),
        SensorParams().clean(),
        SceneParams(),
        name="kick",
    )
    seq_path = root / "kick.h5"
    write_sequence(seq, seq_path)
    return db_path, seq_path


@pytest.mark.slow
def test_ctrl_c_stops_track(tmp_path: Path, db_and_sequence: tuple[Path, Path]) -> None:
    db_path, seq_path = db_and_sequence
    out = tmp_path / "res"
    args = ["track", str(seq_path), "--db", str(db_path), "--out", str(out)]
    code, err = _interrupt_when(args, "tracking", tmp_path)
    assert code == 130, err
    assert _check_one_line(err) == "interrupted; nothing written"
    assert _temp_files(out) == []
    assert list(out.glob("*.h5")) == []


# ---------------------------------------------------------------- the mechanism


def test_first_ctrl_c_waits_for_a_safe_point() -> None:
    before = signal.getsignal(signal.SIGINT)
    with interrupt.InterruptGuard(grace_s=30.0) as guard:
        signal.raise_signal(signal.SIGINT)  # the handler only records it
        assert guard.requested
        with pytest.raises(Interrupted):
            interrupt.checkpoint()
    assert signal.getsignal(signal.SIGINT) is before
    assert interrupt.current() is None
    interrupt.checkpoint()  # no guard: nothing to do


def test_no_safe_point_within_the_grace_period_stops_anyway() -> None:
    with interrupt.InterruptGuard(grace_s=0.1), pytest.raises(KeyboardInterrupt):
        signal.raise_signal(signal.SIGINT)
        for _ in range(600):  # a command without progress reports
            time.sleep(0.05)


def test_second_ctrl_c_stops_at_once() -> None:
    with interrupt.InterruptGuard(grace_s=30.0), pytest.raises(KeyboardInterrupt):
        signal.raise_signal(signal.SIGINT)
        signal.raise_signal(signal.SIGINT)


def test_summary_lines(tmp_path: Path) -> None:
    with interrupt.InterruptGuard() as guard:
        assert guard.summary() == "interrupted; nothing written"
        interrupt.expect_outputs(12, "sequences", tmp_path)
        assert guard.summary() == "interrupted; nothing written"
        interrupt.output_written(tmp_path / "a.h5")
        interrupt.output_written(tmp_path / "b.h5")
        assert guard.summary() == f"interrupted; 2 of 12 sequences written to {tmp_path}"


def _fake_render(stop_with: BaseException | None) -> Callable[..., list[Path]]:
    def render_jobs(
        jobs: object, out_dir: object, *, progress: Callable[[str, int, int], None], **kw: object
    ) -> list[Path]:
        signal.raise_signal(signal.SIGINT)  # Ctrl-C while a kernel runs ...
        if stop_with is not None:
            raise stop_with  # ... which the kernel turns into something else
        progress("rendering x", 1, 2)  # ... or the next progress report
        raise AssertionError("not interrupted")

    return render_jobs


@pytest.mark.parametrize(
    "stop_with",
    [
        None,
        SystemError("CPUDispatcher(<function _kernel>) returned a result with an exception set"),
        KeyboardInterrupt(),
    ],
    ids=["progress", "numba-systemerror", "keyboardinterrupt"],
)
def test_group_turns_an_interrupt_into_one_line_and_130(
    runner: CliRunner,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    stop_with: BaseException | None,
) -> None:
    import posetrack_cli.synth

    monkeypatch.setattr(posetrack_cli.synth, "render_jobs", _fake_render(stop_with))
    r = runner.invoke(cli, ["synth", "--suite", "procedural", "--out", str(tmp_path / "s"), "-q"])
    assert r.exit_code == 130, r.output
    assert r.output.strip() == "interrupted; nothing written"


def test_interrupt_summary_names_files_written_since_the_start(tmp_path: Path) -> None:
    out = tmp_path / "res"
    out.mkdir()
    (out / "old.h5").write_text("x")
    old = (out / "old.h5").stat().st_mtime - 3600  # an hour before it was written
    os.utime(out / "old.h5", (old, old))
    with interrupt.InterruptGuard(grace_s=30.0) as guard:
        guard._outputs = [out, tmp_path / "mesh.obj"]  # what the handler reads from --out
        (out / "new.h5").write_text("y")
        (out / ".new.h5.posetrack-h-1-abc.h5.tmp").write_text("z")
        assert guard.summary() == f"interrupted; 1 file written to {out}"
        (tmp_path / "mesh.obj").write_text("v")
        assert re.fullmatch(
            r"interrupted; 1 file written to .*; .*mesh\.obj written", guard.summary()
        )
