"""Shared pieces of the fuzz tests: seeded mutators and the check of a command's result.

Every fuzz test takes a small valid input, makes a bounded number of mutants of it with a
fixed seed (so that a failure is reproducible by its index), runs the command that reads
it through click's ``CliRunner`` and checks the contract of ``posetrack``'s error
handling (:func:`check_result`): exit status 0 or 2, never a traceback or a warning, at
most two lines on standard error, and no output file left behind on failure.

Run one reader's fuzz test with ``pytest tests/fuzz/test_fuzz_mocap.py -k bvh``; a
failing mutant is named by its index and a description of the mutation.  With
``POSETRACK_FUZZ_VERBOSE=1`` (and ``pytest -s``) every mutant's exit status and message
is printed.
"""

from __future__ import annotations

import os
import random
import re
import shutil
import traceback
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from click.testing import Result

__all__ = [
    "JUNK_TOKENS",
    "check_result",
    "h5_mutants",
    "text_mutants",
]

#: Tokens put in place of a token of a text file.
JUNK_TOKENS = (
    "nan", "NaN", "inf", "-inf", "1e999", "-1e999", "1e300", "-1e300", "1e-320", "0", "-0",
    "-1", "x", "", "1_0", "\u0661", "0x10", "{", "}", ":", "(", ")", "#", "9" * 30,
    "99999999999", "-99999999999", "\ufeff", "end", "begin", "root", "MOTION", "JOINT",
    "End", "Site", "OFFSET", "CHANNELS", "Frames:", "Frame", "Time:", "null", "true",
    "\"x\"", "[]", "{}", "1.5", "1e6",
)  # fmt: skip

_NUMBER = re.compile(rb"-?\d+(\.\d*)?([eE][-+]?\d+)?")
#: Numbers put in place of a number: NaN, infinities, huge, tiny, zero, negative.
_NUMBERS = (
    "nan", "inf", "-inf", "1e308", "-1e308", "1e-310", "0", "-0", "1e30", "1e9", "-1e9",
    "1e6", "-1", "1e-9", "180", "-720",
)  # fmt: skip


# --------------------------------------------------------------------------- text files
def text_mutants(
    data: bytes, n: int, seed: int, *, tokens: Sequence[str] = JUNK_TOKENS
) -> list[tuple[str, bytes]]:
    """``n`` mutants of a text file, each with a description of what was done.

    The mutations: truncate at a random offset, flip bytes, delete, duplicate or swap
    lines, put a junk token in place of a token, put NaN or inf in place of a number,
    insert bytes that are not UTF-8, and one to three of these at once.
    """
    rnd = random.Random(seed)
    out = []
    for _ in range(n):
        cur = data
        steps = []
        for _ in range(rnd.choice((1, 1, 1, 2, 3))):
            desc, cur = _text_step(cur, rnd, tokens)
            steps.append(desc)
        out.append(("; ".join(steps), cur))
    return out


def _text_step(data: bytes, rnd: random.Random, tokens: Sequence[str]) -> tuple[str, bytes]:
    lines = data.split(b"\n")
    op = rnd.choice(
        ("truncate", "flip", "delete", "duplicate", "swap", "token", "token", "number",
         "number", "bytes")
    )  # fmt: skip
    if not data:
        return "empty", data
    if op == "truncate":
        k = rnd.randrange(len(data))
        return f"truncated at byte {k}", data[:k]
    if op == "flip":
        b = bytearray(data)
        where = []
        for _ in range(rnd.randint(1, 4)):
            k = rnd.randrange(len(b))
            b[k] ^= 1 << rnd.randrange(8)
            where.append(k)
        return f"bits flipped at bytes {where}", bytes(b)
    k = rnd.randrange(len(lines))
    if op == "delete":
        del lines[k]
        return f"line {k + 1} deleted", b"\n".join(lines)
    if op == "duplicate":
        lines.insert(k, lines[k])
        return f"line {k + 1} duplicated", b"\n".join(lines)
    if op == "swap":
        j = rnd.randrange(len(lines))
        lines[k], lines[j] = lines[j], lines[k]
        return f"lines {k + 1} and {j + 1} swapped", b"\n".join(lines)
    if op == "token":
        toks = lines[k].split(b" ")
        t = rnd.randrange(len(toks))
        junk = rnd.choice(tokens)
        toks[t] = junk.encode("utf-8")
        lines[k] = b" ".join(toks)
        return f"line {k + 1} token {t} -> {junk!r}", b"\n".join(lines)
    if op == "number":
        numbers = list(_NUMBER.finditer(data))
        if not numbers:
            return "no number to replace", data
        m = rnd.choice(numbers)
        junk = rnd.choice(_NUMBERS)
        return (
            f"number {m.group().decode()!r} at byte {m.start()} -> {junk}",
            data[: m.start()] + junk.encode() + data[m.end() :],
        )
    # bytes that are not UTF-8 (Latin-1 letters, a lone continuation byte, 0xff)
    junk_b = rnd.choice((b"\xe9", b"\xff", b"\x80", b"\xc3", b"\xfe\xff"))
    line = lines[k]
    pos = rnd.randrange(len(line) + 1)
    lines[k] = line[:pos] + junk_b + line[pos:]
    return f"line {k + 1} byte {junk_b!r} inserted at column {pos + 1}", b"\n".join(lines)


