"""Acclaim skeleton files (ASF), as written by the CMU motion-capture database.

An ASF describes a skeleton in its rest pose: a root (which carries the global
translation and rotation) and a tree of bones.  Every bone has

* ``direction`` -- a unit vector in the *global* frame of the rest pose, the way the bone
  points from its start (the end of its parent, or the root) to its end;
* ``length`` -- in the file's length unit;
* ``axis ax ay az ORDER`` -- Euler angles of the bone's local frame ``C`` relative to the
  global frame (``ORDER`` is the order the rotations are applied in, ``XYZ`` in CMU
  files, so ``C = Rz(az) @ Ry(ay) @ Rx(ax)``);
* ``dof`` -- the rotational degrees of freedom the AMC motion gives values for, in the
  order of the values (a subset of ``rx ry rz``), and optional ``limits`` per dof.

Units
-----
``:units`` gives ``length`` (the file's length unit) and ``angle`` (``deg`` or ``rad``).
As in the CMU FAQ, one length unit is ``(1 / length) * 0.0254`` metres (the data are in
inches scaled by ``length``); CMU files say ``length 0.45``, so one unit is 0.056444 m.
Lengths are stored in metres, angles in degrees whatever the file uses.

This module also holds the small helpers the other readers share (reading a text file
into lines, rotation matrices about named axes).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from posetrack.body.rotations import rotx, roty, rotz
from posetrack.errors import MocapFormatError
from posetrack.io.files import not_a_file

FloatArray = NDArray[np.float64]

__all__ = [
    "INCH_M",
    "MAX_ABS_VALUE",
    "AsfBone",
    "AsfRoot",
    "AsfSkeleton",
    "AsfUnits",
    "axis_rotation",
    "check_values",
    "euler_rotation",
    "is_plain_number",
    "parse_finite",
    "read_asf",
    "read_lines",
]

#: One inch in metres.
INCH_M = 0.0254
#: Largest magnitude of a number of a skeleton (ASF, BVH hierarchy): no skeleton holds
#: more (it would be 10,000 km in centimetres), and larger values overflow the
#: kinematics.  Motion values (AMC, BVH frames) may be any finite number; the joints
#: they give are checked (:data:`posetrack.mocap.readers.MAX_POSITION_M`).
MAX_ABS_VALUE = 1e9
#: Range of the ASF ``:units length`` scale (CMU files say 0.45).
UNITS_LENGTH_RANGE = (1e-6, 1e6)

_AXES = ("X", "Y", "Z")


# --------------------------------------------------------------------------- helpers
def read_lines(path: str | Path, kind: type[MocapFormatError] = MocapFormatError) -> list[str]:
    """Read a UTF-8 (or ASCII) text file and split it into lines (CRLF, LF or a mix).

    Parameters
    ----------
    path : str or Path
        The file.
    kind : type of MocapFormatError
        The exception raised when the file cannot be read.

    Returns
    -------
    list of str
        The lines without their terminators; ``lines[i]`` is line ``i + 1`` of the file.
        A stray ``\\r`` left inside a line is whitespace to ``str.split``.

    Raises
    ------
    MocapFormatError
        The file cannot be read (missing, a directory, no permission), or it is not UTF-8
        text: the first byte that is not is named by line and column.  (Motion-capture
        exporters write ASCII; a byte that is not UTF-8 is damage or a file of another
        kind, so it is refused rather than guessed at.)
    """
    p = Path(path)
    problem = not_a_file(p)
    if problem:
        raise kind(p, problem)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise kind(p, f"cannot read the file: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line_start = raw.rfind(b"\n", 0, exc.start) + 1
        raise kind(
            p,
            f"not UTF-8 text: byte 0x{raw[exc.start]:02x} at column {exc.start - line_start + 1}",
            line=raw.count(b"\n", 0, exc.start) + 1,
        ) from None
    if text.startswith("\ufeff"):
        text = text[1:]  # a UTF-8 byte-order mark
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()  # the terminator of the last line starts no new line
    return lines


def is_plain_number(token: str) -> bool:
    """Whether ``float(token)`` reads the token as written in a motion file.

    Python's ``float`` also takes digit separators (``1_0`` is 10) and non-ASCII digits
    (U+0661, ARABIC-INDIC DIGIT ONE, is 1); a motion file holds neither, so such a token
    is not a number.
    """
    return token.isascii() and "_" not in token


def parse_finite(
    token: str,
    path: str | Path,
    line: int,
    what: str,
    *,
    frame: int | None = None,
    allow_inf: bool = False,
    max_abs: float | None = MAX_ABS_VALUE,
) -> float:
    """Parse one number, rejecting NaN, infinity (unless ``allow_inf``) and huge values.

    Parameters
    ----------
    token : str
        The text of the number (``-1.68967e-015`` and the like are fine).
    path : str or Path
        File, for the error message.
    line : int
        1-based line number, for the error message.
    what : str
        What the number is (``"length of bone 'lfemur'"``), for the error message.
    frame : int, optional
        Frame number, for the error message.
    allow_inf : bool
        Accept ``inf`` / ``-inf`` (ASF limits use them for "unlimited").
    max_abs : float or None
        Largest magnitude accepted (default :data:`MAX_ABS_VALUE`); ``None``: any finite
        value.

    Returns
    -------
    float

    Raises
    ------
    MocapFormatError
        ``token`` is not a number, not finite, or larger than ``max_abs`` in magnitude.
    """
    try:
        if not is_plain_number(token):
            raise ValueError(token)
        v = float(token)
    except ValueError:
        raise MocapFormatError(
            path, f"{what}: {token!r} is not a number", line=line, frame=frame
        ) from None
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        raise MocapFormatError(
            path, f"{what}: {token!r} is not a finite number", line=line, frame=frame
        )
    if max_abs is not None and math.isfinite(v) and abs(v) > max_abs:
        raise MocapFormatError(
            path,
            f"{what}: {token!r} is out of range (at most {max_abs:g} in magnitude)",
            line=line,
            frame=frame,
        )
    return v


def check_values(
    values: NDArray[np.float64] | None,
    tokens: Sequence[Sequence[str]],
    lines: Sequence[int],
    path: str | Path,
    what: str,
    frames: Sequence[int | None] | None = None,
    *,
    max_abs: float | None = MAX_ABS_VALUE,
) -> None:
    """Check numbers converted in bulk, and name the first bad one like :func:`parse_finite`.

    Parameters
    ----------
    values : (R, C) float64 or None
        ``numpy.array(tokens, dtype=float64)``; ``None``: check every token.
    tokens : R sequences of C str
        The tokens the values were converted from.
    lines : R int
        1-based line of each row.
    path : str or Path
        File, for the error message.
    what : str
        What the numbers are, for the error message.
    frames : R int or None, optional
        Frame number of each row, for the error message.
    max_abs : float or None
        Largest magnitude accepted; ``None``: any finite value.

    Raises
    ------
    MocapFormatError
        A value that is not finite or is out of range, or a token that is not a plain
        number (:func:`is_plain_number`; numpy takes ``1_0`` as 10).
    """
    if values is not None and bool(
        np.isfinite(values).all()
        and (max_abs is None or (np.abs(values) <= max_abs).all())
        and all(is_plain_number(t) for row in tokens for t in row)
    ):
        return
    for k, row in enumerate(tokens):
        for t in row:
            parse_finite(
                t,
                path,
                lines[k],
                what,
                frame=None if frames is None else frames[k],
                max_abs=max_abs,
            )
    raise AssertionError("unreachable")  # pragma: no cover


def axis_rotation(axis: str, angle_rad: NDArray[np.float64] | float) -> FloatArray:
    """Rotation matrices about the global axis ``"X"``, ``"Y"`` or ``"Z"``.

    Parameters
    ----------
    axis : {"X", "Y", "Z"}
        Case-insensitive.
    angle_rad : (...) float
        Angles, radians.

    Returns
    -------
    (..., 3, 3) float64
    """
    a = axis.upper()
    if a == "X":
        return rotx(angle_rad)
    if a == "Y":
        return roty(angle_rad)
    if a == "Z":
        return rotz(angle_rad)
    raise ValueError(f"unknown rotation axis {axis!r}")


def euler_rotation(angles_rad: NDArray[np.float64], order: Sequence[str]) -> FloatArray:
    """Rotation from successive rotations about global axes, the first listed applied first.

    Parameters
    ----------
    angles_rad : (..., k) float
        Angles in radians, ``angles_rad[..., i]`` about ``order[i]``.
    order : sequence of k str
        Axes ``"X"``, ``"Y"``, ``"Z"`` in application order.

    Returns
    -------
    (..., 3, 3) float64
        ``R(order[k-1]) @ ... @ R(order[1]) @ R(order[0])``: a vector is rotated about
        ``order[0]`` first.  With ``order = "XYZ"`` this is ``Rz @ Ry @ Rx``.
    """
    a = np.asarray(angles_rad, dtype=np.float64)
    out: FloatArray = np.broadcast_to(np.eye(3), (*a.shape[:-1], 3, 3)).copy()
    for i, ax in enumerate(order):
        out = axis_rotation(ax, a[..., i]) @ out
    return out


# --------------------------------------------------------------------------- data
@dataclass(frozen=True)
class AsfUnits:
    """The ``:units`` section.

    Attributes
    ----------
    mass : float
        Mass unit (not used by posetrack).
    length : float
        Length scale: one file unit is ``(1 / length) * 0.0254`` metres.
    angle : {"deg", "rad"}
        Unit of the angles in the ASF (``axis``, ``limits``, root ``orientation``).
    """

    mass: float = 1.0
    length: float = 1.0
    angle: Literal["deg", "rad"] = "deg"

    @property
    def m_per_unit(self) -> float:
        """Metres per file length unit, ``(1 / length) * 0.0254``."""
        return (1.0 / self.length) * INCH_M


@dataclass(frozen=True, eq=False)
class AsfRoot:
    """The ``:root`` section.

    Attributes
    ----------
    order : tuple of str
        The AMC root channels in the order of their values, upper case, e.g.
        ``("TX", "TY", "TZ", "RX", "RY", "RZ")``.
    axis_order : str
        Order of the ``orientation`` Euler angles, e.g. ``"XYZ"``.
    position_m : (3,) float64
        Rest position of the root, metres.
    orientation_deg : (3,) float64
        Rest orientation of the root, degrees, in ``axis_order``.
    """

    order: tuple[str, ...]
    axis_order: str
    position_m: FloatArray
    orientation_deg: FloatArray


@dataclass(frozen=True, eq=False)
class AsfBone:
    """One bone of the ``:bonedata`` section.

    Attributes
    ----------
    name : str
        Bone name.
    id : int or None
        The ``id`` field, if given.
    direction : (3,) float64
        Unit vector (global rest frame) from the bone's start to its end.
    length_m : float
        Bone length, metres.
    axis_deg : (3,) float64
        Euler angles of the bone's local frame, degrees, in ``axis_order``.
    axis_order : str
        Application order of ``axis_deg``, e.g. ``"XYZ"``.
    dof : tuple of str
        Degrees of freedom in the order of the AMC values: ``"rx"``, ``"ry"``, ``"rz"``.
    limits_deg : tuple of (float, float)
        ``(lower, upper)`` per dof, degrees (``±inf`` for unlimited); empty if not given.
    line : int
        1-based line of the bone's ``name`` field (for error messages).
    """

    name: str
    id: int | None
    direction: FloatArray
    length_m: float
    axis_deg: FloatArray
    axis_order: str
    dof: tuple[str, ...]
    limits_deg: tuple[tuple[float, float], ...]
    line: int

    @property
    def offset_m(self) -> FloatArray:
        """``direction * length_m``: the bone vector of the rest pose, (3,) metres."""
        out: FloatArray = self.direction * self.length_m
        return out

    def axis_matrix(self) -> FloatArray:
        """The bone's local frame ``C`` (3, 3): Euler ``axis_deg`` in ``axis_order``."""
        return euler_rotation(np.deg2rad(self.axis_deg), self.axis_order)


