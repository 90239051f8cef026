"""The layouts of posetrack's HDF5 files, declared once as data, and their one validator.

Each HDF5 file posetrack writes (pose database, benchmark sequence, tracking result) is
a :class:`Layout`: the ``kind`` and ``schema_version`` its root attributes must hold, and
one :class:`Field` per attribute and dataset: its name, symbolic shape such as
``("F", "H", "W")`` (a :class:`Dim` names each symbol), dtype, whether it is required,
and its unit.  The layouts live beside their readers (``SEQUENCE_LAYOUT`` in
:mod:`posetrack.io.sequence`, ``RESULT_LAYOUT`` in :mod:`posetrack.io.result`,
``DATABASE_LAYOUT`` in :mod:`posetrack.database.store`); the tables of
``datasets/FORMAT.md`` are checked against them (``tests/unit/test_format_tables.py``).

:func:`validate` checks an open file against its layout: the ``kind`` and
``schema_version``, every attribute's presence and type, every dataset's presence
(required ones, and those declared together), shape (one value per symbol throughout
the file, at least the symbol's minimum) and dtype, then reads the datasets.
:func:`coerce` checks an in-memory array against the same declaration.  Both raise the
caller's error class through a :class:`Fail` (:func:`file_error` for a reader,
:func:`value_error` for a constructor or writer), one line each.

What a value means (ranges, NaN, vertex indices, consistency between datasets) is
checked by each format's module, with :func:`first_true` and :func:`first_bad_value`.
"""

from __future__ import annotations

import contextlib
import json
import math
import re
from collections.abc import Collection, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Protocol

import h5py
import numpy as np
from numpy.typing import ArrayLike, NDArray

from posetrack.errors import InputFileError, PosetrackError
from posetrack.io.files import not_a_file

__all__ = [
    "ATTRIBUTE_TYPES",
    "DATASET_DTYPES",
    "BadValue",
    "CheckedFile",
    "Dim",
    "Fail",
    "Field",
    "Layout",
    "OpenGroup",
    "attribute",
    "coerce",
    "damaged_as",
    "dataset",
    "file_error",
    "first_bad_value",
    "first_true",
    "missing_partner",
    "one_line",
    "open_failure",
    "open_h5",
    "shape_problem",
    "validate",
    "value_error",
]

#: Types of an attribute: ``str``, numbers, a boolean, or JSON text holding a value of
#: any kind, a list, a list of strings, an object, or an object or ``null``.
ATTRIBUTE_TYPES = (
    "str",
    "int",
    "float",
    "bool",
    "JSON",
    "JSON list",
    "JSON list of str",
    "JSON object",
    "JSON object or null",
)
# dtype of a dataset -> (numpy kind, item size); "str" is an HDF5 string of any kind
_EXACT: dict[str, tuple[str, int]] = {
    "float32": ("f", 4),
    "float64": ("f", 8),
    "int8": ("i", 1),
    "int64": ("i", 8),
    "uint8": ("u", 1),
    "bool": ("b", 1),
}
# what readers may accept besides an exact dtype: numpy kinds
_CLASSES = {"number": "fiu", "integer": "iu"}
#: Dtypes of a dataset (``str``: UTF-8 strings), and the classes ``number`` (any
#: integer or float) and ``integer`` a reader may accept instead (:attr:`Field.accept`).
DATASET_DTYPES = (*_EXACT, "str", *_CLASSES)
_NUMPY: dict[str, type[np.generic]] = {
    "float32": np.float32,
    "float64": np.float64,
    "int8": np.int8,
    "int64": np.int64,
    "uint8": np.uint8,
    "bool": np.bool_,
    "str": np.object_,
}
_SHOWN = {"str": "UTF-8 strings", "number": "numbers", "integer": "integers"}
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")
# what h5py raises on a damaged file: a chunk that does not decompress, a corrupt
# object header, an undecodable string
_DAMAGE = (OSError, KeyError, ValueError, TypeError, RuntimeError, AttributeError)


# --------------------------------------------------------------------------- declarations


