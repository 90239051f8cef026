"""Acclaim motion files (AMC) and forward kinematics of an ASF skeleton.

File format
-----------
An AMC starts with a header of ``#`` comments and ``:`` keywords (``:FULLY-SPECIFIED``,
``:DEGREES`` or ``:RADIANS``); the ``#!OML:ASF <path>`` line names the skeleton file but
is not reliable (it is the path on the capture machine).  Then, per frame, a line with
the frame number alone, followed by one line per bone that has degrees of freedom:
``root tx ty tz rx ry rz`` (in the ASF ``:root order``) and ``<bone> v1 v2 ...`` with one
value per ``dof`` of the bone, in the ASF's ``dof`` order.  Bones may come in any order
within a frame; each must appear exactly once.  Angles are in degrees (``:DEGREES``, the
CMU files) or radians (``:RADIANS``; without either keyword the ASF ``angle`` unit is
used); the root translation is in the ASF's length unit.

Forward kinematics
------------------
For every bone, with ``C`` the rotation of its ``axis`` (Euler angles applied in the
given order, ``XYZ``: ``C = Rz Ry Rx``) and ``M`` the rotation of its dof values applied
in the order they are listed (``rx ry rz``: ``M = Rz(rz) Ry(ry) Rx(rx)``)::

    L      = C @ M @ C.T                       # local motion, expressed in global axes
    G_bone = G_parent @ L
    end    = start + G_bone @ (direction * length),   start = end of the parent

The root: ``G_root = O @ M_root`` with ``O`` the ASF root ``orientation`` (in its
``axis`` order; zero in every CMU file) and ``M_root`` the root rotation channels applied
in the order ``:root order`` lists them; its position is the AMC translation (for any
translation channel the ``order`` lacks, the ASF ``position``).  With all angles zero the
skeleton is in its ASF rest pose.  The convention is verified against the BVH
conversions of the same trials (``tests/unit/test_mocap_realdata.py``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from posetrack.errors import MocapFormatError
from posetrack.mocap.asf import (
    AsfSkeleton,
    check_values,
    euler_rotation,
    is_plain_number,
    read_lines,
)

FloatArray = NDArray[np.float64]

__all__ = ["AmcMotion", "AsfPose", "asf_forward_kinematics", "asf_rest_pose", "read_amc"]


@dataclass(frozen=True, eq=False)
class AmcMotion:
    """The values of an AMC file.

    Attributes
    ----------
    path : Path
        The AMC file.
    frame_numbers : (F,) int64
        Frame labels as written (strictly increasing; 1..F in CMU files).
    values : dict of str to (F, k) float64
        Per bone that has dof (and ``"root"``), the values as written: angles in the
        file's angle unit, the root translation in ASF length units; columns in the ASF
        ``dof`` (or ``:root order``) order.
    degrees : bool
        Whether the angles are degrees (else radians).
    frame_lines : tuple of int
        1-based line of every frame's number (empty when not known).
    """

    path: Path
    frame_numbers: NDArray[np.int64]
    values: dict[str, FloatArray]
    degrees: bool
    frame_lines: tuple[int, ...] = ()

    @property
    def n_frames(self) -> int:
        return int(self.frame_numbers.shape[0])


@dataclass(frozen=True, eq=False)
class AsfPose:
    """Result of :func:`asf_forward_kinematics`.

    Attributes
    ----------
    bone_names : tuple of str
        Bone order of the arrays (the skeleton's ``bones`` order).
    root_m : (F, 3) float64
        Root position, metres.
    root_rotation : (F, 3, 3) float64
        Global rotation of the root.
    starts_m, ends_m : (F, B, 3) float64
        Start and end point of every bone, metres.
    rotations : (F, B, 3, 3) float64
        Global rotation ``G`` of every bone.
    """

    bone_names: tuple[str, ...]
    root_m: FloatArray
    root_rotation: FloatArray
    starts_m: FloatArray
    ends_m: FloatArray
    rotations: FloatArray

    def end(self, bone: str) -> FloatArray:
        """End point of ``bone`` (F, 3), metres."""
        return self.ends_m[:, self.bone_names.index(bone)]

    def start(self, bone: str) -> FloatArray:
        """Start point of ``bone`` (F, 3), metres (``"root"``: the root position)."""
        if bone == "root":
            return self.root_m
        return self.starts_m[:, self.bone_names.index(bone)]


# --------------------------------------------------------------------------- parsing
def _first_bad_value(
    path: Path,
    bone: str,
    rows: list[list[str]],
    where: list[int],
    labels: list[int],
    frames: list[int],
) -> MocapFormatError | None:
    """The error of the first bad value of one bone, or None (slow, exact)."""
    try:
        check_values(
            None,
            rows,
            [w + 1 for w in where],
            path,
            f"bone {bone!r}",
            [labels[f] for f in frames],
            max_abs=None,
        )
    except MocapFormatError as exc:
        return exc
    return None


def _values_ok(arr: NDArray[np.float64], rows: list[list[str]]) -> bool:
    return bool(np.isfinite(arr).all() and all(is_plain_number(t) for row in rows for t in row))


#: Largest AMC frame number.
MAX_FRAME_NUMBER = 10**9


def read_amc(path: str | Path, skeleton: AsfSkeleton) -> AmcMotion:
    """Parse an AMC motion file against its ASF skeleton.

    Parameters
    ----------
    path : str or Path
        The AMC file (CRLF or LF line endings).
    skeleton : AsfSkeleton
        The skeleton the motion belongs to (see :func:`posetrack.mocap.asf.read_asf`).

    Returns
    -------
    AmcMotion

    Raises
    ------
    MocapFormatError
        With file, 1-based line and frame: a bone the ASF does not define, a bone without
        dof given values, a wrong number of values on a line (also when the AMC was
        written for another skeleton), a non-number, NaN or infinity, a frame lacking a
        bone (also a file cut mid-frame), a bone twice in a frame, frame numbers that do
        not increase, or no frames at all.
    """
    p = Path(path)
    lines = read_lines(p)
    n = len(lines)

    ndof: dict[str, int] = {"root": len(skeleton.root.order)}
    for b in skeleton.bones:
        if b.dof:
            ndof[b.name] = len(b.dof)
    no_dof = {b.name for b in skeleton.bones if not b.dof}
    expected = len(ndof)

    # header
    degrees: bool | None = None
    i = 0
    while i < n:
        toks = lines[i].split()
        if not toks or toks[0].startswith("#"):
            i += 1
            continue
        if toks[0].startswith(":"):
            kw = toks[0].upper()
            if kw == ":DEGREES":
                degrees = True
            elif kw == ":RADIANS":
                degrees = False
            i += 1
            continue
        break
    if degrees is None:
        degrees = skeleton.units.angle == "deg"
    last_line = n
    while last_line > 0 and not lines[last_line - 1].strip():
        last_line -= 1

    def err(msg: str, idx: int, frame: int | None) -> MocapFormatError:
        if idx + 1 >= last_line:
            msg += " (the file ends here: truncated?)"
        return MocapFormatError(p, msg, line=idx + 1, frame=frame)

    vals: dict[str, list[list[str]]] = {b: [] for b in ndof}
    where: dict[str, list[int]] = {b: [] for b in ndof}
    frame_of: dict[str, list[int]] = {b: [] for b in ndof}
    seen: dict[str, int] = dict.fromkeys(ndof, -1)
    labels: list[int] = []
    label_lines: list[int] = []
    fidx = -1
    count = 0

    def missing_error(f: int) -> MocapFormatError:
        lacking = [b for b in ndof if seen[b] != f]
        msg = f"frame {labels[f]} lacks bone(s) {', '.join(lacking)} (they have dof in the ASF)"
        if f == len(labels) - 1 and label_lines[f] + 1 + count >= last_line:
            msg += " (the file ends inside this frame: truncated?)"
        return MocapFormatError(p, msg, line=label_lines[f] + 1, frame=labels[f])

    body_start = i
    for i in range(body_start, n):
        toks = lines[i].split()
        if not toks:
            continue
        head = toks[0]
        nd = ndof.get(head)
        if nd is not None:
            if fidx < 0:
                raise err(f"bone line {head!r} before the first frame number", i, None)
            if len(toks) != nd + 1:
                what = "values" if head == "root" else "dof"
                spec = skeleton.root.order if head == "root" else skeleton.bone(head).dof
                raise err(
                    f"bone {head!r} has {len(toks) - 1} values but the ASF gives it {nd} "
                    f"{what} ({' '.join(spec)})",
                    i,
                    labels[fidx],
                )
            if seen[head] == fidx:
                raise err(f"bone {head!r} appears twice in frame {labels[fidx]}", i, labels[fidx])
            seen[head] = fidx
            count += 1
            vals[head].append(toks[1:])
            where[head].append(i)
            frame_of[head].append(fidx)
            continue
        if len(toks) == 1 and head.isascii() and head.isdigit():
            if fidx >= 0 and count != expected:
                raise missing_error(fidx)
            label = int(head)
            if label > MAX_FRAME_NUMBER:
                raise err(f"frame number {head} is out of range (at most 1e9)", i, None)
            if labels and label <= labels[-1]:
                raise err(
                    f"frame number {label} after frame {labels[-1]} (frame numbers must increase)",
                    i,
                    label,
                )
            fidx += 1
            labels.append(label)
            label_lines.append(i)
            count = 0
            continue
        if head.startswith("#"):
            continue
        frame = labels[fidx] if fidx >= 0 else None
        if head in no_dof:
            raise err(f"bone {head!r} has no dof in the ASF but is given values", i, frame)
        try:
            float(head)
        except ValueError:
            pass
        else:
            raise err(
                "expected a frame number alone on its line or a bone name, got "
                f"{lines[i].strip()!r}",
                i,
                frame,
            )
        if head.startswith(":"):
            raise err(f"keyword {head!r} after the first frame", i, frame)
        raise err(f"unknown bone {head!r} (not in the ASF {skeleton.path.name})", i, frame)

    if fidx < 0:
        raise MocapFormatError(p, "no frames", line=max(last_line, 1))
    if count != expected:
        raise missing_error(fidx)

    values: dict[str, FloatArray] = {}
    bad: list[MocapFormatError] = []
    for bn in ndof:
        try:
            arr = np.array(vals[bn], dtype=np.float64).reshape(len(labels), ndof[bn])
        except ValueError:
            arr = None
        if arr is None or not _values_ok(arr, vals[bn]):
            e = _first_bad_value(p, bn, vals[bn], where[bn], labels, frame_of[bn])
            if e is None:  # pragma: no cover - numpy refused what float() accepts
                e = MocapFormatError(p, f"bad values for bone {bn!r}", line=where[bn][0] + 1)
            bad.append(e)
            continue
        values[bn] = arr
    if bad:
        raise min(bad, key=lambda e: e.line or 0)
    return AmcMotion(
        path=p,
        frame_numbers=np.array(labels, dtype=np.int64),
        values=values,
        degrees=degrees,
        frame_lines=tuple(i + 1 for i in label_lines),
    )


# --------------------------------------------------------------------------- kinematics
def asf_forward_kinematics(
    skeleton: AsfSkeleton,
    values: Mapping[str, NDArray[np.floating]],
    *,
    degrees: bool = True,
    rest_root: bool = False,
) -> AsfPose:
    """Bone positions of an ASF skeleton over all frames (vectorised over frames).

    Parameters
    ----------
    skeleton : AsfSkeleton
        The skeleton.
    values : mapping of str to (F, k) float
        Per bone, its dof values (columns in the bone's ``dof`` order), and for ``"root"``
        the root channels in ``:root order`` (translation in ASF length units).  A bone
        that is absent keeps its rest orientation; an absent root stays at the ASF root
        ``position`` and ``orientation``.  :attr:`AmcMotion.values` fits as it is.
    degrees : bool
        Whether the angles are degrees (else radians).
    rest_root : bool
        Put the root at the origin with the identity rotation, ignoring the ``"root"``
        values and the ASF root ``position`` and ``orientation``.

    Returns
    -------
    AsfPose
        Positions in metres.

    Raises
    ------
    ValueError
        ``values`` hold arrays of different frame counts or of the wrong width.
    """
    counts = {np.asarray(v).shape[0] for v in values.values()}
    if len(counts) > 1:
        raise ValueError(f"values have different frame counts: {sorted(counts)}")
    f = counts.pop() if counts else 1
    scale = np.pi / 180.0 if degrees else 1.0
    root = skeleton.root

    # root
    root_pos = np.broadcast_to(root.position_m, (f, 3)).copy()
    rot_root = np.broadcast_to(
        euler_rotation(np.deg2rad(root.orientation_deg), root.axis_order), (f, 3, 3)
    ).copy()
    if rest_root:
        root_pos[:] = 0.0
        rot_root[:] = np.eye(3)
    elif "root" in values:
        rv = np.asarray(values["root"], dtype=np.float64)
        if rv.shape != (f, len(root.order)):
            raise ValueError(
                f"root values must have shape ({f}, {len(root.order)}), got {rv.shape}"
            )
        rot_axes: list[str] = []
        rot_cols: list[int] = []
        for k, ch in enumerate(root.order):
            if ch[0] == "T":
                root_pos[:, "XYZ".index(ch[1])] = rv[:, k] * skeleton.m_per_unit
            else:
                rot_axes.append(ch[1])
                rot_cols.append(k)
        if rot_axes:
            rot_root = rot_root @ euler_rotation(rv[:, rot_cols] * scale, rot_axes)

    names = skeleton.bone_names
    nb = len(names)
    index = {nm: k for k, nm in enumerate(names)}
    starts = np.empty((f, nb, 3))
    ends = np.empty((f, nb, 3))
    rots = np.empty((f, nb, 3, 3))
    for k, bone in enumerate(skeleton.bones):
        parent = skeleton.parents[bone.name]
        if parent == "root":
            g_par = rot_root
            start = root_pos
        else:
            j = index[parent]
            g_par = rots[:, j]
            start = ends[:, j]
        v = values.get(bone.name)
        if bone.dof and v is not None:
            a = np.asarray(v, dtype=np.float64)
            if a.shape != (f, len(bone.dof)):
                raise ValueError(
                    f"values of bone {bone.name!r} must have shape ({f}, {len(bone.dof)}), "
                    f"got {a.shape}"
                )
            c = bone.axis_matrix()
            m = euler_rotation(a * scale, [d[1] for d in bone.dof])
            g = g_par @ (c @ m @ c.T)
        else:
            g = g_par
        rots[:, k] = g
        starts[:, k] = start
        ends[:, k] = start + g @ bone.offset_m
    return AsfPose(
        bone_names=names,
        root_m=root_pos,
        root_rotation=rot_root,
        starts_m=starts,
        ends_m=ends,
        rotations=rots,
    )


def asf_rest_pose(skeleton: AsfSkeleton) -> AsfPose:
    """The rest pose: all angles zero, root at the origin with no rotation.

    Parameters
    ----------
    skeleton : AsfSkeleton

    Returns
    -------
    AsfPose
        One frame (F = 1), metres.  The ASF root ``position`` and ``orientation`` are not
        applied.
    """
    return asf_forward_kinematics(skeleton, {}, rest_root=True)
