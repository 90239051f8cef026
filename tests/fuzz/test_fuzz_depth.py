"""Fuzzing the inputs of ``posetrack import``: the 16-bit PNG folder, the intrinsics JSON
and the marker CSV.

Each test damages one input of a small valid import (three 8×6 frames) with a fixed seed
and runs ``posetrack import`` on it.  A mutant that imports must give a sequence file
that reads back.
"""

from __future__ import annotations

import io
import json
import random
import struct
import zlib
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
N_PNG = 40
N_JSON = 40
N_CSV = 30
INTRINSICS = {"fx": 10.0, "fy": 11.0, "cx": 3.5, "cy": 2.5, "width": W, "height": H, "fps": 30}


def _png16(path: Path, values: np.ndarray) -> Path:
    Image.fromarray(np.asarray(values, dtype=np.uint16)).save(path)
    return path


@pytest.fixture()
def recording(tmp_path: Path) -> Path:
    """``frames/depth_{1,2,3}.png``, ``cam.json`` and ``markers.csv`` in ``tmp_path``."""
    frames = tmp_path / "frames"
    frames.mkdir()
    rng = np.random.default_rng(0)
    for k in range(3):
        a = rng.integers(500, 4000, size=(H, W)).astype(np.uint16)
        a[0, 0] = 0
        _png16(frames / f"depth_{k + 1}.png", a)
    (tmp_path / "cam.json").write_text(json.dumps(INTRINSICS))
    (tmp_path / "markers.csv").write_text(
        "frame,marker,x,y,z,visible,vertex\n"
        "1,LFHD,0.1,-0.6,2.5,1,12\n1,RFHD,0.2,-0.6,2.5,1,-1\n"
        "2,LFHD,0.1,-0.6,2.5,1,12\n2,RFHD,,,,0,-1\n# a comment\n"
        "3,LFHD,0.1,-0.6,2.5,true,12\n"
    )
    return tmp_path


def _import(runner: CliRunner, root: Path, what: str, *, markers: bool = False) -> None:
    out = root / "out"
    out.mkdir(exist_ok=True)
    args = ["import", str(root / "frames"), "--intrinsics", str(root / "cam.json")]
    args += ["--out", str(out / "seq.h5"), "-q"]
    if markers:
        args += ["--markers", str(root / "markers.csv")]
    result = runner.invoke(cli, args)
    check_result(result, what, out_dirs=[out])
    if result.exit_code == 0:
        seq = read_sequence(out / "seq.h5")
        assert seq.n_frames >= 1, what
        (out / "seq.h5").unlink()


def _try(
    failures: list[str], runner: CliRunner, root: Path, what: str, *, markers: bool = False
) -> None:
    """:func:`_import`, collecting a failed check instead of stopping at it."""
    try:
        _import(runner, root, what, markers=markers)
    except AssertionError as exc:
        failures.append(str(exc))


# --------------------------------------------------------------------------- PNG frames
def _chunks(data: bytes) -> list[tuple[bytes, bytes]]:
    out, k = [], 8
    while k + 8 <= len(data):
        (n,) = struct.unpack(">I", data[k : k + 4])
        out.append((data[k + 4 : k + 8], data[k + 8 : k + 8 + n]))
        k += 12 + n
    return out


def _png(chunks: list[tuple[bytes, bytes]]) -> bytes:
    body = b"".join(
        struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d)) for t, d in chunks
    )
    return b"\x89PNG\r\n\x1a\n" + body


