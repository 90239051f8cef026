"""A z-buffer triangle rasteriser for depth images (numba kernel), used by the simulator
(``posetrack.synth``) and by the tracker (``auto_scale``); it depends on the camera only.

Strategy
--------
Triangles are given in the camera frame (:mod:`posetrack.camera`: metres, x right,
y down, z forward).  For each triangle:

1. **Depth from the plane.**  The supporting plane ``n · p = d`` (``n`` the
   unnormalised normal, ``d = n · p0``) is intersected exactly with the ray of each
   pixel: pixel ``(u, v)`` looks along ``r = ((u − cx)/fx, (v − cy)/fy, 1)``, so the
   point it sees has ``z = d / (n · r)`` and ``n · r = a u + b v + c`` is linear in
   ``(u, v)``.  This is the exact ray–plane intersection and therefore perspective
   correct (``1/z`` is linear in screen space).
2. **Near-plane clipping.**  The triangle is clipped against ``z >= near_m``
   (Sutherland–Hodgman against one plane: the result has 0, 3 or 4 vertices and is
   split into one or two triangles).  Clipping changes only *which* pixels are covered;
   their depth still comes from the plane of the original triangle, so no pixel reads a
   depth below ``near_m``.  A triangle wholly behind the near plane draws nothing.
3. **Coverage.**  The clipped triangle is projected (``u = fx x/z + cx``) and every
   pixel centre inside its clamped bounding box is tested with the three edge functions.
   The sign of the projected area is folded into the test, so both windings are drawn
   (no back-face culling).  The test is inclusive: a pixel centre exactly on an edge is
   covered by both triangles that share the edge (harmless for a z-buffer, and no
   cracks).
4. **Depth test.**  A pixel is written when its depth is strictly less than the stored
   one, so the nearest surface wins whatever the drawing order (for exactly equal
   depths the first drawn triangle keeps the pixel).  Each face is processed with its
   vertex indices sorted, so the depths do not depend, to the last bit, on the winding
   or on which vertex a face lists first.

Pixel ``(u, v)`` is sampled at its centre, which is at the integer coordinates
``(u, v)`` (column, row) as in :mod:`posetrack.camera`.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from posetrack.camera import Camera, DepthKind, ray_directions

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["DEFAULT_NEAR_M", "rasterize", "zbuffer_to_depth"]

#: Default near clipping distance, metres (camera-frame z).
DEFAULT_NEAR_M = 0.05


@numba.njit(cache=True)
def _draw_clipped(
    q: FloatArray,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    a: float,
    b: float,
    c: float,
    dplane: float,
    near: float,
    face: int,
    zbuf: FloatArray,
    tri: NDArray[np.int32],
) -> None:
    """Rasterise one triangle ``q`` (3, 3), all vertices at ``z >= near``."""
    height, width = zbuf.shape
    u0 = fx * q[0, 0] / q[0, 2] + cx
    v0 = fy * q[0, 1] / q[0, 2] + cy
    u1 = fx * q[1, 0] / q[1, 2] + cx
    v1 = fy * q[1, 1] / q[1, 2] + cy
    u2 = fx * q[2, 0] / q[2, 2] + cx
    v2 = fy * q[2, 1] / q[2, 2] + cy
    area = (u1 - u0) * (v2 - v0) - (v1 - v0) * (u2 - u0)
    if area == 0.0 or not math.isfinite(area):
        return
    s = 1.0 if area > 0.0 else -1.0
    umin = max(0.0, math.ceil(min(u0, u1, u2)))
    umax = min(width - 1.0, math.floor(max(u0, u1, u2)))
    vmin = max(0.0, math.ceil(min(v0, v1, v2)))
    vmax = min(height - 1.0, math.floor(max(v0, v1, v2)))
    if umin > umax or vmin > vmax:
        return
    for vi in range(int(vmin), int(vmax) + 1):
        v = float(vi)
        for ui in range(int(umin), int(umax) + 1):
            u = float(ui)
            e0 = s * ((u1 - u0) * (v - v0) - (v1 - v0) * (u - u0))
            if e0 < 0.0:
                continue
            e1 = s * ((u2 - u1) * (v - v1) - (v2 - v1) * (u - u1))
            if e1 < 0.0:
                continue
            e2 = s * ((u0 - u2) * (v - v2) - (v0 - v2) * (u - u2))
            if e2 < 0.0:
                continue
            den = a * u + b * v + c
            if den == 0.0:
                continue
            z = dplane / den
            if z >= near and z < zbuf[vi, ui]:
                zbuf[vi, ui] = z
                tri[vi, ui] = face


@numba.njit(cache=True)
def _rasterize_kernel(
    verts: FloatArray,
    faces: IntArray,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    near: float,
    zbuf: FloatArray,
    tri: NDArray[np.int32],
) -> None:
    """Draw every face into ``zbuf`` / ``tri`` in place (module docstring)."""
    poly = np.empty((4, 3))
    sub = np.empty((3, 3))
    p = np.empty((3, 3))
    for f in range(faces.shape[0]):
        # canonical vertex order (sorted indices): the result does not depend on the
        # winding or on which vertex a face lists first, to the last bit
        i0, i1, i2 = faces[f, 0], faces[f, 1], faces[f, 2]
        if i0 > i1:
            i0, i1 = i1, i0
        if i1 > i2:
            i1, i2 = i2, i1
        if i0 > i1:
            i0, i1 = i1, i0
        ok = True
        for j in range(3):
            p[0, j] = verts[i0, j]
            p[1, j] = verts[i1, j]
            p[2, j] = verts[i2, j]
        for k in range(3):
            for j in range(3):
                if not math.isfinite(p[k, j]):
                    ok = False
        if not ok:
            continue
        if p[0, 2] < near and p[1, 2] < near and p[2, 2] < near:
            continue
        # supporting plane n . x = dplane
        e1x = p[1, 0] - p[0, 0]
        e1y = p[1, 1] - p[0, 1]
        e1z = p[1, 2] - p[0, 2]
        e2x = p[2, 0] - p[0, 0]
        e2y = p[2, 1] - p[0, 1]
        e2z = p[2, 2] - p[0, 2]
        nx = e1y * e2z - e1z * e2y
        ny = e1z * e2x - e1x * e2z
        nz = e1x * e2y - e1y * e2x
        dplane = nx * p[0, 0] + ny * p[0, 1] + nz * p[0, 2]
        if dplane == 0.0:
            continue  # the plane passes through the centre of projection: edge-on
        a = nx / fx
        b = ny / fy
        c = nz - a * cx - b * cy
        # clip against z >= near (Sutherland-Hodgman, one plane)
        n_out = 0
        for k in range(3):
            kn = (k + 1) % 3
            za = p[k, 2]
            zb = p[kn, 2]
            if za >= near:
                for j in range(3):
                    poly[n_out, j] = p[k, j]
                n_out += 1
            if (za >= near) != (zb >= near):
                t = (near - za) / (zb - za)
                for j in range(3):
                    poly[n_out, j] = p[k, j] + t * (p[kn, j] - p[k, j])
                poly[n_out, 2] = near
                n_out += 1
        for m in range(1, n_out - 1):
            for j in range(3):
                sub[0, j] = poly[0, j]
                sub[1, j] = poly[m, j]
                sub[2, j] = poly[m + 1, j]
            _draw_clipped(sub, fx, fy, cx, cy, a, b, c, dplane, near, f, zbuf, tri)


def rasterize(
    vertices_cam: NDArray[np.floating],
    faces: NDArray[np.integer],
    camera: Camera,
    *,
    zbuf: NDArray[np.floating] | None = None,
    near_m: float = DEFAULT_NEAR_M,
) -> tuple[FloatArray, NDArray[np.int32]]:
    """Render triangles into a z-buffer.

    Parameters
    ----------
    vertices_cam : (V, 3) float
        Vertex positions, metres, camera frame (x right, y down, z forward).
    faces : (T, 3) int
        Vertex indices of each triangle; either winding is drawn.
    camera : Camera
        Intrinsics and image size.
    zbuf : (H, W) float, optional
        Initial z-buffer (camera-frame z, metres, ``+inf`` where empty), e.g. the
        background of :func:`posetrack.synth.scene.render_background`.  It is not
        modified; where it stays nearer, the output keeps its value with ``tri = -1``.
    near_m : float
        Near clipping distance, metres: only surface points with ``z >= near_m`` are
        drawn.

    Returns
    -------
    z : (H, W) float64
        Camera-frame z of the nearest surface at each pixel centre, metres; ``+inf``
        where nothing was drawn.
    tri : (H, W) int32
        Index of the triangle seen at each pixel, ``-1`` where none.

    Notes
    -----
    Triangles with a non-finite vertex are skipped.  See the module docstring for the
    algorithm.

    Examples
    --------
    >>> import numpy as np
    >>> from posetrack.camera import camera_profile
    >>> cam = camera_profile("sr4000")
    >>> square = np.array([[-1, -1, 2.5], [1, -1, 2.5], [1, 1, 2.5], [-1, 1, 2.5]])
    >>> z, tri = rasterize(square, np.array([[0, 1, 2], [0, 2, 3]]), cam)
    >>> float(z[72, 88])
    2.5
    """
    v = np.ascontiguousarray(vertices_cam, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices_cam must have shape (V, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"faces must have shape (T, 3), got {f.shape}")
    if f.size and (f.min() < 0 or f.max() >= v.shape[0]):
        raise ValueError(f"face indices must be in [0, {v.shape[0]}), got {f.min()}..{f.max()}")
    if not (math.isfinite(near_m) and near_m > 0.0):
        raise ValueError(f"near_m must be positive and finite, got {near_m}")
    if zbuf is None:
        z = np.full(camera.shape, np.inf)
    else:
        z = np.array(zbuf, dtype=np.float64, order="C", copy=True)
        if z.shape != camera.shape:
            raise ValueError(f"zbuf shape {z.shape} is not the camera's {camera.shape}")
    tri = np.full(camera.shape, -1, dtype=np.int32)
    _rasterize_kernel(
        v,
        f,
        float(camera.fx),
        float(camera.fy),
        float(camera.cx),
        float(camera.cy),
        float(near_m),
        z,
        tri,
    )
    return z, tri


def zbuffer_to_depth(
    z: NDArray[np.floating],
    camera: Camera,
    *,
    kind: DepthKind | None = None,
    max_range_m: float = math.inf,
) -> FloatArray:
    """A depth image from a z-buffer.

    Parameters
    ----------
    z : (H, W) float
        Camera-frame z, metres, ``+inf`` (or any non-finite value) where nothing.
    camera : Camera
    kind : {"radial", "z"}, optional
        Depth kind of the output; default ``camera.depth_kind``.  ``radial`` is
        ``z * |r|`` with ``r`` the pixel's ray ``((u − cx)/fx, (v − cy)/fy, 1)``.
    max_range_m : float
        Depths (of the output kind) beyond this are "no return".

    Returns
    -------
    (H, W) float64
        Depth, metres; 0 where there is no return.
    """
    zz = np.asarray(z, dtype=np.float64)
    if zz.shape != camera.shape:
        raise ValueError(f"z-buffer shape {zz.shape} is not the camera's {camera.shape}")
    k = camera.depth_kind if kind is None else kind
    valid = np.isfinite(zz) & (zz > 0.0)
    d = np.where(valid, zz, 0.0)
    if k == "radial":
        d = d * np.linalg.norm(ray_directions(camera), axis=-1)
    elif k != "z":
        raise ValueError(f"depth kind must be 'radial' or 'z', got {k!r}")
    d[d > max_range_m] = 0.0
    return d
