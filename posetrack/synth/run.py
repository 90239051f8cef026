"""Running ``posetrack synth``: motions or a suite in, one sequence file each out."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from posetrack.camera import Camera, camera_profile
from posetrack.config import params_from_mapping
from posetrack.errors import ConfigError
from posetrack.io.atomic import write_text_atomic
from posetrack.io.sequence import write_sequence
from posetrack.mocap.load import find_motion_files, load_motion
from posetrack.mocap.motion import Motion
from posetrack.progress import Progress
from posetrack.provenance import make_provenance
from posetrack.synth.scene import SceneParams
from posetrack.synth.sensor import SensorParams, sensor_profile
from posetrack.synth.suites import SuiteEntry, procedural_as_motion, suite_entries
from posetrack.synth.synthesize import SynthParams, synthesize

__all__ = ["SynthJob", "jobs_for_motions", "jobs_for_suite", "render_jobs", "sensor_for"]


@dataclass(frozen=True)
class SynthJob:
    """One sequence to render."""

    name: str
    motion: str  # a path, or "procedural:<name>"
    camera: Camera
    params: SynthParams
    note: str = ""


def sensor_for(camera: Camera, overrides: dict[str, Any] | None = None) -> SensorParams:
    """The sensor model of a camera: its profile's (SR4000's for custom cameras),
    with ``overrides`` (field name → value) applied."""
    base = (
        sensor_profile(camera.name)
        if camera.name in ("sr4000", "camcube2", "kinect1")
        else SensorParams()
    )
    if not overrides:
        return base
    return params_from_mapping(SensorParams, overrides, where="[sensor]", base=base)


def jobs_for_motions(
    paths: Iterable[str | Path], camera: Camera, params: SynthParams
) -> list[SynthJob]:
    """One job per motion file (folders searched recursively): ``<stem>_<camera>``."""
    out = []
    for p in find_motion_files(paths):
        out.append(SynthJob(f"{p.stem}_{camera.name}", str(p), camera, params))
    names = [j.name for j in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"two motions would write the same sequence name: {', '.join(dup)}")
    return out


def jobs_for_suite(
    suite: str, seed: int, cmu_root: Path | None, *, overrides: dict[str, Any] | None = None
) -> list[SynthJob]:
    """The jobs of a suite (:mod:`posetrack.synth.suites`).

    Parameters
    ----------
    suite : str
    seed : int
    cmu_root : Path or None
        The ``cmu-mocap`` folder; required by every suite but ``procedural``.
    overrides : dict, optional
        SynthParams fields to set on every entry (e.g. from a config file).
    """
    entries: tuple[SuiteEntry, ...] = suite_entries(suite, seed)
    jobs = []
    for e in entries:
        prm = dataclasses.replace(e.params, **(overrides or {}))
        if e.motion.startswith("procedural:"):
            motion = e.motion
        else:
            if cmu_root is None:
                raise ConfigError(
                    f"suite {suite!r} needs the CMU files (set POSETRACK_DATA, or put them in "
                    "../shared/datasets); --suite procedural works without them"
                )
            motion = str(cmu_root / e.motion)
        jobs.append(SynthJob(e.name, motion, camera_profile(e.camera), prm, e.note))
    return jobs


def _load(motion: str) -> Motion:
    if motion.startswith("procedural:"):
        return procedural_as_motion(motion.split(":", 1)[1])
    return load_motion(motion)


def render_jobs(
    jobs: list[SynthJob],
    out_dir: str | Path,
    *,
    scene: SceneParams,
    sensor_overrides: dict[str, Any] | None = None,
    command: str | None = None,
    progress: Progress | None = None,
    suite: str | None = None,
) -> list[Path]:
    """Render every job to ``out_dir/<name>.h5`` and write ``out_dir/suite.json``.

    Returns
    -------
    list of Path
        The sequence files, in job order.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    manifest: list[dict[str, Any]] = []
    for job in jobs:
        motion = _load(job.motion)
        sensor = sensor_for(job.camera, sensor_overrides)
        inputs = [] if job.motion.startswith("procedural:") else [motion.source.path]
        if motion.source.skeleton_path is not None:
            inputs.append(motion.source.skeleton_path)
        config = {
            "synth": dataclasses.asdict(job.params),
            "sensor": dataclasses.asdict(sensor),
            "scene": dataclasses.asdict(scene),
            "camera": dataclasses.asdict(job.camera),
        }
        prov = make_provenance(command=command, config=config, inputs=inputs)
        seq = synthesize(
            motion,
            job.camera,
            job.params,
            sensor,
            scene,
            name=job.name,
            progress=progress,
            provenance=prov,
        )
        path = out / f"{job.name}.h5"
        write_sequence(seq, path)
        written.append(path)
        manifest.append(
            {
                "name": job.name,
                "file": path.name,
                "motion": job.motion,
                "camera": job.camera.name,
                "frames": int(seq.frame_times_s.shape[0]),
                "note": job.note,
                "heading_deg": job.params.heading_deg,
                "actor": dataclasses.asdict(job.params.actor),
                "seed": job.params.seed,
            }
        )
    doc = {
        "kind": "posetrack-synth-manifest",
        "suite": suite,
        "command": command,
        "sequences": manifest,
    }
    write_text_atomic(out / "suite.json", json.dumps(doc, indent=1) + "\n")
    return written