@dataclass(frozen=True)
class Field:
    """One attribute or dataset of a file layout.

    Attributes
    ----------
    name : str
        The attribute's name, or the dataset's path in the file (``"extra/n_points"``).
    kind : {"attribute", "dataset"}
    dtype : str
        An attribute's type (:data:`ATTRIBUTE_TYPES`) or a dataset's dtype as written
        (:data:`DATASET_DTYPES`).
    shape : tuple of str or int
        A dataset's shape: a symbol of the layout's :attr:`Layout.dims` (the same value
        throughout the file) or a fixed size.  ``()`` for attributes.
    required : bool
        Whether a reader refuses a file without it.
    together_with : str or None
        Another dataset that this one is present with exactly (both or neither).
    condition : str
        When an optional field is present, or what a reader does without it (the
        "required" column of ``datasets/FORMAT.md``).
    default : bool, int or None
        An optional attribute's value when absent.
    accept : tuple of str
        The dtypes a reader accepts (default: ``dtype`` alone); ``"number"`` and
        ``"integer"`` stand for every dtype of that class.
    read : bool
        ``False`` for a field written for people that readers neither need nor check.
    unit : str
        The unit of the values (``"m"``, ``"rad"``, ``"px"``, ``"s"``); empty when none.
    """

    name: str
    kind: Literal["attribute", "dataset"]
    dtype: str
    shape: tuple[str | int, ...] = ()
    required: bool = True
    together_with: str | None = None
    condition: str = ""
    default: bool | int | None = None
    accept: tuple[str, ...] = ()
    read: bool = True
    unit: str = ""

    def __post_init__(self) -> None:
        types = ATTRIBUTE_TYPES if self.kind == "attribute" else DATASET_DTYPES
        for t in (self.dtype, *self.accept):
            if t not in types:
                raise ValueError(f"field {self.name!r}: unknown {self.kind} type {t!r}")
        if self.required and (self.together_with or self.condition or self.default is not None):
            raise ValueError(f"field {self.name!r}: required, yet with a presence condition")
        if self.kind == "attribute" and self.shape:
            raise ValueError(f"field {self.name!r}: an attribute has no shape")

    @property
    def accepted(self) -> tuple[str, ...]:
        """The dtypes a reader accepts."""
        return self.accept or (self.dtype,)

    def table_type(self) -> str:
        """The "type" (attributes) or "shape, dtype" cell of ``datasets/FORMAT.md``.

        Examples
        --------
        >>> dataset("depth", ("F", "H", "W"), "float32").table_type()
        '(F, H, W) float32'
        >>> dataset("source_file", ("S",), "str").table_type()
        '(S,) UTF-8 str'
        """
        if self.kind == "attribute":
            return self.dtype
        dims = ", ".join(map(str, self.shape)) + ("," if len(self.shape) == 1 else "")
        return f"({dims}) {'UTF-8 str' if self.dtype == 'str' else self.dtype}"

    def table_required(self) -> str:
        """The "required" cell of ``datasets/FORMAT.md`` (``yes``, ``with `markers```, ...)."""
        if self.required:
            return "yes"
        if self.together_with is not None:
            return f"with `{self.together_with}`"
        return self.condition or "no"


def attribute(name: str, dtype: str, **options: Any) -> Field:
    """A root attribute (``options``: the other :class:`Field` attributes)."""
    return Field(name, "attribute", dtype, **options)


def dataset(name: str, shape: tuple[str | int, ...], dtype: str, **options: Any) -> Field:
    """A dataset (``options``: the other :class:`Field` attributes).

    A dataset declared ``together_with`` another, or with a ``condition``, is optional.
    """
    if "required" not in options:
        options["required"] = not (options.get("together_with") or options.get("condition"))
    return Field(name, "dataset", dtype, shape, **options)


@dataclass(frozen=True)
class Dim:
    """A symbol of dataset shapes: ``F`` frames, ``M`` markers, ...

    Attributes
    ----------
    symbol : str
    noun : str
        What it counts, for messages (``"frames"``).
    minimum : int
        The smallest size a file may have.
    """

    symbol: str
    noun: str
    minimum: int = 1


@dataclass(frozen=True)
class OpenGroup:
    """A group of datasets beyond those declared (any name, any shape).

    Attributes
    ----------
    name : str
        The group's path (``"extra"``); optional.
    accept : tuple of str
        The dtypes its undeclared datasets may have (:data:`DATASET_DTYPES`).
    """

    name: str
    accept: tuple[str, ...]