def _png_mutant(data: bytes, rnd: random.Random) -> tuple[str, bytes]:
    """A damaged PNG: bytes, chunks (with valid CRCs, to get past them) or the image."""
    chunks = _chunks(data)
    ihdr = bytearray(chunks[0][1])
    op = rnd.choice(
        ("truncate", "flip", "ihdr", "ihdr", "idat", "idat", "order", "drop", "image",
         "image", "empty")
    )  # fmt: skip
    if op == "truncate":
        k = rnd.randrange(len(data))
        return f"truncated at byte {k}", data[:k]
    if op == "flip":
        b = bytearray(data)
        where = [rnd.randrange(len(b)) for _ in range(rnd.randint(1, 3))]
        for k in where:
            b[k] ^= 1 << rnd.randrange(8)
        return f"bits flipped at {where}", bytes(b)
    if op == "ihdr":
        # width, height (4 bytes each), bit depth, colour type, compression, filter, interlace
        field, value = rnd.choice(
            [("width", 0), ("width", W + 1), ("width", 2**31 - 1), ("height", 0),
             ("height", 100000), ("bits", 8), ("bits", 1), ("bits", 7), ("colour", 2),
             ("colour", 3), ("colour", 4), ("colour", 5), ("compression", 1), ("filter", 3),
             ("interlace", 1), ("interlace", 9)]
        )  # fmt: skip
        if field in ("width", "height"):
            off = 0 if field == "width" else 4
            ihdr[off : off + 4] = struct.pack(">I", value)
        else:
            ihdr[
                {"bits": 8, "colour": 9, "compression": 10, "filter": 11, "interlace": 12}[field]
            ] = value
        return f"IHDR {field} = {value}", _png([(b"IHDR", bytes(ihdr)), *chunks[1:]])
    if op == "idat":
        raw = zlib.decompress(b"".join(d for t, d in chunks if t == b"IDAT"))
        kind = rnd.choice(("garbage", "short", "long", "filter", "empty", "not-zlib"))
        if kind == "garbage":
            b = bytearray(raw)
            for _ in range(5):
                b[rnd.randrange(len(b))] = rnd.randrange(256)
            raw = bytes(b)
        elif kind == "short":
            raw = raw[: rnd.randrange(len(raw))]
        elif kind == "long":
            raw = raw + raw[: 1 + 2 * W]
        elif kind == "filter":
            b = bytearray(raw)
            b[0] = rnd.choice((5, 255))  # a filter type that does not exist
            raw = bytes(b)
        elif kind == "empty":
            raw = b""
        idat = b"\x00\x01garbage" if kind == "not-zlib" else zlib.compress(raw)
        keep = [(t, d) for t, d in chunks if t not in (b"IDAT", b"IEND")]
        return f"IDAT {kind}", _png([*keep, (b"IDAT", idat), (b"IEND", b"")])
    if op == "order":
        return "IEND before IDAT", _png([chunks[0], (b"IEND", b""), *chunks[1:-1], chunks[-1]])
    if op == "drop":
        k = rnd.randrange(len(chunks))
        return f"chunk {chunks[k][0]!r} dropped", _png(chunks[:k] + chunks[k + 1 :])
    if op == "image":
        # another kind of image, well formed
        rng = np.random.default_rng(rnd.randrange(1000))
        gray8 = Image.fromarray(rng.integers(0, 255, (H, W)).astype(np.uint8))
        kind, im = rnd.choice(
            [("8-bit", gray8),
             ("RGB", Image.fromarray(rng.integers(0, 255, (H, W, 3)).astype(np.uint8))),
             ("palette", gray8.convert("P")),
             ("1-bit", Image.fromarray(rng.integers(0, 2, (H, W)).astype(bool))),
             ("16-bit of another size", Image.fromarray(np.ones((H + 1, W), np.uint16))),
             ("16-bit 1x1", Image.fromarray(np.ones((1, 1), np.uint16))),
             ("grayscale+alpha", Image.fromarray(np.zeros((H, W, 2), np.uint8), "LA")),
             ("JPEG", gray8)]
        )  # fmt: skip
        buf = io.BytesIO()
        im.save(buf, format="JPEG" if kind == "JPEG" else "PNG")
        return f"a {kind} image", buf.getvalue()
    return "empty file", b""


