"""posetrack's 20-joint kinematic chain, the pose vector θ and forward kinematics.

Coordinate frame of the body model
----------------------------------
Metres, right-handed, **Y up**.  In the rest pose the body stands with its pelvis at the
origin, faces **+Z** and its left side is **+X** (the CMU convention).  The rest pose is a
T-pose: spine, neck and head straight up, arms straight out sideways (left arm along +X),
legs straight down, feet pointing forward and slightly down.

Joints
------
Twenty joints, each a point of the body (the order is :data:`JOINT_NAMES`):

======  ================  =======  ===============================================
index   name              parent   where it is
======  ================  =======  ===============================================
0       pelvis            --       midpoint of the two hip joints (root)
1       spine             pelvis   top of the lumbar spine
2       neck              spine    base of the neck (C7)
3       head              neck     top of the head
4       left_shoulder     neck     shoulder joint (head of the humerus)
5       left_elbow        l_sh.    elbow
6       left_wrist        l_elb.   wrist
7       left_hand         l_wr.    tip of the hand (fingers)
8-11    right_...         ...      as 4-7, right side
12      left_hip          pelvis   hip joint (head of the femur)
13      left_knee         l_hip    knee
14      left_ankle        l_knee   ankle
15      left_foot         l_ank.   tip of the toes
16-19   right_...         ...      as 12-15, right side
======  ================  =======  ===============================================

Segments and rotations
----------------------
Every non-root joint ``j`` ends a rigid segment that starts at its parent.  The segment
has a global rotation ``G_j = G_parent(j) @ R_j`` and ``p_j = p_parent(j) + G_j @ o_j``,
where ``o_j`` is the rest offset (canonical direction times bone length).  ``R_j`` is the
segment's local rotation, built from the DOF group of segment ``j`` (identity for the two
hip segments, which are part of the rigid pelvis).  The root has ``G_0`` and ``p_0``.  So
a joint's rotation is stored with the segment it moves: the upper arm's rotation about
the shoulder belongs to segment ``left_elbow``; the head and the two clavicles hang off
the neck with rotations of their own.

The pose vector θ (``D = 42`` values)
------------------------------------
============================  =====  ====================================================
slice                         count  meaning
============================  =====  ====================================================
``theta[0:3]``                3      root (pelvis) position, metres
``theta[3:6]``                3      root rotation: yaw about Y, pitch about X, roll about
                                     Z, radians; ``G_0 = Ry(yaw) @ Rx(pitch) @ Rz(roll)``.
                                     The yaw is the body's heading; the database removes
                                     only it.
then one group per segment    36     see :data:`DOF_GROUPS` (order, axes, limits)
============================  =====  ====================================================

Group kinds: ``axes`` groups are successive rotations about fixed local axes
(``R = R(a_1, q_1) @ R(a_2, q_2) ...``), used for hinges and the small 2- and 3-DOF joints;
``rotvec`` groups (shoulders and hips, which swing far) are a rotation vector (axis times
angle) so that they have no gimbal lock inside their range.  Limits are boxes per value.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from posetrack.body.rotations import axis_angle_matrix, rotvec_to_matrix, rotx, roty, rotz

FloatArray = NDArray[np.float64]

__all__ = [
    "DOF_GROUPS",
    "END_EFFECTORS",
    "JOINT_INDEX",
    "JOINT_NAMES",
    "N_DOF",
    "N_JOINTS",
    "PARENTS",
    "REST_DIRECTIONS",
    "BodyShape",
    "DofGroup",
    "Skeleton",
    "default_skeleton",
    "dof_names",
    "forward_kinematics",
    "group_of_joint",
    "group_rotation",
    "group_slice",
    "local_rotations",
    "root_angles",
    "root_rotation",
    "segment_transforms",
    "theta_limits",
]

JOINT_NAMES: tuple[str, ...] = (
    "pelvis",
    "spine",
    "neck",
    "head",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "left_hand",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "right_hand",
    "left_hip",
    "left_knee",
    "left_ankle",
    "left_foot",
    "right_hip",
    "right_knee",
    "right_ankle",
    "right_foot",
)
N_JOINTS = len(JOINT_NAMES)
JOINT_INDEX: dict[str, int] = {n: i for i, n in enumerate(JOINT_NAMES)}
PARENTS: tuple[int, ...] = (-1, 0, 1, 2, 2, 4, 5, 6, 2, 8, 9, 10, 0, 12, 13, 14, 0, 16, 17, 18)

#: The five end effectors of the paper (§2), in the order of the feature vector E⁵.
END_EFFECTORS: tuple[str, ...] = ("left_hand", "right_hand", "left_foot", "right_foot", "head")

_FOOT_DIR = np.array([0.0, -0.1, 1.0]) / np.linalg.norm([0.0, -0.1, 1.0])

#: Canonical rest direction of segment ``parent(j) -> j`` (unit vectors; row 0 unused).
REST_DIRECTIONS: FloatArray = np.array(
    [
        [0.0, 0.0, 0.0],  # pelvis (root)
        [0.0, 1.0, 0.0],  # spine
        [0.0, 1.0, 0.0],  # neck
        [0.0, 1.0, 0.0],  # head
        [1.0, 0.0, 0.0],  # left_shoulder (clavicle)
        [1.0, 0.0, 0.0],  # left_elbow (upper arm)
        [1.0, 0.0, 0.0],  # left_wrist (forearm)
        [1.0, 0.0, 0.0],  # left_hand
        [-1.0, 0.0, 0.0],  # right_shoulder
        [-1.0, 0.0, 0.0],  # right_elbow
        [-1.0, 0.0, 0.0],  # right_wrist
        [-1.0, 0.0, 0.0],  # right_hand
        [1.0, 0.0, 0.0],  # left_hip (half pelvis width)
        [0.0, -1.0, 0.0],  # left_knee (thigh)
        [0.0, -1.0, 0.0],  # left_ankle (shin)
        _FOOT_DIR,  # left_foot
        [-1.0, 0.0, 0.0],  # right_hip
        [0.0, -1.0, 0.0],  # right_knee
        [0.0, -1.0, 0.0],  # right_ankle
        _FOOT_DIR,  # right_foot
    ]
)

#: Bone lengths of the default model (metres, index = the joint that ends the segment):
#: an adult of about 1.72 m, close to the median of the CMU subjects.
DEFAULT_BONE_LENGTHS_M: FloatArray = np.array(
    [
        0.0,  # pelvis
        0.225,  # spine: hip centre -> top of lumbar spine
        0.235,  # neck: -> C7
        0.300,  # head: -> top of head
        0.190,  # left clavicle
        0.285,  # left upper arm
        0.280,  # left forearm
        0.120,  # left hand (wrist -> finger tips)
        0.190,
        0.285,
        0.280,
        0.120,
        0.085,  # left half pelvis width
        0.410,  # left thigh
        0.420,  # left shin
        0.195,  # left foot (ankle -> toe tip)
        0.085,
        0.410,
        0.420,
        0.195,
    ]
)

X = (1.0, 0.0, 0.0)
Y = (0.0, 1.0, 0.0)
Z = (0.0, 0.0, 1.0)
NX = (-1.0, 0.0, 0.0)
NY = (0.0, -1.0, 0.0)


@dataclass(frozen=True)
class DofGroup:
    """The degrees of freedom of one segment's local rotation.

    Attributes
    ----------
    name : str
        Name of the group (anatomical: ``left_knee_flexion`` ...).
    joint : int
        Index of the joint that ends the segment this group rotates.
    kind : {"axes", "rotvec"}
        ``axes``: successive rotations about ``axes`` (local frame); ``rotvec``: a rotation
        vector in the local frame (3 values).
    axes : tuple of (3,) tuples
        The local rotation axes of an ``axes`` group, in application order (outermost first).
    lower, upper : tuple of float
        Box limits per value, radians.
    value_names : tuple of str
        Name of each value, for tables and the documentation.
    """

    name: str
    joint: int
    kind: Literal["axes", "rotvec"]
    axes: tuple[tuple[float, float, float], ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    value_names: tuple[str, ...]

    @property
    def size(self) -> int:
        return 3 if self.kind == "rotvec" else len(self.axes)


def _deg(*v: float) -> tuple[float, ...]:
    return tuple(float(np.deg2rad(x)) for x in v)


def _arm(side: str, sign: float) -> list[DofGroup]:
    # left arm rest along +X, right along -X; ``sign`` mirrors axes so that the same
    # positive angle means the same anatomical motion on both sides.
    j = JOINT_INDEX
    s = side
    elbow_axis = (0.0, -sign, 0.0)  # flexion swings the forearm forward (+Z) from the T-pose
    return [
        DofGroup(
            f"{s}_clavicle",
            j[f"{s}_shoulder"],
            "axes",
            ((0.0, -sign, 0.0), (0.0, 0.0, sign)),
            _deg(-30, -25),
            _deg(30, 55),
            (f"{s}_clavicle_protraction", f"{s}_clavicle_elevation"),
        ),
        DofGroup(
            f"{s}_shoulder",
            j[f"{s}_elbow"],
            "rotvec",
            (),
            _deg(-180, -180, -180),
            _deg(180, 180, 180),
            (f"{s}_shoulder_rx", f"{s}_shoulder_ry", f"{s}_shoulder_rz"),
        ),
        DofGroup(
            f"{s}_elbow",
            j[f"{s}_wrist"],
            "axes",
            (elbow_axis,),
            _deg(-5),
            _deg(160),
            (f"{s}_elbow_flexion",),
        ),
        DofGroup(
            f"{s}_wrist",
            j[f"{s}_hand"],
            "axes",
            ((0.0, 0.0, sign), (0.0, -sign, 0.0)),
            _deg(-80, -50),
            _deg(80, 50),
            (f"{s}_wrist_flexion", f"{s}_wrist_deviation"),
        ),
    ]


def _leg(side: str, sign: float) -> list[DofGroup]:
    j = JOINT_INDEX
    s = side
    return [
        DofGroup(
            f"{s}_hip",
            j[f"{s}_knee"],
            "rotvec",
            (),
            _deg(-150, -90, -90),
            _deg(60, 90, 90),
            (f"{s}_hip_rx", f"{s}_hip_ry", f"{s}_hip_rz"),
        ),
        DofGroup(
            f"{s}_knee",
            j[f"{s}_ankle"],
            "axes",
            (X,),
            _deg(-10),
            _deg(160),
            (f"{s}_knee_flexion",),
        ),
        DofGroup(
            f"{s}_ankle",
            j[f"{s}_foot"],
            "axes",
            (X, (0.0, sign, 0.0)),
            _deg(-65, -45),
            _deg(65, 45),
            (f"{s}_ankle_flexion", f"{s}_ankle_rotation"),
        ),
    ]


#: The DOF groups after the root's six values, in θ order.
DOF_GROUPS: tuple[DofGroup, ...] = (
    DofGroup(
        "lower_spine",
        JOINT_INDEX["spine"],
        "axes",
        (X, Z, Y),
        _deg(-40, -35, -45),
        _deg(70, 35, 45),
        ("lower_spine_flexion", "lower_spine_lateral", "lower_spine_twist"),
    ),
    DofGroup(
        "upper_spine",
        JOINT_INDEX["neck"],
        "axes",
        (X, Z, Y),
        _deg(-40, -35, -45),
        _deg(60, 35, 45),
        ("upper_spine_flexion", "upper_spine_lateral", "upper_spine_twist"),
    ),
    DofGroup(
        "neck",
        JOINT_INDEX["head"],
        "axes",
        (X, Z),
        _deg(-50, -45),
        _deg(70, 45),
        ("neck_flexion", "neck_lateral"),
    ),
    *_arm("left", 1.0),
    *_arm("right", -1.0),
    *_leg("left", 1.0),
    *_leg("right", -1.0),
)

_ROOT_NAMES = ("root_x", "root_y", "root_z", "root_yaw", "root_pitch", "root_roll")


def _group_offsets() -> tuple[int, ...]:
    offs = []
    k = 6
    for g in DOF_GROUPS:
        offs.append(k)
        k += g.size
    return tuple(offs)


_GROUP_OFFSETS = _group_offsets()
N_DOF: int = 6 + sum(g.size for g in DOF_GROUPS)


def dof_names() -> tuple[str, ...]:
    """Names of the ``N_DOF`` values of θ, in order."""
    names: list[str] = list(_ROOT_NAMES)
    for g in DOF_GROUPS:
        names.extend(g.value_names)
    return tuple(names)


def theta_limits() -> tuple[FloatArray, FloatArray]:
    """Box limits of θ.

    Returns
    -------
    lower, upper : (N_DOF,) float64
        Root translation is unbounded (``±inf``); root yaw and roll are free (``±inf``),
        root pitch is within ``±pi/2``; the joint groups have their anatomical limits.
    """
    lo = [-np.inf] * 3 + [-np.inf, -np.pi / 2, -np.inf]
    hi = [np.inf] * 3 + [np.inf, np.pi / 2, np.inf]
    for g in DOF_GROUPS:
        lo.extend(g.lower)
        hi.extend(g.upper)
    return np.array(lo), np.array(hi)


def group_slice(group: DofGroup | str) -> slice:
    """The slice of θ that holds a DOF group (by object or name)."""
    name = group if isinstance(group, str) else group.name
    for g, off in zip(DOF_GROUPS, _GROUP_OFFSETS, strict=True):
        if g.name == name:
            return slice(off, off + g.size)
    raise KeyError(name)


@dataclass(frozen=True)
class BodyShape:
    """A body shape relative to the default model; the mesh topology never changes.

    Attributes
    ----------
    height_scale : float
        Scales every bone length (and, with it, the girths).
    girth_scale : float
        Scales every girth (cross-section radius) on top of ``height_scale``.
    arm_length : float
        Extra factor on clavicle, upper arm, forearm and hand lengths.
    leg_length : float
        Extra factor on thigh, shin and foot lengths.
    torso_length : float
        Extra factor on spine, neck and head segment lengths.
    """

    height_scale: float = 1.0
    girth_scale: float = 1.0
    arm_length: float = 1.0
    leg_length: float = 1.0
    torso_length: float = 1.0

    def __post_init__(self) -> None:
        for name in ("height_scale", "girth_scale", "arm_length", "leg_length", "torso_length"):
            v = getattr(self, name)
            if not (0.5 <= v <= 2.0):
                raise ValueError(f"BodyShape.{name} = {v} is outside [0.5, 2.0]")

    def bone_lengths_m(self, base_m: FloatArray | None = None) -> FloatArray:
        """Bone lengths of this shape, (20,) metres, from ``base_m`` (default model's)."""
        b = DEFAULT_BONE_LENGTHS_M if base_m is None else np.asarray(base_m, dtype=np.float64)
        f = np.full(N_JOINTS, float(self.height_scale))
        for name in ("spine", "neck", "head"):
            f[JOINT_INDEX[name]] *= self.torso_length
        for side in ("left", "right"):
            for part in ("shoulder", "elbow", "wrist", "hand"):
                f[JOINT_INDEX[f"{side}_{part}"]] *= self.arm_length
            for part in ("knee", "ankle", "foot"):
                f[JOINT_INDEX[f"{side}_{part}"]] *= self.leg_length
        out: FloatArray = b * f
        return out


@dataclass(frozen=True)
class Skeleton:
    """Bone lengths of one body; with :data:`REST_DIRECTIONS` they fix the rest pose.

    Attributes
    ----------
    bone_lengths_m : (20,) float64
        Length of segment ``parent(j) -> j`` in metres (entry 0 is unused, 0).
    shape : BodyShape
        The body shape these lengths came from (default shape for measured skeletons).
    """

    bone_lengths_m: FloatArray
    shape: BodyShape = field(default_factory=BodyShape)

    def __post_init__(self) -> None:
        b = np.asarray(self.bone_lengths_m, dtype=np.float64)
        if b.shape != (N_JOINTS,):
            raise ValueError(f"bone_lengths_m must have shape ({N_JOINTS},), got {b.shape}")
        if not np.all(np.isfinite(b)) or np.any(b[1:] <= 0):
            raise ValueError("bone lengths must be finite and positive")
        object.__setattr__(self, "bone_lengths_m", b.copy())
        b.setflags(write=False)

    @property
    def offsets_m(self) -> FloatArray:
        """Rest offsets ``o_j`` (20, 3), metres, in the parent segment's frame."""
        out: FloatArray = REST_DIRECTIONS * self.bone_lengths_m[:, None]
        return out

    def rest_joints(self) -> FloatArray:
        """Joint positions of the rest pose (20, 3), metres, pelvis at the origin."""
        off = self.offsets_m
        p = np.zeros((N_JOINTS, 3))
        for j in range(1, N_JOINTS):
            p[j] = p[PARENTS[j]] + off[j]
        return p

    def height_m(self) -> float:
        """Standing height of the skeleton: top of head minus lowest joint (rest pose)."""
        p = self.rest_joints()
        return float(p[:, 1].max() - p[:, 1].min())

    def __hash__(self) -> int:
        return hash((self.bone_lengths_m.tobytes(), self.shape))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Skeleton):
            return NotImplemented
        return bool(
            np.array_equal(self.bone_lengths_m, other.bone_lengths_m) and self.shape == other.shape
        )


