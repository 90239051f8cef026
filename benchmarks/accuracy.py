"""Tracking accuracy over the standard suite (``make bench-accuracy``).

Builds the pose database from ``train/``, renders the standard suite with several seeds
(0, 1, 2 by default) and, as a sequence of its own, ``heldout/141/141_04`` at the SR4000
with seed 3; tracks every sequence in the three modes (hybrid, local, db) and writes
``results/bench/accuracy.json`` with, per seed and pooled over the seeds: eq. 7 per mode,
feature accuracy, the vote's share, the share of frames over 100 mm, the longest run of
frames over 150 mm, the share of frames whose tracked heading is more than 90° off (a
flipped body), and per sequence the same.  The issue-8 targets are checked on the mean
over the seeds.

Ablations: ``--set stage.field=value`` (repeatable, TOML literals) or ``--config FILE``
change the tracker's parameters for every run, so two runs on the same seeds differ by
one change; ``--tag`` names the output (``accuracy-<tag>.json``).  ``--work DIR`` keeps
the database and the rendered sequences between runs (``--reuse``).

Run ``python benchmarks/accuracy.py --help``.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import os
import shutil
import sys
import tempfile
import time
import tomllib
from collections.abc import Sequence as SequenceABC
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from posetrack import __version__
from posetrack.io.atomic import write_text_atomic
from posetrack.provenance import git_revision

MODES = ("hybrid", "local", "db")
SEEDS = (0, 1, 2)
OVER_MM = 100.0
RUN_MM = 150.0
MIN_FRAMES = 30  # sequences shorter than this are reported but not held to per-sequence targets
SPECIAL = ("jumps_sr4000", 3)  # heldout/141/141_04 at the SR4000, seed 3, as its own sequence
TARGETS = {
    "hybrid_mean_mm": 50.0,
    "sequence_max_mm": 80.0,
    "ablation_margin_mm": 2.0,
    "feature_accuracy": 0.65,
    "over_100mm_share": 0.06,
    "longest_run_over_150mm": 15,
    "special_hybrid_mm": 60.0,
}


# ---------------------------------------------------------------------------------------
# configuration


def _parse_sets(items: SequenceABC[str]) -> dict[str, dict[str, Any]]:
    """``stage.field=value`` strings as TOML tables."""
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        key, sep, value = item.partition("=")
        stage, dot, name = key.strip().partition(".")
        if not sep or not dot:
            raise SystemExit(f"accuracy: --set {item!r}: expected stage.field=value")
        try:
            parsed = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            parsed = value.strip()
        out.setdefault(stage, {})[name] = parsed
    return out


def _config_file(
    base: Path | None, sets: dict[str, dict[str, Any]], work: Path, tag: str
) -> Path | None:
    """One TOML file with ``base``'s tables and the ``--set`` values on top."""
    if base is None and not sets:
        return None
    data: dict[str, dict[str, Any]] = {}
    if base is not None:
        data = tomllib.loads(base.read_text(encoding="utf-8"))
    for stage, kv in sets.items():
        data.setdefault(stage, {}).update(kv)
    lines = []
    for stage, kv in data.items():
        lines.append(f"[{stage}]")
        for k, v in kv.items():
            lines.append(f"{k} = {_toml_value(v)}")
    p = work / f"ablation-{tag}.toml"
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p


