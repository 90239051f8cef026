"""The generated body mesh: closed part surfaces, skinned to the 20-joint skeleton.

The paper's mesh came from a laser scan; ours is generated (SPEC "Body mesh") from the
skeleton's bone lengths and the girth table :data:`GIRTH_TABLE_M`.

Construction
------------
The body is made of fifteen parts (:data:`PART_NAMES`), each a closed surface of its
own; parts overlap at the joints instead of being stitched into one watertight mesh.
Every part is a *swept tube*: a sequence of elliptic rings along an axis, closed by one
pole vertex at each end.

* The axis of a part is a polyline through joints of the rest pose (its *knots*, for
  instance shoulder -> elbow).  The position along it is the knot parameter ``u``:
  ``u = 0`` at the first knot, ``u = 1`` at the second, ``u = 2`` at the third; values
  outside the range extrapolate along the end segment.  So ``u`` is measured in bone
  lengths, and a ring at fixed ``u`` is the same body point for every body shape.
* Ring ``k`` is the ellipse ``c_k + g r1_k cos(phi_i) e1 + g r2_k sin(phi_i) e2`` with
  ``phi_i = 2 pi i / n_around``, centre ``c_k`` on the axis (optionally offset), radii
  ``r1, r2`` interpolated in the girth table and ``g`` the girth scale.  ``e1`` is a fixed
  rest-pose direction per part and ``e2 = axis x e1``, so that ``(e1, e2, axis)`` is
  right-handed and the triangles below face outwards.
* Ends are closed by caps: rings at latitudes ``beta_j = j pi / (2 (n + 1))`` from the
  pole, at ``u_end -/+ depth cos(beta_j)`` with radii ``r_end sin(beta_j)``, and a pole at
  ``u_end -/+ depth``.  Cap depths are in ``u`` units (bone lengths) too.
* The head is an ellipsoid whose top pole is the ``head`` joint (the top of the head);
  the hands and feet end in a pole at the ``*_hand`` / ``*_foot`` joint (finger tip, toe
  tip): these poles are the end-effector vertices
  (:func:`posetrack.body.vertex_sets.end_effector_vertices`).
* The foot runs from the heel, behind the ankle, to the toe tip along the foot bone; its
  ring centres are shifted along ``e2`` (the foot's "up") so that the lowest point of
  every ring lies on one horizontal sole plane, and the lower half of its cross section
  is a flattened superellipse.

All ring counts are constants (:data:`PART_TOPOLOGY`), so the vertex and face arrays have
the same layout for every skeleton and shape: vertex ``i`` is the same body point.

Vertex order inside a part: the start pole, then ring 0 (``phi_0 .. phi_{n-1}``), ring
1, ..., then the end pole.  Parts follow each other in :data:`PART_NAMES` order.

Skinning weights
----------------
Weights depend only on the topology (ring parameter ``u`` and the ring direction of a
vertex in the rest frame), never on the shape.  Across each joint a smoothstep blend
``S(x) = 3x^2 - 2x^3`` shares the weight of the vertices within a blend zone (half-width
in metres for the default body, :data:`JOINT_BLEND_HALF_WIDTH_M`, turned into ``u``
units with the default bone lengths) between the two segments; at the joint itself the
split is 50/50.  The torso blends pelvis -> lumbar -> thorax along its height and gives
its upper lateral vertices up to 45 % to the clavicle on their side; the neck blends
thorax -> head; the upper side of the foot near the ankle gives up to 40 % to the shin.
Segment indices are joint indices (:mod:`posetrack.body.skeleton`): segment ``j`` ends
at joint ``j`` and pivots at its parent; ``0`` is the root (pelvis).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from posetrack.body.skeleton import (
    DEFAULT_BONE_LENGTHS_M,
    JOINT_INDEX,
    N_JOINTS,
    REST_DIRECTIONS,
    Skeleton,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = [
    "GIRTH_TABLE_M",
    "HEAD_GEOMETRY",
    "JOINT_BLEND_HALF_WIDTH_M",
    "N_INFLUENCES",
    "PART_INDEX",
    "PART_NAMES",
    "PART_TOPOLOGY",
    "BodyMesh",
    "PartLayout",
    "PartTopology",
    "build_mesh",
]

#: Names of the mesh parts, in vertex order.
PART_NAMES: tuple[str, ...] = (
    "torso",
    "neck",
    "head",
    "left_upper_arm",
    "left_forearm",
    "left_hand",
    "right_upper_arm",
    "right_forearm",
    "right_hand",
    "left_thigh",
    "left_shin",
    "left_foot",
    "right_thigh",
    "right_shin",
    "right_foot",
)
PART_INDEX: Mapping[str, int] = MappingProxyType({n: i for i, n in enumerate(PART_NAMES)})

#: Number of (bone, weight) pairs stored per vertex.
N_INFLUENCES = 4

_Row = tuple[float, float, float]

#: Cross-section table of the default body (bone lengths ``DEFAULT_BONE_LENGTHS_M``).
#: Rows are ``(u, r1_m, r2_m)``: knot parameter ``u`` (bone lengths from the part's first
#: knot) and the two semi-axes of the elliptic cross section, **metres**, along the
#: part's ``e1`` and ``e2`` (see :data:`PART_TOPOLOGY`).  Radii between rows are
#: interpolated linearly.  Keys are part kinds; left and right share a row set.
#:
#: ===========  ===========================  ================  =====================
#: kind         knots (u = 0, 1, 2)          r1 along          r2 along
#: ===========  ===========================  ================  =====================
#: torso        pelvis, spine, neck          front-back (Z)    left-right (X)
#: neck         neck, head                   front-back        left-right
#: upper_arm    shoulder, elbow              up-down (Y)       front-back
#: forearm      elbow, wrist                 up-down           front-back
#: hand         wrist, hand tip              thickness (Y)     width (Z)
#: thigh        hip, knee                    left-right        front-back
#: shin         knee, ankle                  left-right        front-back
#: foot         ankle, toe tip               half width (X)    half height (foot up)
#: ===========  ===========================  ================  =====================
GIRTH_TABLE_M: Mapping[str, tuple[_Row, ...]] = MappingProxyType(
    {
        "torso": (
            (-0.50, 0.080, 0.135),  # crotch
            (-0.25, 0.098, 0.160),  # buttocks / hips
            (0.05, 0.100, 0.165),  # hip joints
            (0.40, 0.090, 0.148),
            (0.75, 0.088, 0.135),  # waist
            (1.10, 0.095, 0.142),
            (1.40, 0.103, 0.152),
            (1.65, 0.105, 0.162),  # chest
            (1.85, 0.095, 0.175),  # shoulder line
            (2.00, 0.075, 0.160),  # base of the neck
        ),
        "neck": (
            (-0.10, 0.060, 0.062),
            (0.15, 0.050, 0.052),
            (0.40, 0.050, 0.050),
        ),
        "upper_arm": (
            (0.00, 0.055, 0.055),
            (0.30, 0.050, 0.050),
            (0.70, 0.042, 0.043),
            (1.00, 0.038, 0.040),
        ),
        "forearm": (
            (0.00, 0.038, 0.040),
            (0.25, 0.040, 0.043),
            (0.70, 0.030, 0.035),
            (1.00, 0.020, 0.030),
        ),
        "hand": (
            (0.00, 0.018, 0.032),
            (0.35, 0.016, 0.045),
            (0.60, 0.013, 0.043),
            (0.80, 0.011, 0.036),  # last ring; the finger cap reaches u = 1 (the tip)
        ),
        "thigh": (
            (0.00, 0.080, 0.085),
            (0.20, 0.078, 0.082),
            (0.60, 0.063, 0.066),
            (1.00, 0.050, 0.052),
        ),
        "shin": (
            (0.00, 0.048, 0.050),
            (0.25, 0.050, 0.057),  # calf
            (0.65, 0.038, 0.042),
            (1.00, 0.032, 0.034),
        ),
        "foot": (
            (-0.18, 0.030, 0.030),  # heel (behind the ankle)
            (0.00, 0.034, 0.040),
            (0.20, 0.040, 0.038),
            (0.45, 0.045, 0.028),
            (0.70, 0.047, 0.020),  # ball of the foot
            (0.88, 0.043, 0.013),  # last ring; the toe cap reaches u = 1 (the toe tip)
        ),
    }
)


@dataclass(frozen=True)
class HeadGeometry:
    """The head ellipsoid of the default body.

    Attributes
    ----------
    depth_m, width_m : float
        Front-back and left-right semi-axes, metres (scaled by the girth scale).
    height_fraction : float
        Vertical semi-axis as a fraction of the head segment (neck joint -> top of head),
        so that the head scales with the torso length.
    forward_m : float
        Forward (+Z) shift of the ellipsoid's equator, metres; zero at the poles.
    """

    depth_m: float = 0.098
    width_m: float = 0.078
    height_fraction: float = 0.38
    forward_m: float = 0.012


#: The head of the default body.
HEAD_GEOMETRY = HeadGeometry()

#: Half-width of the skinning blend zone across each joint, metres, default body.
JOINT_BLEND_HALF_WIDTH_M: Mapping[str, float] = MappingProxyType(
    {
        "shoulder": 0.040,
        "elbow": 0.035,
        "wrist": 0.025,
        "hip": 0.060,
        "knee": 0.050,
        "ankle": 0.030,
    }
)

_Kind = Literal["tube", "ellipsoid", "foot"]


@dataclass(frozen=True)
class PartTopology:
    """Fixed ring counts and layout of one part (the same for every body shape).

    Attributes
    ----------
    name : str
        Part name (:data:`PART_NAMES`).
    kind : {"tube", "ellipsoid", "foot"}
        How the rings are made.
    girth : str
        Key in :data:`GIRTH_TABLE_M` (unused for the ellipsoid).
    knots : tuple of str
        Joint names the axis runs through.
    e1 : (3,) tuple
        Rest-pose direction of the first cross-section axis (unit, normal to the axis).
    n_around : int
        Vertices per ring.
    n_body : int
        Rings between the first and last girth-table rows (evenly spaced in ``u``).
    n_cap_start, n_cap_end : int
        Cap rings at each end (pole excluded).
    cap_start_u, cap_end_u : float
        Cap depths, knot-parameter units (bone lengths).
    """

    name: str
    kind: _Kind
    girth: str
    knots: tuple[str, ...]
    e1: tuple[float, float, float]
    n_around: int
    n_body: int
    n_cap_start: int
    n_cap_end: int
    cap_start_u: float
    cap_end_u: float


_UP = (0.0, 1.0, 0.0)
_FRONT = (0.0, 0.0, 1.0)
_LEFT = (1.0, 0.0, 0.0)


def _arm_parts(side: str) -> tuple[PartTopology, ...]:
    return (
        PartTopology(
            f"{side}_upper_arm", "tube", "upper_arm",
            (f"{side}_shoulder", f"{side}_elbow"), _UP, 12, 4, 1, 1, 0.15, 0.10,
        ),
        PartTopology(
            f"{side}_forearm", "tube", "forearm",
            (f"{side}_elbow", f"{side}_wrist"), _UP, 8, 4, 1, 1, 0.10, 0.06,
        ),
        PartTopology(
            f"{side}_hand", "tube", "hand",
            (f"{side}_wrist", f"{side}_hand"), _UP, 8, 3, 1, 2, 0.15, 0.20,
        ),
    )  # fmt: skip


def _leg_parts(side: str) -> tuple[PartTopology, ...]:
    return (
        PartTopology(
            f"{side}_thigh", "tube", "thigh",
            (f"{side}_hip", f"{side}_knee"), _LEFT, 12, 5, 1, 1, 0.15, 0.08,
        ),
        PartTopology(
            f"{side}_shin", "tube", "shin",
            (f"{side}_knee", f"{side}_ankle"), _LEFT, 12, 4, 1, 1, 0.08, 0.05,
        ),
        PartTopology(
            f"{side}_foot", "foot", "foot",
            (f"{side}_ankle", f"{side}_foot"), _LEFT, 8, 6, 1, 2, 0.08, 0.12,
        ),
    )  # fmt: skip


#: Ring counts of every part, in :data:`PART_NAMES` order.  Every ``n_around`` is a
#: multiple of 4, so that each ring has vertices exactly at ``+-e1`` and ``+-e2``.
PART_TOPOLOGY: tuple[PartTopology, ...] = (
    PartTopology("torso", "tube", "torso", ("pelvis", "spine", "neck"), _FRONT,
                 16, 10, 1, 1, 0.15, 0.12),
    PartTopology("neck", "tube", "neck", ("neck", "head"), _FRONT, 8, 3, 1, 1, 0.08, 0.08),
    PartTopology("head", "ellipsoid", "", ("neck", "head"), _FRONT, 12, 10, 0, 0, 0.0, 0.0),
    *_arm_parts("left"),
    *_arm_parts("right"),
    *_leg_parts("left"),
    *_leg_parts("right"),
)  # fmt: skip

#: Parts whose end pole is exactly the distal knot (a limb tip).
_TIP_PARTS = frozenset({"left_hand", "right_hand", "left_foot", "right_foot", "head"})


@dataclass(frozen=True)
class PartLayout:
    """Where one part's vertices are, and their shape-independent parameters.

    Attributes
    ----------
    name : str
        Part name.
    index : int
        Index in :data:`PART_NAMES`.
    first_vertex : int
        Index of the part's start pole in the mesh.
    n_rings, n_around : int
        Rings (poles excluded) and vertices per ring.
    ring_u : tuple of float
        Knot parameter of each ring (bone lengths along the part's axis).
    start_pole_u, end_pole_u : float
        Knot parameter of the two poles.
    axis, e1, e2 : (3,) tuple of float
        Rest-pose frame of the cross sections: ``axis`` from the first to the last
        knot, ``e2 = axis x e1``.  Ring vertex ``i`` lies in direction
        ``cos(phi_i) e1 + sin(phi_i) e2`` from the ring centre.
    """

    name: str
    index: int
    first_vertex: int
    n_rings: int
    n_around: int
    ring_u: tuple[float, ...]
    start_pole_u: float
    end_pole_u: float
    axis: tuple[float, float, float]
    e1: tuple[float, float, float]
    e2: tuple[float, float, float]

    @property
    def n_vertices(self) -> int:
        """Vertices of the part, poles included."""
        return self.n_rings * self.n_around + 2

    @property
    def stop(self) -> int:
        """One past the part's last vertex index."""
        return self.first_vertex + self.n_vertices

    @property
    def start_pole(self) -> int:
        """Vertex index of the pole at the first knot's end."""
        return self.first_vertex

    @property
    def end_pole(self) -> int:
        """Vertex index of the pole at the last knot's end."""
        return self.stop - 1

    def ring_vertex(self, ring: int, around: int) -> int:
        """Vertex index of ring ``ring`` (negative counts from the end), position ``around``."""
        if not -self.n_rings <= ring < self.n_rings:
            raise IndexError(f"{self.name}: ring {ring} out of range ({self.n_rings} rings)")
        return (
            self.first_vertex + 1 + (ring % self.n_rings) * self.n_around + (around % self.n_around)
        )

    def around_directions(self) -> FloatArray:
        """Rest-frame unit direction of each ring position, (n_around, 3)."""
        phi = 2.0 * np.pi * np.arange(self.n_around) / self.n_around
        out: FloatArray = np.cos(phi)[:, None] * np.array(self.e1) + np.sin(phi)[
            :, None
        ] * np.array(self.e2)
        return out

    def nearest_ring(self, u: float) -> int:
        """The ring whose knot parameter is closest to ``u``."""
        return int(np.argmin(np.abs(np.array(self.ring_u) - u)))


@dataclass(frozen=True, eq=False)
class BodyMesh:
    """A skinned body mesh in its rest pose.

    Attributes
    ----------
    rest_vertices_m : (V, 3) float64
        Rest-pose (T-pose) vertex positions, metres, the skeleton's rest frame (pelvis at
        the origin, Y up, facing +Z, left = +X).
    faces : (T, 3) int32
        Triangles, counter-clockwise seen from outside (normals point outwards).
    bone_ids : (V, K) int64
        Segments (joint indices, ``0`` = root) that move each vertex, largest weight
        first; unused slots repeat the first bone with weight 0.
    bone_weights : (V, K) float64
        Linear-blend-skinning weights, rows sum to 1.
    part_of_vertex : (V,) int64
        Index into :data:`PART_NAMES` of each vertex.
    part_of_face : (T,) int64
        Index into :data:`PART_NAMES` of each face.
    parts : tuple of PartLayout
        Layout of each part, in :data:`PART_NAMES` order.
    part_radius_m : (P,) float64
        Per part, the largest distance of a ring vertex from the part's axis polyline
        at that ring's ``u`` (ring centre offsets included), metres.
    skeleton : Skeleton
        The skeleton the mesh was built on.
    girth_scale : float
        Factor applied to :data:`GIRTH_TABLE_M` and :data:`HEAD_GEOMETRY`.
    """

    rest_vertices_m: FloatArray
    faces: NDArray[np.int32]
    bone_ids: IntArray
    bone_weights: FloatArray
    part_of_vertex: IntArray
    part_of_face: IntArray
    parts: tuple[PartLayout, ...]
    part_radius_m: FloatArray
    skeleton: Skeleton
    girth_scale: float

    @property
    def n_vertices(self) -> int:
        """Number of vertices ``V``."""
        return int(self.rest_vertices_m.shape[0])

    @property
    def n_faces(self) -> int:
        """Number of triangles ``T``."""
        return int(self.faces.shape[0])

    def part(self, name: str) -> PartLayout:
        """The layout of a part, by name."""
        return self.parts[PART_INDEX[name]]

    def part_vertices(self, name: str) -> IntArray:
        """Vertex indices of a part, (n,) int64."""
        p = self.part(name)
        return np.arange(p.first_vertex, p.stop, dtype=np.int64)

    def part_faces(self, name: str) -> NDArray[np.int32]:
        """Triangles of a part, (m, 3) int32 (indices into the whole mesh)."""
        out: NDArray[np.int32] = self.faces[self.part_of_face == PART_INDEX[name]]
        return out

    def dense_weights(self) -> FloatArray:
        """Skinning weights as a dense (V, 20) float64 matrix."""
        w = np.zeros((self.n_vertices, N_JOINTS))
        rows = np.repeat(np.arange(self.n_vertices), self.bone_ids.shape[1])
        np.add.at(w, (rows, self.bone_ids.ravel()), self.bone_weights.ravel())
        return w


# --------------------------------------------------------------------------- geometry


@dataclass(frozen=True)
class _Rings:
    """Ring parameters of one part before vertices are placed (metres except ``u``)."""

    u: FloatArray  # (R,)
    r1_m: FloatArray  # (R,)
    r2_m: FloatArray  # (R,)
    o1_m: FloatArray  # (R,) centre offset along e1
    o2_m: FloatArray  # (R,) centre offset along e2
    start_u: float
    end_u: float
    start_o_m: tuple[float, float]
    end_o_m: tuple[float, float]


def _smoothstep(x: FloatArray) -> FloatArray:
    t = np.clip(x, 0.0, 1.0)
    out: FloatArray = t * t * (3.0 - 2.0 * t)
    return out


def _along(knots: FloatArray, u: FloatArray) -> FloatArray:
    """Points of the knot polyline at parameters ``u`` (extrapolating the end segments)."""
    seg = np.clip(np.floor(u).astype(np.int64), 0, knots.shape[0] - 2)
    t = (u - seg)[:, None]
    out: FloatArray = (1.0 - t) * knots[seg] + t * knots[seg + 1]
    return out


def _cap_angles(n: int) -> FloatArray:
    """Latitudes of ``n`` cap rings, measured from the pole, nearest the pole first."""
    return np.arange(1, n + 1) * (0.5 * np.pi) / (n + 1)


def _tube_rings(topo: PartTopology, g: float) -> _Rings:
    table = np.array(GIRTH_TABLE_M[topo.girth])
    u_body = np.linspace(table[0, 0], table[-1, 0], topo.n_body)
    r1 = np.interp(u_body, table[:, 0], table[:, 1]) * g
    r2 = np.interp(u_body, table[:, 0], table[:, 2]) * g
    b0 = _cap_angles(topo.n_cap_start)  # near pole first -> far from the body first
    b1 = _cap_angles(topo.n_cap_end)[::-1]  # body side first
    u = np.concatenate(
        [
            u_body[0] - topo.cap_start_u * np.cos(b0),
            u_body,
            u_body[-1] + topo.cap_end_u * np.cos(b1),
        ]
    )
    f1 = np.concatenate([r1[0] * np.sin(b0), r1, r1[-1] * np.sin(b1)])
    f2 = np.concatenate([r2[0] * np.sin(b0), r2, r2[-1] * np.sin(b1)])
    zeros = np.zeros_like(u)
    end_u = float(u_body[-1] + topo.cap_end_u)
    if topo.name in _TIP_PARTS:
        end_u = float(len(topo.knots) - 1)  # exactly the tip joint
    return _Rings(
        u, f1, f2, zeros, zeros.copy(), float(u_body[0] - topo.cap_start_u), end_u,
        (0.0, 0.0), (0.0, 0.0),
    )  # fmt: skip


def _head_rings(topo: PartTopology, g: float) -> _Rings:
    h = HEAD_GEOMETRY
    c = h.height_fraction
    uc = 1.0 - c
    # polar angle from the top; rings ordered bottom -> top (along +axis)
    gamma = np.pi * np.arange(topo.n_body, 0, -1) / (topo.n_body + 1)
    s = np.sin(gamma)
    u = uc + c * np.cos(gamma)
    zeros = np.zeros_like(u)
    return _Rings(
        u, h.depth_m * g * s, h.width_m * g * s, h.forward_m * g * s, zeros,
        uc - c, 1.0, (0.0, 0.0), (0.0, 0.0),
    )  # fmt: skip


def _foot_rings(topo: PartTopology, g: float, knots: FloatArray, e2: FloatArray) -> _Rings:
    base = _tube_rings(topo, g)
    length = float(np.linalg.norm(knots[1] - knots[0]))
    d_y = float((knots[1] - knots[0])[1] / length)
    e2_y = float(e2[1])
    table = np.array(GIRTH_TABLE_M[topo.girth])
    h_last = float(table[-1, 2]) * g
    # Flat sole: the lowest point of ring k, centre_y - r2_k * e2_y, is the same for all
    # body rings; the sole passes h_last * e2_y below the toe tip.
    ankle_y = float(knots[0, 1])
    y_sole = ankle_y + length * d_y - h_last * e2_y
    nb = topo.n_body
    k0 = topo.n_cap_start
    u_body = base.u[k0 : k0 + nb]
    r2_body = base.r2_m[k0 : k0 + nb]
    o_body = (y_sole - ankle_y - u_body * length * d_y) / e2_y + r2_body
    b1 = _cap_angles(topo.n_cap_end)[::-1]
    # heel cap rings keep the heel ring's offset; toe cap rings close in on the tip joint
    o2 = np.concatenate([np.full(topo.n_cap_start, o_body[0]), o_body, o_body[-1] * np.sin(b1)])
    return _Rings(
        base.u, base.r1_m, base.r2_m, base.o1_m, o2, base.start_u, base.end_u,
        (0.0, float(o_body[0])), (0.0, 0.0),
    )  # fmt: skip


def _ring_points(
    centres: FloatArray,
    r1: FloatArray,
    r2: FloatArray,
    e1: FloatArray,
    e2: FloatArray,
    n_around: int,
    lower_power: float,
) -> FloatArray:
    """Ring vertices (R, n_around, 3); ``lower_power < 1`` flattens the ``sin < 0`` half."""
    phi = 2.0 * np.pi * np.arange(n_around) / n_around
    # exact zeros at the quarter turns (cos(pi/2) is 6e-17, and 6e-17 ** 0.6 is not small)
    c = np.where(np.abs(np.cos(phi)) < 1e-12, 0.0, np.cos(phi))
    s = np.where(np.abs(np.sin(phi)) < 1e-12, 0.0, np.sin(phi))
    if lower_power != 1.0:
        low = s < 0.0
        c = np.where(low, np.sign(c) * np.abs(c) ** lower_power, c)
        s = np.where(low, np.sign(s) * np.abs(s) ** lower_power, s)
    out: FloatArray = (
        centres[:, None, :]
        + (r1[:, None] * c[None, :])[..., None] * e1
        + (r2[:, None] * s[None, :])[..., None] * e2
    )
    return out


def _tube_faces(first: int, n_rings: int, n: int) -> NDArray[np.int32]:
    """Triangles of a tube with poles, outward for a right-handed (e1, e2, axis) frame."""
    i = np.arange(n)
    j = (i + 1) % n
    start = first
    end = first + 1 + n_rings * n
    ring = first + 1
    tris = [np.stack([np.full(n, start), ring + j, ring + i], axis=1)]
    for k in range(n_rings - 1):
        a = ring + k * n
        b = a + n
        tris.append(np.stack([a + i, a + j, b + j], axis=1))
        tris.append(np.stack([a + i, b + j, b + i], axis=1))
    last = ring + (n_rings - 1) * n
    tris.append(np.stack([last + i, last + j, np.full(n, end)], axis=1))
    return np.concatenate(tris).astype(np.int32)


# --------------------------------------------------------------------------- weights


def _blend_u(joint_kind: str, bone: str) -> float:
    """A joint's blend half-width in the knot parameter of the part along ``bone``."""
    return JOINT_BLEND_HALF_WIDTH_M[joint_kind] / float(DEFAULT_BONE_LENGTHS_M[JOINT_INDEX[bone]])


def _limb_weights(
    u: FloatArray,
    own: int,
    parent: int,
    b_parent: float,
    child: int | None,
    b_child: float,
) -> FloatArray:
    w = np.zeros((u.shape[0], N_JOINTS))
    w_par = 1.0 - _smoothstep((u + b_parent) / (2.0 * b_parent))
    w_child = _smoothstep((u - 1.0 + b_child) / (2.0 * b_child)) if child is not None else 0.0 * u
    w[:, parent] = w_par
    if child is not None:
        w[:, child] = w_child
    w[:, own] = 1.0 - w_par - w_child
    return w


def _part_weights(topo: PartTopology, u: FloatArray, dirs: FloatArray) -> FloatArray:
    """Dense weights (n, 20) of a part's vertices from parameter ``u`` and ring direction.

    ``dirs`` is the rest-frame unit direction of each vertex from its ring centre (zero
    for poles).
    """
    j = JOINT_INDEX
    name = topo.name
    if name == "torso":
        w = np.zeros((u.shape[0], N_JOINTS))
        w0 = 1.0 - _smoothstep((u + 0.2) / 0.6)  # pelvis -> lumbar around s = 0.1
        w2 = _smoothstep((u - 0.7) / 0.6)  # lumbar -> thorax around the spine joint
        w[:, 0] = w0
        w[:, j["spine"]] = 1.0 - w0 - w2
        w[:, j["neck"]] = w2
        lateral = _smoothstep((np.abs(dirs[:, 0]) - 0.5) / 0.5)
        top = _smoothstep((u - 1.6) / 0.4)
        wc = 0.45 * lateral * top
        w *= (1.0 - wc)[:, None]
        w[:, j["left_shoulder"]] = np.where(dirs[:, 0] > 0.0, wc, 0.0)
        w[:, j["right_shoulder"]] = np.where(dirs[:, 0] < 0.0, wc, 0.0)
        return w
    if name == "neck":
        w = np.zeros((u.shape[0], N_JOINTS))
        w3 = _smoothstep((u + 0.07) / 0.24)
        w[:, j["head"]] = w3
        w[:, j["neck"]] = 1.0 - w3
        return w
    if name == "head":
        w = np.zeros((u.shape[0], N_JOINTS))
        w[:, j["head"]] = 1.0
        return w
    side, limb = name.split("_", 1)
    if limb == "upper_arm":
        return _limb_weights(
            u, j[f"{side}_elbow"], j[f"{side}_shoulder"], _blend_u("shoulder", "left_elbow"),
            j[f"{side}_wrist"], _blend_u("elbow", "left_elbow"),
        )  # fmt: skip
    if limb == "forearm":
        return _limb_weights(
            u, j[f"{side}_wrist"], j[f"{side}_elbow"], _blend_u("elbow", "left_wrist"),
            j[f"{side}_hand"], _blend_u("wrist", "left_wrist"),
        )  # fmt: skip
    if limb == "hand":
        return _limb_weights(
            u, j[f"{side}_hand"], j[f"{side}_wrist"], _blend_u("wrist", "left_hand"), None, 1.0
        )
    if limb == "thigh":
        return _limb_weights(
            u, j[f"{side}_knee"], 0, _blend_u("hip", "left_knee"),
            j[f"{side}_ankle"], _blend_u("knee", "left_knee"),
        )  # fmt: skip
    if limb == "shin":
        return _limb_weights(
            u, j[f"{side}_ankle"], j[f"{side}_knee"], _blend_u("knee", "left_ankle"),
            j[f"{side}_foot"], _blend_u("ankle", "left_ankle"),
        )  # fmt: skip
    if limb == "foot":
        w = np.zeros((u.shape[0], N_JOINTS))
        e2 = np.cross(_rest_axis(topo), np.array(topo.e1))
        up = np.clip(dirs @ e2, 0.0, 1.0)
        w_shin = 0.4 * up * (1.0 - _smoothstep(u / 0.3))
        w[:, j[f"{side}_ankle"]] = w_shin
        w[:, j[f"{side}_foot"]] = 1.0 - w_shin
        return w
    raise AssertionError(f"no weights for part {name}")  # pragma: no cover


def _rest_axis(topo: PartTopology) -> FloatArray:
    """The part's rest axis direction (shape-independent: rest directions are fixed).

    Every part's knots are collinear in the rest pose, so this is the rest direction of
    the segment that ends at the last knot.
    """
    d = REST_DIRECTIONS[JOINT_INDEX[topo.knots[-1]]]
    out: FloatArray = d / np.linalg.norm(d)
    return out


def _pack_weights(dense: FloatArray, k: int) -> tuple[IntArray, FloatArray]:
    """Top-``k`` (bone, weight) pairs per row of a dense (V, 20) weight matrix."""
    dense = np.where(dense < 1e-12, 0.0, dense)
    order = np.argsort(-dense, axis=1, kind="stable")[:, :k]
    w = np.take_along_axis(dense, order, axis=1)
    w = w / w.sum(axis=1, keepdims=True)
    ids = np.where(w > 0.0, order, order[:, :1]).astype(np.int64)
    return ids, w


# --------------------------------------------------------------------------- builder


def build_mesh(skeleton: Skeleton, *, girth_scale: float | None = None) -> BodyMesh:
    """Generate the skinned body mesh of a skeleton in its rest pose.

    Parameters
    ----------
    skeleton : Skeleton
        Bone lengths (and the shape they came from).
    girth_scale : float, optional
        Factor on every girth of :data:`GIRTH_TABLE_M` (metres, default body).  Defaults
        to ``skeleton.shape.girth_scale * skeleton.shape.height_scale``.

    Returns
    -------
    BodyMesh
        About 1170 vertices; the topology (vertex layout, faces, weights, vertex sets)
        is the same for every skeleton and girth scale.

    Raises
    ------
    ValueError
        If ``girth_scale`` is not a positive finite number.

    Examples
    --------
    >>> from posetrack.body.skeleton import default_skeleton
    >>> mesh = build_mesh(default_skeleton())
    >>> mesh.n_vertices == mesh.rest_vertices_m.shape[0]
    True
    """
    g = (
        skeleton.shape.girth_scale * skeleton.shape.height_scale
        if girth_scale is None
        else float(girth_scale)
    )
    if not (np.isfinite(g) and g > 0.0):
        raise ValueError(f"girth_scale must be positive and finite, got {g}")
    rest = skeleton.rest_joints()
    verts: list[FloatArray] = []
    faces: list[NDArray[np.int32]] = []
    dense: list[FloatArray] = []
    part_v: list[IntArray] = []
    part_f: list[IntArray] = []
    layouts: list[PartLayout] = []
    radius: list[float] = []
    first = 0
    for index, topo in enumerate(PART_TOPOLOGY):
        knots = rest[[JOINT_INDEX[k] for k in topo.knots]]
        axis = _rest_axis(topo)
        e1 = np.array(topo.e1)
        e2 = np.cross(axis, e1)
        if topo.kind == "ellipsoid":
            rings = _head_rings(topo, g)
        elif topo.kind == "foot":
            rings = _foot_rings(topo, g, knots, e2)
        else:
            rings = _tube_rings(topo, g)
        n = topo.n_around
        axis_pts = _along(knots, rings.u)
        centres = axis_pts + rings.o1_m[:, None] * e1 + rings.o2_m[:, None] * e2
        ring_pts = _ring_points(
            centres, rings.r1_m, rings.r2_m, e1, e2, n, 0.6 if topo.kind == "foot" else 1.0
        )
        pole_u = np.array([rings.start_u, rings.end_u])
        poles = _along(knots, pole_u)
        poles[0] += rings.start_o_m[0] * e1 + rings.start_o_m[1] * e2
        poles[1] += rings.end_o_m[0] * e1 + rings.end_o_m[1] * e2
        if topo.name in _TIP_PARTS:
            poles[1] = knots[-1]
        v = np.concatenate([poles[:1], ring_pts.reshape(-1, 3), poles[1:]])
        n_rings = rings.u.shape[0]
        layout = PartLayout(
            topo.name, index, first, n_rings, n, tuple(float(x) for x in rings.u),
            float(rings.start_u), float(rings.end_u),
            _tuple3(axis), _tuple3(e1), _tuple3(e2),
        )  # fmt: skip
        dirs_ring = np.tile(layout.around_directions(), (n_rings, 1))
        dirs = np.concatenate([np.zeros((1, 3)), dirs_ring, np.zeros((1, 3))])
        u_v = np.concatenate([[rings.start_u], np.repeat(rings.u, n), [rings.end_u]])
        dense.append(_part_weights(topo, u_v, dirs))
        f = _tube_faces(first, n_rings, n)
        verts.append(v)
        faces.append(f)
        part_v.append(np.full(v.shape[0], index, dtype=np.int64))
        part_f.append(np.full(f.shape[0], index, dtype=np.int64))
        radius.append(float(np.linalg.norm(ring_pts - axis_pts[:, None, :], axis=2).max()))
        layouts.append(layout)
        first += v.shape[0]
    bone_ids, bone_weights = _pack_weights(np.concatenate(dense), N_INFLUENCES)
    vertices = np.concatenate(verts)
    all_faces = np.concatenate(faces)
    part_of_vertex = np.concatenate(part_v)
    part_of_face = np.concatenate(part_f)
    part_radius = np.array(radius)
    for a in (vertices, all_faces, bone_ids, bone_weights, part_of_vertex, part_of_face):
        a.setflags(write=False)
    part_radius.setflags(write=False)
    return BodyMesh(
        rest_vertices_m=vertices,
        faces=all_faces,
        bone_ids=bone_ids,
        bone_weights=bone_weights,
        part_of_vertex=part_of_vertex,
        part_of_face=part_of_face,
        parts=tuple(layouts),
        part_radius_m=part_radius,
        skeleton=skeleton,
        girth_scale=g,
    )


def _tuple3(a: FloatArray) -> tuple[float, float, float]:
    return (float(a[0]), float(a[1]), float(a[2]))
