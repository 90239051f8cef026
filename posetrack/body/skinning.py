"""Linear blend skinning of the body mesh, vectorised over frames.

A vertex ``v`` with bones ``b_k`` and weights ``w_k`` moves to
``sum_k w_k (R_{b_k} v + t_{b_k})`` where ``(R_j, t_j)`` are the segment transforms of
:func:`posetrack.body.skeleton.segment_transforms`.  The blended matrix
``M = sum_k w_k R_{b_k}`` and translation ``t = sum_k w_k t_{b_k}`` are formed first, so
the work per vertex is one 3x3 product whatever ``K`` is.  The tracker calls this per
frame on 5 to 200 vertices, so ``vertex_ids`` restricts all of it to a subset.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from posetrack.body.mesh import BodyMesh
from posetrack.body.skeleton import Skeleton, segment_transforms

__all__ = ["skin", "skin_transforms"]

FloatArray = NDArray[np.float64]


def skin_transforms(
    rot: FloatArray,
    trans_m: FloatArray,
    rest_vertices_m: FloatArray,
    bone_ids: NDArray[np.integer],
    bone_weights: FloatArray,
) -> FloatArray:
    """Skin vertices with given bone transforms (the array kernel of :func:`skin`).

    Parameters
    ----------
    rot : (F, B, 3, 3) float64
        Bone rotations.
    trans_m : (F, B, 3) float64
        Bone translations, metres.
    rest_vertices_m : (n, 3) float64
        Rest positions of the vertices, metres.
    bone_ids : (n, K) int
        Bones of each vertex.
    bone_weights : (n, K) float64
        Their weights (rows sum to 1).

    Returns
    -------
    (F, n, 3) float64
        Skinned positions, metres.
    """
    r = rot[:, bone_ids]  # (F, n, K, 3, 3)
    m = np.einsum("fnkab,nk->fnab", r, bone_weights)
    t = np.einsum("fnka,nk->fna", trans_m[:, bone_ids], bone_weights)
    out: FloatArray = np.einsum("fnab,nb->fna", m, rest_vertices_m) + t
    return out


def skin(
    theta: NDArray[np.floating] | Sequence[float],
    skeleton: Skeleton,
    mesh: BodyMesh,
    vertex_ids: NDArray[np.integer] | Sequence[int] | None = None,
) -> FloatArray:
    """Posed mesh vertices by linear blend skinning.

    Parameters
    ----------
    theta : (F, N_DOF) or (N_DOF,) float
        Poses (:mod:`posetrack.body.skeleton`).
    skeleton : Skeleton
        Bone lengths used for the bone transforms; normally ``mesh.skeleton``, since the
        rest mesh was built on it.
    mesh : BodyMesh
        Rest vertices and skinning weights.
    vertex_ids : (n,) int, optional
        Skin only these vertices (in this order).  Default: all ``V``.

    Returns
    -------
    (F, n, 3) float64, or (n, 3) for a single pose
        Vertex positions, metres, in the frame of the root translation.

    Examples
    --------
    >>> import numpy as np
    >>> from posetrack.body.mesh import build_mesh
    >>> from posetrack.body.skeleton import N_DOF, default_skeleton
    >>> sk = default_skeleton()
    >>> mesh = build_mesh(sk)
    >>> v = skin(np.zeros(N_DOF), sk, mesh)
    >>> bool(np.allclose(v, mesh.rest_vertices_m))
    True
    """
    rot, trans = segment_transforms(theta, skeleton)
    single = rot.ndim == 3
    if single:
        rot = rot[None]
        trans = trans[None]
    if vertex_ids is None:
        rest = mesh.rest_vertices_m
        ids = mesh.bone_ids
        w = mesh.bone_weights
    else:
        sel = np.asarray(vertex_ids, dtype=np.int64)
        if sel.ndim != 1:
            raise ValueError(f"vertex_ids must be one-dimensional, got shape {sel.shape}")
        rest = mesh.rest_vertices_m[sel]
        ids = mesh.bone_ids[sel]
        w = mesh.bone_weights[sel]
    out = skin_transforms(rot, trans, rest, ids, w)
    return out[0] if single else out