def default_skeleton(shape: BodyShape | None = None) -> Skeleton:
    """The tracker's default body model skeleton, optionally reshaped."""
    s = shape if shape is not None else BodyShape()
    return Skeleton(s.bone_lengths_m(), s)


def local_rotations(theta: FloatArray) -> FloatArray:
    """Local rotation ``R_j`` of every segment.

    Parameters
    ----------
    theta : (F, N_DOF) float64

    Returns
    -------
    (F, 20, 3, 3) float64
        Entry 0 is the root rotation ``G_0``; entries of 0-DOF segments are the identity.
    """
    f = theta.shape[0]
    out = np.broadcast_to(np.eye(3), (f, N_JOINTS, 3, 3)).copy()
    out[:, 0] = root_rotation(theta)
    for g in DOF_GROUPS:
        out[:, g.joint] = group_rotation(theta, g)
    return out


def root_rotation(theta: FloatArray) -> FloatArray:
    """Root rotation ``G_0 = Ry(yaw) @ Rx(pitch) @ Rz(roll)``, (F, 3, 3), of θ (F, N_DOF)."""
    out: FloatArray = roty(theta[:, 3]) @ rotx(theta[:, 4]) @ rotz(theta[:, 5])
    return out


def root_angles(g: FloatArray) -> FloatArray:
    """Inverse of :func:`root_rotation`: (yaw, pitch, roll) of rotations (F, 3, 3).

    Returns
    -------
    (F, 3) float64
        With ``g = Ry(yaw) @ Rx(pitch) @ Rz(roll)``, pitch in [-pi/2, pi/2].
    """
    pitch = np.arcsin(np.clip(-g[:, 1, 2], -1.0, 1.0))
    yaw = np.arctan2(g[:, 0, 2], g[:, 2, 2])
    roll = np.arctan2(g[:, 1, 0], g[:, 1, 1])
    out: FloatArray = np.stack([yaw, pitch, roll], axis=-1)
    return out


