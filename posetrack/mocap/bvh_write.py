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
Yrotation`` (``R = Rz Rx Ry``).  Degrees; lengths in centimetres (``units_m = 0.01``).
"""

from __future__ import annotations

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


def _zxy_deg(r: FloatArray) -> FloatArray:
    """Angles (z, x, y) in degrees with ``r = Rz(z) Rx(x) Ry(y)``, shape (F, 3)."""
    x = np.arcsin(np.clip(r[:, 2, 1], -1.0, 1.0))
    z = np.arctan2(-r[:, 0, 1], r[:, 1, 1])
    y = np.arctan2(-r[:, 2, 0], r[:, 2, 2])
    out: FloatArray = np.rad2deg(np.stack([z, x, y], axis=-1))
    return out


def bvh_text(theta: NDArray[np.floating], skeleton: Skeleton, fps: float) -> str:
    """The BVH text of a motion.

    Parameters
    ----------
    theta : (F, N_DOF) float
        Poses.
    skeleton : Skeleton
        Bone lengths (written as OFFSETs, centimetres).
    fps : float
        Frame rate.
    """
    th = np.asarray(theta, dtype=np.float64)
    root = _build(0, skeleton, np.zeros(3))
    nodes = _flatten(root)
    lines = ["HIERARCHY"]

    def emit(node: _Node, depth: int) -> None:
        ind = "  " * depth
        kw = "ROOT" if depth == 0 else "JOINT"
        lines.append(f"{ind}{kw} {node.name}")
        lines.append(f"{ind}{{")
        o = np.asarray(node.offset_m) / BVH_UNITS_M
        lines.append(f"{ind}  OFFSET {o[0]:.6f} {o[1]:.6f} {o[2]:.6f}")
        if depth == 0:
            lines.append(
                f"{ind}  CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation"
            )
        else:
            lines.append(f"{ind}  CHANNELS 3 Zrotation Xrotation Yrotation")
        for c in node.children:
            emit(c, depth + 1)
        if node.end_site_m is not None:
            e = np.asarray(node.end_site_m) / BVH_UNITS_M
            lines.append(f"{ind}  End Site")
            lines.append(f"{ind}  {{")
            lines.append(f"{ind}    OFFSET {e[0]:.6f} {e[1]:.6f} {e[2]:.6f}")
            lines.append(f"{ind}  }}")
        lines.append(f"{ind}}}")

    emit(root, 0)
    f = th.shape[0]
    cols: list[FloatArray] = [th[:, 0:3] / BVH_UNITS_M, np.rad2deg(th[:, 3:6])]
    for node in nodes[1:]:
        if node.segment is None:
            cols.append(np.zeros((f, 3)))
        else:
            grp = group_of_joint(node.segment)
            if grp is None:
                cols.append(np.zeros((f, 3)))
            else:
                cols.append(_zxy_deg(group_rotation(th, grp)))
    data = np.concatenate(cols, axis=1)
    lines.append("MOTION")
    lines.append(f"Frames: {f}")
    lines.append(f"Frame Time: {1.0 / fps:.8f}")
    for row in data:
        lines.append(" ".join(f"{v:.5f}" for v in row))
    return "\n".join(lines) + "\n"


def write_bvh(
    path: str | Path, theta: NDArray[np.floating], skeleton: Skeleton, fps: float
) -> None:
    """Write a motion as BVH, atomically (see :func:`bvh_text`)."""
    write_text_atomic(path, bvh_text(theta, skeleton, fps))
