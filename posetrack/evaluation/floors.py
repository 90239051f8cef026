"""Error floors: what each stage of the tracker reaches when it is helped by the truth.

End-to-end eq. 7 mixes every cause, and two runs differ by several millimetres of noise
(one long sequence can flip between two outcomes).  The floors are steadier measures,
one per frame and without feedback, so they say which stage limits the accuracy:

``fit``
    The tracker's body model fitted to the true joints by inverse kinematics
    (:func:`posetrack.body.ik.fit_theta`): the body-shape floor (the actor's bones
    differ from the model's).
``refine_truth``
    The local optimisation (§3.1) started from that fitted pose, against the frame's
    prepared cloud: the floor of the local optimisation.
``refine_previous``
    Started from the *previous* frame's fitted pose: what one frame of motion costs it
    (its capture range); the frame before the first is the first itself.
``database_nearest``
    The database pose nearest the fitted pose, by the normalised mean joint distance
    of ``db-info --coverage`` (pelvis at the origin, heading removed): the database's
    coverage of the motion.
``refine_database``
    That database pose placed with the true heading and pelvis and refined as the
    database hypothesis is (``localopt.iterations + db_extra_iterations``): the floor of
    the database hypothesis under a perfect lookup.

All are mean joint distances to the true joints in metres (the tracker frame ``W``),
NaN in frames whose prepared cloud has fewer than ``min_points`` points.  Beside them,
``effector_hidden`` says which of the five end effectors (feature order: left hand,
right hand, left foot, right foot, head) the depth camera cannot see: outside the
image, or behind a surface nearer than ``hidden_margin_m`` at its pixel.  A hidden
hand has no data to be fitted to, and none of the stages above can place it.
``effector_lost`` says which of the *visible* ones the preparation lost: no point of the
prepared cloud lies within ``lost_radius_m`` of the effector's joint (the hands that
"vanish in preparation").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from posetrack.body.ik import fit_theta
from posetrack.body.mesh import build_mesh
from posetrack.body.skeleton import END_EFFECTORS, JOINT_NAMES, forward_kinematics
from posetrack.body.vertex_sets import correspondence_vertices
from posetrack.camera import Camera, project
from posetrack.database.coverage import coverage_of_joints
from posetrack.database.normalize import normalize_theta
from posetrack.database.store import PoseDatabase
from posetrack.io.sequence import Sequence
from posetrack.tracking.frames import cam_to_world
from posetrack.tracking.kinematics import SkinModel
from posetrack.tracking.localopt import refine
from posetrack.tracking.prepare import prepare
from posetrack.tracking.tracker import TrackerParams
from posetrack.tracking.voting import OcclusionMap

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

__all__ = ["FLOORS", "SequenceFloors", "effectors_hidden", "effectors_lost", "sequence_floors"]

#: The floors, in the order of the module docstring.
FLOORS = ("fit", "refine_truth", "refine_previous", "database_nearest", "refine_database")


@dataclass(frozen=True, eq=False)
class SequenceFloors:
    """The floors of one sequence (module docstring).

    Attributes
    ----------
    name : str
    errors_m : dict of str to (F,) float64
        Per floor (:data:`FLOORS`), the mean joint distance of each frame, metres; NaN
        where the frame has too few points.
    effector_hidden : (F, 5) bool
        End effectors the depth camera cannot see (feature order).
    effector_lost : (F, 5) bool
        Visible end effectors with no prepared cloud point near them
        (:func:`effectors_lost`); False where hidden.
    """

    name: str
    errors_m: dict[str, FloatArray]
    effector_hidden: BoolArray
    effector_lost: BoolArray

    def summary(self) -> dict[str, float | int]:
        """Means over the usable frames, in mm, and the hidden shares."""
        out: dict[str, float | int] = {"n_frames": int(self.effector_hidden.shape[0])}
        for k in FLOORS:
            v = self.errors_m[k]
            out[f"{k}_mm"] = float(np.nanmean(v) * 1e3) if np.isfinite(v).any() else float("nan")
        hands = self.effector_hidden[:, :2]
        out["hand_hidden_share"] = float(hands.mean()) if hands.size else 0.0
        out["frames_with_hidden_effector"] = float(self.effector_hidden.any(axis=1).mean())
        visible = int((~hands).sum())
        lost = int(self.effector_lost[:, :2].sum())
        out["hands_visible"] = visible
        out["hands_lost"] = lost
        out["visible_hand_lost_share"] = lost / visible if visible else 0.0
        return out


def effectors_hidden(
    joints_cam: NDArray[np.floating],
    depth_m: NDArray[np.floating],
    camera: Camera,
    margin_m: float = 0.15,
) -> BoolArray:
    """Which end effectors the depth camera cannot see.

    Parameters
    ----------
    joints_cam : (F, 20, 3) float
        Joints, metres, camera frame.
    depth_m : (F, H, W) float
        The depth frames, metres, in ``camera.depth_kind`` (0 or NaN: no return).
    camera : Camera
    margin_m : float
        An effector is hidden when the depth seen at its pixel is nearer than its own by
        more than this, metres (joints lie a few cm behind the skin).

    Returns
    -------
    (F, 5) bool
        Feature order (left hand, right hand, left foot, right foot, head); True outside
        the image (or behind the camera) and behind a nearer surface.
    """
    j = np.asarray(joints_cam, dtype=np.float64)
    p = j[:, [JOINT_NAMES.index(n) for n in END_EFFECTORS], :]  # (F, 5, 3)
    uv, depth = project(p, camera)  # depth in the camera's depth kind, as the frames
    h, w = camera.shape
    with np.errstate(invalid="ignore"):
        col = np.rint(uv[..., 0])
        row = np.rint(uv[..., 1])
        inside = (p[..., 2] > 0) & (col >= 0) & (col < w) & (row >= 0) & (row < h)
    hidden = ~inside
    k, i = np.nonzero(inside)
    seen = np.asarray(depth_m)[k, row[k, i].astype(np.int64), col[k, i].astype(np.int64)]
    seen = seen.astype(np.float64)
    # no return at the pixel (0, NaN): nothing in front of the effector either
    with np.errstate(invalid="ignore"):
        hidden[k, i] = np.isfinite(seen) & (seen > 0) & (seen < depth[k, i] - margin_m)
    out: BoolArray = hidden
    return out


def effectors_lost(
    effectors_w: NDArray[np.floating],
    cloud_tree: cKDTree,
    visible: NDArray[np.bool_],
    radius_m: float = 0.1,
) -> BoolArray:
    """Which visible end effectors have no cloud point within ``radius_m``.

    Parameters
    ----------
    effectors_w : (5, 3) float
        The end effectors' joints, metres, in the cloud's frame.
    cloud_tree : cKDTree
        Over the prepared cloud (it may be empty: then every visible effector is lost).
    visible : (5,) bool
        Which effectors the camera sees (``~effectors_hidden``).
    radius_m : float
        Joints lie a few cm inside the body: 0.1 m finds the surface of a hand or foot.

    Returns
    -------
    (5,) bool
        False where not visible.
    """
    vis = np.asarray(visible, dtype=bool)
    out = np.zeros(vis.shape[0], dtype=bool)
    if cloud_tree.n == 0:
        out[:] = vis
        return out
    d, _ = cloud_tree.query(np.asarray(effectors_w, dtype=np.float64), k=1, workers=1)
    out[:] = vis & ~(d <= radius_m)
    return out


def sequence_floors(
    seq: Sequence,
    db: PoseDatabase,
    params: TrackerParams | None = None,
    *,
    hidden_margin_m: float = 0.15,
    lost_radius_m: float = 0.1,
    progress: Callable[[int, int], None] | None = None,
) -> SequenceFloors:
    """The floors of a rendered sequence (module docstring).

    Parameters
    ----------
    seq : Sequence
        With depth frames and ground truth (``joints_cam``).
    db : PoseDatabase
        Its body model is the tracker's.
    params : TrackerParams, optional
        The tracker's parameters (preparation, local optimisation, the database
        hypothesis' extra iterations).  Default: the defaults.
    hidden_margin_m : float
        An end effector is hidden when the surface seen at its pixel is nearer than its
        own depth by more than this (joints lie inside the body, a few cm behind the
        skin), metres.
    lost_radius_m : float
        A visible end effector is lost when no cloud point lies within this of its
        joint, metres (:func:`effectors_lost`).
    progress : callable, optional
        Called as ``progress(done, total)`` after every frame.

    Returns
    -------
    SequenceFloors

    Raises
    ------
    ValueError
        When the sequence has no depth frames or no ground-truth joints.
    """
    if seq.depth_m is None or seq.joints_cam is None:
        raise ValueError(f"{seq.name}: the floors need depth frames and ground-truth joints")
    prm = params if params is not None else TrackerParams()
    skel = db.skeleton
    mesh = build_mesh(skel)
    corr = SkinModel.build(skel, mesh, correspondence_vertices(mesh))  # C_χ, as the tracker's
    lo = prm.localopt
    db_lo = replace(lo, iterations=lo.iterations + prm.loop.db_extra_iterations)
    joints_w = cam_to_world(seq.joints_cam)
    f = int(joints_w.shape[0])
    fit, _ = fit_theta(joints_w, skel)
    fit_joints, _ = forward_kinematics(fit, skel)
    cov = coverage_of_joints(db, forward_kinematics(normalize_theta(fit), skel)[0], seq.name)
    errors = {k: np.full(f, np.nan) for k in FLOORS}
    errors["database_nearest"] = cov.distance_m.astype(np.float64)
    prep = replace(prm.prep, resolution=prm.loop.resolution)
    hidden = effectors_hidden(seq.joints_cam, seq.depth_m, seq.camera, hidden_margin_m)
    lost = np.zeros(hidden.shape, dtype=bool)
    eff = [JOINT_NAMES.index(n) for n in END_EFFECTORS]

    def err(theta: FloatArray, k: int) -> float:
        j, _ = forward_kinematics(theta, skel)
        return float(np.linalg.norm(j - joints_w[k], axis=-1).mean())

    for k in range(f):
        frame = prepare(seq.depth_m[k], seq.background_m, seq.camera, prep)
        errors["fit"][k] = float(np.linalg.norm(fit_joints[k] - joints_w[k], axis=-1).mean())
        cloud = frame.cloud_w
        tree = cKDTree(cloud)
        # the cloud may be scaled about its centroid (prep.cloud_scale): so are the joints
        c, s = frame.centroid_w, prep.cloud_scale
        at = joints_w[k, eff] if cloud.shape[0] == 0 else c + s * (joints_w[k, eff] - c)
        lost[k] = effectors_lost(at, tree, ~hidden[k], lost_radius_m)
        if frame.cloud_w.shape[0] >= prm.loop.min_points:
            occ = None  # what the tracker's refinements leave out (``refine_occlusion``)
            if prm.loop.refine_occlusion:
                occ = OcclusionMap.of_frame(frame, prep.cloud_scale, prm.loop.occlusion_margin_m)
            errors["refine_truth"][k] = err(refine(fit[k], tree, cloud, corr, lo, occ).theta, k)
            start = fit[max(k - 1, 0)]
            errors["refine_previous"][k] = err(refine(start, tree, cloud, corr, lo, occ).theta, k)
            th = db.theta[int(cov.nearest[k])].copy()
            th[3] = fit[k, 3]
            th[0:3] = 0.0
            th[0:3] = fit_joints[k, 0] - forward_kinematics(th, skel)[0][0]
            errors["refine_database"][k] = err(refine(th, tree, cloud, corr, db_lo, occ).theta, k)
        if progress is not None:
            progress(k + 1, f)
    return SequenceFloors(seq.name, errors, hidden, lost)
