"""Error floors over the standard suite (``make bench-floors``).

Steadier than end-to-end eq. 7: per sequence and frame, what each stage reaches when
the truth helps it, without feedback (:mod:`posetrack.evaluation.floors`): the body
model fitted to the true joints, the local optimisation from the true pose and from the
previous frame's, the database's nearest pose and that pose refined, which end
effectors the depth camera cannot see, and which visible hands the preparation lost
(no cloud point within 10 cm).  Builds the database from ``train/`` and renders
the suite as ``benchmarks/accuracy.py`` does (``--work DIR --reuse`` shares its files).

With ``--results DIR`` (an accuracy run's ``results-<tag>`` folder) the tracker's own
per-frame joint error is put beside the floors, split by frames with and without a
hidden hand: the share of its error that no stage can reach from the depth image.

Writes ``results/bench/floors.json``.  Run ``python benchmarks/floors.py --help``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import accuracy  # the sibling script: database, suite, --set

from posetrack import __version__
from posetrack.io.atomic import write_text_atomic
from posetrack.provenance import git_revision


def _floor_task(args: tuple[str, str, str | None, str | None]) -> dict[str, Any]:
    from posetrack.database.store import read_database
    from posetrack.evaluation.floors import FLOORS, sequence_floors
    from posetrack.io.result import read_result
    from posetrack.io.sequence import read_sequence

    seq_path, db_path, config, result = args
    seq = read_sequence(seq_path)
    params = accuracy._tracker_params(None if config is None else Path(config), "hybrid")
    fl = sequence_floors(seq, read_database(db_path), params)
    row: dict[str, Any] = fl.summary()
    sums = {k: float(np.nansum(fl.errors_m[k])) for k in FLOORS}
    counts = {k: int(np.isfinite(fl.errors_m[k]).sum()) for k in FLOORS}
    row["_sums"], row["_counts"] = sums, counts
    row["_hidden_frames"] = int(fl.effector_hidden[:, :2].any(axis=1).sum())
    lost_frames = fl.effector_lost[:, :2].any(axis=1)
    if result is not None and Path(result).is_file():
        assert seq.joints_cam is not None
        res = read_result(result)
        err = np.linalg.norm(res.joints_cam - seq.joints_cam, axis=-1).mean(axis=1)
        hid = fl.effector_hidden[:, :2].any(axis=1)
        ok = np.isfinite(err)
        row["tracker_mm"] = float(err[ok].mean() * 1e3)
        row["tracker_hidden_hand_mm"] = (
            float(err[ok & hid].mean() * 1e3) if (ok & hid).any() else None
        )
        row["tracker_visible_hands_mm"] = (
            float(err[ok & ~hid].mean() * 1e3) if (ok & ~hid).any() else None
        )
        row["tracker_error_share_in_hidden_hand_frames"] = float(
            err[ok & hid].sum() / max(1e-12, err[ok].sum())
        )
        row["tracker_lost_hand_mm"] = (
            float(err[ok & lost_frames].mean() * 1e3) if (ok & lost_frames).any() else None
        )
        row["_tracker"] = (
            float(err[ok].sum()),
            int(ok.sum()),
            float(err[ok & hid].sum()),
            float(err[ok & lost_frames].sum()),
        )
    return row


def _pool(rows: list[dict[str, Any]]) -> dict[str, Any]:
    from posetrack.evaluation.floors import FLOORS

    out: dict[str, Any] = {"n_frames": sum(r["n_frames"] for r in rows)}
    for k in FLOORS:
        n = sum(r["_counts"][k] for r in rows)
        out[f"{k}_mm"] = sum(r["_sums"][k] for r in rows) / n * 1e3 if n else None
    out["frames_with_hidden_hand"] = sum(r["_hidden_frames"] for r in rows) / max(
        1, out["n_frames"]
    )
    visible = sum(r["hands_visible"] for r in rows)
    out["visible_hand_lost_share"] = sum(r["hands_lost"] for r in rows) / max(1, visible)
    tr = [r["_tracker"] for r in rows if "_tracker" in r]
    if tr:
        total = sum(t[0] for t in tr)
        out["tracker_mm"] = total / max(1, sum(t[1] for t in tr)) * 1e3
        out["tracker_error_share_in_hidden_hand_frames"] = sum(t[2] for t in tr) / max(1e-12, total)
        out["tracker_error_share_in_lost_hand_frames"] = sum(t[3] for t in tr) / max(1e-12, total)
    return out


def main(argv: list[str] | None = None) -> int:
    from posetrack.paths import cmu_root

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("results/bench"))
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--sequences", nargs="+", default=None, help="only these suite entries")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--config", type=Path, default=None, help="a posetrack TOML config")
    ap.add_argument("--set", dest="sets", action="append", default=[], help="stage.field=value")
    ap.add_argument("--work", type=Path, default=None, help="keep db and sequences here")
    ap.add_argument("--reuse", action="store_true", help="reuse db and sequences in --work")
    ap.add_argument(
        "--results", type=Path, default=None, help="an accuracy run's results-<tag> folder"
    )
    args = ap.parse_args(argv)
    cmu = cmu_root()
    if cmu is None:
        print("floors: CMU data not found (set POSETRACK_DATA); nothing measured", file=sys.stderr)
        return 1
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work if args.work is not None else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        cfg = accuracy._config_file(args.config, accuracy._parse_sets(args.sets), work, "floors")
        accuracy._tracker_params(cfg, "hybrid")  # validates before anything is run
        db = accuracy._database(cmu / "train", work, args.reuse, cfg)
        only = set(args.sequences) if args.sequences else None
        tasks: list[tuple[str, str, str | None, str | None]] = []
        index: list[tuple[int, str]] = []
        for seed in args.seeds:
            for p in accuracy._render(cmu, seed, work / f"seed{seed}", args.reuse, only):
                res = None if args.results is None else args.results / f"s{seed}-{p.stem}.hybrid.h5"
                tasks.append(
                    (
                        str(p),
                        str(db),
                        None if cfg is None else str(cfg),
                        None if res is None else str(res),
                    )
                )
                index.append((seed, p.stem))
        per_seed: dict[str, Any] = {}
        with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            for (seed, name), row in zip(index, pool.map(_floor_task, tasks), strict=True):
                per_seed.setdefault(str(seed), {})[name] = row
                print(f"floors: seed {seed} {name}: done", file=sys.stderr)
        data: dict[str, Any] = {
            "benchmark": "floors",
            "suite": "standard",
            "seeds": args.seeds,
            "overrides": accuracy._parse_sets(args.sets),
            "results": None if args.results is None else str(args.results),
            "pooled": _pool([r for s in per_seed.values() for r in s.values()]),
            "per_seed": {
                s: {
                    n: {k: v for k, v in r.items() if not k.startswith("_")}
                    for n, r in rows.items()
                }
                for s, rows in per_seed.items()
            },
            "total_wall_s": time.perf_counter() - t0,
            "machine": {
                "cpu_count": os.cpu_count(),
                "jobs": args.jobs,
                "posetrack_version": __version__,
                "git_revision": git_revision(),
            },
        }
    args.out.mkdir(parents=True, exist_ok=True)
    target = args.out / "floors.json"
    write_text_atomic(target, json.dumps(data, indent=1, sort_keys=True) + "\n")
    print(json.dumps(data["pooled"], indent=1), file=sys.stderr)
    print(f"floors: {target} ({data['total_wall_s']:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