def group_rotation(theta: FloatArray, group: DofGroup) -> FloatArray:
    """Local rotation (F, 3, 3) that one DOF group of θ (F, N_DOF) gives its segment."""
    sl = group_slice(group)
    if group.kind == "rotvec":
        return rotvec_to_matrix(theta[:, sl])
    r = axis_angle_matrix(np.array(group.axes[0]), theta[:, sl.start])
    for k in range(1, len(group.axes)):
        r = r @ axis_angle_matrix(np.array(group.axes[k]), theta[:, sl.start + k])
    return r


def group_of_joint(joint: int) -> DofGroup | None:
    """The DOF group that rotates the segment ending at ``joint`` (None: no DOFs)."""
    for g in DOF_GROUPS:
        if g.joint == joint:
            return g
    return None


def _as_frames(theta: NDArray[np.floating] | Sequence[float]) -> tuple[FloatArray, bool]:
    t = np.asarray(theta, dtype=np.float64)
    single = t.ndim == 1
    if single:
        t = t[None]
    if t.ndim != 2 or t.shape[1] != N_DOF:
        raise ValueError(f"theta must have shape (F, {N_DOF}) or ({N_DOF},), got {t.shape}")
    return t, single


def forward_kinematics(
    theta: NDArray[np.floating] | Sequence[float], skeleton: Skeleton
) -> tuple[FloatArray, FloatArray]:
    """Joint positions and segment rotations of poses, vectorised over frames.

    Parameters
    ----------
    theta : (F, N_DOF) or (N_DOF,) float
        Poses.
    skeleton : Skeleton
        Bone lengths.

    Returns
    -------
    joints_m : (F, 20, 3) float64, or (20, 3) for a single pose
        Joint positions, metres, in the frame of the root translation.
    rotations : (F, 20, 3, 3) float64, or (20, 3, 3)
        Global rotation ``G_j`` of every segment (``G_0`` is the root's).
    """
    t, single = _as_frames(theta)
    local = local_rotations(t)
    off = skeleton.offsets_m
    f = t.shape[0]
    g = np.empty((f, N_JOINTS, 3, 3))
    p = np.empty((f, N_JOINTS, 3))
    g[:, 0] = local[:, 0]
    p[:, 0] = t[:, 0:3]
    for j in range(1, N_JOINTS):
        par = PARENTS[j]
        g[:, j] = g[:, par] @ local[:, j]
        p[:, j] = p[:, par] + g[:, j] @ off[j]
    if single:
        return p[0], g[0]
    return p, g


def segment_transforms(
    theta: NDArray[np.floating] | Sequence[float], skeleton: Skeleton
) -> tuple[FloatArray, FloatArray]:
    """Rigid transforms that carry the rest pose's segments to the posed ones.

    Segment ``j`` (the root for ``j = 0``) is pivoted at ``p_parent(j)`` (at ``p_0`` for the
    root).  A point ``x`` rigidly attached to it moves to ``R_j @ x + t_j``.  These are the
    bone transforms of linear blend skinning.

    Parameters
    ----------
    theta : (F, N_DOF) or (N_DOF,) float
    skeleton : Skeleton

    Returns
    -------
    rot : (F, 20, 3, 3) float64, or (20, 3, 3)
    trans_m : (F, 20, 3) float64, or (20, 3)
    """
    t, single = _as_frames(theta)
    p, g = forward_kinematics(t, skeleton)
    rest = skeleton.rest_joints()
    pivot_idx = np.array([0, *PARENTS[1:]])
    pivot_pose = p[:, pivot_idx]
    pivot_rest = rest[pivot_idx]
    trans = pivot_pose - np.einsum("fjab,jb->fja", g, pivot_rest)
    if single:
        return g[0], trans[0]
    return g, trans
