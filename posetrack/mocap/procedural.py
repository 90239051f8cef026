"""Procedural motions: a built-in default when no motion-capture data is at hand.

A fresh checkout without the CMU files can still build a pose database and, later, a
benchmark: these motions are smooth periodic joint-angle curves (a walk, waving, squats,
kicks, punches, jumping jacks, a turn on the spot, reaching), deterministic for a given
seed, on the default skeleton.  They are no substitute for real motion capture (their
poses are far less varied), and every output made from them says so in its provenance.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from posetrack.body.rotations import matrix_to_rotvec, rotx, rotz
from posetrack.body.skeleton import N_DOF, Skeleton, default_skeleton, group_slice, theta_limits
from posetrack.mocap.bvh_write import write_bvh

FloatArray = NDArray[np.float64]

__all__ = ["PROCEDURAL_MOTIONS", "ProceduralParams", "procedural_motion", "write_procedural_set"]


#: Height of the pelvis above the floor in the standing pose of the default body (metres).
PELVIS_HEIGHT_M = 0.92


@dataclass(frozen=True)
class ProceduralParams:
    """Parameters of the procedural motions.

    Attributes
    ----------
    fps : float
        Frames per second (CMU's 120 Hz by default).
    seconds : float
        Length of each motion.
    seed : int
        Seeds the small per-motion variations (amplitudes, phases, tempo).
    """

    fps: float = 120.0
    seconds: float = 4.0
    seed: int = 0


def _arm(side: str, down_deg: FloatArray, forward_deg: FloatArray) -> tuple[slice, FloatArray]:
    """Shoulder rotation vector: lower the arm from the T-pose, then swing it forward."""
    sign = 1.0 if side == "left" else -1.0
    r = rotx(np.deg2rad(-forward_deg)) @ rotz(np.deg2rad(-sign * down_deg))
    return group_slice(f"{side}_shoulder"), matrix_to_rotvec(r)


def _leg(side: str, forward_deg: FloatArray, out_deg: FloatArray) -> tuple[slice, FloatArray]:
    """Hip rotation vector: swing the leg forward and out to the side."""
    sign = 1.0 if side == "left" else -1.0
    r = rotz(np.deg2rad(sign * out_deg)) @ rotx(np.deg2rad(-forward_deg))
    return group_slice(f"{side}_hip"), matrix_to_rotvec(r)


def _base(n: int) -> FloatArray:
    return np.zeros((n, N_DOF))


def _set(th: FloatArray, item: tuple[slice, FloatArray]) -> None:
    th[:, item[0]] = item[1]


def _walk(t: FloatArray, rng: np.random.Generator) -> FloatArray:
    f = 0.9 + 0.2 * rng.random()
    w = 2 * np.pi * f * t
    th = _base(t.size)
    th[:, 2] = 1.1 * t  # forward along +Z
    th[:, 1] = 0.02 * np.cos(2 * w)
    for side, ph in (("left", 0.0), ("right", np.pi)):
        _set(th, _leg(side, 25 * np.sin(w + ph), np.full(t.size, 3.0)))
        th[:, group_slice(f"{side}_knee")] = np.deg2rad(30 + 30 * np.sin(w + ph - np.pi / 2))[
            :, None
        ]
        th[:, group_slice(f"{side}_ankle")] = np.deg2rad(10 * np.sin(w + ph))[:, None] * [1, 0]
        _set(th, _arm(side, np.full(t.size, 80.0), -20 * np.sin(w + ph)))
        th[:, group_slice(f"{side}_elbow")] = np.deg2rad(20 + 10 * np.sin(w + ph))[:, None]
    th[:, group_slice("upper_spine")] = np.deg2rad(np.stack([5 + 0 * t, 0 * t, 6 * np.sin(w)], 1))
    return th


def _wave(t: FloatArray, rng: np.random.Generator) -> FloatArray:
    f = 1.2 + 0.4 * rng.random()
    w = 2 * np.pi * f * t
    th = _base(t.size)
    _set(th, _arm("left", np.full(t.size, 80.0), np.zeros(t.size)))
    _set(th, _arm("right", np.full(t.size, -40.0) + 10 * np.sin(w), 20 + 0 * t))
    th[:, group_slice("right_elbow")] = np.deg2rad(70 + 35 * np.sin(w))[:, None]
    th[:, group_slice("neck")] = np.deg2rad(np.stack([5 * np.sin(w / 2), 8 * np.sin(w / 3)], 1))
    return th


def _squat(t: FloatArray, rng: np.random.Generator) -> FloatArray:
    f = 0.4 + 0.2 * rng.random()
    s = 0.5 - 0.5 * np.cos(2 * np.pi * f * t)  # 0 standing .. 1 deep
    th = _base(t.size)
    knee = 110 * s
    hip = 90 * s
    th[:, 1] = -0.40 * s  # the pelvis goes down
    for side in ("left", "right"):
        _set(th, _leg(side, hip, np.full(t.size, 8.0)))
        th[:, group_slice(f"{side}_knee")] = np.deg2rad(knee)[:, None]
        th[:, group_slice(f"{side}_ankle")] = np.deg2rad(-25 * s)[:, None] * [1, 0]
        _set(th, _arm(side, 80 - 80 * s, 90 * s))
    th[:, group_slice("lower_spine")] = np.deg2rad(np.stack([30 * s, 0 * s, 0 * s], 1))
    return th


def _kick(t: FloatArray, rng: np.random.Generator) -> FloatArray:
    f = 0.6 + 0.3 * rng.random()
    k = np.clip(np.sin(2 * np.pi * f * t), 0, None) ** 2
    th = _base(t.size)
    _set(th, _leg("right", 85 * k, np.zeros(t.size)))
    th[:, group_slice("right_knee")] = np.deg2rad(70 * (1 - k) * (k > 0.05))[:, None]
    _set(th, _leg("left", np.zeros(t.size), np.full(t.size, 4.0)))
    for side in ("left", "right"):
        _set(th, _arm(side, 50 + 10 * k, 30 * k))
        th[:, group_slice(f"{side}_elbow")] = np.deg2rad(60 + 0 * t)[:, None]
    th[:, group_slice("lower_spine")] = np.deg2rad(np.stack([-10 * k, 0 * k, 0 * k], 1))
    return th


def _punch(t: FloatArray, rng: np.random.Generator) -> FloatArray:
    f = 0.8 + 0.4 * rng.random()
    w = 2 * np.pi * f * t
    th = _base(t.size)
    for side, ph in (("left", 0.0), ("right", np.pi)):
        p = np.clip(np.sin(w + ph), 0, None)
        _set(th, _arm(side, 80 - 75 * p, 10 + 80 * p))
        th[:, group_slice(f"{side}_elbow")] = np.deg2rad(130 * (1 - p) + 5)[:, None]
        _set(th, _leg(side, np.full(t.size, 15.0), np.full(t.size, 8.0)))
        th[:, group_slice(f"{side}_knee")] = np.deg2rad(20 + 0 * t)[:, None]
    th[:, group_slice("upper_spine")] = np.deg2rad(np.stack([0 * t, 0 * t, 20 * np.sin(w)], 1))
    return th


def _jacks(t: FloatArray, rng: np.random.Generator) -> FloatArray:
    f = 0.7 + 0.3 * rng.random()
    s = 0.5 - 0.5 * np.cos(2 * np.pi * f * t)
    th = _base(t.size)
    th[:, 1] = 0.08 * np.abs(np.sin(2 * np.pi * f * t))
    for side in ("left", "right"):
        _set(th, _arm(side, 85 - 150 * s, np.zeros(t.size)))
        _set(th, _leg(side, np.zeros(t.size), 2 + 18 * s))
    return th


def _turn(t: FloatArray, rng: np.random.Generator) -> FloatArray:
    th = _walk(t, rng)
    th[:, 0:3] = 0.0
    th[:, 3] = np.deg2rad(60) * np.sin(2 * np.pi * 0.25 * t)
    return th


def _reach(t: FloatArray, rng: np.random.Generator) -> FloatArray:
    f = 0.3 + 0.2 * rng.random()
    w = 2 * np.pi * f * t
    th = _base(t.size)
    a = 0.5 - 0.5 * np.cos(w)
    _set(th, _arm("left", 80 - 130 * a, 40 * a))
    _set(th, _arm("right", 80 - 60 * np.sin(w / 2) ** 2, 70 * np.sin(w / 2) ** 2))
    th[:, group_slice("lower_spine")] = np.deg2rad(np.stack([10 * a, -15 * a, 10 * a], 1))
    th[:, group_slice("left_wrist")] = np.deg2rad(np.stack([30 * a, 0 * a], 1))
    return th


#: name -> generator of θ (F, N_DOF) from times (F,) seconds.
PROCEDURAL_MOTIONS: dict[str, Callable[[FloatArray, np.random.Generator], FloatArray]] = {
    "walk": _walk,
    "wave": _wave,
    "squat": _squat,
    "kick": _kick,
    "punch": _punch,
    "jacks": _jacks,
    "turn": _turn,
    "reach": _reach,
}


def procedural_motion(name: str, params: ProceduralParams | None = None) -> FloatArray:
    """θ of one procedural motion, (F, N_DOF), within the joint limits.

    Parameters
    ----------
    name : str
        One of :data:`PROCEDURAL_MOTIONS`.
    params : ProceduralParams, optional
    """
    prm = params if params is not None else ProceduralParams()
    if name not in PROCEDURAL_MOTIONS:
        raise KeyError(
            f"unknown procedural motion {name!r} (known: {', '.join(PROCEDURAL_MOTIONS)})"
        )
    n = max(2, round(prm.seconds * prm.fps))
    t = np.arange(n) / prm.fps
    idx = list(PROCEDURAL_MOTIONS).index(name)
    rng = np.random.default_rng([prm.seed, idx])
    th = PROCEDURAL_MOTIONS[name](t, rng)
    th[:, 1] += PELVIS_HEIGHT_M
    lo, hi = theta_limits()
    out: FloatArray = np.clip(th, lo, hi)
    return out


def write_procedural_set(
    folder: str | Path,
    params: ProceduralParams | None = None,
    *,
    names: tuple[str, ...] | None = None,
    skeleton: Skeleton | None = None,
) -> list[Path]:
    """Write procedural motions as BVH files (``<name>.bvh``) into ``folder``.

    Returns
    -------
    list of Path
        The files written, in :data:`PROCEDURAL_MOTIONS` order.
    """
    prm = params if params is not None else ProceduralParams()
    skel = skeleton if skeleton is not None else default_skeleton()
    out_dir = Path(folder)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name in names if names is not None else tuple(PROCEDURAL_MOTIONS):
        th = procedural_motion(name, prm)
        p = out_dir / f"{name}.bvh"
        write_bvh(p, th, skel, prm.fps)
        written.append(p)
    return written
