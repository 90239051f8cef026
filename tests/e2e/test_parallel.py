"""Parallel and distributed runs (``--jobs``, ``--scheduler``, ``posetrack sweep``) on the
quick suite: a ``LocalCluster`` of two worker processes, and a real Dask scheduler and
worker started as subprocesses on 127.0.0.1, each compared with a serial run; a worker
killed in the middle of a task; a resumed sweep.

Everything these tests start they stop (the scheduler and workers in ``finally``).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from posetrack_cli.main import cli

from posetrack.io.result import read_result

# cluster start-up and tracking: tens of seconds
pytestmark = pytest.mark.slow

RESULT_ARRAYS = ("theta", "joints_cam", "markers_cam", "winner", "vote_m", "tracked", "extrema_cam")
GRID = '"localopt.iterations" = [4, 6]\nmodes = ["hybrid", "db"]\n'


def _ok(args: list[str]) -> str:
    r = CliRunner().invoke(cli, args, catch_exceptions=False)
    assert r.exit_code == 0, r.output
    return r.output


@pytest.fixture(scope="module")
def quick(cmu_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The quick suite (0.7 s of each motion), a small database and serial results."""
    root = tmp_path_factory.mktemp("parallel")
    env_data = str(cmu_dir.parent)
    old = os.environ.get("POSETRACK_DATA")
    os.environ["POSETRACK_DATA"] = env_data
    try:
        _ok(["synth", "--suite", "quick", "--max-seconds", "0.7", "--out", str(root / "seq"), "-q"])
    finally:
        if old is None:
            os.environ.pop("POSETRACK_DATA", None)
        else:
            os.environ["POSETRACK_DATA"] = old
    _ok(["build-db", str(cmu_dir / "train" / "01"), str(cmu_dir / "train" / "07"),
         "--out", str(root / "db.h5"), "--threshold-m", "0.03", "-q"])  # fmt: skip
    _ok(["track", str(root / "seq"), "--db", str(root / "db.h5"), "--out", str(root / "serial"),
         "-q"])  # fmt: skip
    (root / "grid.toml").write_text(GRID)
    _ok(["sweep", str(root / "grid.toml"), str(root / "seq"), "--db", str(root / "db.h5"),
         "--out", str(root / "sweep-serial"), "-q"])  # fmt: skip
    return {
        "root": root,
        "seq": root / "seq",
        "db": root / "db.h5",
        "serial": root / "serial",
        "grid": root / "grid.toml",
        "sweep": root / "sweep-serial",
    }


def _same_results(a: Path, b: Path) -> None:
    """Every result of folder ``a`` has a twin in ``b`` with identical arrays."""
    names = sorted(p.name for p in a.glob("*.h5"))
    assert names and names == sorted(p.name for p in b.glob("*.h5"))
    for n in names:
        ra, rb = read_result(a / n), read_result(b / n)
        for k in RESULT_ARRAYS:
            assert np.array_equal(getattr(ra, k), getattr(rb, k), equal_nan=True), (n, k)


def _same_sweep(a: Path, b: Path) -> None:
    """Two sweep tables with the same rows, the timing apart."""
    ta = pd.read_csv(a / "sweep.csv").drop(columns="median_ms_per_frame")
    tb = pd.read_csv(b / "sweep.csv").drop(columns="median_ms_per_frame")
    keys = ["config", "sequence"]
    ta, tb = (
        ta.sort_values(keys).reset_index(drop=True),
        tb.sort_values(keys).reset_index(drop=True),
    )
    assert len(ta) == 8  # 2 x 2 configurations x 2 sequences
    pd.testing.assert_frame_equal(ta, tb)


