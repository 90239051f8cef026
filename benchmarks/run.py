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
from typing import Any, Literal

from posetrack import __version__
from posetrack.database.build import DatabaseParams, poses_from_motions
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


def _host_probe_ms() -> float:
    """A yardstick of the host's speed that no posetrack code changes: the median of five
    sorts of the same million random doubles, ms (on a shared host it moves with the
    other tenants' load, as the tracking times do)."""
    import numpy as np

    a = np.random.default_rng(0).random(1_000_000)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        np.sort(a)
        times.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(times))


def _write(out_dir: Path, name: str, data: dict[str, Any]) -> Path:
    from posetrack.io.atomic import write_text_atomic

    out_dir.mkdir(parents=True, exist_ok=True)
    p = out_dir / f"{name}.json"
    write_text_atomic(p, json.dumps(data, indent=1, sort_keys=True) + "\n")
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
    from posetrack.mocap.load import find_motion_files
    from posetrack.mocap.readers import read_source

    t0 = time.perf_counter()
    n_parsed = sum(read_source(p).n_frames for p in find_motion_files([train]))
    parse_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    poses = poses_from_motions([train])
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
        "parse_only_s": parse_s,
        "parse_only_frames": n_parsed,
        "parse_only_target_s": 5.0,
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


def _reference_refine_ms(path: Path, db: Any, resolution: Literal["full", "half"]) -> float:
    """Median wall time of one fixed call, for comparing runs on a machine whose speed
    varies (a shared host): 6 local-optimisation iterations from the model's neutral
    pose placed at the cloud's centroid, on frame 10 of ``path``, ms (30 repeats)."""
    from dataclasses import replace

    import numpy as np
    from scipy.spatial import cKDTree

    from posetrack.body.skeleton import N_DOF
    from posetrack.io.sequence import read_sequence
    from posetrack.tracking.localopt import refine
    from posetrack.tracking.prepare import prepare
    from posetrack.tracking.tracker import Tracker, TrackerParams

    seq = read_sequence(path)
    assert seq.depth_m is not None
    prm = TrackerParams.of(resolution=resolution)
    tr = Tracker(db, prm)
    fr = prepare(
        seq.depth_m[10],
        seq.background_m,
        seq.camera,
        replace(prm.prep, resolution=prm.loop.resolution),
    )
    tree = cKDTree(fr.cloud_w)
    theta = np.zeros(N_DOF)
    theta[:3] = fr.centroid_w
    times = []
    for _ in range(30):
        t0 = time.perf_counter()
        refine(theta, tree, fr.cloud_w, tr.corr_model, prm.localopt)
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3)


#: Runs of the tracking benchmark's sequences per resolution (:func:`bench_track`).
TRACK_REPEATS = 3


