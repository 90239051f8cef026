"""Fuzzing the motion-capture readers (ASF, AMC, BVH) through ``model`` and ``build-db``.

Each test mutates a small valid file (:func:`fuzzing.text_mutants`, a fixed seed) and
reads every mutant with ``posetrack model --motion`` (even mutants) or ``posetrack
build-db`` (odd ones), the two cheapest commands that read, map and fit a motion.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner
from fuzzing import check_result, text_mutants
from posetrack_cli.main import cli

from posetrack.body.skeleton import default_skeleton
from posetrack.mocap.bvh_write import write_bvh
from posetrack.mocap.procedural import ProceduralParams, procedural_motion

pytestmark = pytest.mark.filterwarnings("error")

N_MUTANTS = 30
N_FRAMES = 3


def _run_all(
    runner: CliRunner, folder: Path, name: str, mutants: list[tuple[str, bytes]], motion: str
) -> None:
    """Write each mutant as ``folder/name`` and read ``folder/motion`` with a command."""
    originals = {p.name: p.read_bytes() for p in folder.iterdir()}
    out_dir = folder.parent / f"out_{name}"
    failures = []
    for i, (desc, data) in enumerate(mutants):
        (folder / name).write_bytes(data)
        out_dir.mkdir(exist_ok=True)
        if i % 2 == 0:
            args = ["model", "--motion", str(folder / motion), "--out", str(out_dir / "m.obj")]
        else:
            args = ["build-db", str(folder / motion), "--out", str(out_dir / "db.h5"), "-q"]
        result = runner.invoke(cli, args)
        try:
            check_result(result, f"mutant {i} ({args[0]}): {desc}", out_dirs=[out_dir])
        except AssertionError as exc:
            failures.append(str(exc))
        for q in out_dir.iterdir():
            q.unlink()
        (folder / name).write_bytes(originals[name])
    assert not failures, f"{len(failures)} of {len(mutants)} mutants:\n" + "\n\n".join(failures)


def _cut_amc(text: str, n_frames: int) -> str:
    """The header and the first ``n_frames`` frames of an AMC."""
    out = []
    frames = 0
    for line in text.splitlines():
        toks = line.split()
        if len(toks) == 1 and toks[0].isdigit():
            frames += 1
            if frames > n_frames:
                break
        out.append(line)
    return "\n".join(out) + "\n"


@pytest.fixture(scope="module")
def asf_amc(cmu_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with the real ``01.asf`` and the first frames of ``01_01.amc``."""
    folder = tmp_path_factory.mktemp("asf_amc") / "in"
    folder.mkdir()
    src = cmu_dir / "train" / "01"
    (folder / "01.asf").write_bytes((src / "01.asf").read_bytes())
    amc = _cut_amc((src / "01_01.amc").read_text(encoding="ascii"), N_FRAMES)
    (folder / "01_01.amc").write_text(amc, encoding="ascii")
    return folder


@pytest.mark.realdata
def test_fuzz_asf(asf_amc: Path, runner: CliRunner) -> None:
    data = (asf_amc / "01.asf").read_bytes()
    _run_all(runner, asf_amc, "01.asf", text_mutants(data, N_MUTANTS, seed=101), "01_01.amc")


@pytest.mark.realdata
def test_fuzz_amc(asf_amc: Path, runner: CliRunner) -> None:
    data = (asf_amc / "01_01.amc").read_bytes()
    _run_all(runner, asf_amc, "01_01.amc", text_mutants(data, N_MUTANTS, seed=102), "01_01.amc")


def _cut_bvh(text: str, n_frames: int) -> str:
    head, motion = text.split("MOTION", 1)
    lines = motion.strip().splitlines()
    frames = lines[2 : 2 + n_frames]
    return head + "MOTION\n" + "\n".join([f"Frames: {len(frames)}", lines[1], *frames]) + "\n"


def test_fuzz_bvh_posetrack(tmp_path: Path, runner: CliRunner) -> None:
    """A BVH that posetrack writes (procedural walk, 3 frames)."""
    folder = tmp_path / "in"
    folder.mkdir()
    theta = procedural_motion("walk", ProceduralParams(seconds=0.1))[:N_FRAMES]
    write_bvh(folder / "walk.bvh", theta, default_skeleton(), 120.0)
    data = (folder / "walk.bvh").read_bytes()
    _run_all(runner, folder, "walk.bvh", text_mutants(data, N_MUTANTS, seed=103), "walk.bvh")


@pytest.mark.realdata
def test_fuzz_bvh_cgspeed(cmu_dir: Path, tmp_path: Path, runner: CliRunner) -> None:
    """The first frames of a cgspeed (MotionBuilder flavour) BVH: a T-pose, then motion."""
    folder = tmp_path / "in"
    folder.mkdir()
    text = (cmu_dir / "bvh" / "01_01.bvh").read_text(encoding="ascii")
    (folder / "01_01.bvh").write_text(_cut_bvh(text, N_FRAMES), encoding="ascii")
    data = (folder / "01_01.bvh").read_bytes()
    _run_all(runner, folder, "01_01.bvh", text_mutants(data, N_MUTANTS, seed=104), "01_01.bvh")