def test_fuzz_png_frames(recording: Path, runner: CliRunner) -> None:
    rnd = random.Random(201)
    target = recording / "frames" / "depth_2.png"
    original = target.read_bytes()
    failures: list[str] = []
    for i in range(N_PNG):
        desc, data = _png_mutant(original, rnd)
        target.write_bytes(data)
        _try(failures, runner, recording, f"mutant {i}: {desc}")
    # the folder itself: a frame without a number, two frames with one number, a folder
    target.write_bytes(original)
    frames = recording / "frames"
    for desc, name in (
        ("a frame without a number", "depth.png"),
        ("two frames numbered 2", "depth_02.png"),
        ("a folder named like a frame", "depth_4.png/"),
    ):
        if name.endswith("/"):
            (frames / name).mkdir()
        else:
            (frames / name).write_bytes(original)
        _try(failures, runner, recording, desc)
        for q in ("depth.png", "depth_02.png"):
            (frames / q).unlink(missing_ok=True)
    assert not failures, f"{len(failures)} mutants:\n" + "\n\n".join(failures)


# --------------------------------------------------------------------------- intrinsics
_JSON_VALUES: tuple[object, ...] = (
    None, True, False, "640", "", [], {}, [640], 0, -1, 0.5, 1e308, -1e308, 1e-320,
    float("nan"), float("inf"), 10**400, -(10**30), 2**63, W + 0.5, 1e9,
)  # fmt: skip


def _json_mutant(rnd: random.Random) -> tuple[str, str]:
    doc: dict[str, object] = dict(INTRINSICS)
    op = rnd.choice(("value", "value", "value", "delete", "unknown", "nest", "alias", "text"))
    key = rnd.choice(sorted(doc))
    if op == "value":
        v = rnd.choice(_JSON_VALUES)
        doc[key] = v
        return f"{key} = {v!r}", json.dumps(doc)
    if op == "delete":
        del doc[key]
        return f"{key} deleted", json.dumps(doc)
    if op == "unknown":
        doc[rnd.choice(("k1", "FX", "depth_scale", "intrinsics_"))] = 1
        return "an unknown key", json.dumps(doc)
    if op == "nest":
        inner = {k: doc.pop(k) for k in ("fx", "fy", "cx", "cy")}
        doc["intrinsics"] = rnd.choice((inner, [inner], "x", None, {**inner, "fx": "10"}))
        return f"nested: {doc['intrinsics']!r}", json.dumps(doc)
    if op == "alias":
        text = json.dumps(doc)
        extra = rnd.choice(
            ('"ppx": 3.5', '"cx": 4.5', '"fx": 12.0', '"depth_kind": "x"',
             '"depth_kind": "radial"', '"camera_name": 5', '"model": "none"')
        )  # fmt: skip
        return f"with {extra}", text[:-1] + ", " + extra + "}"
    desc, data = text_mutants(json.dumps(doc, indent=1).encode(), 1, rnd.randrange(10**6))[0]
    return f"text: {desc}", data.decode("utf-8", "surrogateescape")


def test_fuzz_intrinsics(recording: Path, runner: CliRunner) -> None:
    rnd = random.Random(202)
    cam = recording / "cam.json"
    failures: list[str] = []
    for i in range(N_JSON):
        desc, text = _json_mutant(rnd)
        cam.write_bytes(text.encode("utf-8", "surrogateescape"))
        _try(failures, runner, recording, f"mutant {i}: {desc}")
    assert not failures, f"{len(failures)} mutants:\n" + "\n\n".join(failures)


# --------------------------------------------------------------------------- markers
def test_fuzz_marker_csv(recording: Path, runner: CliRunner) -> None:
    csv = recording / "markers.csv"
    tokens = ("nan", "inf", "-inf", "1e999", "", "x", "1_0", "\u0661", "0", "-2", "9" * 30,
              "true", "maybe", "4", "frame", "LFHD", ",", '"', '"a,b"', "\ufeff")  # fmt: skip
    failures: list[str] = []
    for i, (desc, data) in enumerate(text_mutants(csv.read_bytes(), N_CSV, 203, tokens=tokens)):
        csv.write_bytes(data)
        _try(failures, runner, recording, f"mutant {i}: {desc}", markers=True)
    assert not failures, f"{len(failures)} mutants:\n" + "\n\n".join(failures)
