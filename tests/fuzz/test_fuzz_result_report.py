"""Fuzzing the two readers of issue 9: result HDF5 files (``evaluate``), reports (``compare``).

Real generated files (a tracked result, its evaluation report) are mutated a bounded
number of times with a fixed seed: truncated at random offsets, bytes flipped, datasets
and attributes deleted or re-typed, NaN and inf inserted.  Each mutant goes through the
command (click's CliRunner, warnings are errors under pytest's configuration), which must
exit 0 or 2 (3 where ``--strict`` applies, 1 for a regression in ``compare``), never
with a traceback or a warning, write at most two lines to stderr on failure, naming the
file, and leave no file in its output folder on failure.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
from click.testing import CliRunner, Result
from posetrack_cli.main import cli

from posetrack.camera import camera_profile
from posetrack.database.build import DatabaseParams, build_database
from posetrack.database.store import write_database
from posetrack.io.result import write_result
from posetrack.io.sequence import write_sequence
from posetrack.mocap.procedural import ProceduralParams, write_procedural_set
from posetrack.provenance import make_provenance
from posetrack.synth.scene import SceneParams
from posetrack.synth.sensor import SensorParams
from posetrack.synth.suites import procedural_as_motion
from posetrack.synth.synthesize import SynthParams, synthesize
from posetrack.tracking.tracker import TrackerParams, track_sequence

SEED = 20260917
N_RESULT_MUTANTS = 32
N_REPORT_MUTANTS = 120

DATASETS = (
    "theta", "joints", "markers", "winner", "vote", "extrema", "tracked", "timing_ms",
    "extra/n_points", "extra/heading_rad", "extra/cloud_scale",
)  # fmt: skip
ATTRIBUTES = (
    "kind", "schema_version", "sequence_name", "sequence_file", "sequence_file_rel",
    "sequence_sha256", "mode", "resolution", "config", "provenance", "joint_names",
)  # fmt: skip


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(a tracked result file, the report.json of its evaluation)."""
    root = tmp_path_factory.mktemp("fuzz")
    prm = SynthParams(actor_height_scale=1.0, actor_girth_scale=1.0, max_seconds=0.3)
    seq = synthesize(
        procedural_as_motion("kick"), camera_profile("sr4000"), prm, SensorParams(),
        SceneParams(), name="kick",
    )  # fmt: skip
    seq_path = root / "seqs" / "kick.h5"
    seq_path.parent.mkdir()
    write_sequence(seq, seq_path)
    motions = root / "motions"
    write_procedural_set(motions, ProceduralParams(seconds=0.5))  # a small database: fast
    db, _ = build_database([motions], params=DatabaseParams(threshold_m=0.12))
    db_path = root / "db.h5"
    write_database(db, db_path)
    params = TrackerParams()
    conf = {"tracker": dataclasses.asdict(params)}
    prov = make_provenance(command="test", config=conf, inputs=[seq_path, db_path])
    res = track_sequence(seq_path, db, params, provenance=prov, config=conf)
    res_path = root / "res" / "kick.hybrid.h5"
    write_result(res, res_path)
    r = CliRunner().invoke(cli, ["evaluate", str(res_path), "--out", str(root / "report")])
    assert r.exit_code == 0, r.output
    return res_path, root / "report" / "report.json"


def _check_run(r: Result, what: str, mutant: Path, out: Path, ok: tuple[int, ...]) -> None:
    assert r.exception is None or isinstance(r.exception, SystemExit), (what, repr(r.exception))
    assert "Traceback" not in r.output, what
    assert r.exit_code in ok, (what, r.exit_code, r.output)
    if r.exit_code == 2:
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert 1 <= len(lines) <= 2, (what, r.stderr)
        assert str(mutant.parent) in r.stderr, (what, r.stderr)  # the file is named
        assert not out.exists() or not any(out.rglob("*")), (what, list(out.rglob("*")))


# --- result files ----------------------------------------------------------------------


