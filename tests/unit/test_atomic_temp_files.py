"""Temporary files of atomic writes: named as posetrack's, removed on an interrupt, and
removed by the next write when a killed process left them behind."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from posetrack.io.atomic import (
    STALE_AFTER_S,
    atomic_path,
    remove_stale_temp_files,
    temp_prefix,
    write_text_atomic,
)

HOST = re.sub(r"[^A-Za-z0-9]", "", socket.gethostname())[:24]


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_temp_file_names_say_whose_they_are(tmp_path: Path) -> None:
    with atomic_path(tmp_path / "db.h5", suffix=".h5.tmp") as tmp:
        assert tmp.parent == tmp_path
        assert tmp.name.startswith(f".db.h5.posetrack-{HOST}-{os.getpid()}-")
        assert tmp.name.endswith(".h5.tmp")
        assert tmp.name.startswith(temp_prefix(tmp_path / "db.h5"))
        tmp.write_text("x")
    assert [p.name for p in tmp_path.iterdir()] == ["db.h5"]


def test_keyboard_interrupt_removes_the_temp_file_and_keeps_the_old_target(
    tmp_path: Path,
) -> None:
    target = tmp_path / "a.json"
    target.write_text("old")
    with pytest.raises(KeyboardInterrupt), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise KeyboardInterrupt
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]
    assert target.read_text() == "old"


def test_stale_temp_files_are_removed_and_no_others(tmp_path: Path) -> None:
    # "now" is the file system's own clock, read from a file made here (no wall clock)
    stamp = tmp_path / "stamp"
    stamp.write_text("")
    now = stamp.stat().st_mtime
    stamp.unlink()
    dead = _dead_pid()
    names = {
        "dead": f".a.h5.posetrack-{HOST}-{dead}-abc12345.h5.tmp",
        "mine": f".b.h5.posetrack-{HOST}-{os.getpid()}-abc12345.h5.tmp",
        "alive": f".c.h5.posetrack-{HOST}-{os.getppid()}-abc12345.h5.tmp",
        "elsewhere": f".d.h5.posetrack-otherhost-{dead}-abc12345.h5.tmp",
        "elsewhere_old": f".e.h5.posetrack-otherhost-{os.getpid()}-abc12345.tmp",
        "alive_old": f".f.h5.posetrack-{HOST}-{os.getppid()}-abc12345.part",
        "not_ours": ".g.h5.k2v9x0aq.tmp",
        "not_hidden": f"h.h5.posetrack-{HOST}-{dead}-abc12345.tmp",
        "result": "walk.hybrid.h5",
    }
    for name in names.values():
        (tmp_path / name).write_text("x")
    old = now - STALE_AFTER_S - 60
    for key in ("elsewhere_old", "alive_old", "not_ours"):
        os.utime(tmp_path / names[key], (old, old))
    (tmp_path / f".dir.posetrack-{HOST}-{dead}-abc12345.tmp").mkdir()
    removed = remove_stale_temp_files(tmp_path, now_s=now)
    assert sorted(p.name for p in removed) == sorted(
        names[k] for k in ("dead", "elsewhere_old", "alive_old")
    )
    kept = {names[k] for k in ("mine", "alive", "elsewhere", "not_ours", "not_hidden", "result")}
    kept.add(f".dir.posetrack-{HOST}-{dead}-abc12345.tmp")  # not a file
    assert {p.name for p in tmp_path.iterdir()} == kept
    assert remove_stale_temp_files(tmp_path / "missing") == []


_WRITER = """
import sys, time
from posetrack.io.atomic import atomic_path
with atomic_path(sys.argv[1], suffix=".h5.tmp") as tmp:
    tmp.write_text("half")
    print("writing", flush=True)
    time.sleep(120)
"""


@pytest.mark.skipif(os.name == "nt", reason="needs SIGKILL")
def test_temp_file_of_a_killed_writer_goes_with_the_next_write(tmp_path: Path) -> None:
    with subprocess.Popen(
        [sys.executable, "-c", _WRITER, str(tmp_path / "db.h5")], stdout=subprocess.PIPE
    ) as proc:
        assert proc.stdout is not None
        assert proc.stdout.readline() == b"writing\n"
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    left = [p.name for p in tmp_path.iterdir()]
    assert len(left) == 1 and left[0].startswith(f".db.h5.posetrack-{HOST}-{proc.pid}-")
    write_text_atomic(tmp_path / "other.json", "{}")
    assert [p.name for p in tmp_path.iterdir()] == ["other.json"]