def test_local_cluster_gives_the_serial_results(quick: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "jobs2"
    text = _ok(["track", str(quick["seq"]), "--db", str(quick["db"]), "--out", str(out),
                "--jobs", "2", "-q"])  # fmt: skip
    assert text.count("frames,") == 2
    _same_results(quick["serial"], out)
    sweep = tmp_path / "sweep"
    _ok(["sweep", str(quick["grid"]), str(quick["seq"]), "--db", str(quick["db"]),
         "--out", str(sweep), "--jobs", "2", "-q"])  # fmt: skip
    _same_sweep(quick["sweep"], sweep)


def _datasets(path: Path) -> dict[str, np.ndarray]:
    import h5py

    out: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as f:
        f.visititems(
            lambda name, obj: out.update({name: obj[()]}) if isinstance(obj, h5py.Dataset) else None
        )
    return out


def test_local_cluster_renders_and_evaluates_as_one_process(
    quick: dict[str, Path], cmu_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("POSETRACK_DATA", str(cmu_dir.parent))
    seq = tmp_path / "seq"
    _ok(["synth", "--suite", "quick", "--max-seconds", "0.7", "--out", str(seq), "--jobs", "2",
         "-q"])  # fmt: skip
    serial = sorted(quick["seq"].glob("*.h5"))
    assert [p.name for p in sorted(seq.glob("*.h5"))] == [p.name for p in serial]
    for p in serial:
        a, b = _datasets(p), _datasets(seq / p.name)
        assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a), p.name
    manifest = [
        json.loads((d / "suite.json").read_text())["sequences"] for d in (seq, quick["seq"])
    ]
    assert manifest[0] == manifest[1]
    reports = []
    for jobs in ("1", "2"):
        out = tmp_path / f"report{jobs}"
        _ok(["evaluate", str(quick["serial"]), "--out", str(out), "--jobs", jobs, "-q"])
        doc = json.loads((out / "report.json").read_text())
        doc.pop("provenance")
        reports.append(doc)
    assert reports[0] == reports[1]


def test_a_resumed_sweep_reuses_every_pair(quick: dict[str, Path], tmp_path: Path) -> None:
    runs = sorted((quick["sweep"] / "runs").glob("*.h5"))
    assert len(runs) == 8
    before = {p: p.stat().st_mtime_ns for p in runs}
    text = _ok(["sweep", str(quick["grid"]), str(quick["seq"]), "--db", str(quick["db"]),
                "--out", str(quick["sweep"]), "-q"])  # fmt: skip
    assert "(8 pairs reused)" in text
    assert {p: p.stat().st_mtime_ns for p in runs} == before
    md = (quick["sweep"] / "sweep.md").read_text()
    default_rows = [line for line in md.splitlines() if line.endswith("**default** |")]
    assert len(default_rows) == 1 and "| 6 | hybrid |" in default_rows[0]  # the defaults
    assert len(list(quick["sweep"].glob("sweep_*.png"))) == 2


@pytest.fixture()
def scheduler(tmp_path: Path) -> Iterator[tuple[str, list[subprocess.Popen[bytes]]]]:
    """A Dask scheduler and a worker process with two single-threaded workers, on
    127.0.0.1, as subprocesses: (address, [scheduler, worker])."""
    info = tmp_path / "scheduler.json"
    procs: list[subprocess.Popen[bytes]] = []
    log = open(tmp_path / "dask.log", "wb")  # noqa: SIM115 - closed in finally
    try:
        procs.append(
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "distributed.cli.dask_scheduler",
                    "--host",
                    "127.0.0.1",
                    "--port",
                    "0",
                    "--no-dashboard",
                    "--scheduler-file",
                    str(info),
                ],
                stdout=log,
                stderr=subprocess.STDOUT,
            )
        )
        for _ in range(600):  # a hang guard: up to 600 looks, 0.1 s apart
            if info.exists():
                break
            time.sleep(0.1)
        assert info.exists(), "the scheduler did not start"
        address = json.loads(info.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        procs.append(
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "distributed.cli.dask_worker",
                    address,
                    "--nworkers",
                    "2",
                    "--nthreads",
                    "1",
                    "--no-dashboard",
                    "--host",
                    "127.0.0.1",
                ],
                stdout=log,
                stderr=subprocess.STDOUT,
                env={**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"},
            )
        )
        _wait_for_workers(address, 2)
        yield address, procs
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)
        log.close()


