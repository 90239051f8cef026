"""Fuzzing the HDF5 readers: the benchmark sequence (``track``) and the pose database
(``db-info`` and ``track``).

The inputs are tiny: a two-frame 88×72 sequence rendered from a procedural walk, and a
database built from two short procedural motions.  Each mutant (:func:`fuzzing.h5_mutants`,
a fixed seed) is read by the command; on failure no result file may be left.
"""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import h5py
import pytest
from click.testing import CliRunner
from fuzzing import check_result, h5_mutants
from posetrack_cli.main import cli

from posetrack.camera import camera_profile
from posetrack.database.build import build_database
from posetrack.database.store import write_database
from posetrack.io.sequence import write_sequence
from posetrack.mocap.procedural import ProceduralParams, write_procedural_set
from posetrack.synth.scene import SceneParams
from posetrack.synth.sensor import SensorParams
from posetrack.synth.suites import procedural_as_motion
from posetrack.synth.synthesize import SynthParams, synthesize

pytestmark = pytest.mark.filterwarnings("error")

N_SEQUENCE = 30
N_DATABASE = 40


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """``seq.h5`` (2 frames, 88×72, SR4000 at half size) and ``db.h5``."""
    root = tmp_path_factory.mktemp("h5")
    motions = root / "motions"
    write_procedural_set(motions, ProceduralParams(seconds=0.5), names=("walk", "wave"))
    db, _ = build_database([motions])
    write_database(db, root / "db.h5")
    cam = dataclasses.replace(camera_profile("sr4000").scaled(0.5), name="sr4000-half")
    prm = SynthParams(actor_height_scale=1.0, actor_girth_scale=1.0, max_seconds=2 / 30)
    seq = synthesize(
        procedural_as_motion("walk"), cam, prm, SensorParams().clean(), SceneParams(), name="w"
    )
    assert seq.n_frames == 2
    write_sequence(seq, root / "seq.h5")
    return root / "seq.h5", root / "db.h5"


def _track(runner: CliRunner, seq: Path, db: Path, out: Path, what: str) -> None:
    result = runner.invoke(cli, ["track", str(seq), "--db", str(db), "--out", str(out), "-q"])
    check_result(result, what, out_dirs=[out])
    if out.is_dir():
        for q in out.iterdir():
            q.unlink()


def test_unmutated_inputs_track(
    inputs: tuple[Path, Path], runner: CliRunner, tmp_path: Path
) -> None:
    seq, db = inputs
    result = runner.invoke(cli, ["track", str(seq), "--db", str(db), "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "w.hybrid.h5").is_file()


def test_fuzz_sequence(inputs: tuple[Path, Path], runner: CliRunner, tmp_path: Path) -> None:
    seq, db = inputs
    failures = []
    for i, desc, mutant in h5_mutants(seq, tmp_path, N_SEQUENCE, seed=301):
        try:
            _track(runner, mutant, db, tmp_path / "out", f"mutant {i}: {desc}")
        except AssertionError as exc:
            failures.append(str(exc))
    assert not failures, f"{len(failures)} of {N_SEQUENCE}:\n" + "\n\n".join(failures)


def test_fuzz_database(inputs: tuple[Path, Path], runner: CliRunner, tmp_path: Path) -> None:
    seq, db = inputs
    failures = []
    for i, desc, mutant in h5_mutants(db, tmp_path, N_DATABASE, seed=302):
        what = f"mutant {i}: {desc}"
        try:
            if i % 3 == 0:
                _track(runner, seq, mutant, tmp_path / "out", f"{what} (track)")
            else:
                check_result(runner.invoke(cli, ["db-info", str(mutant)]), f"{what} (db-info)")
        except AssertionError as exc:
            failures.append(str(exc))
    assert not failures, f"{len(failures)} of {N_DATABASE}:\n" + "\n\n".join(failures)


def test_sequence_without_a_person_tracks(
    inputs: tuple[Path, Path], runner: CliRunner, tmp_path: Path
) -> None:
    """A valid sequence whose frames are all "no return" tracks: no frame is tracked."""
    seq, db = inputs
    empty = tmp_path / "empty.h5"
    shutil.copyfile(seq, empty)
    with h5py.File(empty, "a") as h5:
        h5["depth"][...] = 0.0
    result = runner.invoke(cli, ["track", str(empty), "--db", str(db), "--out", str(tmp_path)])
    check_result(result, "all frames empty")
    assert result.exit_code == 0, result.output
