"""Fuzzing the TUM RGB-D and NumPy inputs of ``posetrack import``: ``depth.txt``, ``.npy``
and ``.npz`` stacks.

Each test damages one input of a small valid import (three 8×6 frames) with a fixed seed
and runs ``posetrack import`` on it (:func:`fuzzing.check_result`: exit 0 or 2, one line,
no traceback or warning, nothing left behind).  A mutant that imports must give a
sequence file that reads back.
"""

from __future__ import annotations

import io
import json
import random
import zipfile
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from fuzzing import check_result, text_mutants
from PIL import Image
from posetrack_cli.main import cli

from posetrack.io.sequence import read_sequence

pytestmark = pytest.mark.filterwarnings("error")

H, W = 6, 8
N_TXT = 40
N_NPY = 40
N_NPZ = 20
INTRINSICS = {"fx": 10.0, "fy": 11.0, "cx": 3.5, "cy": 2.5, "width": W, "height": H}


@pytest.fixture()
def root(tmp_path: Path) -> Path:
    """``tum/`` (depth.txt and three PNGs), ``s.npy``, ``s.npz`` and ``cam.json``."""
    rng = np.random.default_rng(0)
    frames = [rng.integers(2000, 20000, size=(H, W)).astype(np.uint16) for _ in range(3)]
    (tmp_path / "tum" / "depth").mkdir(parents=True)
    lines = ["# depth maps", "# timestamp filename"]
    for k, a in enumerate(frames):
        name = f"depth/{1305031102.160407 + k * 0.033:.6f}.png"
        Image.fromarray(a).save(tmp_path / "tum" / name)
        lines.append(f"{1305031102.160407 + k * 0.033:.6f} {name}")
    (tmp_path / "tum" / "depth.txt").write_text("\n".join(lines) + "\n")
    stack = np.stack(frames).astype(np.float32) / 5000
    np.save(tmp_path / "s.npy", stack)
    np.savez(tmp_path / "s.npz", depth=stack)
    (tmp_path / "cam.json").write_text(json.dumps(INTRINSICS))
    return tmp_path


def _import(runner: CliRunner, root: Path, source: str, what: str, *extra: str) -> None:
    out = root / "out"
    out.mkdir(exist_ok=True)
    args = ["import", str(root / source), "--intrinsics", str(root / "cam.json")]
    result = runner.invoke(cli, [*args, "--out", str(out / "seq.h5"), "-q", *extra])
    check_result(result, what, out_dirs=[out])
    if result.exit_code == 0:
        assert read_sequence(out / "seq.h5").n_frames >= 1, what
        (out / "seq.h5").unlink()


def _try(failures: list[str], *args: object) -> None:
    try:
        _import(*args)  # type: ignore[arg-type]
    except AssertionError as exc:
        failures.append(str(exc))


def test_fuzz_import_tum_depth_list(root: Path, runner: CliRunner) -> None:
    txt = root / "tum" / "depth.txt"
    tokens = ("nan", "inf", "-1", "0", "1e999", "", "x", "1_0", "\u0661", "depth/none.png",
              "depth", "/", "..", "#", "\t", "1305031102.160407", "\x00", "\ufeff",
              "1e300")  # fmt: skip
    failures: list[str] = []
    for i, (desc, data) in enumerate(text_mutants(txt.read_bytes(), N_TXT, 301, tokens=tokens)):
        txt.write_bytes(data)
        _try(failures, runner, root, "tum", f"mutant {i}: {desc}")
    assert not failures, f"{len(failures)} mutants:\n" + "\n\n".join(failures)


def _npy_arrays(base: np.ndarray, rnd: random.Random) -> tuple[str, np.ndarray]:
    """An array of a shape, dtype or values that may not be a depth stack's."""
    kind = rnd.choice(
        ("float16", "float64-big-endian", "fortran", "int64-huge", "uint8", "structured",
         "bool", "empty-height", "4d", "1d", "inf", "tiny", "-0", "datetime", "str")
    )  # fmt: skip
    if kind == "float16":
        return kind, base.astype(np.float16)
    if kind == "float64-big-endian":
        return kind, base.astype(">f8")
    if kind == "fortran":
        return kind, np.asfortranarray(base)
    if kind == "int64-huge":
        return kind, np.full(base.shape, 2**62, np.int64)
    if kind == "uint8":
        return kind, (base * 50).astype(np.uint8)
    if kind == "structured":
        return kind, np.zeros(base.shape, dtype=[("d", "f4"), ("c", "u1")])
    if kind == "bool":
        return kind, base > 1
    if kind == "empty-height":
        return kind, np.zeros((3, 0, W), np.float32)
    if kind == "4d":
        return kind, base[None]
    if kind == "1d":
        return kind, base.ravel()
    if kind == "inf":
        a = base.copy()
        a[1, 2, 3] = np.inf
        return kind, a
    if kind == "tiny":
        return kind, np.full(base.shape, 1e-320, np.float64)
    if kind == "-0":
        return kind, np.full(base.shape, -0.0, np.float32)
    if kind == "datetime":
        return kind, np.zeros(base.shape, "datetime64[s]")
    return kind, np.full(base.shape, "1.5")