# --------------------------------------------------------------------------- HDF5 files
def _members(h5: h5py.File) -> tuple[list[str], list[tuple[str, str]]]:
    datasets: list[str] = []
    attrs: list[tuple[str, str]] = [("/", a) for a in h5.attrs]

    def visit(name: str, obj: Any) -> None:
        if isinstance(obj, h5py.Dataset):
            datasets.append(name)
        attrs.extend((name, a) for a in obj.attrs)

    h5.visititems(visit)
    return sorted(datasets), sorted(attrs)


_ATTR_VALUES: tuple[Any, ...] = (
    "x", "", "{", "null", "[]", "{}", "[1, 2]", '"text"', 7, -1, 0, 2**62, 1.5, np.nan,
    np.inf, -np.inf, True, b"\xff\xfe", np.array([1.0, 2.0]), np.array([], dtype=np.int64),
    np.float32(3.5), np.int8(-3),
)  # fmt: skip


def _retype(arr: np.ndarray, rnd: random.Random) -> tuple[str, Any]:
    choices: list[tuple[str, Callable[[], Any]]] = [
        ("as int64", lambda: np.zeros(arr.shape, dtype=np.int64)),
        ("as float32", lambda: np.zeros(arr.shape, dtype=np.float32)),
        ("as float64", lambda: np.ones(arr.shape, dtype=np.float64)),
        ("as uint8", lambda: np.ones(arr.shape, dtype=np.uint8)),
        ("as bool", lambda: np.ones(arr.shape, dtype=np.bool_)),
        ("as strings", lambda: np.full(arr.shape, "x", dtype=object)),
        ("as a scalar", lambda: np.float64(1.0)),
        ("one axis more", lambda: arr[..., None]),
    ]
    if arr.ndim >= 1 and arr.shape[0] > 0:
        choices.append(("first row dropped", lambda: arr[1:]))
        choices.append(("no rows", lambda: arr[:0]))
        choices.append(("first row doubled", lambda: np.concatenate([arr[:1], arr])))
    if arr.ndim >= 2:
        choices.append(("last axis cut", lambda: arr[..., :-1]))
        choices.append(("flattened", lambda: arr.reshape(-1)))
    desc, make = rnd.choice(choices)
    return desc, make()


def _write_like(h5: h5py.File, name: str, data: Any) -> None:
    del h5[name]
    if isinstance(data, np.ndarray) and data.dtype == object:
        h5.create_dataset(name, data=data, dtype=h5py.string_dtype("utf-8"))
    else:
        h5.create_dataset(name, data=data)


def _poke_values(arr: np.ndarray, rnd: random.Random) -> tuple[str, np.ndarray] | None:
    out = np.array(arr, copy=True)
    if out.size == 0:
        return None
    idx = tuple(rnd.randrange(s) for s in out.shape)
    if out.dtype.kind == "f":
        v = rnd.choice((np.nan, np.inf, -np.inf, -1.0, 0.0, 1e300, -1e300, 1e-310, 1e30, 3e38))
    elif out.dtype.kind in "iu":
        info = np.iinfo(out.dtype)
        v = min(max(rnd.choice((-1, -2, 0, 10**6, 2**62, -(2**62))), info.min), info.max)
    elif out.dtype.kind == "b":
        v = not bool(out[idx])
    else:
        return None
    with np.errstate(over="ignore"):  # 1e300 in a float32 dataset is inf
        out[idx] = v
    return f"value at {idx} -> {v}", out


