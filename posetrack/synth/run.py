"""Running ``posetrack synth``: motions or a suite in, one sequence file each out."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from posetrack.batch import BatchParams, Task, TaskFailure, raise_failures, run_tasks
from posetrack.camera import Camera, camera_profile
from posetrack.errors import ConfigError
from posetrack.io.atomic import output_folder, write_text_atomic
from posetrack.io.sequence import Sequence, write_sequence
from posetrack.mocap.load import find_motion_files, load_motion
from posetrack.mocap.motion import Motion
from posetrack.params import params_from_mapping
from posetrack.progress import Progress
from posetrack.provenance import make_provenance
from posetrack.synth.scene import SceneParams
from posetrack.synth.sensor import SensorParams, sensor_profile
from posetrack.synth.suites import SuiteEntry, procedural_as_motion, suite_entries
from posetrack.synth.synthesize import SynthParams, synthesize

__all__ = [
    "SHORT_FRAMES",
    "SynthJob",
    "jobs_for_motions",
    "jobs_for_suite",
    "manifest_entry",
    "render_jobs",
    "sensor_for",
]

#: A sequence with fewer rendered frames than this is marked ``"short"`` in the manifest:
#: too short to judge a tracker on its own.
SHORT_FRAMES = 30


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


def manifest_entry(job: SynthJob, seq: Sequence, motion: Motion, file_name: str) -> dict[str, Any]:
    """The ``suite.json`` record of one rendered sequence.

    Parameters
    ----------
    job : SynthJob
    seq : Sequence
        The rendered sequence (its ``synth_config["placement"]`` says what was chosen).
    motion : Motion
        Its source motion.
    file_name : str
        The sequence file's name.

    Returns
    -------
    dict
        Name, file, motion, camera, frames (rendered), ``recording_s`` (the whole
        recording's length), ``frames_available`` (after ``start_s`` and
        ``max_seconds``), ``kept_share``, ``body_in_image_share``,
        ``heading_range_deg``, the placement, ``short`` (fewer than
        :data:`SHORT_FRAMES` frames) and a ``note`` that says so, actor, seed.
    """
    place = seq.synth_config.get("placement", {})
    frames = int(seq.frame_times_s.shape[0])
    fps = job.camera.fps
    short = frames < SHORT_FRAMES
    note = job.note
    rec_s = (motion.n_frames - 1) / motion.source.fps
    if short:
        note = (
            f"{note}; short: {frames} frames ({frames / fps:.2f} s at {fps:g} fps) rendered "
            f"from a {rec_s:.2f} s recording, too few to judge the tracker alone (read it "
            "together with the other sequences)"
        ).lstrip("; ")
    return {
        "name": job.name,
        "file": file_name,
        "motion": job.motion,
        "camera": job.camera.name,
        "frames": frames,
        "recording_s": rec_s,
        "frames_available": place.get("frames_available"),
        "kept_share": place.get("kept_share"),
        "first_resampled_frame": place.get("first_resampled_frame"),
        "start_s": job.params.start_s,
        "max_seconds": job.params.max_seconds,
        "body_in_image_share": place.get("body_in_image_share"),
        "markers_in_image_share": place.get("markers_in_image_share"),
        "heading_deg": job.params.heading_deg,
        "heading_range_deg": place.get("heading_range_deg"),
        "root_distance_m": place.get("root_distance_m"),
        "camera_eye_m": place.get("camera_eye_m"),
        "short": short,
        "note": note,
        "actor": dataclasses.asdict(job.params.actor),
        "seed": job.params.seed,
    }


def render_job(
    job: SynthJob,
    out: Path,
    scene: SceneParams,
    sensor_overrides: dict[str, Any] | None,
    command: str | None,
    progress: Progress | None = None,
) -> tuple[Path, dict[str, Any]]:
    """Render one job to ``out/<name>.h5`` (a task of :func:`render_jobs`).

    Returns
    -------
    (Path, dict)
        The sequence file and its manifest entry.
    """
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
        motion, job.camera, job.params, sensor, scene, name=job.name, progress=progress,
        provenance=prov,
    )  # fmt: skip
    path = out / f"{job.name}.h5"
    write_sequence(seq, path)
    return path, manifest_entry(job, seq, motion, path.name)


def render_jobs(
    jobs: list[SynthJob],
    out_dir: str | Path,
    *,
    scene: SceneParams,
    sensor_overrides: dict[str, Any] | None = None,
    command: str | None = None,
    progress: Progress | None = None,
    suite: str | None = None,
    on_written: Callable[[Path], None] | None = None,
    batch: BatchParams | None = None,
) -> list[Path]:
    """Render every job to ``out_dir/<name>.h5`` and write ``out_dir/suite.json``.

    ``out_dir`` (and its missing parents) is created; if rendering fails or is
    interrupted before the first sequence is written, the folders created here are
    removed again, so that a failed run leaves nothing behind.  Sequence files written
    before a failure stay (each is complete); ``suite.json`` is written last, only when
    every job is done.

    Parameters
    ----------
    jobs : list of SynthJob
    out_dir : str or Path
    scene : SceneParams
    sensor_overrides : dict, optional
        SensorParams fields set on every camera's sensor model.
    command : str, optional
        The command line, for the provenance records.
    progress : Progress, optional
        Stage ``"rendering <name>"`` per sequence, over frames (in one process), or
        ``"tasks"`` over finished sequences (on a cluster); it may raise
        :class:`~posetrack.errors.Interrupted` to stop.
    suite : str, optional
        The suite's name, for the manifest.
    on_written : callable, optional
        Called with the path of each sequence file once it is complete.
    batch : BatchParams, optional
        Where the jobs run (:mod:`posetrack.batch`; default: one after another here).
        The files are the same either way.

    Returns
    -------
    list of Path
        The sequence files, in job order.

    Raises
    ------
    OutputError
        When ``out_dir`` cannot be created or written.
    TasksFailed
        On a cluster: the jobs that failed after their retries, by name (the others are
        written, the manifest is not).
    """
    prm = batch if batch is not None else BatchParams()
    with output_folder(out_dir) as out:
        tasks = []
        for job in jobs:
            args = (job, out, scene, sensor_overrides, command)
            # frame by frame in this process; on a cluster run_tasks counts the tasks
            kwargs = {} if prm.distributed else {"progress": progress}
            tasks.append(Task(job.name, render_job, args, kwargs))

        def written(_: int, done: tuple[Path, dict[str, Any]] | TaskFailure) -> None:
            if on_written is not None and not isinstance(done, TaskFailure):
                on_written(done[0])

        done = run_tasks(tasks, prm, progress=progress, on_done=written)
        raise_failures(done)
        ok = [d for d in done if not isinstance(d, TaskFailure)]
        doc = {
            "kind": "posetrack-synth-manifest",
            "suite": suite,
            "command": command,
            "sequences": [entry for _, entry in ok],
        }
        write_text_atomic(out / "suite.json", json.dumps(doc, indent=1) + "\n")
        return [path for path, _ in ok]
