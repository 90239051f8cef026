"""Parallel runs and the per-frame costs a user feels (part of ``make bench``).

Writes ``results/bench/parallel.json``:

- the wall time of ``posetrack track`` over the standard suite with ``--jobs 1`` and with
  ``--jobs 2``, in the same run, and their ratio (target >= 1.6 on a 2-core machine),
  each the fastest of :data:`WALL_REPEATS` runs made alternately;
- a sweep's throughput (``posetrack sweep``, 2 x 2 grid on the quick suite, ``--jobs 2``),
  in tracked sequences per minute;
- a fresh process' cost of its first tracked frame (numba's on-disk cache loaded, not
  compiled: target < 1 s), as a Dask worker pays it;
- Kinect-resolution (640 x 480) tracking time per frame, median on one core, each
  frame's time from the fastest of :data:`KINECT_REPEATS` runs (target <= 12 ms), and the
  sensor effects' time per frame at 640 x 480, the median of 30 calls in the fastest of
  3 batches (target <= 6 ms);
- what two processes at once give on this machine: one ``track`` of a sequence alone and
  two at once, and the speed-up ``2 × alone / pair`` that two jobs could reach with no
  cost of Dask at all (the two cores share caches and memory).

Run ``python benchmarks/parallel.py --help``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from posetrack import __version__
from posetrack.paths import cmu_root
from posetrack.provenance import git_revision

POSETRACK = str(Path(sys.executable).with_name("posetrack"))

#: Runs of each timed tracking job; the fastest counts (the work is deterministic, and on
#: a shared host other work only adds time).
WALL_REPEATS = 2
#: Runs of the Kinect sequence (84 frames, about 1.5 s a run): tracking is deterministic,
#: and a shared host's interference only adds time to a frame.
KINECT_REPEATS = 4
#: Sensor-effect calls per batch, and batches (the fastest batch's median is reported).
SENSOR_CALLS = 30
SENSOR_BATCHES = 3

FIRST_FRAME = """
import sys, time
t0 = time.perf_counter()
from posetrack.database.store import read_database
from posetrack.io.sequence import read_sequence
from posetrack.tracking.tracker import Tracker, TrackerParams
seq = read_sequence(sys.argv[2])
db = read_database(sys.argv[1])
t1 = time.perf_counter()
tr = Tracker(db, TrackerParams())
t2 = time.perf_counter()
tr.step(seq.depth_m[0], seq.background_m, seq.camera)
t3 = time.perf_counter()
print(t1 - t0, t2 - t1, t3 - t2)
"""


def _run(args: list[str], env: dict[str, str]) -> float:
    """Wall time of one posetrack command, seconds (it must succeed)."""
    t0 = time.perf_counter()
    subprocess.run([POSETRACK, *args], check=True, env=env, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def _concurrency(seq: Path, db: Path, work: Path, env: dict[str, str]) -> dict[str, Any]:
    """What two processes on this machine's two cores can give: the wall time of one
    ``track --jobs 1`` of a sequence alone and of two of them at once (each the fastest
    of :data:`WALL_REPEATS`, alternately), and the speed-up two jobs could reach without
    any cost of Dask, ``2 × alone / pair``."""
    alone: list[float] = []
    pair: list[float] = []
    args = ["track", str(seq), "--db", str(db), "--overwrite", "-q", "--out"]
    for _ in range(WALL_REPEATS):
        alone.append(_run([*args, str(work / "c0")], env))
        t0 = time.perf_counter()
        procs = [
            subprocess.Popen(
                [POSETRACK, *args, str(work / f"c{k}")], env=env, stdout=subprocess.DEVNULL
            )
            for k in (1, 2)
        ]
        if any(pr.wait() != 0 for pr in procs):
            raise RuntimeError("posetrack track failed")
        pair.append(time.perf_counter() - t0)
    return {
        "sequence": seq.stem,
        "alone_wall_s": min(alone),
        "two_at_once_wall_s": min(pair),
        "ceiling_speedup": 2.0 * min(alone) / min(pair),
    }


def _one_core_ms(fn: Any, repeats: int) -> list[float]:
    """Per-call wall times of ``fn()`` pinned to one core, milliseconds."""
    old = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(old)})
    try:
        fn()  # warm-up (numba)
        out = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            out.append((time.perf_counter() - t0) * 1e3)
        return out
    finally:
        os.sched_setaffinity(0, old)


def bench_kinect(seq_path: Path, db_path: Path) -> dict[str, Any]:
    """Tracking per frame at 640 x 480 (one core), and the sensor effects per frame."""
    import numpy as np

    from posetrack.database.store import read_database
    from posetrack.io.sequence import read_sequence
    from posetrack.synth.sensor import apply_sensor, sensor_profile
    from posetrack.tracking.tracker import TrackerParams, track_sequence

    db = read_database(db_path)
    old = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(old)})
    try:
        track_sequence(seq_path, db, TrackerParams())  # compile, index
        runs = [track_sequence(seq_path, db, TrackerParams()) for _ in range(KINECT_REPEATS)]
    finally:
        os.sched_setaffinity(0, old)
    res = runs[0]
    # the same work in every run: each frame's stages from its fastest run
    stack = np.stack([r.timing_ms[1:][r.tracked[1:]] for r in runs])
    t = stack[np.argmin(stack.sum(axis=2), axis=0), np.arange(stack.shape[1])]
    seq = read_sequence(seq_path)
    assert seq.depth_m is not None
    clean = np.where(seq.depth_m[len(seq.depth_m) // 2] > 0, seq.depth_m[len(seq.depth_m) // 2], 0)
    sensor = sensor_profile("kinect1")
    rng = np.random.default_rng(0)
    # the same work in every call: the median of each batch of calls, the fastest batch
    # (a shared host's interference only adds time, and comes in bursts)
    batches = [
        _one_core_ms(lambda: apply_sensor(clean, seq.camera, sensor, rng), SENSOR_CALLS)
        for _ in range(SENSOR_BATCHES)
    ]
    sensor_ms = min(batches, key=lambda b: float(np.median(b)))
    return {
        "sequence": seq.name,
        "resolution": [seq.camera.width, seq.camera.height],
        "frames": int(t.shape[0]),
        "median_points": float(np.median(res.extra["n_points"])),
        "track_median_ms": float(np.median(t.sum(axis=1))),
        "track_first_run_median_ms": float(np.median(stack[0].sum(axis=1))),
        "track_timing": f"per frame, the fastest of {KINECT_REPEATS} runs",
        "track_stage_median_ms": {
            s: float(np.median(t[:, i]))
            for i, s in enumerate(("prep", "local_opt", "extrema", "lookup", "voting"))
        },
        "sensor_median_ms": float(np.median(sensor_ms)),
        "sensor_timing": (
            f"median of {SENSOR_CALLS} calls, the fastest of {SENSOR_BATCHES} batches"
        ),
        "sensor_batch_median_ms": [float(np.median(b)) for b in batches],
        "sensor_fastest_ms": float(np.min(sensor_ms)),
        "sensor_quartile_ms": float(np.percentile(sensor_ms, 25)),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--out", type=Path, default=Path("results/bench"))
    ap.add_argument("--work", type=Path, default=None, help="keep the suite and database here")
    args = ap.parse_args(argv)
    root = cmu_root()
    if root is None:
        print(
            "parallel: CMU data not found (set POSETRACK_DATA); nothing measured", file=sys.stderr
        )
        return 1
    env = {**os.environ, "POSETRACK_DATA": str(root.parent)}
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work if args.work is not None else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        db = work / "db.h5"
        suite = work / "standard"
        quick = work / "quick"
        if not db.exists():
            _run(["build-db", str(root / "train"), "--out", str(db), "-q"], env)
        if not suite.exists():
            _run(["synth", "--suite", "standard", "--out", str(suite), "--jobs", "2", "-q"], env)
        if not quick.exists():
            _run(["synth", "--suite", "quick", "--out", str(quick), "-q"], env)
        n_seq = len(list(suite.glob("*.h5")))
        # alternately, each the fastest of WALL_REPEATS runs (a shared host only adds time)
        serial_runs: list[float] = []
        jobs2_runs: list[float] = []
        for _ in range(WALL_REPEATS):
            serial_runs.append(_run(["track", str(suite), "--db", str(db), "--out",
                                     str(work / "t1"), "--overwrite", "-q"], env))  # fmt: skip
            jobs2_runs.append(_run(["track", str(suite), "--db", str(db), "--out",
                                    str(work / "t2"), "--overwrite", "--jobs", "2", "-q"],
                                   env))  # fmt: skip
        serial_s, jobs2_s = min(serial_runs), min(jobs2_runs)
        grid = work / "grid.toml"
        grid.write_text('"localopt.iterations" = [4, 6]\nmodes = ["hybrid", "db"]\n')
        sweep_dir = work / "sweep"
        if sweep_dir.exists():
            import shutil

            shutil.rmtree(sweep_dir)
        sweep_s = _run(["sweep", str(grid), str(quick), "--db", str(db), "--out", str(sweep_dir),
                        "--jobs", "2", "-q"], env)  # fmt: skip
        n_pairs = 4 * len(list(quick.glob("*.h5")))
        one = sorted(quick.glob("*.h5"))[0]
        first = subprocess.run(
            [sys.executable, "-c", FIRST_FRAME, str(db), str(one)],
            check=True, capture_output=True, text=True, env=env,
        )  # fmt: skip
        read_s, setup_s, frame_s = (float(x) for x in first.stdout.split())
        kinect = bench_kinect(suite / "walk_kinect1.h5", db)
        ceiling = _concurrency(suite / "balance_turned-30_sr4000.h5", db, work, env)
    data: dict[str, Any] = {
        "benchmark": "parallel",
        "track_standard_suite": {
            "sequences": n_seq,
            "jobs1_wall_s": serial_s,
            "jobs2_wall_s": jobs2_s,
            "runs": {"jobs1_wall_s": serial_runs, "jobs2_wall_s": jobs2_runs},
            "timing": "the fastest of the runs, jobs 1 and jobs 2 alternately",
            "speedup": serial_s / jobs2_s,
            "target_speedup": 1.6,
            "met": bool(serial_s / jobs2_s >= 1.6),
            "two_processes_at_once": ceiling,
        },
        "sweep_quick_2x2_jobs2": {
            "pairs": n_pairs,
            "wall_s": sweep_s,
            "sequences_per_minute": 60.0 * n_pairs / sweep_s,
        },
        "fresh_process_first_frame": {
            "imports_and_reading_s": read_s,
            "tracker_setup_s": setup_s,
            "first_frame_s": frame_s,
            "target_s": 1.0,
            "met": bool(frame_s < 1.0),
        },
        "kinect_640x480": {
            **kinect,
            "track_target_ms": 12.0,
            "track_met": bool(kinect["track_median_ms"] <= 12.0),
            "sensor_target_ms": 6.0,
            "sensor_met": bool(kinect["sensor_median_ms"] <= 6.0),
        },
        "machine": {
            "cpu_count": os.cpu_count(),
            "posetrack_version": __version__,
            "git_revision": git_revision(),
            "load_average_1min": os.getloadavg()[0],
        },
    }
    from posetrack.io.atomic import write_text_atomic

    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "parallel.json"
    write_text_atomic(path, json.dumps(data, indent=1, sort_keys=True) + "\n")
    t = data["track_standard_suite"]
    print(
        f"parallel: track {n_seq} sequences {serial_s:.0f} s (1 job) / {jobs2_s:.0f} s (2 jobs) "
        f"= {t['speedup']:.2f}x (target 1.6; two processes at once allow "
        f"{ceiling['ceiling_speedup']:.2f}x); sweep {60.0 * n_pairs / sweep_s:.1f} sequences/min; "
        f"first frame of a fresh process {frame_s:.2f} s; Kinect {kinect['track_median_ms']:.1f} "
        f"ms/frame, sensor {kinect['sensor_median_ms']:.1f} ms/frame -> {path}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
