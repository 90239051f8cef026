"""Writing motions on posetrack's chain as BVH (the ``bvh-posetrack`` flavour).

BVH rotates a joint's children by the joint's own rotation; posetrack rotates each
segment by a rotation of its own, and two joints (pelvis, neck) start several segments
with different rotations.  The writer therefore gives every segment that starts at such a
joint a zero-offset *pivot* joint named ``<parent>_<child>_pivot`` that carries the
segment's rotation; every other joint carries the rotation of its single child segment.
The result is an ordinary BVH file that any viewer plays, and that posetrack reads back
through the ``bvh-posetrack`` joint map (every posetrack joint is the BVH joint of the
same name; the end effectors are End Sites).

Channel orders: root ``Xposition Yposition Zposition Yrotation Xrotation Zrotation``
(``R = Ry Rx Rz``, posetrack's root convention); other joints ``Zrotation Xrotation
Yrotation`` (``R = Rz Rx Ry``).  Degrees; lengths in centimetres (``units_m = 0.01``,
:data:`BVH_UNITS_M`, what the ``bvh-posetrack`` joint map reads) unless ``units_m`` says
otherwise (``1.0``: metres; read such a file back with ``read_source(path, units_m=1.0)``).
Positions are written to 1e-7 m (1e-5 cm), angles to 1e-5 degrees.

Lengths and positions are taken as they are: the frame of θ's root translation (Y up
for posetrack's motions) is the BVH file's frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from posetrack.body.skeleton import (
    JOINT_NAMES,
    PARENTS,
    Skeleton,
    group_of_joint,
    group_rotation,
)
from posetrack.io.atomic import write_text_atomic

FloatArray = NDArray[np.float64]

__all__ = ["BVH_UNITS_M", "bvh_text", "write_bvh"]

BVH_UNITS_M = 0.01  # centimetres


@dataclass(frozen=True)
class _Node:
    name: str
    offset_m: tuple[float, float, float]
    segment: int | None  # the posetrack segment whose local rotation this joint carries
    children: tuple[_Node, ...]
    end_site_m: tuple[float, float, float] | None = None


def _children(j: int) -> list[int]:
    return [c for c in range(1, len(PARENTS)) if PARENTS[c] == j]


def _build(j: int, skel: Skeleton, offset: FloatArray) -> _Node:
    """The BVH node of posetrack joint ``j`` at ``offset`` from its BVH parent."""
    kids = _children(j)
    off = skel.offsets_m
    if not kids:
        raise AssertionError("leaves are End Sites of their parent")
    if len(kids) == 1:
        c = kids[0]
        sub = _segment_children(c, skel)
        return _Node(JOINT_NAMES[j], _t(offset), c, sub, _end(c, off))
    nodes: list[_Node] = []
    for c in kids:
        if group_of_joint(c) is None:  # a rigid segment (the hips): no pivot needed
            nodes.append(_build(c, skel, off[c]))
        else:
            nodes.append(
                _Node(
                    f"{JOINT_NAMES[j]}_{JOINT_NAMES[c]}_pivot",
                    (0.0, 0.0, 0.0),
                    c,
                    _segment_children(c, skel),
                    _end(c, off),
                )
            )
    return _Node(JOINT_NAMES[j], _t(offset), None, tuple(nodes))


def _segment_children(c: int, skel: Skeleton) -> tuple[_Node, ...]:
    """Nodes below a joint that carries segment ``c``: joint ``c`` itself unless a leaf."""
    if not _children(c):
        return ()
    return (_build(c, skel, skel.offsets_m[c]),)


def _end(c: int, off: FloatArray) -> tuple[float, float, float] | None:
    return _t(off[c]) if not _children(c) else None


def _t(v: FloatArray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _flatten(node: _Node) -> list[_Node]:
    out = [node]
    for c in node.children:
        out.extend(_flatten(c))
    return out


#: Below this ``cos(x)`` the Z-X-Y angles are in gimbal lock (``x = ±90°``, where only
#: ``z ± y`` is defined): :func:`_zxy_deg` then sets ``y = 0``.
_GIMBAL_COS = 1e-9


def _zxy_deg(r: FloatArray) -> FloatArray:
    """Angles (z, x, y) in degrees with ``r = Rz(z) Rx(x) Ry(y)``, shape (F, 3).

    In gimbal lock (``x = ±90°``) the rotation fixes only ``z ± y``; there ``y = 0`` and
    ``z`` is read from the first column (``r[:, 0, 0] = cos z``, ``r[:, 1, 0] = sin z``).
    """
    x = np.arcsin(np.clip(r[:, 2, 1], -1.0, 1.0))
    z = np.arctan2(-r[:, 0, 1], r[:, 1, 1])
    y = np.arctan2(-r[:, 2, 0], r[:, 2, 2])
    lock = np.hypot(r[:, 2, 0], r[:, 2, 2]) < _GIMBAL_COS
    if lock.any():
        z = np.where(lock, np.arctan2(r[:, 1, 0], r[:, 0, 0]), z)
        y = np.where(lock, 0.0, y)
    out: FloatArray = np.rad2deg(np.stack([z, x, y], axis=-1))
    return out


def _decimals(units_m: float, at_cm: int) -> int:
    """Decimals that resolve what ``at_cm`` decimals of centimetres do, in ``units_m``."""
    return at_cm + max(0, round(math.log10(units_m / BVH_UNITS_M)))


def bvh_text(
    theta: NDArray[np.floating],
    skeleton: Skeleton,
    fps: float,
    *,
    units_m: float = BVH_UNITS_M,
) -> str:
    """The BVH text of a motion.

    Parameters
    ----------
    theta : (F, N_DOF) float
        Poses (root translation in metres, angles in radians).
    skeleton : Skeleton
        Bone lengths (written as OFFSETs).
    fps : float
        Frame rate (``Frame Time`` is ``1 / fps`` seconds).
    units_m : float
        Metres per length unit of the file: 0.01 (centimetres, the default) or 1.0
        (metres); the OFFSETs and the root's position channels are in this unit.

    Returns
    -------
    str
        The file's text, ending with a newline.

    Examples
    --------
    >>> from posetrack.body.skeleton import N_DOF, default_skeleton
    >>> text = bvh_text(np.zeros((2, N_DOF)), default_skeleton(), 30.0, units_m=1.0)
    >>> text.splitlines()[11]  # the spine, 0.225 m above the pelvis
    '      OFFSET 0.00000000 0.22500000 0.00000000'
    """
    if not (math.isfinite(units_m) and units_m > 0):
        raise ValueError(f"units_m must be a positive number, got {units_m}")
    th = np.asarray(theta, dtype=np.float64)
    dec_off, dec_pos = _decimals(units_m, 6), _decimals(units_m, 5)
    root = _build(0, skeleton, np.zeros(3))
    nodes = _flatten(root)
    lines = ["HIERARCHY"]

    def emit(node: _Node, depth: int) -> None:
        ind = "  " * depth
        kw = "ROOT" if depth == 0 else "JOINT"
        lines.append(f"{ind}{kw} {node.name}")
        lines.append(f"{ind}{{")
        o = np.asarray(node.offset_m) / units_m
        lines.append(f"{ind}  OFFSET {o[0]:.{dec_off}f} {o[1]:.{dec_off}f} {o[2]:.{dec_off}f}")
        if depth == 0:
            lines.append(
                f"{ind}  CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation"
            )
        else:
            lines.append(f"{ind}  CHANNELS 3 Zrotation Xrotation Yrotation")
        for c in node.children:
            emit(c, depth + 1)
        if node.end_site_m is not None:
            e = np.asarray(node.end_site_m) / units_m
            lines.append(f"{ind}  End Site")
            lines.append(f"{ind}  {{")
            lines.append(
                f"{ind}    OFFSET {e[0]:.{dec_off}f} {e[1]:.{dec_off}f} {e[2]:.{dec_off}f}"
            )
            lines.append(f"{ind}  }}")
        lines.append(f"{ind}}}")

    emit(root, 0)
    f = th.shape[0]
    cols: list[FloatArray] = [np.rad2deg(th[:, 3:6])]
    for node in nodes[1:]:
        if node.segment is None:
            cols.append(np.zeros((f, 3)))
        else:
            grp = group_of_joint(node.segment)
            if grp is None:
                cols.append(np.zeros((f, 3)))
            else:
                cols.append(_zxy_deg(group_rotation(th, grp)))
    pos = th[:, 0:3] / units_m
    rot = np.concatenate(cols, axis=1)
    lines.append("MOTION")
    lines.append(f"Frames: {f}")
    lines.append(f"Frame Time: {1.0 / fps:.8f}")
    for p, row in zip(pos, rot, strict=True):
        lines.append(" ".join([*(f"{v:.{dec_pos}f}" for v in p), *(f"{v:.5f}" for v in row)]))
    return "\n".join(lines) + "\n"


def write_bvh(
    path: str | Path,
    theta: NDArray[np.floating],
    skeleton: Skeleton,
    fps: float,
    *,
    units_m: float = BVH_UNITS_M,
) -> None:
    """Write a motion as BVH, atomically (see :func:`bvh_text`)."""
    write_text_atomic(path, bvh_text(theta, skeleton, fps, units_m=units_m))
