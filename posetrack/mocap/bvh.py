"""Biovision hierarchy files (BVH) and their forward kinematics.

File format
-----------
::

    HIERARCHY
    ROOT <name>
    {
        OFFSET x y z
        CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
        JOINT <name>
        {
            OFFSET x y z
            CHANNELS 3 Zrotation Xrotation Yrotation
            End Site
            {
                OFFSET x y z
            }
        }
    }
    MOTION
    Frames: <F>
    Frame Time: <seconds>
    <one line per frame: all channels in hierarchy order>

Forward kinematics
------------------
A joint's rotation is the product of its rotation channels *in the listed order*
(``Zrotation Yrotation Xrotation`` gives ``R = Rz @ Ry @ Rx``), angles in degrees::

    G_joint = G_parent @ R_joint
    p_joint = p_parent + G_parent @ OFFSET_joint      (End Sites likewise, no rotation)

The root's position channels give its position directly: they *replace* the root
``OFFSET`` (an axis without a position channel keeps the ``OFFSET`` value).  This was
settled on the data: IMUSim's ``16_15.bvh`` has ``ROOT OFFSET 6.939 97.422 -151.953``,
which is exactly its first frame's position channels, and only ``OFFSET``-replaced-by-
channels matches the AMC of the same trial (adding the ``OFFSET`` misplaces the whole
body by 1.8 m); the cgspeed files have a zero root ``OFFSET``, so either reading fits
them.  Position channels on a non-root joint replace its ``OFFSET`` in the same way.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from posetrack.errors import MocapFormatError
from posetrack.mocap.asf import axis_rotation, check_values, parse_finite, read_lines

FloatArray = NDArray[np.float64]

__all__ = [
    "FRAME_TIME_RANGE_S",
    "BvhEndSite",
    "BvhFile",
    "BvhJoint",
    "BvhPose",
    "bvh_forward_kinematics",
    "bvh_rest_pose",
    "is_tpose_frame",
    "read_bvh",
]

#: Range of ``Frame Time`` (seconds): 0.1 to 100,000 frames per second.
FRAME_TIME_RANGE_S = (1e-5, 10.0)
#: Largest rotation (degrees, any channel) a frame may have to count as a T-pose.
TPOSE_MAX_DEG = 20.0
#: Share of rotation channels that must be zero (within ``TPOSE_ZERO_DEG``) in a T-pose.
TPOSE_ZERO_SHARE = 0.5
TPOSE_ZERO_DEG = 1e-6

_CHANNELS = {f"{a}{k}".lower(): f"{a}{k}" for a in "XYZ" for k in ("position", "rotation")}


@dataclass(frozen=True, eq=False)
class BvhJoint:
    """A ``ROOT`` or ``JOINT``.

    Attributes
    ----------
    name : str
        Joint name.
    parent : int
        Index of the parent joint in :attr:`BvhFile.joints` (-1 for the root).
    offset : (3,) float64
        ``OFFSET`` in file units, in the parent's frame.
    channels : tuple of str
        Channel names, normalised (``"Xposition"`` ... ``"Zrotation"``), file order.
    first_column : int
        Column of the first channel in :attr:`BvhFile.motion`.
    line : int
        1-based line of the ``ROOT``/``JOINT`` keyword.
    """

    name: str
    parent: int
    offset: FloatArray
    channels: tuple[str, ...]
    first_column: int
    line: int


@dataclass(frozen=True, eq=False)
class BvhEndSite:
    """An ``End Site``: a point fixed in its joint's frame.

    Attributes
    ----------
    parent : int
        Index of the joint the end site belongs to.
    offset : (3,) float64
        ``OFFSET`` in file units.
    line : int
        1-based line of ``End Site``.
    """

    parent: int
    offset: FloatArray
    line: int


@dataclass(frozen=True, eq=False)
class BvhFile:
    """A parsed BVH.

    Attributes
    ----------
    path : Path
        The file.
    joints : tuple of BvhJoint
        Joints in file order (parents before children; index 0 is the root).
    end_sites : tuple of BvhEndSite
        End sites in file order.
    frame_time : float
        Seconds per frame.
    motion : (F, C) float64
        Channel values as written (positions in file units, angles in degrees).
    first_frame_line : int
        1-based line of the first frame line (frame ``k``, 1-based, is on line
        ``first_frame_line + k - 1`` when there are no blank lines).
    frame_lines : tuple of int
        1-based line of every frame (empty when not known).
    """

    path: Path
    joints: tuple[BvhJoint, ...]
    end_sites: tuple[BvhEndSite, ...]
    frame_time: float
    motion: FloatArray
    first_frame_line: int
    frame_lines: tuple[int, ...] = ()

    @property
    def n_frames(self) -> int:
        return int(self.motion.shape[0])

    @property
    def n_channels(self) -> int:
        return int(self.motion.shape[1])

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    def rotation_columns(self) -> NDArray[np.int64]:
        """Columns of :attr:`motion` that hold rotation channels, (R,) int64."""
        cols = [
            j.first_column + k
            for j in self.joints
            for k, ch in enumerate(j.channels)
            if ch.endswith("rotation")
        ]
        return np.array(cols, dtype=np.int64)


@dataclass(frozen=True, eq=False)
class BvhPose:
    """Result of :func:`bvh_forward_kinematics`.

    Attributes
    ----------
    joint_names : tuple of str
        Order of the joint axis.
    joints_m : (F, J, 3) float64
        Joint positions, metres.
    end_sites_m : (F, E, 3) float64
        End-site positions, metres (order of :attr:`BvhFile.end_sites`).
    end_site_parents : tuple of int
        Joint index of each end site.
    rotations : (F, J, 3, 3) float64
        Global rotation of every joint.
    """

    joint_names: tuple[str, ...]
    joints_m: FloatArray
    end_sites_m: FloatArray
    end_site_parents: tuple[int, ...]
    rotations: FloatArray

    def joint(self, name: str) -> FloatArray:
        """Position of joint ``name`` (F, 3), metres."""
        return self.joints_m[:, self.joint_names.index(name)]

    def end_site(self, name: str) -> FloatArray:
        """Position of the (single) end site of joint ``name`` (F, 3), metres."""
        j = self.joint_names.index(name)
        ks = [k for k, p in enumerate(self.end_site_parents) if p == j]
        if len(ks) != 1:
            raise KeyError(f"joint {name!r} has {len(ks)} end sites")
        return self.end_sites_m[:, ks[0]]


# --------------------------------------------------------------------------- parsing
class _Tokens:
    """The header as a stream of (token, 0-based line index)."""

    def __init__(self, path: Path, lines: list[str], stop: int) -> None:
        self.path = path
        self.items: list[tuple[str, int]] = []
        for i in range(stop):
            for t in lines[i].split():
                self.items.append((t, i))
        self.k = 0
        self.end_line = stop  # 0-based index of the MOTION line (or len(lines))

    def err(self, msg: str, idx: int) -> MocapFormatError:
        return MocapFormatError(self.path, msg, line=idx + 1)

    def peek(self) -> tuple[str, int] | None:
        return self.items[self.k] if self.k < len(self.items) else None

    def next(self, what: str) -> tuple[str, int]:
        if self.k >= len(self.items):
            raise self.err(f"the hierarchy ends where {what} was expected", self.end_line)
        t = self.items[self.k]
        self.k += 1
        return t

    def expect(self, word: str, what: str) -> int:
        t, i = self.next(f"'{word}' ({what})")
        if t != word:
            raise self.err(f"expected '{word}' {what}, got {t!r}", i)
        return i

    def number(self, what: str) -> float:
        t, i = self.next(what)
        return parse_finite(t, self.path, i + 1, what)


def _parse_hierarchy(
    path: Path, lines: list[str], motion_idx: int
) -> tuple[list[BvhJoint], list[BvhEndSite]]:
    tk = _Tokens(path, lines, motion_idx)
    first = tk.peek()
    if first is None or first[0].upper() != "HIERARCHY":
        i = first[1] if first else 0
        raise tk.err("the file does not start with HIERARCHY", i)
    tk.next("HIERARCHY")
    joints: list[BvhJoint] = []
    ends: list[BvhEndSite] = []
    names: set[str] = set()
    column = 0
    # open joints: (joint index, 0-based line of its '{', name)
    stack: list[tuple[int, int, str]] = []

    t, i = tk.next("ROOT")
    if t != "ROOT":
        raise tk.err(f"expected 'ROOT', got {t!r}", i)
    pending: tuple[str, int] | None = ("ROOT", i)
    while True:
        if pending is not None:
            kind, i = pending
            pending = None
            parent = stack[-1][0] if stack else -1
            if kind == "End":
                tk.expect("Site", "after 'End'")
                tk.expect("{", "after 'End Site'")
                tk.expect("OFFSET", "in End Site")
                off = [tk.number("End Site OFFSET") for _ in range(3)]
                ends.append(BvhEndSite(parent, np.array(off), i + 1))
                tk.expect("}", "to close End Site (an End Site has only an OFFSET)")
            else:
                name_t, ni = tk.next(f"the name of the {kind}")
                if name_t in ("{", "}"):
                    raise tk.err(f"{kind} without a name", ni)
                if name_t in names:
                    raise tk.err(f"joint {name_t!r} is defined twice", ni)
                names.add(name_t)
                bi = tk.expect("{", f"after {kind} {name_t}")
                tk.expect("OFFSET", f"first in {kind} {name_t}")
                off = [tk.number(f"OFFSET of {name_t}") for _ in range(3)]
                chans: list[str] = []
                nxt = tk.peek()
                if nxt is not None and nxt[0] == "CHANNELS":
                    tk.next("CHANNELS")
                    ct, cl = tk.next("the channel count")
                    if not (ct.isascii() and ct.isdigit()):
                        raise tk.err(f"CHANNELS: {ct!r} is not a channel count", cl)
                    for _ in range(int(ct)):
                        c, cl2 = tk.next(f"a channel of {name_t}")
                        norm = _CHANNELS.get(c.lower())
                        if norm is None:
                            raise tk.err(
                                f"CHANNELS of {name_t}: {c!r} is not a channel name "
                                "(or the count is wrong)",
                                cl2,
                            )
                        chans.append(norm)
                    if len(set(chans)) != len(chans):
                        raise tk.err(f"CHANNELS of {name_t} lists a channel twice", cl)
                joints.append(BvhJoint(name_t, parent, np.array(off), tuple(chans), column, i + 1))
                column += len(chans)
                stack.append((len(joints) - 1, bi, name_t))
        tok = tk.peek()
        if tok is None:
            # MOTION reached (or end of file) with joints still open
            if stack:
                _, bi, nm = stack[-1]
                raise tk.err(
                    f"unbalanced braces: {len(stack)} '{{' not closed before MOTION "
                    f"(joint {nm!r}, opened on line {bi + 1})",
                    motion_idx,
                )
            break
        t, i = tk.next("a joint")
        if t == "}":
            if not stack:
                raise tk.err("unbalanced braces: '}' closes nothing", i)
            stack.pop()
            continue
        if not stack:
            raise tk.err(f"{t!r} after the root's closing '}}' (only one ROOT is supported)", i)
        if t in ("JOINT", "End"):
            pending = (t, i)
            continue
        if t == "{":
            raise tk.err("unbalanced braces: '{' without JOINT or End Site", i)
        raise tk.err(f"expected JOINT, End Site or '}}', got {t!r}", i)
    return joints, ends


def read_bvh(path: str | Path) -> BvhFile:
    """Parse a BVH file.

    Parameters
    ----------
    path : str or Path
        The file (CRLF or LF line endings).

    Returns
    -------
    BvhFile
        Values as written (file units, degrees).

    Raises
    ------
    MocapFormatError
        With file and 1-based line (and frame, for motion lines): bytes that are not
        UTF-8, unbalanced braces, a missing or misplaced keyword, an unknown channel, a
        bad ``Frames:`` (not a count, or 0) or ``Frame Time:`` (not within
        :data:`FRAME_TIME_RANGE_S`), a frame line with the wrong number of values, a
        non-number, NaN or infinity, a hierarchy value (``OFFSET``) beyond
        :data:`~posetrack.mocap.asf.MAX_ABS_VALUE`, fewer (or more) frame lines than
        ``Frames:`` says.  A file of one frame is a motion of one frame (even when its
        flavour adds a T-pose as frame 1 and the frame looks like one).
    """
    p = Path(path)
    lines = read_lines(p)
    motion_idx = next((i for i, ln in enumerate(lines) if ln.split()[:1] == ["MOTION"]), None)
    if motion_idx is None:
        raise MocapFormatError(p, "no MOTION section", line=len(lines))
    joints, ends = _parse_hierarchy(p, lines, motion_idx)
    n_ch = sum(len(j.channels) for j in joints)

    def header(idx: int, key: tuple[str, ...]) -> tuple[str, int]:
        while idx < len(lines) and not lines[idx].strip():
            idx += 1
        if idx >= len(lines):
            raise MocapFormatError(
                p, f"the file ends where '{' '.join(key)}' was expected", line=len(lines)
            )
        toks = lines[idx].replace(":", " : ").split()
        if toks[: len(key)] != list(key) or toks[len(key) : len(key) + 1] != [":"]:
            raise MocapFormatError(
                p, f"expected '{' '.join(key)}: ...', got {lines[idx].strip()!r}", line=idx + 1
            )
        rest = toks[len(key) + 1 :]
        if len(rest) != 1:
            raise MocapFormatError(
                p, f"'{' '.join(key)}:' needs one value, got {len(rest)}", line=idx + 1
            )
        return rest[0], idx

    ftok, frames_idx = header(motion_idx + 1, ("Frames",))
    if not (ftok.isascii() and ftok.isdigit()):
        raise MocapFormatError(p, f"Frames: {ftok!r} is not a frame count", line=frames_idx + 1)
    n_frames = int(ftok)
    if n_frames == 0:
        raise MocapFormatError(
            p, "'Frames: 0': the file holds no motion (at least one frame)", line=frames_idx + 1
        )
    ttok, time_idx = header(frames_idx + 1, ("Frame", "Time"))
    frame_time = parse_finite(ttok, p, time_idx + 1, "Frame Time")
    if frame_time <= 0:
        raise MocapFormatError(p, f"Frame Time must be positive, got {ttok}", line=time_idx + 1)
    lo, hi = FRAME_TIME_RANGE_S
    if not lo <= frame_time <= hi:
        raise MocapFormatError(
            p,
            f"Frame Time {ttok} s is outside [{lo:g}, {hi:g}] s "
            f"(a frame rate of {1 / hi:g} to {1 / lo:g} frames per second)",
            line=time_idx + 1,
        )

    rows: list[list[str]] = []
    row_lines: list[int] = []
    for i in range(time_idx + 1, len(lines)):
        toks = lines[i].split()
        if not toks:
            continue
        if len(rows) == n_frames:
            raise MocapFormatError(
                p,
                f"more frame lines than 'Frames: {n_frames}'",
                line=i + 1,
                frame=len(rows) + 1,
            )
        if len(toks) != n_ch:
            raise MocapFormatError(
                p,
                f"frame line has {len(toks)} values, the hierarchy has {n_ch} channels",
                line=i + 1,
                frame=len(rows) + 1,
            )
        rows.append(toks)
        row_lines.append(i)
    if len(rows) < n_frames:
        raise MocapFormatError(
            p,
            f"'Frames: {n_frames}' but only {len(rows)} frame lines follow (truncated?)",
            line=frames_idx + 1,
        )
    try:
        motion = np.array(rows, dtype=np.float64).reshape(n_frames, n_ch)
    except ValueError:
        motion = None
    check_values(
        motion,
        rows,
        [i + 1 for i in row_lines],
        p,
        "frame value",
        list(range(1, n_frames + 1)),
        max_abs=None,
    )
    assert motion is not None
    first = row_lines[0] + 1 if row_lines else time_idx + 2
    return BvhFile(
        path=p,
        joints=tuple(joints),
        end_sites=tuple(ends),
        frame_time=frame_time,
        motion=motion,
        first_frame_line=first,
        frame_lines=tuple(i + 1 for i in row_lines),
    )


# --------------------------------------------------------------------------- kinematics
def bvh_forward_kinematics(
    bvh: BvhFile,
    units_m: float,
    *,
    frames: NDArray[np.integer] | slice | None = None,
    add_root_offset: bool = False,
    motion: NDArray[np.floating] | None = None,
) -> BvhPose:
    """Joint and end-site positions over frames (vectorised over frames).

    Parameters
    ----------
    bvh : BvhFile
        The parsed file.
    units_m : float
        Metres per file unit (0.01 for centimetres).
    frames : index array or slice, optional
        Frames to compute (default all), indexing rows of ``motion``.
    add_root_offset : bool
        Add the root ``OFFSET`` to the root position channels instead of letting the
        channels replace it (the alternative reading, kept to document the finding in
        the module docstring; the data say ``False``).
    motion : (F, C) float, optional
        Channel values to use instead of ``bvh.motion``.

    Returns
    -------
    BvhPose
        Positions in metres.
    """
    m = np.asarray(bvh.motion if motion is None else motion, dtype=np.float64)
    if frames is not None:
        m = m[frames]
    f = m.shape[0]
    nj = len(bvh.joints)
    pos = np.empty((f, nj, 3))
    rot = np.empty((f, nj, 3, 3))
    deg = np.pi / 180.0
    for k, j in enumerate(bvh.joints):
        local = np.broadcast_to(j.offset * units_m, (f, 3)).copy()
        r = np.broadcast_to(np.eye(3), (f, 3, 3)).copy()
        for c, ch in enumerate(j.channels):
            col = m[:, j.first_column + c]
            ax = ch[0]
            if ch.endswith("position"):
                a = "XYZ".index(ax)
                if j.parent < 0 and add_root_offset:
                    local[:, a] += col * units_m
                else:
                    local[:, a] = col * units_m
            else:
                r = r @ axis_rotation(ax, col * deg)
        if j.parent < 0:
            pos[:, k] = local
            rot[:, k] = r
        else:
            g_par = rot[:, j.parent]
            pos[:, k] = pos[:, j.parent] + np.einsum("fab,fb->fa", g_par, local)
            rot[:, k] = g_par @ r
    ends = np.empty((f, len(bvh.end_sites), 3))
    for k, e in enumerate(bvh.end_sites):
        ends[:, k] = pos[:, e.parent] + rot[:, e.parent] @ (e.offset * units_m)
    return BvhPose(
        joint_names=bvh.joint_names,
        joints_m=pos,
        end_sites_m=ends,
        end_site_parents=tuple(e.parent for e in bvh.end_sites),
        rotations=rot,
    )


def bvh_rest_pose(bvh: BvhFile, units_m: float) -> BvhPose:
    """The zero pose: every channel zero, so the root is at the origin.

    Parameters
    ----------
    bvh : BvhFile
    units_m : float
        Metres per file unit.

    Returns
    -------
    BvhPose
        One frame (F = 1), metres.  A root without position channels sits at its
        ``OFFSET``; it is moved to the origin.
    """
    zero = np.zeros((1, sum(len(j.channels) for j in bvh.joints)))
    pose = bvh_forward_kinematics(bvh, units_m, motion=zero)
    shift = pose.joints_m[:, :1].copy()
    return BvhPose(
        joint_names=pose.joint_names,
        joints_m=pose.joints_m - shift,
        end_sites_m=pose.end_sites_m - shift,
        end_site_parents=pose.end_site_parents,
        rotations=pose.rotations,
    )


def is_tpose_frame(bvh: BvhFile, index: int = 0) -> bool:
    """Whether a frame is a converter's added T-pose (the zero pose, nearly).

    The rule (checked on the cgspeed files: the MotionBuilder flavour's frame 1 has 86 of
    90 rotation channels exactly 0 and four hip/shoulder angles of 5-17 degrees; the Daz
    flavour's frame 1 has the root rotation exactly 0, curled fingers up to 10 degrees and
    about 60 % of its channels below 1e-6 degrees):

    * the root's rotation channels are all exactly 0, and
    * no rotation channel exceeds :data:`TPOSE_MAX_DEG` (20 degrees) in magnitude, and
    * at least :data:`TPOSE_ZERO_SHARE` (half) of the rotation channels are zero to within
      :data:`TPOSE_ZERO_DEG`.

    Parameters
    ----------
    bvh : BvhFile
    index : int
        0-based frame index.

    Returns
    -------
    bool
    """
    if not 0 <= index < bvh.n_frames:
        return False
    row = bvh.motion[index]
    root = bvh.joints[0]
    root_rot = [
        row[root.first_column + k] for k, ch in enumerate(root.channels) if ch.endswith("rotation")
    ]
    if any(v != 0.0 for v in root_rot):
        return False
    rot = np.abs(row[bvh.rotation_columns()])
    if rot.size == 0:
        return False
    return bool(rot.max() <= TPOSE_MAX_DEG and np.mean(rot <= TPOSE_ZERO_DEG) >= TPOSE_ZERO_SHARE)
