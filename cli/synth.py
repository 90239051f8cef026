"""``posetrack synth``: render benchmark sequences with a simulated depth camera."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import click
from posetrack_cli import interrupt
from posetrack_cli.options import (
    batch_options,
    batch_params,
    command_line,
    config_field_option,
    config_option,
    config_with_flags,
    flags_given,
    out_option,
    quiet_option,
)
from posetrack_cli.progress import ClickProgress

from posetrack.camera import CAMERA_PROFILES, camera_profile
from posetrack.config import Config
from posetrack.io.depth_import import read_intrinsics
from posetrack.paths import cmu_root
from posetrack.synth.run import jobs_for_motions, jobs_for_suite, render_jobs
from posetrack.synth.suites import SUITES


@click.command("synth")
@click.argument("motions", nargs=-1, type=click.Path(exists=True, path_type=Path))
@out_option("folder", help="Folder for the sequence files (<name>.h5) and suite.json.")
@click.option(
    "--suite",
    type=click.Choice(list(SUITES)),
    default=None,
    help="Render this benchmark suite (datasets/SUITES.md) instead of MOTIONS.",
)
@click.option(
    "--camera",
    type=click.Choice(sorted(CAMERA_PROFILES)),
    default="sr4000",
    show_default=True,
    help="Camera profile for MOTIONS (a suite names its own).",
)
@click.option(
    "--intrinsics",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="Intrinsics JSON (as for `posetrack import`) instead of --camera's profile.",
)
@config_field_option("synth.seed", "--seed", help="Seed of all randomness.")
@config_field_option(
    "synth.heading_deg",
    "--heading-deg",
    help="The actor's mean heading relative to facing the camera, degrees, within ±45.",
)
@config_field_option(
    "synth.max_seconds",
    "--max-seconds",
    show_default="the whole motion",
    help="Render at most this many seconds of each motion.",
)
@config_field_option(
    "synth.actor_height_scale",
    "--actor-height-scale",
    help="Scale of every bone length and girth of the actor (the tracker's model is 1).",
)
@config_field_option(
    "synth.actor_girth_scale",
    "--actor-girth-scale",
    help="Extra scale of every girth of the actor (the tracker's model is 1).",
)
@batch_options
@config_option
@quiet_option
def synth(
    motions: tuple[Path, ...],
    out_dir: Path,
    suite: str | None,
    camera: str,
    intrinsics: Path | None,
    seed: int,
    heading_deg: float,
    max_seconds: float | None,
    actor_height_scale: float,
    actor_girth_scale: float,
    jobs: int,
    scheduler: str | None,
    config: Config,
    quiet: bool,
) -> None:
    """Render depth sequences with a simulated ToF camera.

    Renders MOTIONS (motion capture files) or the motions of a --suite.  Each sequence
    holds the depth frames, the background, the camera and the ground truth (markers,
    joints, θ); see datasets/FORMAT.md and datasets/SUITES.md.

    Examples:

    \b
      posetrack synth --suite procedural --out sequences/ --jobs 2
      posetrack synth --suite quick --out sequences/ --seed 1
      posetrack synth motions/walk.bvh motions/wave.bvh --out sequences/
    """
    if bool(motions) == bool(suite):
        raise click.UsageError("give either MOTION files or --suite, not both or neither")
    cfg = config_with_flags(config)  # --seed, --heading-deg ... over the file's [synth]
    params = cfg.synth
    if suite is not None:
        # the suite's entries keep their own settings but for those the file or a flag set
        given = {name for table, name in flags_given() if table == "synth"}
        file_keys = {f.name for f in dataclasses.fields(params)} & set(cfg.synth_keys)
        overrides = {k: getattr(params, k) for k in file_keys | given}
        overrides.pop("seed", None)
        work = jobs_for_suite(suite, params.seed, cmu_root(), overrides=overrides)
    else:
        cam = read_intrinsics(intrinsics) if intrinsics is not None else camera_profile(camera)
        work = jobs_for_motions(motions, cam, params)
    interrupt.expect_outputs(len(work), "sequences", out_dir)
    with ClickProgress(enabled=not quiet) as bar:
        files = render_jobs(
            work,
            out_dir,
            scene=cfg.scene,
            sensor_overrides=cfg.sensor,
            command=command_line(),
            progress=bar,
            suite=suite,
            on_written=interrupt.output_written,
            batch=batch_params(jobs, scheduler),
        )
    click.echo(f"wrote {len(files)} sequences to {out_dir} (manifest: {out_dir / 'suite.json'})")