def _retype_dataset(h5: h5py.File, name: str, rng: np.random.Generator) -> str:
    old = h5[name]
    shape = old.shape
    choice = int(rng.integers(6))
    del h5[name]
    if choice == 0:
        h5.create_dataset(name, data=np.full(shape, b"x", dtype="S1"))
    elif choice == 1:
        h5.create_dataset(name, data=np.zeros((*shape, 2)))
    elif choice == 2:
        h5.create_group(name)
    elif choice == 3:
        h5.create_dataset(name, data=3.5)
    elif choice == 4:
        h5.create_dataset(name, data=np.ones(shape[:1] + (1,) * (len(shape) - 1), dtype=np.int8))
    else:
        h5.create_dataset(name, data=np.full(shape, 7, dtype=np.int64))
    return f"re-type dataset {name} ({choice})"


def _retype_attribute(h5: h5py.File, name: str, rng: np.random.Generator) -> str:
    values: list[Any] = [
        7, 1.5, np.arange(3), b"\xff\xfe", "x", "{}", '{"inputs": [{"path": 1}]}', "",
        "line\nbreak", np.bool_(True), "hybrid", "half", "a" * 64, "[]",
    ]  # fmt: skip
    i = int(rng.integers(len(values)))
    h5.attrs[name] = values[i]
    return f"re-type attribute {name} ({i})"


def _mutate_result(src: Path, dst: Path, rng: np.random.Generator) -> str:
    raw = src.read_bytes()
    kind = int(rng.integers(6))
    if kind == 0:
        cut = int(rng.integers(0, len(raw)))
        dst.write_bytes(raw[:cut])
        return f"truncate at {cut}"
    if kind == 1:
        b = bytearray(raw)
        idx = rng.integers(0, len(b), size=int(rng.integers(1, 24)))
        for i in idx:
            b[i] ^= int(rng.integers(1, 256))
        dst.write_bytes(bytes(b))
        return f"flip bytes at {sorted(int(i) for i in idx)}"
    shutil.copy(src, dst)
    with h5py.File(dst, "a") as h5:
        if kind == 2:
            if rng.random() < 0.5:
                name = DATASETS[int(rng.integers(len(DATASETS)))]
                del h5[name]
                return f"delete dataset {name}"
            name = ATTRIBUTES[int(rng.integers(len(ATTRIBUTES)))]
            if name in h5.attrs:
                del h5.attrs[name]
            return f"delete attribute {name}"
        if kind == 3:
            return _retype_dataset(h5, DATASETS[int(rng.integers(len(DATASETS)))], rng)
        if kind == 4:
            return _retype_attribute(h5, ATTRIBUTES[int(rng.integers(len(ATTRIBUTES)))], rng)
        floats = [n for n in DATASETS if h5[n].dtype.kind == "f"]
        name = floats[int(rng.integers(len(floats)))]
        a = h5[name][()]
        flat = a.reshape(-1)
        idx = rng.integers(0, flat.size, size=int(rng.integers(1, 4)))
        flat[idx] = rng.choice([np.nan, np.inf, -np.inf, 1e300])
        h5[name][...] = a
        return f"insert NaN/inf into {name} at {sorted(int(i) for i in idx)}"


def test_evaluate_survives_mutated_results(generated: tuple[Path, Path], tmp_path: Path) -> None:
    res_path, _ = generated
    rng = np.random.default_rng(SEED)
    runner = CliRunner()
    codes = []
    for k in range(N_RESULT_MUTANTS):
        mutant = tmp_path / f"m{k:03d}" / res_path.name
        mutant.parent.mkdir()
        what = f"mutant {k}: " + _mutate_result(res_path, mutant, rng)
        out = tmp_path / f"out{k:03d}"
        r = runner.invoke(cli, ["evaluate", str(mutant), "--out", str(out), "--strict"])
        _check_run(r, what, mutant, out, (0, 2, 3))
        codes.append(r.exit_code)
    assert codes.count(2) >= N_RESULT_MUTANTS // 2  # most mutants are bad input


# --- reports -----------------------------------------------------------------------------