def _h5_step(path: Path, rnd: random.Random) -> str:
    op = rnd.choice(
        ("truncate", "flip", "flip", "delete-dataset", "delete-attr", "retype-dataset",
         "retype-dataset", "retype-attr", "retype-attr", "values", "values", "values")
    )  # fmt: skip
    size = path.stat().st_size
    if op == "truncate":
        k = rnd.randrange(size)
        with open(path, "r+b") as fh:
            fh.truncate(k)
        return f"truncated at byte {k} of {size}"
    if op == "flip":
        where = []
        with open(path, "r+b") as fh:
            for _ in range(rnd.randint(1, 8)):
                # the metadata sits mostly in the first few kilobytes
                k = rnd.randrange(min(size, 4096)) if rnd.random() < 0.5 else rnd.randrange(size)
                fh.seek(k)
                b = fh.read(1)[0]
                fh.seek(k)
                fh.write(bytes([b ^ (1 << rnd.randrange(8))]))
                where.append(k)
        return f"bits flipped at bytes {where}"
    with h5py.File(path, "a") as h5:
        datasets, attrs = _members(h5)
        if op == "delete-dataset" and datasets:
            name = rnd.choice(datasets)
            del h5[name]
            return f"dataset {name!r} deleted"
        if op == "delete-attr" and attrs:
            obj, a = rnd.choice(attrs)
            del h5[obj].attrs[a]
            return f"attribute {a!r} of {obj!r} deleted"
        if op == "retype-dataset" and datasets:
            name = rnd.choice(datasets)
            arr = h5[name][()]
            if isinstance(arr, np.ndarray) and arr.dtype.kind == "O":
                arr = np.asarray(h5[name].asstr()[()], dtype=object)
            desc, data = _retype(np.asarray(arr), rnd)
            _write_like(h5, name, data)
            return f"dataset {name!r} {desc}"
        if op == "retype-attr" and attrs:
            obj, a = rnd.choice(attrs)
            v = rnd.choice(_ATTR_VALUES)
            h5[obj].attrs[a] = v
            return f"attribute {a!r} of {obj!r} -> {v!r}"
        if datasets:
            for _ in range(10):
                name = rnd.choice(datasets)
                poked = _poke_values(np.asarray(h5[name][()]), rnd)
                if poked is not None:
                    h5[name][...] = poked[1]
                    return f"dataset {name!r} {poked[0]}"
        # a numeric attribute set to NaN or inf
        num = [(o, a) for o, a in attrs if isinstance(h5[o].attrs[a], float | np.floating)]
        if num:
            obj, a = rnd.choice(num)
            v = rnd.choice((np.nan, np.inf, -np.inf, 0.0, -1.0))
            h5[obj].attrs[a] = v
            return f"attribute {a!r} of {obj!r} -> {v}"
    return "unchanged"


def h5_mutants(src: Path, folder: Path, n: int, seed: int) -> Iterator[tuple[int, str, Path]]:
    """Yield ``n`` mutated copies of the HDF5 file ``src`` (index, description, path).

    The mutations: truncate at a random offset; flip bits (half of them in the first
    4 kB, where the metadata is); delete a dataset or an attribute; re-type a dataset
    (another dtype, shape or rank) or an attribute (a string, number, NaN, inf, bytes,
    array...); put NaN, inf, a negative or huge value into a dataset; one or two of these
    at once.  Each mutant is written to ``folder`` and removed before the next one.
    """
    rnd = random.Random(seed)
    for i in range(n):
        p = folder / f"mutant_{i:03d}{src.suffix}"
        shutil.copyfile(src, p)
        steps = []
        for _ in range(rnd.choice((1, 1, 1, 2))):
            try:
                steps.append(_h5_step(p, rnd))
            except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
                # the file is already too broken for h5py to edit it further
                steps.append(f"(edit refused: {type(exc).__name__})")
                break
        yield i, "; ".join(steps), p
        p.unlink(missing_ok=True)


# --------------------------------------------------------------------------- the contract
def check_result(
    result: Result, what: str, *, outputs: Sequence[Path] = (), out_dirs: Sequence[Path] = ()
) -> None:
    """Assert the error contract of a command run on a (possibly) damaged input.

    Parameters
    ----------
    result : click.testing.Result
    what : str
        The mutant's description, for the assertion messages.
    outputs : sequence of Path
        Files the command writes; none may exist after a failure.
    out_dirs : sequence of Path
        Folders the command writes into; they must hold no file after a failure.
    """
    if os.environ.get("POSETRACK_FUZZ_VERBOSE"):
        said = result.stderr.strip() if result.exit_code else result.output.strip()
        print(f"[exit {result.exit_code}] {what}\n    {said[:300]}")
    exc = result.exception
    if exc is not None and not isinstance(exc, SystemExit):
        # the innermost frames say where it happened
        tb = "".join(traceback.format_tb(result.exc_info[2], limit=-3)) if result.exc_info else ""
        raise AssertionError(f"{what}: uncaught {type(exc).__name__}: {exc}\n{tb}")
    assert result.exit_code in (0, 2), f"{what}: exit {result.exit_code}\n{result.output}"
    if result.exit_code == 0:
        return
    err = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert 1 <= len(err) <= 2, f"{what}: {len(err)} lines on stderr:\n{result.stderr}"
    assert "Traceback" not in result.output, f"{what}: {result.output}"
    for p in outputs:
        assert not p.exists(), f"{what}: {p} was left behind after a failure"
    for d in out_dirs:
        left = sorted(q.name for q in d.rglob("*") if q.is_file()) if d.is_dir() else []
        assert not left, f"{what}: files left in {d} after a failure: {left}"