def bench_track(cmu: Path, out_dir: Path) -> dict[str, Any]:
    """Per-stage tracking time at SR4000 full and half resolution, on one core.

    The database is built from train/; the sequences are the SR4000 heldout walk and
    jumps of the standard suite (rendered here), each tracked :data:`TRACK_REPEATS`
    times per resolution; a frame's stage times are those of its fastest run (the
    tracking is deterministic, and on a shared host other work only adds time: single
    runs of the same code measured 10.2 to 13.7 ms a frame within ten minutes).  Also
    the cost of the n-th extremum, incremental against restart (the paper's Fig. 3),
    over the walk's frames.
    """
    import tempfile

    import numpy as np

    from posetrack.camera import camera_profile
    from posetrack.database.build import build_database
    from posetrack.io.result import STAGES
    from posetrack.io.sequence import read_sequence, write_sequence
    from posetrack.mocap.load import load_motion
    from posetrack.synth.scene import SceneParams
    from posetrack.synth.sensor import sensor_profile
    from posetrack.synth.synthesize import SynthParams, synthesize
    from posetrack.tracking.extrema import ExtremaParams
    from posetrack.tracking.extrema_bench import extrema_cost_per_n
    from posetrack.tracking.prepare import PrepParams, prepare
    from posetrack.tracking.tracker import Tracker, TrackerParams, track_sequence

    db, _ = build_database([cmu / "train"])
    cam = camera_profile("sr4000")
    rows: list[dict[str, Any]] = []
    fig3: dict[str, Any] = {}
    old = os.sched_getaffinity(0)
    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for name, motion in (("walk", "heldout/16/16_15.amc"), ("jumps", "heldout/141/141_04.amc")):
            seq = synthesize(
                load_motion(cmu / motion), cam, SynthParams(max_seconds=15.0),
                sensor_profile("sr4000"), SceneParams(), name=name,
            )  # fmt: skip
            p = Path(tmp) / f"{name}.h5"
            write_sequence(seq, p)
            paths.append(p)
        os.sched_setaffinity(0, {min(old)})
        try:
            # warm-up: numba compilation and the lookup index of the database
            Tracker(db, TrackerParams())
            resolutions: tuple[Literal["full", "half"], ...] = ("full", "half")
            for res_name in resolutions:
                t0 = time.perf_counter()
                track_sequence(paths[0], db, TrackerParams.of(resolution=res_name))
                warm = time.perf_counter() - t0
                # Tracking is deterministic: every repeat does the same work frame by
                # frame, and a shared host's interference only adds time, so each
                # frame's stages are taken from its fastest repeat (the first repeat
                # alone is reported as well).
                repeats = []
                iters = []
                for rep in range(TRACK_REPEATS):
                    timing = []
                    for p in paths:
                        r = track_sequence(p, db, TrackerParams.of(resolution=res_name))
                        timing.append(r.timing_ms[1:][r.tracked[1:]])
                        if rep == 0:
                            iters.append(r.extra["localopt_iterations"][1:][r.tracked[1:]])
                    repeats.append(np.concatenate(timing))
                stack = np.stack(repeats)  # (repeats, frames, stages)
                fastest = np.argmin(stack.sum(axis=2), axis=0)
                t = stack[fastest, np.arange(stack.shape[1])]
                it = np.concatenate(iters)
                total = t.sum(axis=1)
                first_total = stack[0].sum(axis=1)
                rows.append(
                    {
                        "resolution": res_name,
                        "frames": int(t.shape[0]),
                        "stages": {
                            s: {
                                "median_ms": float(np.median(t[:, i])),
                                "p95_ms": float(np.percentile(t[:, i], 95)),
                                "mean_ms": float(np.mean(t[:, i])),
                            }
                            for i, s in enumerate(STAGES)
                        },
                        "total": {
                            "median_ms": float(np.median(total)),
                            "p95_ms": float(np.percentile(total, 95)),
                            "mean_ms": float(np.mean(total)),
                        },
                        "repeats": TRACK_REPEATS,
                        "timing": "per frame, the fastest of the repeats",
                        "first_repeat_total": {
                            "median_ms": float(np.median(first_total)),
                            "mean_ms": float(np.mean(first_total)),
                        },
                        "first_run_s_incl_setup": warm,
                        # the work done, independent of the machine's speed
                        "localopt_iterations_per_frame": {
                            "median": float(np.median(it)),
                            "mean": float(np.mean(it)),
                            "p95": float(np.percentile(it, 95)),
                        },
                        "reference_refine_ms": _reference_refine_ms(paths[0], db, res_name),
                        "host_probe_ms": _host_probe_ms(),
                    }
                )
            seq = read_sequence(paths[0])
            assert seq.depth_m is not None
            per_n: list[dict[str, Any]] = []
            for k in range(0, seq.depth_m.shape[0], 3):
                fr = prepare(seq.depth_m[k], seq.background_m, cam, PrepParams())
                if fr.cloud_w.shape[0] > 200:
                    per_n.append(
                        extrema_cost_per_n(
                            fr.cloud_w, fr.pixel_index, fr.mask.shape, ExtremaParams()
                        )
                    )
            inc = np.array([f["incremental_visits"] for f in per_n if len(f["n"]) == 20])
            rst = np.array([f["restart_visits"] for f in per_n if len(f["n"]) == 20])
            inc_ms = np.array([f["incremental_ms"] for f in per_n if len(f["n"]) == 20])
            rst_ms = np.array([f["restart_ms"] for f in per_n if len(f["n"]) == 20])
            fig3 = {
                "frames": len(per_n),
                "summary": {
                    "visits_ratio_sum_over_20": float(rst.sum() / inc.sum()),
                    "same_extrema_all_frames": all(f["same_extrema"] for f in per_n),
                    "mean_visits_per_n_incremental": inc.mean(axis=0).tolist(),
                    "mean_visits_per_n_restart": rst.mean(axis=0).tolist(),
                    "mean_ms_per_n_incremental": inc_ms.mean(axis=0).tolist(),
                    "mean_ms_per_n_restart": rst_ms.mean(axis=0).tolist(),
                },
                "per_frame": per_n,
            }
        finally:
            os.sched_setaffinity(0, old)
    full = rows[0]["total"]["median_ms"]
    half = rows[1]["total"]["median_ms"]
    ext_full = rows[0]["stages"]["extrema"]["median_ms"]
    data = {
        "benchmark": "track",
        "sequences": ["walk_sr4000 (heldout 16_15)", "jumps_sr4000 (heldout 141_04)"],
        "database": {"poses": db.size, "threshold_m": db.threshold_m},
        "cores": 1,
        "rows": rows,
        "fig3": fig3,
        "targets": {
            "total_full_ms": {"target": 10.0, "median": full, "met": bool(full <= 10.0)},
            "total_half_ms": {"target": 6.0, "median": half, "met": bool(half <= 6.0)},
            "extrema20_full_ms": {"target": 2.0, "median": ext_full, "met": bool(ext_full <= 2.0)},
            "visits_ratio": {
                "target": 5.0,
                "median": fig3["summary"]["visits_ratio_sum_over_20"],
                "met": bool(fig3["summary"]["visits_ratio_sum_over_20"] >= 5.0),
            },
        },
        "paper_cpp_ms": {"full": 16.6, "half": 10.0},
        "machine": _machine(),
    }
    _write(out_dir, "track", data)
    return data


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("results/bench"))
    ap.add_argument("--only", choices=["build-db", "synth", "track"], default=None)
    args = ap.parse_args(argv)
    root = cmu_root()
    if root is None:
        print("bench: CMU data not found (set POSETRACK_DATA); nothing measured", file=sys.stderr)
        return 1
    # build-db first: its peak memory is read from the child processes, and a child
    # forked from a process that has grown counts the parent's pages until it execs
    if args.only in (None, "build-db"):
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
    if args.only in (None, "synth"):
        syn = bench_synth(root, args.out)
        for row in syn["rows"]:
            print(
                f"synth {row['camera']} {row['resolution'][0]}x{row['resolution'][1]}: "
                f"{row['frames_per_s']:.0f} frames/s on one core"
            )
        print(f"  target >= 200 frames/s at 176x144: {'met' if syn['target_met'] else 'NOT met'}")
    if args.only in (None, "track"):
        trk = bench_track(root, args.out)
        for row in trk["rows"]:
            st = row["stages"]
            parts = ", ".join(f"{k} {v['median_ms']:.2f}" for k, v in st.items())
            print(
                f"track {row['resolution']}: total median {row['total']['median_ms']:.1f} ms, "
                f"p95 {row['total']['p95_ms']:.1f} ms ({parts})"
            )
        for k, v in trk["targets"].items():
            print(
                f"  {k}: {v['median']:.2f} (target {v['target']}): "
                f"{'met' if v['met'] else 'NOT met'}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