_KEY_PATHS: tuple[tuple[str, ...], ...] = (
    ("kind",), ("schema_version",), ("overall",), ("overall", "mean_error_mm"),
    ("overall", "feature_accuracy"), ("overall", "tracked_share"), ("overall", "n_tracked"),
    ("overall", "n_frames"), ("sequences",), ("sequences", "kick"),
    ("sequences", "kick", "mean_error_mm"), ("sequences", "kick", "n_tracked"), ("config",),
    ("missing",), ("complete",),
)  # fmt: skip
_VALUES: tuple[Any, ...] = (
    "x", None, True, [], {}, 1e308, -1, 10**30, {"a": 1}, [{"sequence": 1}], 0, 2.5, "NaN",
    "posetrack-evaluation", 99,
)  # fmt: skip


def _nodes(d: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out: list[tuple[Any, ...]] = []
    items = d.items() if isinstance(d, dict) else enumerate(d) if isinstance(d, list) else ()
    for k, v in items:
        out.append((*prefix, k))
        out.extend(_nodes(v, (*prefix, k)))
    return out


def _pick(data: dict[str, Any], rng: np.random.Generator) -> tuple[Any, ...] | None:
    if rng.random() < 0.6:
        path = _KEY_PATHS[int(rng.integers(len(_KEY_PATHS)))]
    else:
        nodes = _nodes(data)
        path = nodes[int(rng.integers(len(nodes)))]
    node: Any = data
    for k in path[:-1]:
        try:
            node = node[k]
        except (KeyError, IndexError, TypeError):
            return None
    if isinstance(node, dict) and path[-1] in node:
        return path
    if isinstance(node, list) and isinstance(path[-1], int) and path[-1] < len(node):
        return path
    return None


def _parent(data: Any, path: tuple[Any, ...]) -> Any:
    for k in path[:-1]:
        data = data[k]
    return data


def _mutate_report(text: str, rng: np.random.Generator) -> tuple[str | bytes, str]:
    kind = int(rng.integers(5))
    if kind == 0:
        cut = int(rng.integers(0, len(text)))
        return text[:cut], f"truncate at {cut}"
    if kind == 1:
        b = bytearray(text.encode("utf-8"))
        idx = rng.integers(0, len(b), size=int(rng.integers(1, 12)))
        for i in idx:
            b[i] ^= int(rng.integers(1, 256))
        return bytes(b), f"flip bytes at {sorted(int(i) for i in idx)}"
    data = json.loads(text)
    path = _pick(data, rng)
    if path is None:
        return text, "unchanged"
    parent = _parent(data, path)
    if kind == 2:
        del parent[path[-1]]
        what = f"delete {'.'.join(map(str, path))}"
    elif kind == 3:
        value = _VALUES[int(rng.integers(len(_VALUES)))]
        parent[path[-1]] = value
        what = f"re-type {'.'.join(map(str, path))} to {value!r}"
    else:
        value = float(rng.choice([math.nan, math.inf, -math.inf]))
        parent[path[-1]] = value
        what = f"insert {value} at {'.'.join(map(str, path))}"
    return json.dumps(data, allow_nan=True), what


def test_compare_survives_mutated_reports(generated: tuple[Path, Path], tmp_path: Path) -> None:
    _, report = generated
    text = report.read_text(encoding="utf-8")
    rng = np.random.default_rng(SEED + 1)
    runner = CliRunner()
    codes = []
    for k in range(N_REPORT_MUTANTS):
        body, what = _mutate_report(text, rng)
        folder = tmp_path / f"m{k:03d}"
        folder.mkdir()
        mutant = folder / "report.json"
        if isinstance(body, bytes):
            mutant.write_bytes(body)
        else:
            mutant.write_text(body, encoding="utf-8")
        out = tmp_path / f"out{k:03d}"
        new = mutant if k % 3 else folder  # a report folder stands for its report.json
        args = [str(report), str(new)] if k % 2 else [str(new), str(report)]
        r = runner.invoke(cli, ["compare", *args, "--markdown", str(out / "compare.md")])
        _check_run(r, f"mutant {k}: {what}", mutant, out, (0, 1, 2))
        codes.append(r.exit_code)
    assert codes.count(2) >= N_REPORT_MUTANTS // 4 and codes.count(0) >= 1
