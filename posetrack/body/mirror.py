"""Left–right mirroring of poses: reflection through the body's sagittal plane.

Strategy
--------
The reflection is ``M = diag(-1, 1, 1)`` (x → −x in the body frame: Y up, facing +Z,
left = +X), followed by swapping every left joint with its right partner (``σ``).  The
mirrored pose of a real pose is a real pose; the database adds them (SPEC "Beyond the
paper").

It is done on θ exactly, without refitting.  On a left–right symmetric skeleton
(``o_σ(j) = M o_j``, which :data:`~posetrack.body.skeleton.REST_DIRECTIONS` and equal left
and right bone lengths give), the mirrored pose needs the global rotations
``G'_j = M G_σ(j) M`` and hence the local rotations ``R'_j = M R_σ(j) M``.  For a rotation
about a unit axis ``a`` by an angle ``q``, ``M R(a, q) M = R(−M a, q)`` (``M`` is a
reflection, ``det M = −1``), and a product of such rotations maps factor by factor.  So:

* root position ``(x, y, z)`` → ``(−x, y, z)``; root ``(yaw, pitch, roll)`` →
  ``(−yaw, pitch, −roll)``, since ``−M`` keeps the X axis and reverses Y and Z;
* a ``rotvec`` group (shoulders, hips) ``v`` → ``−M v = (v_x, −v_y, −v_z)``, moved to the
  partner group;
* an ``axes`` group: each angle moves to the partner group's angle of the same rank, and
  keeps its sign when the partner's axis is ``−M a``, changes it when it is ``+M a``
  (posetrack's right-side axes are built as the mirrored left ones, so the arm and leg
  angles keep their sign; the spine's and neck's lateral bend and twist change theirs).

The map is a signed permutation of θ's values (:data:`MIRROR_SOURCE`,
:data:`MIRROR_SIGN`), derived at import from :data:`~posetrack.body.skeleton.DOF_GROUPS`
(an axis that is neither ``±M a`` would be an error there).  Mirroring twice is the
identity, exactly.  Every joint limit box maps onto itself, because the left and right
groups share their limits and the groups whose values change sign have limits symmetric
about zero (:func:`mirror_preserves_limits` checks it).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from posetrack.body.skeleton import (
    DOF_GROUPS,
    JOINT_INDEX,
    JOINT_NAMES,
    N_DOF,
    N_JOINTS,
    DofGroup,
    Skeleton,
    group_slice,
    theta_limits,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = [
    "MIRROR_JOINTS",
    "MIRROR_SIGN",
    "MIRROR_SOURCE",
    "is_symmetric",
    "mirror_joints",
    "mirror_preserves_limits",
    "mirror_theta",
]

_REFLECT = np.array([-1.0, 1.0, 1.0])


def _partner_name(name: str) -> str:
    if name.startswith("left_"):
        return "right_" + name[5:]
    if name.startswith("right_"):
        return "left_" + name[6:]
    return name


#: ``MIRROR_JOINTS[j]``: the joint whose mirror image is joint ``j`` (its left/right
#: partner, or ``j`` itself on the midline); an involution.
MIRROR_JOINTS: tuple[int, ...] = tuple(JOINT_INDEX[_partner_name(n)] for n in JOINT_NAMES)


def _group_map(group: DofGroup) -> tuple[list[int], list[float]]:
    """Source indices (into θ) and signs of the values of ``group`` in a mirrored θ."""
    partner_name = _partner_name(group.name)
    partner = next((g for g in DOF_GROUPS if g.name == partner_name), None)
    if partner is None or partner.kind != group.kind or partner.size != group.size:
        raise ValueError(f"DOF group {group.name} has no mirror partner {partner_name}")
    src = list(range(group_slice(partner).start, group_slice(partner).stop))
    if group.kind == "rotvec":
        return src, [1.0, -1.0, -1.0]
    signs: list[float] = []
    for a_own, a_partner in zip(group.axes, partner.axes, strict=True):
        image = -_REFLECT * np.asarray(a_partner)  # -M a of the partner's axis
        if np.allclose(image, a_own, atol=1e-12):
            signs.append(1.0)
        elif np.allclose(image, -np.asarray(a_own), atol=1e-12):
            signs.append(-1.0)
        else:
            raise ValueError(
                f"DOF group {group.name}: axis {a_own} is not the mirror image of "
                f"{partner.name}'s {a_partner}"
            )
    return src, signs


def _theta_map() -> tuple[IntArray, FloatArray]:
    src = [0, 1, 2, 3, 4, 5]
    sign = [-1.0, 1.0, 1.0, -1.0, 1.0, -1.0]  # root x; yaw, roll
    for g in DOF_GROUPS:
        s, g_sign = _group_map(g)
        src.extend(s)
        sign.extend(g_sign)
    out_src = np.array(src, dtype=np.int64)
    out_sign = np.array(sign)
    if out_src.shape != (N_DOF,) or sorted(out_src.tolist()) != list(range(N_DOF)):
        raise ValueError("the mirror map of θ is not a permutation")
    out_src.setflags(write=False)
    out_sign.setflags(write=False)
    return out_src, out_sign


#: ``mirror_theta(θ)[i] = MIRROR_SIGN[i] * θ[MIRROR_SOURCE[i]]``.
MIRROR_SOURCE: IntArray
MIRROR_SIGN: FloatArray
MIRROR_SOURCE, MIRROR_SIGN = _theta_map()


def mirror_theta(theta: NDArray[np.floating]) -> FloatArray:
    """The left–right mirrored poses of θ.

    Forward kinematics of the result on a symmetric skeleton (:func:`is_symmetric`) gives
    exactly :func:`mirror_joints` of the original's joints.

    Parameters
    ----------
    theta : (..., N_DOF) float
        Poses (radians, metres).

    Returns
    -------
    (..., N_DOF) float64
        A new array; ``mirror_theta(mirror_theta(t)) == t`` exactly.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.zeros(N_DOF)
    >>> t[0] = 0.25                       # root 25 cm to the left (+X)
    >>> float(mirror_theta(t)[0])
    -0.25
    """
    t = np.asarray(theta, dtype=np.float64)
    if t.shape[-1:] != (N_DOF,):
        raise ValueError(f"theta must end in {N_DOF} values, got shape {t.shape}")
    out: FloatArray = t[..., MIRROR_SOURCE] * MIRROR_SIGN
    return out


def mirror_joints(joints_m: NDArray[np.floating]) -> FloatArray:
    """Reflect joint positions through the plane x = 0 and swap left and right joints.

    Parameters
    ----------
    joints_m : (..., 20, 3) float
        Joint positions in the body frame (or any frame whose x = 0 plane is the mirror).

    Returns
    -------
    (..., 20, 3) float64
        ``out[..., j] = M @ joints_m[..., MIRROR_JOINTS[j]]`` with ``M = diag(-1, 1, 1)``.
    """
    p = np.asarray(joints_m, dtype=np.float64)
    if p.shape[-2:] != (N_JOINTS, 3):
        raise ValueError(f"joints must end in ({N_JOINTS}, 3), got shape {p.shape}")
    out: FloatArray = p[..., list(MIRROR_JOINTS), :] * _REFLECT
    return out


def is_symmetric(skeleton: Skeleton, *, atol_m: float = 1e-12) -> bool:
    """Whether every left bone has the length of its right partner (metres, ``atol_m``)."""
    b = skeleton.bone_lengths_m
    return bool(np.allclose(b, b[list(MIRROR_JOINTS)], rtol=0.0, atol=atol_m))


def mirror_preserves_limits() -> bool:
    """Whether the mirror map carries θ's limit box (:func:`theta_limits`) onto itself.

    A value that keeps its sign must have its partner's limits; a value that changes sign
    must have its partner's limits negated and swapped.
    """
    lo, hi = theta_limits()
    pos = MIRROR_SIGN > 0
    lo_img = np.where(pos, lo[MIRROR_SOURCE], -hi[MIRROR_SOURCE])
    hi_img = np.where(pos, hi[MIRROR_SOURCE], -lo[MIRROR_SOURCE])
    return bool(np.array_equal(lo_img, lo) and np.array_equal(hi_img, hi))