@dataclass(frozen=True, eq=False)
class AsfSkeleton:
    """A parsed ASF.

    Attributes
    ----------
    path : Path
        The ASF file.
    name : str
        The ``:name`` field ("" if absent).
    units : AsfUnits
        The ``:units`` section as written.
    m_per_unit : float
        Metres per file length unit used for this skeleton (``units.m_per_unit`` unless
        overridden by the reader's ``units_m``).
    root : AsfRoot
        The root.
    bones : tuple of AsfBone
        All bones, parents before children (depth-first order of ``:hierarchy``).
    parents : dict of str to str
        Parent of each bone (``"root"`` for the root's children).
    """

    path: Path
    name: str
    units: AsfUnits
    m_per_unit: float
    root: AsfRoot
    bones: tuple[AsfBone, ...]
    parents: dict[str, str] = field(default_factory=dict)

    @property
    def bone_names(self) -> tuple[str, ...]:
        """Bone names in the order of :attr:`bones`."""
        return tuple(b.name for b in self.bones)

    def bone(self, name: str) -> AsfBone:
        """The bone called ``name`` (``KeyError`` if there is none)."""
        for b in self.bones:
            if b.name == name:
                return b
        raise KeyError(name)

    def children(self, name: str) -> tuple[str, ...]:
        """Children of bone ``name`` (or of ``"root"``), in hierarchy order."""
        return tuple(b.name for b in self.bones if self.parents[b.name] == name)