@dataclass(frozen=True)
class Layout:
    """The layout of one kind of file.

    Attributes
    ----------
    kind : str
        The ``kind`` root attribute.
    title : str
        What the file is, for messages (``"posetrack sequence"``).
    schema_version : int
        The ``schema_version`` root attribute this posetrack reads and writes.
    fields : tuple of Field
        Every attribute and dataset, ``kind`` and ``schema_version`` first; datasets
        in the order a reader checks them (the first to use a symbol fixes its value).
    dims : tuple of Dim
        The shape symbols.
    open_groups : tuple of OpenGroup
    plain_text : bool
        String attributes must be UTF-8 without control characters.
    json_constants : bool
        JSON attributes may hold ``NaN`` and ``Infinity`` (Python's extension of JSON).
    """

    kind: str
    title: str
    schema_version: int
    fields: tuple[Field, ...]
    dims: tuple[Dim, ...] = ()
    open_groups: tuple[OpenGroup, ...] = ()
    plain_text: bool = False
    json_constants: bool = True

    def __post_init__(self) -> None:
        names = [f.name for f in self.fields]
        if names[:2] != ["kind", "schema_version"] or len(set(names)) != len(names):
            raise ValueError(f"layout {self.kind}: kind, schema_version first, names unique")
        symbols = {d.symbol for d in self.dims}
        for f in self.fields:
            if f.together_with is not None and f.together_with not in names:
                raise ValueError(f"layout {self.kind}: {f.name} goes with an unknown field")
            if any(isinstance(s, str) and s not in symbols for s in f.shape):
                raise ValueError(f"layout {self.kind}: {f.name} has an undeclared symbol")

    def field(self, name: str) -> Field:
        """The field of that name (``KeyError`` if none)."""
        for f in self.fields:
            if f.name == name:
                return f
        raise KeyError(name)

    def dim(self, symbol: str) -> Dim:
        """The :class:`Dim` of a shape symbol."""
        return next(d for d in self.dims if d.symbol == symbol)

    @property
    def attributes(self) -> tuple[Field, ...]:
        return tuple(f for f in self.fields if f.kind == "attribute")

    @property
    def datasets(self) -> tuple[Field, ...]:
        return tuple(f for f in self.fields if f.kind == "dataset")


# --------------------------------------------------------------------------- errors


class Fail(Protocol):
    """Makes the caller's exception from a one-line message (and the frame, if any)."""

    def __call__(self, message: str, /, *, frame: int | None = None) -> Exception: ...


def value_error(message: str, /, *, frame: int | None = None) -> ValueError:
    """A :class:`Fail` for constructors and writers: ``ValueError("frame 3: ...")``."""
    return ValueError(message if frame is None else f"frame {frame}: {message}")


def file_error(cls: type[InputFileError], path: str | Path) -> Fail:
    """A :class:`Fail` for a reader: ``cls(path, message, frame=frame)``."""

    def fail(message: str, /, *, frame: int | None = None) -> Exception:
        return cls(path, message, frame=frame)

    return fail


def one_line(exc: BaseException) -> str:
    """The message of an exception on one line (its type name when it has none)."""
    return " ".join(str(exc).split()) or type(exc).__name__


def open_failure(exc: OSError) -> str:
    """What ``h5py.File`` failing to open a file means, in one line."""
    text = one_line(exc)
    m = re.search(r"truncated file: eof = (\d+).*?stored_eof = (\d+)", text)
    if m:
        return (
            f"not a readable HDF5 file: truncated ({m.group(1)} of {m.group(2)} bytes; "
            "was it fully written or copied?)"
        )
    if "signature" in text:
        return "not a readable HDF5 file (no HDF5 signature)"
    return f"not a readable HDF5 file ({text})"


def open_h5(path: Path, what: str, error: type[InputFileError]) -> h5py.File:
    """Open an input HDF5 file for reading; ``error`` (one line) when it cannot be.

    Parameters
    ----------
    path : Path
    what : str
        What the file should be (``"sequence file"``), for the message.
    error : type
        The caller's error class.
    """
    problem = not_a_file(path, what)
    if problem:
        raise error(path, problem)
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise error(path, open_failure(exc)) from exc


