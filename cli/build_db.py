"""``posetrack build-db`` and ``posetrack db-info``."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import click
import numpy as np
from posetrack_cli.options import command_line, config_option, load_cli_config, quiet_option
from posetrack_cli.progress import ClickProgress

from posetrack.database.build import build_database
from posetrack.database.sampling import min_pairwise_distance
from posetrack.database.store import read_database, write_database


@click.command("build-db")
@click.argument("paths", nargs=-1, required=True, type=click.Path(exists=True, path_type=Path))
@click.option(
    "--out",
    "out_path",
    required=True,
    type=click.Path(dir_okay=False, path_type=Path),
    help="The database file to write (HDF5).",
)
@click.option(
    "--threshold-m",
    type=float,
    default=None,
    help="Sampling threshold: mean joint distance in metres [default 0.018].",
)
@click.option(
    "--frame-step", type=int, default=None, help="Use every n-th input frame [default 1]."
)
@config_option
@quiet_option
def build_db(
    paths: tuple[Path, ...],
    out_path: Path,
    threshold_m: float | None,
    frame_step: int | None,
    config_path: Path | None,
    quiet: bool,
) -> None:
    """Build a pose database from motion capture (ASF/AMC, BVH): files or folders.

    Poses are normalised (root at the origin, heading removed), selected greedily so
    that no two are closer than the threshold, and their end-effector features stored.
    """
    cfg = load_cli_config(config_path)
    db_params = cfg.database
    if threshold_m is not None:
        db_params = dataclasses.replace(db_params, threshold_m=threshold_m)
    if frame_step is not None:
        db_params = dataclasses.replace(db_params, frame_step=frame_step)
    cfg = dataclasses.replace(cfg, database=db_params)
    with ClickProgress(enabled=not quiet) as bar:
        db, stats = build_database(paths, cfg, command=command_line(), progress=bar)
    write_database(db, out_path)
    t = stats.seconds
    click.echo(
        f"wrote {out_path}: {stats.n_selected} poses selected from {stats.n_input_poses} "
        f"({stats.n_files} files) at threshold {db.threshold_m:.4f} m; "
        f"read+fit {t['read_fit']:.1f} s, sampling {t['sampling']:.1f} s"
    )


@click.command("db-info")
@click.argument("db_path", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def db_info(db_path: Path, as_json: bool) -> None:
    """Summarise a pose database, including the smallest distance between two poses."""
    db = read_database(db_path)
    dmin, a, b = min_pairwise_distance(db.joints_m)
    files = sorted(set(db.source_file.tolist()))
    prov = db.provenance
    summary = {
        "file": str(db_path),
        "poses": db.size,
        "input_poses": db.n_input_poses,
        "threshold_m": db.threshold_m,
        "coverage_m": db.coverage_m,
        "min_pair_distance_m": dmin,
        "min_pair": [
            {"source_file": str(db.source_file[i]), "source_frame": int(db.source_frame[i])}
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
    if as_json:
        click.echo(json.dumps(summary, indent=1))
        return
    click.echo(f"{db_path}")
    click.echo(f"  poses                 {db.size} selected from {db.n_input_poses}")
    click.echo(f"  threshold             {db.threshold_m * 1e3:.3f} mm")
    click.echo(f"  coverage              {db.coverage_m * 1e3:.3f} mm (farthest input pose)")
    click.echo(f"  smallest pair dist.   {dmin * 1e3:.3f} mm")
    click.echo(f"  source motions        {len(files)}")
    click.echo(f"  input files hashed    {summary['inputs']}")
    click.echo(f"  made by               {prov.get('command')}")
    click.echo(f"  posetrack version     {prov.get('posetrack_version')}")