def _npy_mutant(data: bytes, rnd: random.Random) -> tuple[str, bytes]:
    """A damaged .npy: bytes, its header, or a well-formed file of another array."""
    op = rnd.choice(("truncate", "flip", "header", "header", "array", "array", "array"))
    if op == "truncate":
        k = rnd.randrange(len(data))
        return f"truncated at byte {k}", data[:k]
    if op == "flip":
        b = bytearray(data)
        where = [rnd.randrange(len(b)) for _ in range(rnd.randint(1, 3))]
        for k in where:
            b[k] ^= 1 << rnd.randrange(8)
        return f"bits flipped at {where}", bytes(b)
    if op == "header":
        # the header is a Python literal of the dtype, order and shape, padded with spaces
        end = data.index(b"\n") + 1
        head = data[:end].decode("latin-1")
        old, new = rnd.choice(
            [("(3, 6, 8)", "(3, 6, 9)"), ("(3, 6, 8)", "(30, 6, 8)"), ("(3, 6, 8)", "(3, 6)  "),
             ("(3, 6, 8)", "(-3, 6, 8)"), ("(3, 6, 8)", "(3, 6, 8, 1)"), ("'<f4'", "'<c8'"),
             ("'<f4'", "'|O' "), ("'<f4'", "'<f8'"), ("'<f4'", "'xyz'"), ("False", "True "),
             ("(3, 6, 8)", f"({2**40}, 6, 8)"), ("{", "[")]
        )  # fmt: skip
        return f"header {old} -> {new}", (head.replace(old, new, 1)).encode("latin-1") + data[end:]
    kind, arr = _npy_arrays(np.load(io.BytesIO(data)), rnd)
    buf = io.BytesIO()
    np.save(buf, arr)
    return f"a {kind} array", buf.getvalue()


def test_fuzz_import_npy_stack(root: Path, runner: CliRunner) -> None:
    npy = root / "s.npy"
    original = npy.read_bytes()
    rnd = random.Random(302)
    failures: list[str] = []
    for i in range(N_NPY):
        desc, data = _npy_mutant(original, rnd)
        npy.write_bytes(data)
        units = rnd.choice(("m", "mm"))
        _try(failures, runner, root, "s.npy", f"mutant {i}: {desc} ({units})", "--npy-units", units)
    assert not failures, f"{len(failures)} mutants:\n" + "\n\n".join(failures)


def test_fuzz_import_npz_stack(root: Path, runner: CliRunner) -> None:
    npz = root / "s.npz"
    original = npz.read_bytes()
    rnd = random.Random(303)
    failures: list[str] = []
    for i in range(N_NPZ):
        op = rnd.choice(("truncate", "flip", "member", "members", "key"))
        extra: tuple[str, ...] = ()
        if op == "truncate":
            k = rnd.randrange(len(original))
            desc, data = f"truncated at byte {k}", original[:k]
        elif op == "flip":
            b = bytearray(original)
            k = rnd.randrange(len(b))
            b[k] ^= 1 << rnd.randrange(8)
            desc, data = f"bit flipped at byte {k}", bytes(b)
        else:
            buf = io.BytesIO()
            with zipfile.ZipFile(buf, "w") as z:
                if op == "member":  # a member that is not a .npy
                    z.writestr("depth.npy", b"not an array")
                else:
                    z.writestr("notes.txt", b"hello")
                    z.writestr("depth.npy", np.load(root / "s.npy").tobytes())
            desc, data = f"zip with {op}", buf.getvalue()
            if op == "key":
                desc, data, extra = "a key that is not there", original, ("--npz-key", "nope")
        npz.write_bytes(data)
        _try(failures, runner, root, "s.npz", f"mutant {i}: {desc}", "--npy-units", "m", *extra)
    assert not failures, f"{len(failures)} mutants:\n" + "\n\n".join(failures)