@contextlib.contextmanager
def damaged_as(error: type[InputFileError], path: Path) -> Iterator[None]:
    """Turn what h5py raises on a damaged file into ``error(path, "damaged file (…)")``."""
    try:
        yield
    except PosetrackError:
        raise
    except _DAMAGE as exc:
        raise error(path, f"damaged file ({one_line(exc)})") from exc


# --------------------------------------------------------------------------- shapes


def _show(want: tuple[str | int, ...], dims: Mapping[str, int]) -> str:
    shown = (str(dims.get(w, w)) if isinstance(w, str) else str(w) for w in want)
    return "(" + ", ".join(shown) + ")"


def shape_problem(
    label: str,
    shape: tuple[int, ...],
    want: tuple[str | int, ...],
    dims: dict[str, int],
    layout: Layout,
) -> str | None:
    """What is wrong with ``shape`` for a field declared ``want``, or None.

    Symbols already in ``dims`` must match; the others are bound in ``dims`` (and must
    be at least their :attr:`Dim.minimum`).

    Examples
    --------
    >>> lay = Layout("x", "x file", 1, (attribute("kind", "str"),
    ...     attribute("schema_version", "int")), dims=(Dim("F", "frames"),))
    >>> dims = {}
    >>> shape_problem("dataset 'a'", (4, 3), ("F", 3), dims, lay), dims
    (None, {'F': 4})
    >>> shape_problem("dataset 'b'", (5,), ("F",), dims, lay)
    "dataset 'b' has shape (5,), expected (4)"
    """
    if len(shape) != len(want) or any(
        (isinstance(w, int) and g != w) or (isinstance(w, str) and dims.get(w, g) != g)
        for g, w in zip(shape, want, strict=False)
    ):
        return f"{label} has shape {shape}, expected {_show(want, dims)}"
    for g, w in zip(shape, want, strict=True):
        if isinstance(w, str) and w not in dims:
            d = layout.dim(w)
            if g < d.minimum:
                if d.minimum == 1:
                    return f"{label} holds no {d.noun} ({w} = 0)"
                return f"{label} holds {g} {d.noun} ({w} = {g}), at least {d.minimum} needed"
            dims[w] = g
    return None


def _dtype_ok(dtype: np.dtype[Any], spec: str) -> bool:
    if spec == "str":
        return h5py.check_string_dtype(dtype) is not None
    if spec in _CLASSES:
        return dtype.kind in _CLASSES[spec]
    return (dtype.kind, dtype.itemsize) == _EXACT[spec]


def _dtype_problem(label: str, dtype: np.dtype[Any], accepted: tuple[str, ...]) -> str | None:
    if any(_dtype_ok(dtype, a) for a in accepted):
        return None
    return f"{label} has dtype {dtype}, expected {' or '.join(_SHOWN.get(a, a) for a in accepted)}"


def missing_partner(present: Collection[str], layout: Layout) -> tuple[str, str] | None:
    """The first pair of datasets declared together of which only one is present.

    Returns
    -------
    (absent, present) or None
    """
    for f in layout.datasets:
        if f.together_with is None:
            continue
        mine, theirs = f.name in present, f.together_with in present
        if mine != theirs:
            return (f.together_with, f.name) if mine else (f.name, f.together_with)
    return None


def coerce(
    field: Field,
    value: ArrayLike,
    dims: dict[str, int],
    layout: Layout,
    fail: Fail,
    label: str,
) -> NDArray[Any]:
    """An in-memory array as its field's dtype (C-contiguous), its shape checked.

    Parameters
    ----------
    field : Field
    value : array_like
    dims : dict
        Symbol values so far; new symbols are bound (see :func:`shape_problem`).
    layout : Layout
    fail : Fail
        Raises the caller's error (usually :func:`value_error`).
    label : str
        The value's name in messages (``"Sequence.depth_m"``).
    """
    arr = np.ascontiguousarray(value, dtype=_NUMPY[field.dtype])
    problem = shape_problem(label, arr.shape, field.shape, dims, layout)
    if problem is not None:
        raise fail(problem)
    return arr


# --------------------------------------------------------------------------- values


