"""posetrack benchmarks (``make bench``): figures go to ``results/bench/*.json``.

Benchmarks are measurements, not tests: they record numbers, the machine and the
version, and say whether each target was met.  Run ``python benchmarks/run.py --help``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from posetrack import __version__
from posetrack.config import Config, DatabaseParams
from posetrack.database.build import poses_from_motions
from posetrack.database.sampling import farthest_point_sampling
from posetrack.paths import cmu_root
from posetrack.provenance import git_revision

THRESHOLDS_M = (0.01, 0.018, 0.03, 0.05)


def _machine() -> dict[str, Any]:
    return {
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "cpu_count": os.cpu_count(),
        "posetrack_version": __version__,
        "git_revision": git_revision(),
    }


def _write(out_dir: Path, name: str, data: dict[str, Any]) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    p = out_dir / f"{name}.json"
    tmp = p.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    os.replace(tmp, p)
    return p


def bench_build_db(train: Path, out_dir: Path) -> dict[str, Any]:
    """build-db on all of train/: wall time and peak memory of the whole command, and
    how the selected count and the sampling time grow with the threshold."""
    exe = Path(sys.executable).with_name("posetrack")
    with tempfile.TemporaryDirectory() as tmp:
        db = Path(tmp) / "db.h5"
        cmd = [str(exe), "build-db", str(train), "--out", str(db), "--quiet"]
        # one warm-up run fills numba's on-disk cache, so the timed run measures the
        # steady state; the warm-up time is reported apart (it includes compilation)
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        warm = time.perf_counter() - t0
        t0 = time.perf_counter()
        run = subprocess.run(cmd, check=True, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        peak_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    cfg = Config()
    t0 = time.perf_counter()
    poses = poses_from_motions([train], cfg)
    read_fit = time.perf_counter() - t0
    n = poses.theta.shape[0]
    sweep = []
    for thr in THRESHOLDS_M:
        DatabaseParams(threshold_m=thr)  # validates
        t0 = time.perf_counter()
        sel, _, _ = farthest_point_sampling(poses.joints_m, thr)
        dt = time.perf_counter() - t0
        sweep.append({"threshold_m": thr, "selected": int(sel.size), "sampling_s": dt})
    data = {
        "benchmark": "build-db",
        "input": str(train),
        "input_poses": n,
        "command_wall_s": wall,
        "first_run_wall_s_incl_numba_compile": warm,
        "peak_rss_mib": peak_kib / 1024.0,
        "peak_rss_note": "max RSS over the benchmark's child processes (the build-db runs)",
        "command_output": run.stdout.strip(),
        "read_and_fit_s": read_fit,
        "threshold_sweep": sweep,
        "target_wall_s": 30.0,
        "target_met": bool(wall < 30.0),
        "machine": _machine(),
        "max_fit_error_m": poses.max_fit_error_m,
        "selected_per_input": [s["selected"] / n for s in sweep],
    }
    _write(out_dir, "build_db", data)
    return data


def bench_synth(cmu: Path, out_dir: Path) -> dict[str, Any]:
    """Synthesis speed at SR4000 resolution (176x144) on one core, after compilation."""
    from posetrack.camera import camera_profile
    from posetrack.mocap.load import load_motion
    from posetrack.synth.scene import SceneParams
    from posetrack.synth.sensor import sensor_profile
    from posetrack.synth.synthesize import SynthParams, synthesize

    motion = load_motion(cmu / "train/49/49_18.amc")
    rows = []
    old = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(old)})
    try:
        for cam_name in ("sr4000", "kinect1"):
            cam = camera_profile(cam_name)
            sensor = sensor_profile(cam_name)
            # warm-up: numba compilation (cached on disk after the first run)
            t0 = time.perf_counter()
            synthesize(motion, cam, SynthParams(max_seconds=0.2), sensor, SceneParams(), name="w")
            warm = time.perf_counter() - t0
            runs = []
            frames = 0
            for _ in range(3):
                t0 = time.perf_counter()
                seq = synthesize(motion, cam, SynthParams(), sensor, SceneParams(), name="b")
                runs.append(time.perf_counter() - t0)
                frames = int(seq.frame_times_s.shape[0])
            best = min(runs)
            rows.append(
                {
                    "camera": cam_name,
                    "resolution": [cam.width, cam.height],
                    "frames": frames,
                    "best_s": best,
                    "frames_per_s": frames / best,
                    "warmup_s_incl_compile": warm,
                }
            )
    finally:
        os.sched_setaffinity(0, old)
    sr = rows[0]["frames_per_s"]
    data = {
        "benchmark": "synth",
        "motion": "train/49/49_18.amc (balance, 9.2 s)",
        "cores": 1,
        "note": "synthesize() only (resampling, placement, skinning, rasterising, sensor "
        "effects, mocap-ring marker visibility); motion reading and file writing excluded",
        "rows": rows,
        "target_frames_per_s_at_176x144": 200.0,
        "target_met": bool(sr >= 200.0),
        "machine": _machine(),
    }
    _write(out_dir, "synth", data)
    return data


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("results/bench"))
    ap.add_argument("--only", choices=["build-db", "synth"], default=None)
    args = ap.parse_args(argv)
    root = cmu_root()
    if root is None:
        print("bench: CMU data not found (set POSETRACK_DATA); nothing measured", file=sys.stderr)
        return 1
    if args.only in (None, "synth"):
        syn = bench_synth(root, args.out)
        for row in syn["rows"]:
            print(
                f"synth {row['camera']} {row['resolution'][0]}x{row['resolution'][1]}: "
                f"{row['frames_per_s']:.0f} frames/s on one core"
            )
        print(f"  target >= 200 frames/s at 176x144: {'met' if syn['target_met'] else 'NOT met'}")
    if args.only not in (None, "build-db"):
        return 0
    res = bench_build_db(root / "train", args.out)
    print(
        f"build-db: {res['input_poses']} poses in {res['command_wall_s']:.1f} s "
        f"(target < 30 s: {'met' if res['target_met'] else 'NOT met'}), "
        f"peak {res['peak_rss_mib']:.0f} MiB"
    )
    for s in res["threshold_sweep"]:
        print(
            f"  threshold {s['threshold_m']:.3f} m: {s['selected']} poses, "
            f"sampling {s['sampling_s']:.2f} s"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