# --------------------------------------------------------------------------- parsing
_DOF_NAMES = ("rx", "ry", "rz")
_ROOT_CHANNELS = ("TX", "TY", "TZ", "RX", "RY", "RZ")
_IGNORED_BONE_KEYS = frozenset({"bodymass", "cofmass"})


@dataclass
class _BoneDraft:
    line: int
    name: str | None = None
    id: int | None = None
    direction: list[float] | None = None
    length: float | None = None
    axis: list[float] | None = None
    axis_order: str = "XYZ"
    dof: list[str] = field(default_factory=list)
    limits: list[tuple[float, float]] = field(default_factory=list)
    limits_line: int = 0


class _AsfParser:
    def __init__(self, path: Path, lines: list[str]) -> None:
        self.path = path
        self.lines = lines
        self.name = ""
        self.units = AsfUnits()
        self.units_line = 0
        self.root: dict[str, tuple[int, list[str]]] = {}
        self.root_line = 0
        self.drafts: list[_BoneDraft] = []
        self.hierarchy: list[tuple[int, list[str]]] = []
        self.hierarchy_line = 0
        self.hierarchy_closed = False

    def err(self, msg: str, line: int | None) -> MocapFormatError:
        return MocapFormatError(self.path, msg, line=line)

    def num(self, tok: str, line: int, what: str, *, allow_inf: bool = False) -> float:
        return parse_finite(tok, self.path, line, what, allow_inf=allow_inf)

    def nums(self, toks: list[str], n: int, line: int, what: str) -> list[float]:
        if len(toks) != n:
            raise self.err(f"{what}: expected {n} numbers, got {len(toks)}", line)
        return [self.num(t, line, what) for t in toks]

    # -- sections
    def parse(self) -> None:
        section = ""
        draft: _BoneDraft | None = None
        in_block = False  # between begin/end of :bonedata or :hierarchy
        for i, raw in enumerate(self.lines):
            ln = i + 1
            toks = raw.split()
            if not toks or toks[0].startswith("#"):
                continue
            key = toks[0]
            if key.startswith(":"):
                if in_block:
                    what = "bone" if section == ":bonedata" else "hierarchy"
                    raise self.err(f"{key} starts inside a {what} block ('end' missing)", ln)
                section = key.lower()
                self.start_section(section, toks, ln)
                continue
            if section == ":units":
                self.units_entry(toks, ln)
            elif section == ":root":
                self.root[key.lower()] = (ln, toks[1:])
            elif section == ":bonedata":
                kl = key.lower()
                if kl == "begin":
                    if in_block:
                        raise self.err("'begin' inside a bone block ('end' missing)", ln)
                    in_block = True
                    draft = _BoneDraft(line=ln)
                elif kl == "end":
                    if not in_block or draft is None:
                        raise self.err("'end' without 'begin'", ln)
                    self.finish_bone(draft, ln)
                    in_block = False
                    draft = None
                elif draft is None:
                    raise self.err(f"{key!r} outside a begin/end bone block", ln)
                else:
                    self.bone_entry(draft, toks, ln)
            elif section == ":hierarchy":
                kl = key.lower()
                if kl == "begin":
                    in_block = True
                elif kl == "end":
                    if not in_block:
                        raise self.err("'end' without 'begin' in :hierarchy", ln)
                    in_block = False
                    self.hierarchy_closed = True
                elif not in_block:
                    raise self.err(f"{key!r} outside the begin/end of :hierarchy", ln)
                else:
                    self.hierarchy.append((ln, toks))
            elif section == "":
                raise self.err(f"{key!r} before the first section (':version', ':root'...)", ln)
            # other sections (:version continuation, :documentation, :skin...) are ignored
        last = len(self.lines)
        if in_block:
            what = "a bone block" if section == ":bonedata" else "the :hierarchy block"
            raise self.err(f"the file ends inside {what} ('end' missing; truncated?)", last)

    def start_section(self, section: str, toks: list[str], ln: int) -> None:
        if section == ":name":
            self.name = " ".join(toks[1:])
        elif section == ":units":
            self.units_line = ln
        elif section == ":root":
            if self.root_line:
                raise self.err("a second :root section", ln)
            self.root_line = ln
        elif section == ":hierarchy":
            if self.hierarchy_line:
                raise self.err("a second :hierarchy section", ln)
            self.hierarchy_line = ln

    def units_entry(self, toks: list[str], ln: int) -> None:
        key = toks[0].lower()
        if len(toks) != 2:
            raise self.err(f":units {key}: expected one value, got {len(toks) - 1}", ln)
        if key == "angle":
            v = toks[1].lower()
            if v in ("deg", "degree", "degrees"):
                self.units = AsfUnits(self.units.mass, self.units.length, "deg")
            elif v in ("rad", "radian", "radians"):
                self.units = AsfUnits(self.units.mass, self.units.length, "rad")
            else:
                raise self.err(f":units angle must be 'deg' or 'rad', got {toks[1]!r}", ln)
        elif key in ("length", "mass"):
            x = self.num(toks[1], ln, f":units {key}")
            if x <= 0:
                raise self.err(f":units {key} must be positive, got {toks[1]}", ln)
            lo, hi = UNITS_LENGTH_RANGE
            if key == "length" and not lo <= x <= hi:
                raise self.err(f":units length {toks[1]} is outside [{lo:g}, {hi:g}]", ln)
            if key == "length":
                self.units = AsfUnits(self.units.mass, x, self.units.angle)
            else:
                self.units = AsfUnits(x, self.units.length, self.units.angle)
        # other unit keys are not used and are ignored

    def bone_entry(self, d: _BoneDraft, toks: list[str], ln: int) -> None:
        key = toks[0].lower()
        args = toks[1:]
        if key.startswith("("):
            # continuation line of ``limits``
            if d.limits_line == 0:
                raise self.err(f"{toks[0]!r}: a limit outside 'limits'", ln)
            d.limits.extend(self.limit_pairs(args, toks[0], ln))
            return
        d.limits_line = 0
        if key == "id":
            if len(args) != 1 or not (args[0].isascii() and args[0].lstrip("-").isdigit()):
                raise self.err(f"id: expected one integer, got {' '.join(args)!r}", ln)
            d.id = int(args[0])
        elif key == "name":
            if len(args) != 1:
                raise self.err(f"name: expected one word, got {' '.join(args)!r}", ln)
            d.name = args[0]
            d.line = ln
        elif key == "direction":
            d.direction = self.nums(args, 3, ln, "direction")
        elif key == "length":
            d.length = self.nums(args, 1, ln, "length")[0]
            if d.length < 0:
                raise self.err(f"length must not be negative, got {args[0]}", ln)
        elif key == "axis":
            if len(args) != 4:
                raise self.err(
                    f"axis: expected three angles and an order (e.g. 'XYZ'), got {len(args)} "
                    "fields",
                    ln,
                )
            d.axis = self.nums(args[:3], 3, ln, "axis")
            d.axis_order = self.order(args[3], ln, "axis")
        elif key == "dof":
            dofs = [a.lower() for a in args]
            for a in dofs:
                if a not in _DOF_NAMES:
                    raise self.err(f"dof {a!r} is not supported (only rotations rx, ry, rz)", ln)
            if len(set(dofs)) != len(dofs):
                raise self.err(f"dof lists an axis twice: {' '.join(args)}", ln)
            d.dof = dofs
        elif key == "limits":
            d.limits_line = ln
            d.limits.extend(self.limit_pairs(args, "limits", ln))
        elif key in _IGNORED_BONE_KEYS:
            pass
        else:
            raise self.err(f"unknown bone field {toks[0]!r}", ln)

    def limit_pairs(self, args: list[str], first: str, ln: int) -> list[tuple[float, float]]:
        text = " ".join([first if first.startswith("(") else "", *args])
        text = text.replace("(", " ( ").replace(")", " ) ")
        toks = text.split()
        out: list[tuple[float, float]] = []
        k = 0
        while k < len(toks):
            if toks[k] != "(" or k + 3 >= len(toks) or toks[k + 3] != ")":
                raise self.err(f"limits: expected '(lower upper)' pairs, got {text.strip()!r}", ln)
            lo = self.num(toks[k + 1], ln, "limits", allow_inf=True)
            hi = self.num(toks[k + 2], ln, "limits", allow_inf=True)
            if lo > hi:
                raise self.err(f"limits: lower {lo} is above upper {hi}", ln)
            out.append((lo, hi))
            k += 4
        return out

    def order(self, tok: str, ln: int, what: str) -> str:
        o = tok.upper()
        if len(o) != 3 or sorted(o) != list(_AXES):
            raise self.err(f"{what}: the order must be a permutation of XYZ, got {tok!r}", ln)
        return o

    def finish_bone(self, d: _BoneDraft, ln: int) -> None:
        if d.name is None:
            raise self.err("bone block without a 'name'", ln)
        for fld in ("direction", "length"):
            if getattr(d, fld) is None:
                raise self.err(f"bone {d.name!r} has no '{fld}'", ln)
        if d.limits and len(d.limits) != len(d.dof):
            raise self.err(f"bone {d.name!r} has {len(d.limits)} limits for {len(d.dof)} dof", ln)
        if d.name == "root" or any(o.name == d.name for o in self.drafts):
            raise self.err(f"bone {d.name!r} is defined twice (or is called 'root')", d.line)
        self.drafts.append(d)

    # -- assembly
    def build(self, units_m: float | None) -> AsfSkeleton:
        if not self.root_line:
            raise self.err("no :root section", len(self.lines))
        ang: Callable[[float], float] = math.degrees if self.units.angle == "rad" else float
        m_per_unit = self.units.m_per_unit if units_m is None else float(units_m)
        root = self.build_root(m_per_unit, ang)

        bones: dict[str, AsfBone] = {}
        for d in self.drafts:
            assert d.name is not None and d.direction is not None and d.length is not None
            direction = np.array(d.direction, dtype=np.float64)
            norm = float(np.linalg.norm(direction))
            if norm == 0.0:
                if d.length != 0.0:
                    raise self.err(f"bone {d.name!r} has a zero direction", d.line)
            else:
                direction = direction / norm
            axis = np.array([ang(a) for a in (d.axis or [0.0, 0.0, 0.0])], dtype=np.float64)
            limits = tuple((ang(lo), ang(hi)) for lo, hi in d.limits)
            bones[d.name] = AsfBone(
                name=d.name,
                id=d.id,
                direction=direction,
                length_m=d.length * m_per_unit,
                axis_deg=axis,
                axis_order=d.axis_order,
                dof=tuple(d.dof),
                limits_deg=limits,
                line=d.line,
            )

        if not self.hierarchy_line:
            raise self.err("no :hierarchy section", len(self.lines))
        if not self.hierarchy_closed:
            raise self.err(":hierarchy has no begin/end block", self.hierarchy_line)
        parents: dict[str, str] = {}
        children: dict[str, list[str]] = {"root": []}
        for ln, toks in self.hierarchy:
            parent = toks[0]
            if parent != "root" and parent not in bones:
                raise self.err(f"hierarchy names an undefined bone {parent!r}", ln)
            if len(toks) < 2:
                raise self.err(f"hierarchy line for {parent!r} lists no children", ln)
            for c in toks[1:]:
                if c not in bones:
                    raise self.err(f"hierarchy names an undefined bone {c!r}", ln)
                if c in parents:
                    raise self.err(
                        f"bone {c!r} has two parents ({parents[c]!r} and {parent!r})", ln
                    )
                parents[c] = parent
                children.setdefault(parent, []).append(c)
        order: list[str] = []
        stack = list(reversed(children["root"]))
        while stack:
            nm = stack.pop()
            order.append(nm)
            stack.extend(reversed(children.get(nm, [])))
        for name, bone in bones.items():
            if name not in parents:
                raise self.err(f"bone {name!r} is not in the :hierarchy", bone.line)
        if len(order) != len(bones):
            lost = sorted(set(bones) - set(order))
            raise self.err(
                f"bones {', '.join(lost)} are not connected to the root (a loop in the :hierarchy)",
                self.hierarchy_line,
            )
        return AsfSkeleton(
            path=self.path,
            name=self.name,
            units=self.units,
            m_per_unit=m_per_unit,
            root=root,
            bones=tuple(bones[n] for n in order),
            parents=parents,
        )

    def build_root(self, m_per_unit: float, ang: Callable[[float], float]) -> AsfRoot:
        r = self.root
        order: tuple[str, ...] = _ROOT_CHANNELS
        if "order" in r:
            ln, args = r["order"]
            order = tuple(a.upper() for a in args)
            for a in order:
                if a not in _ROOT_CHANNELS:
                    raise self.err(f"root order: unknown channel {a!r}", ln)
            if len(set(order)) != len(order):
                raise self.err("root order lists a channel twice", ln)
        axis_order = "XYZ"
        if "axis" in r:
            ln, args = r["axis"]
            if len(args) != 1:
                raise self.err("root axis: expected one order such as 'XYZ'", ln)
            axis_order = self.order(args[0], ln, "root axis")
        pos = [0.0, 0.0, 0.0]
        if "position" in r:
            ln, args = r["position"]
            pos = self.nums(args, 3, ln, "root position")
        ori = [0.0, 0.0, 0.0]
        if "orientation" in r:
            ln, args = r["orientation"]
            ori = self.nums(args, 3, ln, "root orientation")
        for key, (ln, _) in r.items():
            if key not in ("order", "axis", "position", "orientation"):
                raise self.err(f"unknown :root field {key!r}", ln)
        return AsfRoot(
            order=order,
            axis_order=axis_order,
            position_m=np.array(pos, dtype=np.float64) * m_per_unit,
            orientation_deg=np.array([ang(o) for o in ori], dtype=np.float64),
        )


def read_asf(path: str | Path, *, units_m: float | None = None) -> AsfSkeleton:
    """Parse an ASF skeleton file.

    Parameters
    ----------
    path : str or Path
        The ASF file (CRLF or LF line endings).
    units_m : float, optional
        Metres per file length unit, overriding ``(1 / :units length) * 0.0254``.

    Returns
    -------
    AsfSkeleton
        Lengths in metres, angles in degrees, bones in depth-first hierarchy order.

    Raises
    ------
    MocapFormatError
        The file is malformed: a bad number, a missing field, a hierarchy naming an
        undefined bone, a bone outside the hierarchy, ...  The message names the file and
        the 1-based line.
    """
    p = Path(path)
    if units_m is not None and not (math.isfinite(units_m) and units_m > 0):
        raise MocapFormatError(p, f"units_m must be a positive number, got {units_m}")
    parser = _AsfParser(p, read_lines(p))
    parser.parse()
    return parser.build(units_m)
