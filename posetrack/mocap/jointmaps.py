"""Named joint maps: how each source skeleton's points give posetrack's 20 joints.

A *source point* is either the position of a source joint (``kind="joint"``: a BVH
``JOINT``/``ROOT``, or the start of an ASF bone) or the end of one (``kind="end"``: the
end of an ASF bone, or the ``End Site`` of a BVH joint).  Each of the 20 posetrack joints
(:data:`posetrack.body.skeleton.JOINT_NAMES`) is the mean of one or more source points.

Flavours
--------
``cmu-asf``
    CMU ASF/AMC.  pelvis = mean of the ends of ``lhipjoint`` and ``rhipjoint``; spine =
    end of ``lowerback``; neck = end of ``thorax``; head = end of ``head``; shoulder,
    elbow, wrist, hand = ends of ``lclavicle``, ``lhumerus``, ``lwrist``, ``lfingers``;
    hip, knee, ankle, foot = ends of ``lhipjoint``, ``lfemur``, ``ltibia``, ``ltoes``
    (right side likewise).  Units: the ASF ``:units``.
``bvh-cmu-motionbuilder``
    cgspeed's "MotionBuilder-friendly" BVH (root ``Hips``).  A BVH joint sits where the
    ASF bone of the same role starts, so the same anatomical points are: pelvis = mean of
    ``LeftUpLeg``, ``RightUpLeg``; spine = ``Spine``; neck = ``Neck``; head = End Site of
    ``Head``; ``LeftArm``, ``LeftForeArm``, ``LeftFingerBase``, End Site of ``LFingers``;
    ``LeftUpLeg``, ``LeftLeg``, ``LeftFoot``, End Site of ``LeftToeBase``.  Units: ASF
    units, 0.0254 / 0.45 = 0.056444 m.  Frame 1 is an added T-pose.  Note: this
    conversion gives the ASF ``thorax`` and ``lwrist``/``rwrist`` bones zero length
    (``Neck`` and ``LeftFingerBase`` have a zero ``OFFSET``), so its neck, head and arm
    joints do not coincide with those of the AMC it was made from (see
    ``datasets/MOCAP.md``).
``bvh-asf-names``
    IMUSim's converter (root ``root``, joints named like ASF bones, ``lhipjoint`` and
    ``rhipjoint`` folded into the root).  Same points as ``cmu-asf``: the end of bone *b*
    is the position of *b*'s child joint (pelvis = mean of ``lfemur``, ``rfemur``; spine
    = ``upperback``; neck = ``lowerneck``; head = End Site of ``head``; ``lhumerus``,
    ``lradius``, ``lhand``, End Site of ``lfingers``; ``lfemur``, ``ltibia``, ``lfoot``,
    End Site of ``ltoes``).  Units: centimetres.
``bvh-daz``
    cgspeed's "Daz-friendly" BVH (root ``hip``).  pelvis = mean of ``lThigh``,
    ``rThigh``; spine = ``chest``; neck = ``neck``; head = mean of ``leftEye``,
    ``rightEye``; ``lShldr``, ``lForeArm``, ``lHand``, End Site of ``lMid2`` (the
    deepest middle-finger joint); ``lThigh``, ``lShin``, ``lFoot``, End Site of
    ``lFoot``.  Units: centimetres.  Frame 1 is an added T-pose.

``bvh-posetrack``
    BVH files written by posetrack itself (:mod:`posetrack.mocap.bvh_write`; root
    ``pelvis``): every posetrack joint is the BVH joint of the same name, except the end
    effectors, which are End Sites: the hands and feet of ``left_wrist`` /
    ``left_ankle`` (and right), the head of the zero-offset ``neck_head_pivot``.  The
    writer's other ``<parent>_<child>_pivot`` joints are known names.  Units:
    centimetres.  No T-pose frame.

A file's joint names must all be known to its flavour and must include every joint
the map uses; anything else is a :class:`~posetrack.errors.SkeletonMapError`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from posetrack.body.skeleton import JOINT_NAMES, N_JOINTS
from posetrack.errors import SkeletonMapError

FloatArray = NDArray[np.float64]

__all__ = [
    "FLAVOURS",
    "JointMap",
    "SourcePoint",
    "check_asf_bones",
    "check_bvh_joints",
    "detect_bvh_flavour",
]

PointKind = Literal["joint", "end"]


@dataclass(frozen=True)
class SourcePoint:
    """A point of a source skeleton.

    Attributes
    ----------
    name : str
        Source joint (BVH) or bone (ASF) name.
    kind : {"joint", "end"}
        ``"joint"``: the BVH joint's position / the ASF bone's start; ``"end"``: the ASF
        bone's end / the BVH joint's End Site.
    """

    name: str
    kind: PointKind = "joint"

    def __str__(self) -> str:
        return f"end of {self.name}" if self.kind == "end" else self.name


@dataclass(frozen=True)
class JointMap:
    """How one flavour of source skeleton maps onto the 20 posetrack joints.

    Attributes
    ----------
    flavour : str
        Name of the flavour (``"cmu-asf"`` ...).
    source_format : {"asf", "bvh"}
        File format the flavour belongs to.
    points : tuple of 20 tuples of SourcePoint
        Per posetrack joint (``JOINT_NAMES`` order), the source points it is the mean of.
    known : frozenset of str
        Every joint (bone) name a file of this flavour may contain.
    units_m : float or None
        Metres per file length unit; ``None``: from the ASF ``:units``.
    leading_tpose : bool
        The converter adds a T-pose as frame 1 (dropped when the frame looks like one).
    root : str
        Name of the root joint.
    """

    flavour: str
    source_format: Literal["asf", "bvh"]
    points: tuple[tuple[SourcePoint, ...], ...]
    known: frozenset[str]
    units_m: float | None
    leading_tpose: bool
    root: str

    def __post_init__(self) -> None:
        if len(self.points) != N_JOINTS or any(not p for p in self.points):
            raise ValueError(f"joint map {self.flavour}: need 1+ points for each of 20 joints")

    @property
    def required(self) -> frozenset[str]:
        """Source names the map uses."""
        return frozenset(p.name for pts in self.points for p in pts)

    def uses(self, name: str) -> str:
        """The posetrack joints that use source name ``name`` (for messages)."""
        return ", ".join(
            JOINT_NAMES[j] for j, pts in enumerate(self.points) if any(p.name == name for p in pts)
        )

    def apply(self, lookup: Callable[[SourcePoint], FloatArray]) -> FloatArray:
        """The 20 posetrack joints from source point positions.

        Parameters
        ----------
        lookup : callable
            ``lookup(point)`` returns the point's positions, (F, 3) metres.

        Returns
        -------
        (F, 20, 3) float64
            Each joint is the mean of its source points.
        """
        cols = []
        for pts in self.points:
            acc = lookup(pts[0]).astype(np.float64, copy=True)
            for p in pts[1:]:
                acc += lookup(p)
            cols.append(acc / len(pts))
        out: FloatArray = np.stack(cols, axis=1)
        return out


def _j(name: str) -> SourcePoint:
    return SourcePoint(name, "joint")


def _e(name: str) -> SourcePoint:
    return SourcePoint(name, "end")


def _points(spec: Mapping[str, tuple[SourcePoint, ...]]) -> tuple[tuple[SourcePoint, ...], ...]:
    missing = set(JOINT_NAMES) - set(spec)
    if missing:
        raise ValueError(f"joint map misses {sorted(missing)}")
    return tuple(spec[n] for n in JOINT_NAMES)


def _sided(
    center: Mapping[str, tuple[SourcePoint, ...]],
    side: Callable[[str], Mapping[str, tuple[SourcePoint, ...]]],
) -> tuple[tuple[SourcePoint, ...], ...]:
    spec = dict(center)
    for s in ("left", "right"):
        spec.update({f"{s}_{k}": v for k, v in side(s).items()})
    return _points(spec)


CMU_ASF_BONES: tuple[str, ...] = (
    "lhipjoint", "lfemur", "ltibia", "lfoot", "ltoes",
    "rhipjoint", "rfemur", "rtibia", "rfoot", "rtoes",
    "lowerback", "upperback", "thorax", "lowerneck", "upperneck", "head",
    "lclavicle", "lhumerus", "lradius", "lwrist", "lhand", "lfingers", "lthumb",
    "rclavicle", "rhumerus", "rradius", "rwrist", "rhand", "rfingers", "rthumb",
)  # fmt: skip


def _asf_side(s: str) -> dict[str, tuple[SourcePoint, ...]]:
    c = s[0]
    return {
        "shoulder": (_e(f"{c}clavicle"),),
        "elbow": (_e(f"{c}humerus"),),
        "wrist": (_e(f"{c}wrist"),),
        "hand": (_e(f"{c}fingers"),),
        "hip": (_e(f"{c}hipjoint"),),
        "knee": (_e(f"{c}femur"),),
        "ankle": (_e(f"{c}tibia"),),
        "foot": (_e(f"{c}toes"),),
    }


_CMU_ASF = JointMap(
    flavour="cmu-asf",
    source_format="asf",
    points=_sided(
        {
            "pelvis": (_e("lhipjoint"), _e("rhipjoint")),
            "spine": (_e("lowerback"),),
            "neck": (_e("thorax"),),
            "head": (_e("head"),),
        },
        _asf_side,
    ),
    known=frozenset(CMU_ASF_BONES),
    units_m=None,
    leading_tpose=False,
    root="root",
)


def _mb_side(s: str) -> dict[str, tuple[SourcePoint, ...]]:
    w = s.capitalize()
    c = w[0]
    return {
        "shoulder": (_j(f"{w}Arm"),),
        "elbow": (_j(f"{w}ForeArm"),),
        "wrist": (_j(f"{w}FingerBase"),),
        "hand": (_e(f"{c}Fingers"),),
        "hip": (_j(f"{w}UpLeg"),),
        "knee": (_j(f"{w}Leg"),),
        "ankle": (_j(f"{w}Foot"),),
        "foot": (_e(f"{w}ToeBase"),),
    }


_MB_NAMES = frozenset(
    {"Hips", "LowerBack", "Spine", "Spine1", "Neck", "Neck1", "Head"}
    | {
        n
        for w, c in (("Left", "L"), ("Right", "R"))
        for n in (
            f"{c}HipJoint",
            f"{w}UpLeg",
            f"{w}Leg",
            f"{w}Foot",
            f"{w}ToeBase",
            f"{w}Shoulder",
            f"{w}Arm",
            f"{w}ForeArm",
            f"{w}Hand",
            f"{w}FingerBase",
            f"{c}Fingers",
            f"{c}Thumb",
        )
    }
)

_MOTIONBUILDER = JointMap(
    flavour="bvh-cmu-motionbuilder",
    source_format="bvh",
    points=_sided(
        {
            "pelvis": (_j("LeftUpLeg"), _j("RightUpLeg")),
            "spine": (_j("Spine"),),
            "neck": (_j("Neck"),),
            "head": (_e("Head"),),
        },
        _mb_side,
    ),
    known=_MB_NAMES,
    units_m=0.0254 / 0.45,
    leading_tpose=True,
    root="Hips",
)


def _an_side(s: str) -> dict[str, tuple[SourcePoint, ...]]:
    c = s[0]
    return {
        "shoulder": (_j(f"{c}humerus"),),
        "elbow": (_j(f"{c}radius"),),
        "wrist": (_j(f"{c}hand"),),
        "hand": (_e(f"{c}fingers"),),
        "hip": (_j(f"{c}femur"),),
        "knee": (_j(f"{c}tibia"),),
        "ankle": (_j(f"{c}foot"),),
        "foot": (_e(f"{c}toes"),),
    }


_ASF_NAMES = JointMap(
    flavour="bvh-asf-names",
    source_format="bvh",
    points=_sided(
        {
            "pelvis": (_j("lfemur"), _j("rfemur")),
            "spine": (_j("upperback"),),
            "neck": (_j("lowerneck"),),
            "head": (_e("head"),),
        },
        _an_side,
    ),
    known=frozenset({"root", *CMU_ASF_BONES}),
    units_m=0.01,
    leading_tpose=False,
    root="root",
)


def _daz_side(s: str) -> dict[str, tuple[SourcePoint, ...]]:
    c = s[0]
    return {
        "shoulder": (_j(f"{c}Shldr"),),
        "elbow": (_j(f"{c}ForeArm"),),
        "wrist": (_j(f"{c}Hand"),),
        "hand": (_e(f"{c}Mid2"),),
        "hip": (_j(f"{c}Thigh"),),
        "knee": (_j(f"{c}Shin"),),
        "ankle": (_j(f"{c}Foot"),),
        "foot": (_e(f"{c}Foot"),),
    }


_DAZ_NAMES = frozenset(
    {"hip", "abdomen", "chest", "neck", "head", "leftEye", "rightEye"}
    | {
        f"{c}{part}"
        for c in "lr"
        for part in (
            "Collar",
            "Shldr",
            "ForeArm",
            "Hand",
            "Thumb1",
            "Thumb2",
            "Index1",
            "Index2",
            "Mid1",
            "Mid2",
            "Ring1",
            "Ring2",
            "Pinky1",
            "Pinky2",
            "Buttock",
            "Thigh",
            "Shin",
            "Foot",
        )
    }
)

_DAZ = JointMap(
    flavour="bvh-daz",
    source_format="bvh",
    points=_sided(
        {
            "pelvis": (_j("lThigh"), _j("rThigh")),
            "spine": (_j("chest"),),
            "neck": (_j("neck"),),
            "head": (_j("leftEye"), _j("rightEye")),
        },
        _daz_side,
    ),
    known=_DAZ_NAMES,
    units_m=0.01,
    leading_tpose=True,
    root="hip",
)


def _pt_side(s: str) -> dict[str, tuple[SourcePoint, ...]]:
    return {
        "shoulder": (_j(f"{s}_shoulder"),),
        "elbow": (_j(f"{s}_elbow"),),
        "wrist": (_j(f"{s}_wrist"),),
        "hand": (_e(f"{s}_wrist"),),
        "hip": (_j(f"{s}_hip"),),
        "knee": (_j(f"{s}_knee"),),
        "ankle": (_j(f"{s}_ankle"),),
        "foot": (_e(f"{s}_ankle"),),
    }


#: Zero-offset joints that posetrack's own BVH writer puts where one joint starts several
#: rotating segments (``<parent>_<child>_pivot``).
POSETRACK_PIVOTS: tuple[str, ...] = (
    "pelvis_spine_pivot",
    "neck_head_pivot",
    "neck_left_shoulder_pivot",
    "neck_right_shoulder_pivot",
)

_POSETRACK = JointMap(
    flavour="bvh-posetrack",
    source_format="bvh",
    points=_sided(
        {
            "pelvis": (_j("pelvis"),),
            "spine": (_j("spine"),),
            "neck": (_j("neck"),),
            "head": (_e("neck_head_pivot"),),
        },
        _pt_side,
    ),
    known=frozenset(
        {"pelvis", "spine", "neck", *POSETRACK_PIVOTS}
        | {
            f"{s}_{p}"
            for s in ("left", "right")
            for p in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle")
        }
    ),
    units_m=0.01,
    leading_tpose=False,
    root="pelvis",
)

#: The joint maps by flavour name.
FLAVOURS: dict[str, JointMap] = {
    m.flavour: m for m in (_CMU_ASF, _MOTIONBUILDER, _ASF_NAMES, _DAZ, _POSETRACK)
}
#: The BVH flavours, in the order :func:`detect_bvh_flavour` tries them.
BVH_FLAVOURS: tuple[JointMap, ...] = (_MOTIONBUILDER, _ASF_NAMES, _DAZ, _POSETRACK)


def _check(
    jmap: JointMap,
    names: Iterable[str],
    path: str | Path,
    lines: Mapping[str, int],
    what: str,
) -> None:
    present = set(names)
    unknown = [n for n in names if n not in jmap.known and n != jmap.root]
    if unknown:
        n = unknown[0]
        raise SkeletonMapError(
            path,
            f"unknown {what} {n!r} for flavour {jmap.flavour} (a different skeleton?)",
            line=lines.get(n),
        )
    missing = sorted(jmap.required - present)
    if missing:
        n = missing[0]
        more = f" (also missing: {', '.join(missing[1:])})" if len(missing) > 1 else ""
        raise SkeletonMapError(
            path,
            f"{what} {n!r} is missing; flavour {jmap.flavour} needs it for {jmap.uses(n)}" + more,
        )


def check_asf_bones(
    jmap: JointMap, bones: Iterable[str], path: str | Path, lines: Mapping[str, int]
) -> None:
    """Check that an ASF's bones fit a joint map.

    Parameters
    ----------
    jmap : JointMap
        The ``cmu-asf`` map.
    bones : iterable of str
        The ASF's bone names.
    path : str or Path
        The ASF, for messages.
    lines : mapping of str to int
        1-based line of each bone's definition, for messages.

    Raises
    ------
    SkeletonMapError
        A bone the flavour does not know, or a bone the map needs is missing.
    """
    _check(jmap, list(bones), path, lines, "bone")


def check_bvh_joints(
    jmap: JointMap,
    joints: Iterable[str],
    end_sites: Mapping[str, int],
    path: str | Path,
    lines: Mapping[str, int],
) -> None:
    """Check that a BVH's joints fit a joint map.

    Parameters
    ----------
    jmap : JointMap
        A BVH flavour's map.
    joints : iterable of str
        The BVH's joint names.
    end_sites : mapping of str to int
        Number of End Sites of each joint.
    path : str or Path
        The BVH, for messages.
    lines : mapping of str to int
        1-based line of each joint, for messages.

    Raises
    ------
    SkeletonMapError
        An unknown joint, a missing joint, or a joint whose End Site the map needs but
        that has none (or several).
    """
    _check(jmap, list(joints), path, lines, "joint")
    for j, pts in enumerate(jmap.points):
        for p in pts:
            if p.kind == "end" and end_sites.get(p.name, 0) != 1:
                raise SkeletonMapError(
                    path,
                    f"joint {p.name!r} has {end_sites.get(p.name, 0)} End Sites; flavour "
                    f"{jmap.flavour} needs exactly one for {JOINT_NAMES[j]}",
                    line=lines.get(p.name),
                )


def detect_bvh_flavour(joints: Iterable[str], path: str | Path) -> JointMap:
    """The BVH flavour whose joint names a file's joints match best.

    Parameters
    ----------
    joints : iterable of str
        The BVH's joint names (root first).
    path : str or Path
        The BVH, for messages.

    Returns
    -------
    JointMap
        The flavour that has the largest share of its mapped joints in the file, if that
        share is at least half (the caller then checks the names with
        :func:`check_bvh_joints`).

    Raises
    ------
    SkeletonMapError
        No flavour matches; the message lists the names each flavour expects.
    """
    names = list(joints)
    present = set(names)
    best: JointMap | None = None
    best_score = 0.0
    for m in BVH_FLAVOURS:
        score = len(m.required & present) / len(m.required)
        if score > best_score:
            best, best_score = m, score
    if best is None or best_score < 0.5:
        expected = "; ".join(
            f"{m.flavour} (root {m.root}: {', '.join(sorted(m.required))})" for m in BVH_FLAVOURS
        )
        root = names[0] if names else "none"
        raise SkeletonMapError(
            path,
            f"the joint names (root {root!r}) match no known BVH flavour; expected one of: "
            + expected,
        )
    return best