@dataclass(frozen=True)
class BadValue:
    """The first bad value of an array (:func:`first_bad_value`).

    Attributes
    ----------
    what : {"non-finite", "beyond"}
        NaN or infinite (infinite only, when NaN is allowed), or beyond the bound.
    index : tuple of int
        Its index; ``index[0]`` is the frame (or pose) of a per-frame array.
    """

    what: Literal["non-finite", "beyond"]
    index: tuple[int, ...]


def first_true(mask: ArrayLike) -> tuple[int, ...] | None:
    """The index of the first true element (C order), or None when there is none."""
    mask = np.asarray(mask, dtype=np.bool_)
    if not mask.any():
        return None
    return tuple(int(i) for i in np.unravel_index(int(np.argmax(mask)), mask.shape))


def first_bad_value(
    arr: NDArray[Any], *, max_abs: float | None, allow_nan: bool = False
) -> BadValue | None:
    """The first NaN or infinite value of ``arr``, else the first beyond ``max_abs``.

    Parameters
    ----------
    arr : array of numbers
    max_abs : float or None
        Largest magnitude allowed; ``None``: any finite value.
    allow_nan : bool
        NaN is allowed (only infinite values are "non-finite").

    Examples
    --------
    >>> first_bad_value(np.array([[0.0, 2.0], [np.nan, 9.0]]), max_abs=5.0)
    BadValue(what='non-finite', index=(1, 0))
    >>> first_bad_value(np.array([[0.0, 2.0], [np.nan, 9.0]]), max_abs=5.0, allow_nan=True)
    BadValue(what='beyond', index=(1, 1))
    """
    bad = np.isinf(arr) if allow_nan else ~np.isfinite(arr)
    index = first_true(bad)
    if index is not None:
        return BadValue("non-finite", index)
    if max_abs is not None:
        with np.errstate(invalid="ignore"):
            index = first_true(np.abs(arr) > max_abs)
        if index is not None:
            return BadValue("beyond", index)
    return None


# --------------------------------------------------------------------------- files


class CheckedFile:
    """An open file that passed :func:`validate`: typed attributes, checked datasets.

    Attributes
    ----------
    layout : Layout
    dims : dict of str -> int
        The value of every shape symbol in the file.
    """

    def __init__(
        self,
        layout: Layout,
        fail: Fail,
        dims: dict[str, int],
        attrs: dict[str, object],
        arrays: dict[str, NDArray[Any]],
        datasets: frozenset[str],
    ) -> None:
        self.layout = layout
        self._fail = fail
        self.dims = dims
        self._attrs = attrs
        self._arrays = arrays
        self._datasets = datasets

    def has(self, name: str) -> bool:
        """Whether the file holds the attribute or dataset ``name`` (of those checked)."""
        return name in self._attrs or name in self._datasets

    def _value(self, name: str, types: Collection[str]) -> object:
        f = self.layout.field(name)
        if f.dtype not in types:
            raise TypeError(f"attribute {name!r} is declared {f.dtype}, not {'/'.join(types)}")
        if name in self._attrs:
            return self._attrs[name]
        if f.default is not None:
            return f.default
        raise self._fail(f"missing attribute '{name}'")

    def text(self, name: str) -> str:
        """A ``str`` attribute."""
        return str(self._value(name, ("str",)))

    def number(self, name: str) -> float:
        """A ``float`` attribute (finite)."""
        v = self._value(name, ("float",))
        assert isinstance(v, float)
        return v

    def integer(self, name: str) -> int:
        """An ``int`` attribute (or its default)."""
        v = self._value(name, ("int",))
        assert isinstance(v, int)
        return v

    def flag(self, name: str) -> bool:
        """A ``bool`` attribute (or its default)."""
        return bool(self._value(name, ("bool",)))

    def json(self, name: str) -> object:
        """A JSON attribute, parsed (lists are checked by the caller)."""
        return self._value(name, [t for t in ATTRIBUTE_TYPES if t.startswith("JSON")])

    def json_object(self, name: str) -> dict[str, Any]:
        """A ``JSON object`` attribute."""
        v = self._value(name, ("JSON object",))
        assert isinstance(v, dict)
        return v

    def array(self, name: str) -> NDArray[Any]:
        """A dataset's values (``KeyError`` when absent or read lazily)."""
        return self._arrays[name]

    def get_array(self, name: str) -> NDArray[Any] | None:
        """A dataset's values, or None when the file does not hold it."""
        return self._arrays.get(name)

    def group(self, name: str) -> dict[str, NDArray[Any]]:
        """Every dataset of an open group, by name within the group (empty when absent)."""
        prefix = name + "/"
        return {k[len(prefix) :]: v for k, v in self._arrays.items() if k.startswith(prefix)}