def _wait_for_workers(address: str, n: int) -> None:
    from distributed import Client

    with Client(address, timeout="30s") as client:
        client.wait_for_workers(n, timeout=60)


def test_scheduler_and_worker_processes_give_the_serial_results(
    quick: dict[str, Path], scheduler: tuple[str, list[subprocess.Popen[bytes]]], tmp_path: Path
) -> None:
    address, _ = scheduler
    out = tmp_path / "remote"
    _ok(["track", str(quick["seq"]), "--db", str(quick["db"]), "--out", str(out),
         "--scheduler", address, "-q"])  # fmt: skip
    _same_results(quick["serial"], out)
    sweep = tmp_path / "sweep"
    _ok(["sweep", str(quick["grid"]), str(quick["seq"]), "--db", str(quick["db"]),
         "--out", str(sweep), "--scheduler", address, "-q"])  # fmt: skip
    _same_sweep(quick["sweep"], sweep)


def test_a_worker_killed_mid_task_loses_nothing(
    quick: dict[str, Path], scheduler: tuple[str, list[subprocess.Popen[bytes]]], tmp_path: Path
) -> None:
    from distributed import Client

    address, _ = scheduler
    out = tmp_path / "killed"
    cmd = [str(Path(sys.executable).with_name("posetrack")), "track", str(quick["seq"]), "--db",
           str(quick["db"]), "--out", str(out), "--scheduler", address, "-q"]  # fmt: skip
    run = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    killed = None
    try:
        with Client(address, timeout="30s") as client:
            for _ in range(2400):  # a hang guard: up to 2,400 looks, 0.05 s apart
                if killed is not None or run.poll() is not None:
                    break
                busy = [w for w, keys in client.processing().items() if keys]
                if busy:
                    pid = client.run(os.getpid, workers=busy[:1])[busy[0]]
                    os.kill(pid, signal.SIGKILL)
                    killed = pid
                time.sleep(0.05)
        stdout, stderr = run.communicate(timeout=300)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert killed is not None, "no task was seen running"
    assert run.returncode == 0, stderr.decode()
    # every result written once, complete and equal to the serial run's; no temporary left
    assert sorted(p.name for p in out.iterdir()) == sorted(
        p.name for p in quick["serial"].glob("*.h5")
    )
    _same_results(quick["serial"], out)
    assert stdout.decode().count("frames,") == 2


def _group_alive(pgid: int) -> list[int]:
    """Processes of the process group ``pgid`` (from /proc)."""
    alive = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            alive.append(int(stat.parent.name))
    return alive


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads the process table from /proc")
def test_ctrl_c_stops_a_local_cluster_run_and_its_workers(
    quick: dict[str, Path], tmp_path: Path
) -> None:
    out = tmp_path / "stopped"
    cmd = [str(Path(sys.executable).with_name("posetrack")), "track", str(quick["seq"]), "--db",
           str(quick["db"]), "--out", str(out), "--jobs", "2", "--mode", "local"]  # fmt: skip
    # a session of its own: Ctrl-C in a terminal reaches the whole process group
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True
    )
    try:
        assert proc.stderr is not None
        seen = b""
        while b"tasks" not in seen:  # the bar has started (os.read returns at the end)
            chunk = os.read(proc.stderr.fileno(), 256)
            assert chunk, f"the command ended first: {seen.decode()}"
            seen += chunk
        os.killpg(proc.pid, signal.SIGINT)
        _, rest_err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    err = (seen + rest_err).decode()
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err
    last = [ln for ln in err.splitlines() if ln.strip()][-1]
    assert last.startswith("interrupted; "), err
    written = sorted(out.glob("*.h5")) if out.exists() else []
    assert last == (f"interrupted; {len(written)} of 2 results written to {out}" if written
                    else "interrupted; nothing written")  # fmt: skip
    assert not [p for p in (out.iterdir() if out.exists() else []) if p.name.startswith(".")]
    for _ in range(100):  # the workers go within a few looks, 0.1 s apart
        if not _group_alive(proc.pid):
            break
        time.sleep(0.1)
    assert _group_alive(proc.pid) == []  # no worker left behind
