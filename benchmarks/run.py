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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("results/bench"))
    ap.add_argument("--only", choices=["build-db"], default=None)
    args = ap.parse_args(argv)
    root = cmu_root()
    if root is None:
        print("bench: CMU data not found (set POSETRACK_DATA); nothing measured", file=sys.stderr)
        return 1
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