def validate(
    h5: h5py.Group,
    layout: Layout,
    fail: Fail,
    *,
    lazy: Collection[str] = (),
) -> CheckedFile:
    """Check an open file against its layout and read its attributes and datasets.

    In order: ``kind``; ``schema_version``; every attribute (present when required, of
    its type when present); the open groups; every dataset's presence (the required
    ones, and both or neither of those declared together); each present dataset's
    shape and dtype, in the layout's order; then the values (``lazy`` datasets are not
    read, only checked).  Fields declared ``read=False`` are not looked at.

    Parameters
    ----------
    h5 : h5py.File or h5py.Group
    layout : Layout
    fail : Fail
        Makes the caller's exception (:func:`file_error`).
    lazy : collection of str
        Datasets to check but not read (the caller streams them).

    Returns
    -------
    CheckedFile

    Raises
    ------
    Exception
        What ``fail`` makes: one line naming the attribute or dataset and what is wrong.
    """
    _check_kind(h5, layout, fail)
    attrs = _read_attributes(h5, layout, fail)
    members = _open_group_members(h5, layout, fail)
    declared = [f for f in layout.datasets if f.read]
    present = {f.name for f in declared if f.name in h5}
    for f in declared:
        if f.required and f.name not in present:
            raise fail(f"missing dataset '{f.name}'")
    pair = missing_partner(present, layout)
    if pair is not None:
        raise fail(f"missing dataset '{pair[0]}' ('{pair[0]}' and '{pair[1]}' go together)")
    dims: dict[str, int] = {}
    checked: dict[str, h5py.Dataset] = {}
    for f in declared:
        if f.name in present:
            checked[f.name] = _check_dataset(h5, f.name, f.shape, f.accepted, dims, layout, fail)
    for name, accept in members.items():
        if name not in checked:
            checked[name] = _check_dataset(h5, name, (), accept, None, layout, fail)
    arrays = {name: _values(name, ds, fail) for name, ds in checked.items() if name not in lazy}
    return CheckedFile(layout, fail, dims, attrs, arrays, frozenset(checked))


def _read_attributes(h5: h5py.Group, layout: Layout, fail: Fail) -> dict[str, object]:
    """``schema_version``, then every attribute the layout reads, by type."""
    attrs: dict[str, object] = {}
    for f in layout.attributes[1:]:  # kind is checked first, on its own
        if f.read and f.name in h5.attrs:
            attrs[f.name] = _attribute(h5.attrs[f.name], f, layout, fail)
        elif f.read and f.required:
            raise fail(f"missing attribute '{f.name}'")
        version = attrs.get("schema_version")
        if f.name == "schema_version" and version != layout.schema_version:
            raise fail(
                f"schema_version {version} is not supported "
                f"(this posetrack reads {layout.schema_version})"
            )
    return attrs


def _check_kind(h5: h5py.Group, layout: Layout, fail: Fail) -> None:
    kind = h5.attrs.get("kind")
    if isinstance(kind, bytes):
        kind = kind.decode("utf-8", "replace")
    if not (isinstance(kind, str) and kind == layout.kind):
        what = "missing" if kind is None else f"is {kind!r}"[:60]
        raise fail(f"not a {layout.title} (attribute 'kind' {what})")


def _open_group_members(h5: h5py.Group, layout: Layout, fail: Fail) -> dict[str, tuple[str, ...]]:
    """Every dataset of the open groups by path, with the dtypes it may have."""
    out: dict[str, tuple[str, ...]] = {}
    for g in layout.open_groups:
        if g.name not in h5:
            continue
        group = h5[g.name]
        if not isinstance(group, h5py.Group):
            raise fail(f"'{g.name}' is not a group")
        for member in group:
            if not isinstance(group[member], h5py.Dataset):
                raise fail(f"'{g.name}/{member}' is not a dataset")
            out[f"{g.name}/{member}"] = g.accept
    return out


