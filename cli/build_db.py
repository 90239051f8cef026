"""``posetrack build-db`` and ``posetrack db-info``."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import click
import numpy as np
from posetrack_cli.options import (
    command_line,
    config_field_option,
    config_option,
    config_with_flags,
    out_option,
    quiet_option,
)
from posetrack_cli.progress import ClickProgress

from posetrack.config import Config
from posetrack.database.build import build_database
from posetrack.database.coverage import motion_coverage
from posetrack.database.sampling import min_pairwise_distance
from posetrack.database.store import read_database, write_database
from posetrack.io.atomic import check_output_path


@click.command("build-db")
@click.argument("paths", nargs=-1, required=True, type=click.Path(exists=True, path_type=Path))
@out_option("file", help="The database file to write (HDF5).")
@config_field_option(
    "database.threshold_m",
    "--threshold-m",
    help="Sampling threshold: mean joint distance in metres.",
)
@config_field_option("database.frame_step", "--frame-step", help="Use every n-th input frame.")
@config_field_option(
    "database.mirror",
    "--mirror/--no-mirror",
    help="Add the left-right mirrored pose of every input pose before the selection "
    "(--no-mirror is the paper's database).",
)
@config_option
@quiet_option
def build_db(
    paths: tuple[Path, ...],
    out_path: Path,
    threshold_m: float,
    frame_step: int,
    mirror: bool,
    config: Config,
    quiet: bool,
) -> None:
    """Build a pose database from motion capture files.

    PATHS are ASF/AMC or BVH files, or folders of them.  Poses are normalised (root at
    the origin, heading removed), joined by their left-right mirror images (unless
    --no-mirror), selected greedily so that no two are closer than the threshold, and
    their end-effector features stored.

    Examples:

    \b
      posetrack build-db motions/ --out db.h5
      posetrack build-db ../shared/datasets/cmu-mocap/train --out db.h5 -q
      posetrack build-db motions/walk.bvh --out db.h5 --threshold-m 0.03
    """
    check_output_path(out_path)  # before the minutes of work, not after
    cfg = config_with_flags(config)  # --threshold-m, --frame-step, --mirror over the file
    with ClickProgress(enabled=not quiet) as bar:
        db, stats = build_database(
            paths,
            params=cfg.database,
            shape=cfg.model,
            ik=cfg.ik,
            command=command_line(),
            progress=bar,
        )
    write_database(db, out_path)
    t = stats.seconds
    n_read = stats.n_input_poses - stats.n_input_mirrored
    mirrored = f" ({stats.n_selected_mirrored} mirrored)" if db.mirror else " (no mirrored poses)"
    click.echo(
        f"wrote {out_path}: {stats.n_selected} poses{mirrored} selected from "
        f"{stats.n_input_poses} ({n_read} read from {stats.n_files} files"
        f"{f', {stats.n_input_mirrored} mirrored' if db.mirror else ''}) "
        f"at threshold {db.threshold_m:.4f} m; "
        f"read+fit {t['read_fit']:.1f} s, sampling {t['sampling']:.1f} s"
    )


_COVERAGE_COLUMNS = ("mean_mm", "median_mm", "p90_mm", "p95_mm", "max_mm")


@click.command("db-info")
@click.argument("db_path", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.argument("motions", nargs=-1, type=click.Path(path_type=Path))
@click.option(
    "--coverage",
    is_flag=True,
    help="For each MOTION (files or folders; .amc with its ASF beside it, .bvh): the "
    "distance of its frames to their nearest database pose (mean joint distance, mm).",
)
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@config_option
@quiet_option
def db_info(
    db_path: Path,
    motions: tuple[Path, ...],
    coverage: bool,
    as_json: bool,
    config: Config,
    quiet: bool,
) -> None:
    """Summarise a pose database and its coverage of motions.

    The summary includes the smallest distance between two poses.  With --coverage
    MOTION...: per motion, the distribution of the distance from each frame (fitted with
    the [ik] parameters of --config, normalised like the database's poses) to its
    nearest database pose, by exact exhaustive search.

    Examples:

    \b
      posetrack db-info db.h5
      posetrack db-info db.h5 --json
      posetrack db-info db.h5 --coverage motions/walk.bvh motions/wave.bvh
    """
    if motions and not coverage:
        raise click.UsageError("motion files given without --coverage")
    if coverage and not motions:
        raise click.UsageError("--coverage needs at least one MOTION file or folder")
    db = read_database(db_path)
    cov: list[dict[str, float | int | str]] = []
    if coverage:
        with ClickProgress(enabled=not quiet) as bar:
            cov = [c.summary() for c in motion_coverage(db, motions, ik=config.ik, progress=bar)]
    dmin, a, b = min_pairwise_distance(db.joints_m)
    files = sorted(set(db.source_file.tolist()))
    prov = db.provenance
    summary = {
        "file": str(db_path),
        "poses": db.size,
        "input_poses": db.n_input_poses,
        "threshold_m": db.threshold_m,
        "coverage_m": db.coverage_m,
        "mirror": db.mirror,
        "mirrored_poses": db.n_mirrored,
        "mirrored_input_poses": db.n_input_mirrored,
        "min_pair_distance_m": dmin,
        "min_pair": [
            {
                "source_file": str(db.source_file[i]),
                "source_frame": int(db.source_frame[i]),
                "mirrored": bool(db.mirrored[i]),
            }
            for i in (a, b)
            if i >= 0
        ],
        "source_files": len(files),
        "body_shape": dataclasses.asdict(db.body_shape),
        "feature_extent_m": {
            "min": np.round(db.features_m.reshape(-1, 3).min(axis=0), 4).tolist(),
            "max": np.round(db.features_m.reshape(-1, 3).max(axis=0), 4).tolist(),
        },
        "command": prov.get("command"),
        "posetrack_version": prov.get("posetrack_version"),
        "inputs": len(prov.get("inputs", [])),
    }
    if coverage:
        summary["motion_coverage"] = cov
    if as_json:
        click.echo(json.dumps(summary, indent=1))
        return
    click.echo(f"{db_path}")
    click.echo(f"  poses                 {db.size} selected from {db.n_input_poses}")
    if db.mirror:
        click.echo(
            f"  mirrored poses        {db.n_mirrored} selected "
            f"({db.n_input_mirrored} of the input poses were mirrored)"
        )
    else:
        click.echo("  mirrored poses        none (built without mirroring)")
    click.echo(f"  threshold             {db.threshold_m * 1e3:.3f} mm")
    click.echo(f"  coverage              {db.coverage_m * 1e3:.3f} mm (farthest input pose)")
    click.echo(f"  smallest pair dist.   {dmin * 1e3:.3f} mm")
    click.echo(f"  source motions        {len(files)}")
    click.echo(f"  input files hashed    {summary['inputs']}")
    click.echo(f"  made by               {prov.get('command')}")
    click.echo(f"  posetrack version     {prov.get('posetrack_version')}")
    if coverage:
        _echo_coverage(cov, db.threshold_m)


def _echo_coverage(cov: list[dict[str, float | int | str]], threshold_m: float) -> None:
    click.echo(
        f"  motion coverage: distance of each frame to its nearest pose, mm "
        f"(within: share below the {threshold_m * 1e3:.1f} mm threshold; "
        f"mirr.: share whose nearest pose is mirrored)"
    )
    width = max(len("motion"), *(len(str(c["file"])) for c in cov))
    head = "".join(f"{c.removesuffix('_mm'):>8}" for c in _COVERAGE_COLUMNS)
    click.echo(f"    {'motion':<{width}}  {'frames':>6}{head}  within   mirr.")
    for c in cov:
        vals = "".join(f"{float(c[k]):8.1f}" for k in _COVERAGE_COLUMNS)
        click.echo(
            f"    {c['file']!s:<{width}}  {int(c['frames']):6d}{vals}"
            f"  {float(c['within_threshold']):6.1%}  {float(c['nearest_mirrored']):6.1%}"
        )
