"""Named vertex sets of the body mesh: end effectors, the correspondence set, markers.

All sets are computed from the parametric layout of the mesh (part, ring, position on
the ring; :class:`posetrack.body.mesh.PartLayout`), never from vertex coordinates, so a
set holds the same indices for every body shape.

* End effectors (SPEC "End effectors"): the poles at the finger tips, the toe tips and
  the top of the head, in :data:`posetrack.body.skeleton.END_EFFECTORS` order.  They are
  the extreme surface points of the limbs, where geodesic extrema of a depth image lie.
* The correspondence set C_chi (§3.1): a regular sub-sampling of each part's rings
  (:data:`CORRESPONDENCE_SAMPLING`), denser on the limbs than on the torso, because a
  limb is thin and mis-fitted easily while the torso is large and fits anyway.
* Markers (:data:`MARKER_NAMES`): a Vicon suit modelled on CMU's 41-marker set.  Each is
  given by a part, a knot parameter ``u`` and a rest-pose direction; the marker is the
  vertex of the ring nearest ``u`` whose ring direction is closest to that direction.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from posetrack.body.mesh import PART_NAMES, BodyMesh, PartLayout

__all__ = [
    "CORRESPONDENCE_SAMPLING",
    "MARKERS",
    "MARKER_NAMES",
    "MarkerSpec",
    "RingSampling",
    "correspondence_vertices",
    "end_effector_vertices",
    "marker_vertices",
]

IntArray = NDArray[np.int64]


def end_effector_vertices(mesh: BodyMesh) -> IntArray:
    """Vertex indices of the five end effectors, (5,) int64.

    Order: left hand, right hand, left foot, right foot, head (``END_EFFECTORS``): the
    finger-tip pole of each hand, the toe-tip pole of each foot and the top pole of the
    head.  Each lies exactly on its skeleton joint in the rest pose.
    """
    names = ("left_hand", "right_hand", "left_foot", "right_foot", "head")
    return np.array([mesh.part(n).end_pole for n in names], dtype=np.int64)


@dataclass(frozen=True)
class RingSampling:
    """How many vertices of a part go into the correspondence set.

    Attributes
    ----------
    rings : tuple of int
        Ring indices to sample (negative counts from the end).
    per_ring : int
        Vertices per sampled ring, evenly spaced around it; every other sampled ring is
        rotated by half a step so that the samples interleave.
    end_pole : bool
        Whether the end pole (a limb tip, the head top) is included.
    """

    rings: tuple[int, ...]
    per_ring: int
    end_pole: bool = False


_ARM = (
    ("upper_arm", RingSampling((1, 3, 4), 3)),
    ("forearm", RingSampling((1, 3, 4), 3)),
    ("hand", RingSampling((1, 3), 3, end_pole=True)),
)
_LEG = (
    ("thigh", RingSampling((1, 2, 3, 4, 5), 3)),
    ("shin", RingSampling((1, 3, 4), 3)),
    ("foot", RingSampling((1, 4, 6), 3, end_pole=True)),
)

#: Sampling of every part for the correspondence set (ring indices include cap rings).
CORRESPONDENCE_SAMPLING: Mapping[str, RingSampling] = MappingProxyType(
    {
        "torso": RingSampling((2, 4, 6, 8, 10), 4),
        "neck": RingSampling((2,), 4),
        "head": RingSampling((3, 6), 4, end_pole=True),
        **{f"{side}_{limb}": s for side in ("left", "right") for limb, s in _ARM},
        **{f"{side}_{limb}": s for side in ("left", "right") for limb, s in _LEG},
    }
)


def _sample_part(layout: PartLayout, s: RingSampling) -> list[int]:
    out: list[int] = []
    n = layout.n_around
    for k, ring in enumerate(s.rings):
        phase = 0.5 if k % 2 else 0.0
        around = np.floor((np.arange(s.per_ring) + phase) * n / s.per_ring).astype(np.int64)
        out.extend(layout.ring_vertex(ring, int(a)) for a in around)
    if s.end_pole:
        out.append(layout.end_pole)
    return out


def correspondence_vertices(mesh: BodyMesh) -> IntArray:
    """The correspondence set C_chi of §3.1 as vertex indices, (N,) int64, sorted.

    About 150 vertices, every part sampled (:data:`CORRESPONDENCE_SAMPLING`).
    """
    ids: list[int] = []
    for name in PART_NAMES:
        ids.extend(_sample_part(mesh.part(name), CORRESPONDENCE_SAMPLING[name]))
    return np.unique(np.array(ids, dtype=np.int64))


@dataclass(frozen=True)
class MarkerSpec:
    """Where a marker sits on the body.

    Attributes
    ----------
    name : str
        Vicon / CMU marker name.
    part : str
        Mesh part.
    u : float or None
        Knot parameter along the part (:class:`~posetrack.body.mesh.PartLayout`);
        ``None`` with ``pole`` set.
    direction : (3,) tuple of float
        Rest-pose direction from the ring centre (Y up, front +Z, left +X); need not be
        unit length.
    pole : {"start", "end"} or None
        Use a pole of the part instead of a ring vertex.
    """

    name: str
    part: str
    u: float | None
    direction: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pole: str | None = None


_F, _B, _U = (0.0, 0.0, 1.0), (0.0, 0.0, -1.0), (0.0, 1.0, 0.0)


def _sided(
    prefix: str, part: str, u: float, direction: tuple[float, float, float]
) -> tuple[MarkerSpec, MarkerSpec]:
    """A left marker and its mirror image (``x -> -x``) on the right side.

    ``part`` is a limb kind (``"thigh"``) or a central part (``"head"``, ``"torso"``).
    """
    mirror = (-direction[0], direction[1], direction[2])
    central = part in ("torso", "neck", "head")
    left = part if central else f"left_{part}"
    right = part if central else f"right_{part}"
    return (
        MarkerSpec(f"L{prefix}", left, u, direction),
        MarkerSpec(f"R{prefix}", right, u, mirror),
    )


#: The marker set: CMU's 41-marker Vicon suit without the two fifth-metatarsal markers
#: (LMT5, RMT5), 39 markers; left markers on +X.  ``u`` values: head 0.84 = forehead
#: height; torso 2.0 = base of the neck, 1.55 = sternum, 0.3 = iliac crests.
MARKERS: tuple[MarkerSpec, ...] = (
    *_sided("FHD", "head", 0.84, (0.5, 0.0, 0.866)),  # 30 degrees off the front
    *_sided("BHD", "head", 0.84, (0.5, 0.0, -0.866)),
    MarkerSpec("C7", "torso", 2.0, _B),
    MarkerSpec("T10", "torso", 1.3, _B),
    MarkerSpec("CLAV", "torso", 2.0, _F),
    MarkerSpec("STRN", "torso", 1.55, _F),
    MarkerSpec("RBAC", "torso", 1.6, (-0.5, 0.0, -1.0)),
    *_sided("SHO", "upper_arm", 0.0, _U),
    *_sided("UPA", "upper_arm", 0.5, _B),
    *_sided("ELB", "upper_arm", 1.0, _B),
    *_sided("FRM", "forearm", 0.5, _U),
    *_sided("WRA", "forearm", 1.0, _F),
    *_sided("WRB", "forearm", 1.0, _B),
    *_sided("FIN", "hand", 0.8, _U),
    *_sided("FWT", "torso", 0.3, (1.0, 0.0, 1.0)),
    *_sided("BWT", "torso", 0.3, (1.0, 0.0, -1.0)),
    *_sided("THI", "thigh", 0.5, (1.0, 0.0, 0.0)),
    *_sided("KNE", "thigh", 1.0, (1.0, 0.0, 0.0)),
    *_sided("SHN", "shin", 0.5, _F),
    *_sided("ANK", "shin", 1.0, (1.0, 0.0, 0.0)),
    MarkerSpec("LHEE", "left_foot", None, pole="start"),
    MarkerSpec("RHEE", "right_foot", None, pole="start"),
    *_sided("TOE", "foot", 0.7, _U),
)

#: Marker names, in the order of :func:`marker_vertices`.
MARKER_NAMES: tuple[str, ...] = tuple(m.name for m in MARKERS)


def _marker_vertex(mesh: BodyMesh, spec: MarkerSpec) -> int:
    layout = mesh.part(spec.part)
    if spec.pole == "start":
        return layout.start_pole
    if spec.pole == "end":
        return layout.end_pole
    if spec.u is None:
        raise ValueError(f"marker {spec.name}: needs u or pole")
    ring = layout.nearest_ring(spec.u)
    d = np.array(spec.direction, dtype=np.float64)
    around = int(np.argmax(layout.around_directions() @ d))
    return layout.ring_vertex(ring, around)


def marker_vertices(mesh: BodyMesh) -> IntArray:
    """Vertex index of every marker of :data:`MARKER_NAMES`, (M,) int64."""
    return np.array([_marker_vertex(mesh, m) for m in MARKERS], dtype=np.int64)