def _check_dataset(
    h5: h5py.Group,
    name: str,
    want: tuple[str | int, ...],
    accepted: tuple[str, ...],
    dims: dict[str, int] | None,
    layout: Layout,
    fail: Fail,
) -> h5py.Dataset:
    """The dataset ``name``, its shape (any, when ``dims`` is None) and dtype checked."""
    ds = h5[name]
    if not isinstance(ds, h5py.Dataset):
        raise fail(f"'{name}' is not a dataset")
    label = f"dataset '{name}'"
    problem = None if dims is None else shape_problem(label, tuple(ds.shape), want, dims, layout)
    problem = problem or _dtype_problem(label, ds.dtype, accepted)
    if problem is not None:
        raise fail(problem)
    return ds


def _values(name: str, ds: h5py.Dataset, fail: Fail) -> NDArray[Any]:
    try:
        if h5py.check_string_dtype(ds.dtype) is not None:
            return np.asarray(ds.asstr()[()], dtype=object)
        return np.asarray(ds[()])
    except _DAMAGE as exc:
        raise fail(f"dataset '{name}' cannot be read: damaged file ({one_line(exc)})") from exc


# --------------------------------------------------------------------------- attributes


def _attribute(raw: object, f: Field, layout: Layout, fail: Fail) -> object:
    """The value of an attribute of type ``f.dtype``."""
    if isinstance(raw, np.ndarray) and raw.shape == ():
        raw = raw[()]
    if f.dtype == "str":
        return _text(raw, f.name, layout, fail)
    if f.dtype in ("int", "float"):
        return _number(raw, f.name, fail, integer=f.dtype == "int")
    if f.dtype == "bool":
        if isinstance(raw, bool | np.bool_ | int | np.integer) and raw in (0, 1):
            return bool(raw)
        raise fail(f"attribute '{f.name}' is not a boolean")
    value = _json(_text(raw, f.name, layout, fail), f.name, layout, fail)
    if f.dtype == "JSON object" and not isinstance(value, dict):
        raise fail(f"attribute '{f.name}' is not a JSON object")
    if f.dtype == "JSON object or null" and not isinstance(value, dict | None):
        raise fail(f"attribute '{f.name}' is not a JSON object or null")
    return value


def _text(raw: object, name: str, layout: Layout, fail: Fail) -> str:
    if isinstance(raw, bytes):  # numpy.bytes_ too
        try:
            raw = bytes(raw).decode("utf-8")
        except UnicodeDecodeError:
            raise fail(f"attribute '{name}' is not UTF-8 text") from None
    if not isinstance(raw, str):
        raise fail(f"attribute '{name}' is not a string")
    if layout.plain_text:
        try:
            raw.encode("utf-8")
        except UnicodeEncodeError:
            raise fail(f"attribute '{name}' is not UTF-8 text") from None
        if _CONTROL.search(raw):
            raise fail(f"attribute '{name}' holds control characters")
    return str(raw)


def _number(raw: object, name: str, fail: Fail, *, integer: bool) -> float | int:
    if isinstance(raw, bool | np.bool_) or not isinstance(raw, int | float | np.number):
        raise fail(f"attribute '{name}' is not a number")
    out = float(raw)
    if not math.isfinite(out):
        raise fail(f"attribute '{name}' is not finite")
    if not integer:
        return out
    if out != int(out):
        raise fail(f"attribute '{name}' is not an integer")
    return int(out)


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number")


def _json(text: str, name: str, layout: Layout, fail: Fail) -> object:
    try:
        if layout.json_constants:
            return json.loads(text)
        return json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as exc:
        raise fail(f"attribute '{name}' is not valid JSON ({exc.msg})") from exc
    except RecursionError as exc:
        raise fail(f"attribute '{name}' is not valid JSON (nested too deeply)") from exc
    except ValueError as exc:  # NaN or Infinity where refused
        raise fail(f"attribute '{name}' is not valid JSON ({one_line(exc)})") from exc