def _toml_value(v: Any) -> str:
    """A scalar as a TOML literal (``inf`` and ``nan`` included)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return (
            "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        )
    return json.dumps(v)


def _tracker_params(config: Path | None, mode: str) -> Any:
    from posetrack.config import load_config
    from posetrack.params import params_from_mapping
    from posetrack.tracking.tracker import TrackerLoopParams, TrackerParams

    cfg = load_config(config)
    base: TrackerParams = cfg.tracker_params
    return base.with_loop(
        mode=params_from_mapping(
            TrackerLoopParams, {"mode": mode}, where="--modes", base=base.loop
        ).mode
    )


# ---------------------------------------------------------------------------------------
# inputs


def _database(train: Path, work: Path, reuse: bool, config: Path | None) -> Path:
    from posetrack.config import load_config
    from posetrack.database.build import build_database
    from posetrack.database.store import write_database

    cfg = load_config(config)
    # one database file per database configuration, so that ablations can share a --work
    key = json.dumps(
        {k: dataclasses.asdict(getattr(cfg, k)) for k in ("model", "ik", "database")},
        sort_keys=True,
    )
    path = work / f"db-{hashlib.sha256(key.encode()).hexdigest()[:12]}.h5"
    if reuse and path.is_file():
        return path
    db, _ = build_database(
        [train], params=cfg.database, shape=cfg.model, ik=cfg.ik, command="benchmarks/accuracy.py"
    )
    write_database(db, path)
    return path


def _render(cmu: Path, seed: int, out: Path, reuse: bool, only: set[str] | None) -> list[Path]:
    from posetrack.synth.run import jobs_for_suite, render_jobs
    from posetrack.synth.scene import SceneParams

    jobs = [j for j in jobs_for_suite("standard", seed, cmu) if only is None or j.name in only]
    if reuse and jobs and all((out / f"{j.name}.h5").is_file() for j in jobs):
        return [out / f"{j.name}.h5" for j in jobs]
    return render_jobs(jobs, out, scene=SceneParams(), command="benchmarks/accuracy.py")


# ---------------------------------------------------------------------------------------
# tracking (one task per sequence and mode)


def _track_task(args: tuple[str, str, str, str | None, str]) -> str:
    from posetrack.database.store import read_database
    from posetrack.io.result import write_result
    from posetrack.tracking.tracker import track_sequence

    seq_path, db_path, mode, config, out_path = args
    params = _tracker_params(None if config is None else Path(config), mode)
    res = track_sequence(
        seq_path, read_database(db_path), params, config={"tracker": params.as_record()}
    )
    write_result(res, out_path)
    return out_path


# ---------------------------------------------------------------------------------------
# scoring


def _longest_run(flags: np.ndarray) -> int:
    best = cur = 0
    for f in flags:
        cur = cur + 1 if f else 0
        best = max(best, cur)
    return best


def _score(seq_path: Path, res_path: Path) -> dict[str, Any]:
    """Per-sequence figures of one result, with the raw sums for pooling."""
    from posetrack.evaluation.metrics import FeatureAccuracy, MarkerError, VoteShare
    from posetrack.io.result import read_result
    from posetrack.io.sequence import read_sequence

    seq = read_sequence(seq_path, load_depth=False)
    res = read_result(res_path)
    me = MarkerError().compute(seq, res)
    fa = FeatureAccuracy().compute(seq, res)
    vs = VoteShare().compute(seq, res)
    frame = np.array([np.nan if v is None else v for v in me["frame_error_mm"]])
    has = np.isfinite(frame)
    over = has & (frame > OVER_MM)
    flipped = np.zeros(res.n_frames, dtype=bool)
    if seq.theta is not None:
        d = np.angle(np.exp(1j * (res.theta[:, 3] - seq.theta[:, 3])))
        flipped = np.abs(d) > math.pi / 2
    errs = np.asarray(me["_errors_mm"])
    return {
        "n_frames": int(res.n_frames),
        "mean_error_mm": me["mean_error_mm"],
        "median_frame_mm": me["frame_median_mm"],
        "feature_accuracy": fa["share"],
        "feature_accuracy_first_five": fa["first_five_share"],
        "database_share": vs["database_share"],
        "over_100mm_share": float(over.sum() / max(1, has.sum())),
        "longest_run_over_150mm": _longest_run(has & (frame > RUN_MM)),
        "flipped_share": float(flipped.mean()),
        "flipped_error_share": float(
            np.nansum(np.where(flipped & has, frame, 0.0)) / max(1e-9, np.nansum(frame))
        ),
        "tracked_share": float(res.tracked.mean()),
        "_sum_mm": float(errs.sum()),
        "_n_visible": int(errs.size),
        "_fa": (int(fa["n_correct"]), int(fa["n_frames"])),
        "_fa5": int(fa["n_correct_first_five"]),
        "_vote": (int(vs["n_database"]), int(vs["n_tracked"])),
        "_over": (int(over.sum()), int(has.sum())),
        "_flipped": int(flipped.sum()),
    }


def _pool(rows: SequenceABC[dict[str, Any]]) -> dict[str, Any]:
    """Pooled figures over per-sequence rows (eq. 7 over all visible markers)."""
    s = sum(r["_sum_mm"] for r in rows)
    n = sum(r["_n_visible"] for r in rows)
    fa_ok = sum(r["_fa"][0] for r in rows)
    fa_n = sum(r["_fa"][1] for r in rows)
    fa5_ok = sum(r["_fa5"] for r in rows)
    v_db = sum(r["_vote"][0] for r in rows)
    v_n = sum(r["_vote"][1] for r in rows)
    o = sum(r["_over"][0] for r in rows)
    o_n = sum(r["_over"][1] for r in rows)
    frames = sum(r["n_frames"] for r in rows)
    return {
        "mean_error_mm": s / n if n else None,
        "feature_accuracy": fa_ok / fa_n if fa_n else None,
        "feature_accuracy_first_five": fa5_ok / fa_n if fa_n else None,
        "database_share": v_db / v_n if v_n else None,
        "over_100mm_share": o / o_n if o_n else None,
        "longest_run_over_150mm": max((r["longest_run_over_150mm"] for r in rows), default=0),
        "flipped_share": sum(r["_flipped"] for r in rows) / max(1, frames),
        "n_frames": frames,
        "n_sequences": len(rows),
    }


def _public(row: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in row.items() if not k.startswith("_")}


def _mean(values: SequenceABC[float | None]) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.mean(v)) if v else None


def _targets(per_seed: dict[int, Any], special: dict[str, Any] | None) -> dict[str, Any]:
    """The issue-8 targets on the means over the seeds."""
    seeds = sorted(per_seed)

    def seed_mean(mode: str, key: str) -> float | None:
        return _mean([per_seed[s]["pooled"][mode][key] for s in seeds])

    hyb = seed_mean("hybrid", "mean_error_mm")
    fa = seed_mean("hybrid", "feature_accuracy")
    over = seed_mean("hybrid", "over_100mm_share")
    runs = _mean([per_seed[s]["pooled"]["hybrid"]["longest_run_over_150mm"] for s in seeds])
    names = per_seed[seeds[0]]["sequences"].keys()
    seq_fail: list[str] = []
    abl_fail: list[str] = []
    for name in names:
        rows = {m: [per_seed[s]["sequences"][name][m] for s in seeds] for m in MODES}
        if rows["hybrid"][0]["n_frames"] < MIN_FRAMES:
            continue
        mean = {m: _mean([r["mean_error_mm"] for r in rows[m]]) for m in MODES}
        if mean["hybrid"] is not None and mean["hybrid"] > TARGETS["sequence_max_mm"]:
            seq_fail.append(f"{name} {mean['hybrid']:.1f} mm")
        better = min(v for m, v in mean.items() if m != "hybrid" and v is not None)
        if mean["hybrid"] is not None and mean["hybrid"] > better + TARGETS["ablation_margin_mm"]:
            abl_fail.append(f"{name} hybrid {mean['hybrid']:.1f} vs {better:.1f} mm")
    out: dict[str, Any] = {
        "hybrid_mean_mm": {"target": TARGETS["hybrid_mean_mm"], "value": hyb},
        "sequence_max_mm": {"target": TARGETS["sequence_max_mm"], "failing": seq_fail},
        "hybrid_vs_ablations": {"margin_mm": TARGETS["ablation_margin_mm"], "failing": abl_fail},
        "feature_accuracy": {"target": TARGETS["feature_accuracy"], "value": fa},
        "over_100mm_share": {"target": TARGETS["over_100mm_share"], "value": over},
        "longest_run_over_150mm": {"target": TARGETS["longest_run_over_150mm"], "value": runs},
    }
    out["hybrid_mean_mm"]["met"] = hyb is not None and hyb <= TARGETS["hybrid_mean_mm"]
    out["sequence_max_mm"]["met"] = not seq_fail
    out["hybrid_vs_ablations"]["met"] = not abl_fail
    out["feature_accuracy"]["met"] = fa is not None and fa >= TARGETS["feature_accuracy"]
    out["over_100mm_share"]["met"] = over is not None and over <= TARGETS["over_100mm_share"]
    out["longest_run_over_150mm"]["met"] = (
        runs is not None and runs <= TARGETS["longest_run_over_150mm"]
    )
    if special is not None:
        e = {m: special[m]["mean_error_mm"] for m in MODES}
        ok = e["hybrid"] is not None and e["hybrid"] < TARGETS["special_hybrid_mm"]
        ok = ok and all(e["hybrid"] <= e[m] for m in ("local", "db") if e[m] is not None)
        out["jumps_sr4000_seed3"] = {
            "target_mm": TARGETS["special_hybrid_mm"],
            "value_mm": e,
            "met": bool(ok),
        }
    return out


# ---------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    from posetrack.paths import cmu_root

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("results/bench"))
    ap.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    ap.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES))
    ap.add_argument("--sequences", nargs="+", default=None, help="only these suite entries")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--config", type=Path, default=None, help="a posetrack TOML config")
    ap.add_argument("--set", dest="sets", action="append", default=[], help="stage.field=value")
    ap.add_argument("--tag", default=None, help="write accuracy-<tag>.json")
    ap.add_argument("--work", type=Path, default=None, help="keep db and sequences here")
    ap.add_argument("--reuse", action="store_true", help="reuse db and sequences in --work")
    ap.add_argument("--no-special", action="store_true", help="skip 141_04 seed 3")
    args = ap.parse_args(argv)
    cmu = cmu_root()
    if cmu is None:
        print(
            "accuracy: CMU data not found (set POSETRACK_DATA); nothing measured", file=sys.stderr
        )
        return 1
    t_start = time.perf_counter()
    tmp_ctx = None
    if args.work is None:
        tmp_ctx = tempfile.TemporaryDirectory()
        work = Path(tmp_ctx.name)
    else:
        work = args.work
        work.mkdir(parents=True, exist_ok=True)
    try:
        cfg_path = _config_file(args.config, _parse_sets(args.sets), work, args.tag or "run")
        _tracker_params(cfg_path, "hybrid")  # validates before anything is run
        db = _database(cmu / "train", work, args.reuse, cfg_path)
        only = set(args.sequences) if args.sequences else None
        seqs: dict[int, list[Path]] = {}
        for seed in args.seeds:
            seqs[seed] = _render(cmu, seed, work / f"seed{seed}", args.reuse, only)
            print(f"accuracy: seed {seed}: {len(seqs[seed])} sequences", file=sys.stderr)
        special_path: Path | None = None
        if not args.no_special:
            special_path = _render(cmu, SPECIAL[1], work / "special", args.reuse, {SPECIAL[0]})[0]
        res_dir = work / f"results-{args.tag or 'run'}"
        if res_dir.exists():
            shutil.rmtree(res_dir)
        res_dir.mkdir(parents=True)
        tasks: list[tuple[str, str, str, str | None, str]] = []
        index: list[tuple[int | None, Path, str, Path]] = []
        cfg_s = None if cfg_path is None else str(cfg_path)
        for seed, paths in seqs.items():
            for p in paths:
                for mode in args.modes:
                    out = res_dir / f"s{seed}-{p.stem}.{mode}.h5"
                    tasks.append((str(p), str(db), mode, cfg_s, str(out)))
                    index.append((seed, p, mode, out))
        if special_path is not None:
            for mode in args.modes:
                out = res_dir / f"special-{special_path.stem}.{mode}.h5"
                tasks.append((str(special_path), str(db), mode, cfg_s, str(out)))
                index.append((None, special_path, mode, out))
        t0 = time.perf_counter()
        done = 0
        with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            for _ in pool.map(_track_task, tasks):
                done += 1
                if done % 10 == 0 or done == len(tasks):
                    print(f"accuracy: tracked {done}/{len(tasks)}", file=sys.stderr)
        track_s = time.perf_counter() - t0
        per_seed: dict[int, Any] = {}
        special: dict[str, Any] = {}
        for seed, seq_path, mode, out in index:
            row = _score(seq_path, out)
            if seed is None:
                special[mode] = row
                continue
            d = per_seed.setdefault(seed, {"sequences": {}, "pooled": {}})
            d["sequences"].setdefault(seq_path.stem, {})[mode] = row
        for d in per_seed.values():
            for mode in args.modes:
                d["pooled"][mode] = _pool([v[mode] for v in d["sequences"].values()])
            d["sequences"] = {
                n: {m: _public(r) for m, r in v.items()} for n, v in d["sequences"].items()
            }
        pooled_over_seeds = {
            mode: {
                key: _mean([per_seed[s]["pooled"][mode][key] for s in per_seed])
                for key in per_seed[args.seeds[0]]["pooled"][mode]
            }
            for mode in args.modes
        }
        data: dict[str, Any] = {
            "benchmark": "accuracy",
            "suite": "standard",
            "seeds": args.seeds,
            "modes": args.modes,
            "sequences_filter": sorted(only) if only else None,
            "overrides": _parse_sets(args.sets),
            "config_file": None if args.config is None else str(args.config),
            "mean_over_seeds": pooled_over_seeds,
            "per_seed": {str(s): v for s, v in per_seed.items()},
            "special": {
                "name": f"{SPECIAL[0]} seed {SPECIAL[1]} (heldout/141/141_04)",
                **{m: _public(r) for m, r in special.items()},
            }
            if special
            else None,
            "track_wall_s": track_s,
            "total_wall_s": time.perf_counter() - t_start,
            "machine": {
                "cpu_count": os.cpu_count(),
                "jobs": args.jobs,
                "posetrack_version": __version__,
                "git_revision": git_revision(),
            },
        }
        if set(args.modes) == set(MODES):
            data["targets"] = _targets(per_seed, special or None)
        name = f"accuracy-{args.tag}" if args.tag else "accuracy"
        args.out.mkdir(parents=True, exist_ok=True)
        target = args.out / f"{name}.json"
        write_text_atomic(target, json.dumps(data, indent=1, sort_keys=True) + "\n")
        _print_summary(data)
        print(f"accuracy: {target} ({data['total_wall_s']:.0f} s)", file=sys.stderr)
    finally:
        if tmp_ctx is not None:
            tmp_ctx.cleanup()
    return 0


def _fmt(v: Any, pct: bool = False) -> str:
    if v is None:
        return "-"
    return f"{100 * v:.1f} %" if pct else f"{v:.1f}"


def _print_summary(data: dict[str, Any]) -> None:
    for mode, d in data["mean_over_seeds"].items():
        parts = [
            f"eq.7 {_fmt(d['mean_error_mm'])} mm",
            f"feature {_fmt(d['feature_accuracy'], True)}"
            f" (first five {_fmt(d['feature_accuracy_first_five'], True)})",
            f"db share {_fmt(d['database_share'], True)}",
            f">100 mm {_fmt(d['over_100mm_share'], True)}",
            f"longest >150 mm run {_fmt(d['longest_run_over_150mm'])}",
            f"flipped {_fmt(d['flipped_share'], True)}",
        ]
        print(f"{mode:6s}: " + ", ".join(parts))
    seeds = [str(s) for s in data["seeds"]]
    first = data["per_seed"][seeds[0]]["sequences"]
    for name in first:
        vals = []
        for mode in data["modes"]:
            per = [data["per_seed"][s]["sequences"][name][mode]["mean_error_mm"] for s in seeds]
            vals.append(f"{mode} {_fmt(_mean(per))}")
        frames = first[name][data["modes"][0]]["n_frames"]
        print(f"  {name:28s} {frames:4d} fr  " + "  ".join(vals))
    sp = data.get("special")
    if sp:
        vals = [f"{m} {_fmt(sp[m]['mean_error_mm'])}" for m in data["modes"] if m in sp]
        print(f"  special {sp['name']}: " + ", ".join(vals))
    for k, t in data.get("targets", {}).items():
        rest = json.dumps({a: b for a, b in t.items() if a != "met"})
        print(f"  target {k}: {'met' if t['met'] else 'NOT met'} {rest}")


if __name__ == "__main__":
    sys.exit(main())
