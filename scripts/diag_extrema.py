"""Diagnose contour deletion and geodesic extrema on rendered sequences (issue 8, parts 3, 5).

For every frame of every sequence, and for each *variant* (preparation and extrema
parameters), the frame is prepared as the tracker prepares it
(:func:`posetrack.tracking.prepare.prepare` at the tracker's resolution) and its 20
geodesic extrema are extracted (:func:`posetrack.tracking.extrema.prepare_graph`, then
:func:`~posetrack.tracking.extrema.extrema_on_graph`: what
:func:`~posetrack.tracking.extrema.geodesic_extrema` does).  The ground truth of the
sequence (``joints_cam``; θ and the actor's shape, for the actor's skinned mesh) is put
in the tracker frame ``W`` and compared:

(a) **pixels kept**: ``hand_pixels_kept`` / ``foot_pixels_kept``: cloud points within
    ``--pixel-radius`` (10 cm) of the ground-truth hand and foot joints (the tips of the
    fingers and toes) over the same count in the raw foreground (no contour deletion, no
    median).  Stricter, ``hand_recall`` / ``foot_recall`` / ``recall``: of the pixels where
    the actor's hand (foot, whole body) is rendered in front of the background, the share
    that are in the cloud within 5 cm of the rendered depth; ``precision``: the share of
    the cloud within 5 cm of the actor's rendered surface; ``bad_points``: cloud points per
    frame that are not (mixed pixels, specks).  Full resolution only.
(b) **rank** of each end effector among the extrema: the index of the first extremum
    within ``--radius`` (15 cm) of its joint (20: not among the 20), and the share of
    frames in which it is among the first five.  Hands are split by their distance to the
    nearest vertex of the actor's torso or thighs: ``touch`` (< 3 cm), ``near`` (3–7 cm,
    the "hand within 7 cm of the torso" of issue 8 is touch + near) and ``free``.
(c) **specks**: the share of the first five extrema farther than 25 cm from every
    ground-truth joint (``speck_share_joint``) and, stricter, from every bone segment
    (``speck_share_bone``).

Built-in variants: ``paper`` (one-pixel erosion; every component of 4 points bridged;
plain 3-D edges), ``A`` (the mixed-pixel filter, the paper's extrema), ``B`` (erosion,
the new extrema) and ``new`` (the defaults); ``--config NAME=FILE`` adds one from a TOML
file's ``[prep]`` and ``[extrema]`` tables (``[tracker] resolution`` too).  The paper's
steps are, as a configuration file (also for ``posetrack track --config``)::

    [prep]
    contour = "erode"
    [extrema]
    bridging = "all"
    max_depth_step_m = 0.07   # = edge_threshold_m: no depth-step test

Usage::

    .venv/bin/python scripts/diag_extrema.py /tmp/std_b/*.h5 --out /tmp/diag.json

Prints Markdown tables (all sequences pooled; ``--per-sequence`` for each); ``--out``
writes every number as JSON.  Times (``prep_ms``: :func:`prepare`; ``extrema_ms``: graph,
components, bridges, source and 20 extrema) are medians over the frames of the fastest
of ``--repeats`` runs, milliseconds, wall clock.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from posetrack.body.mesh import PART_NAMES, build_mesh
from posetrack.body.skeleton import PARENTS, default_skeleton
from posetrack.body.skinning import skin
from posetrack.camera import radial_to_z
from posetrack.config import load_config
from posetrack.io.sequence import Sequence, read_sequence
from posetrack.raster import rasterize
from posetrack.synth.scene import CameraPose
from posetrack.tracking.extrema import ExtremaParams, extrema_on_graph, prepare_graph
from posetrack.tracking.frames import cam_to_world
from posetrack.tracking.prepare import PrepParams, prepare
from posetrack.tracking.tracker import TrackerParams

FloatArray = NDArray[np.float64]
Variant = tuple[PrepParams, ExtremaParams]

#: joint indices of the end effectors: left hand, right hand, left foot, right foot, head
EE_JOINTS = (7, 11, 15, 19, 3)
TOUCH_M = 0.03
NEAR_TORSO_M = 0.07
SPECK_M = 0.25
SURFACE_M = 0.05
BONES_A = np.array(PARENTS[1:])
BONES_B = np.arange(1, 20)
PART = {n: i for i, n in enumerate(PART_NAMES)}


def paper_extrema(base: ExtremaParams) -> ExtremaParams:
    """The paper's extrema: every component bridged, plain 3-D edges."""
    return dataclasses.replace(base, bridging="all", max_depth_step_m=base.edge_threshold_m)


def builtin_variants(tracker: TrackerParams) -> dict[str, Variant]:
    """The four built-in variants (module docstring), at the tracker's resolution."""
    prep_new = dataclasses.replace(tracker.prep, resolution=tracker.loop.resolution)
    prep_old = dataclasses.replace(prep_new, contour="erode")
    ext_new = tracker.extrema
    ext_old = paper_extrema(ext_new)
    return {
        "paper": (prep_old, ext_old),
        "A": (prep_new, ext_old),
        "B": (prep_old, ext_new),
        "new": (prep_new, ext_new),
    }


def config_variant(path: Path) -> Variant:
    """A variant from a configuration file."""
    cfg = load_config(path)
    tp = cfg.tracker_params
    return dataclasses.replace(tp.prep, resolution=tp.loop.resolution), tp.extrema


def segment_distance(points: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """(P,) distance of each point (P, 3) to the nearest of the segments a[i]–b[i] (S, 3)."""
    ab = b - a
    ap = points[:, None, :] - a[None, :, :]
    den = np.maximum((ab * ab).sum(-1), 1e-12)
    t = np.clip((ap * ab[None]).sum(-1) / den[None], 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.asarray(np.linalg.norm(points[:, None, :] - closest, axis=-1).min(axis=1))


class GroundTruth:
    """Per-frame ground truth of a synthetic sequence in the tracker frame ``W``."""

    def __init__(self, seq: Sequence) -> None:
        if (
            seq.joints_cam is None
            or seq.theta is None
            or seq.camera_rotation is None
            or seq.camera_translation_m is None
        ):
            raise SystemExit(f"{seq.name}: no ground truth (joints, theta, camera pose)")
        self.seq = seq
        self.theta = seq.theta
        self.joints_w = cam_to_world(seq.joints_cam)  # (F, 20, 3)
        self.actor = default_skeleton(seq.body_shape)
        self.mesh = build_mesh(self.actor)
        self.pose = CameraPose(seq.camera_rotation, seq.camera_translation_m)
        parts = [self.mesh.part_vertices(n) for n in ("torso", "left_thigh", "right_thigh")]
        self.torso_ids = np.concatenate(parts)
        bg = seq.background_m.astype(np.float64)
        self.background_z = radial_to_z(bg, seq.camera) if seq.camera.depth_kind == "radial" else bg

    def frame(self, k: int) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
        """Torso+thigh vertices (W), rendered actor z (H, W) and part per pixel (-1: none)."""
        vc = self.pose.to_camera(skin(self.theta[k], self.actor, self.mesh))
        z, tri = rasterize(vc, self.mesh.faces, self.seq.camera)
        part = np.where(tri >= 0, self.mesh.part_of_face[np.maximum(tri, 0)], -1)
        actor = np.isfinite(z) & (z < self.background_z - 0.1)
        part = np.where(actor, part, -1)
        return cam_to_world(vc[self.torso_ids]), np.where(actor, z, np.nan), part


def _rank(extrema_w: FloatArray, target_w: FloatArray, radius_m: float) -> int:
    """Index of the first extremum within ``radius_m`` of the target; 20 if none."""
    if extrema_w.shape[0] == 0:
        return 20
    hit = np.flatnonzero(np.linalg.norm(extrema_w - target_w, axis=1) < radius_m)
    return int(hit[0]) if hit.size else 20


def _count_near(cloud: FloatArray, targets: FloatArray, radius_m: float) -> list[int]:
    if cloud.shape[0] == 0:
        return [0] * targets.shape[0]
    tree = cKDTree(cloud)
    return [len(tree.query_ball_point(t, radius_m)) for t in targets]


def diagnose_sequence(
    path: Path, var: dict[str, Variant], radius_m: float, pixel_radius_m: float, repeats: int = 1
) -> dict[str, Any]:
    """Per-frame measurements of one sequence, for each variant."""
    seq = read_sequence(path)
    assert seq.depth_m is not None
    gt = GroundTruth(seq)
    cam = seq.camera
    keys = (
        "kept", "ranks", "hand_torso_m", "speck_joint", "speck_bone", "prep_ms", "extrema_ms",
        "surface", "n_points", "components",
    )  # fmt: skip
    acc: dict[str, dict[str, list[Any]]] = {n: {k: [] for k in keys} for n in var}
    raw_counts: list[list[int]] = []
    hand_parts = [PART["left_hand"], PART["right_hand"]]
    foot_parts = [PART["left_foot"], PART["right_foot"]]
    for k in range(seq.depth_m.shape[0]):
        depth = seq.depth_m[k]
        joints = gt.joints_w[k]
        ee = joints[list(EE_JOINTS)]
        torso, actor_z, part = gt.frame(k)
        hand_torso = [float(np.linalg.norm(torso - ee[j], axis=1).min()) for j in (0, 1)]
        actor_px = part >= 0
        hand_px = np.isin(part, hand_parts)
        foot_px = np.isin(part, foot_parts)
        raw_counts.append([])
        for name, (pp, ep) in var.items():
            if not raw_counts[-1]:
                raw = prepare(depth, seq.background_m, cam, dataclasses.replace(
                    pp, contour="none", median=False))  # fmt: skip
                raw_counts[-1] = _count_near(raw.cloud_w, ee[:4], pixel_radius_m)
            a = acc[name]
            t_prep = t_ext = math.inf
            for _ in range(repeats):  # the fastest of a few runs: less noise from load
                t0 = time.perf_counter()
                fr = prepare(depth, seq.background_m, cam, pp)
                t1 = time.perf_counter()
                eg = prepare_graph(fr.cloud_w, fr.pixel_index, fr.mask.shape, ep)
                idx, _, _, _, _ = extrema_on_graph(eg.graph, eg.source, ep.n_extrema)
                t2 = time.perf_counter()
                t_prep = min(t_prep, t1 - t0)
                t_ext = min(t_ext, t2 - t1)
            a["prep_ms"].append(1e3 * t_prep)
            a["extrema_ms"].append(1e3 * t_ext)
            a["n_points"].append(fr.n_points)
            cloud = fr.cloud_w
            a["kept"].append(_count_near(cloud, ee[:4], pixel_radius_m))
            if fr.mask.shape == actor_px.shape:
                z = fr.points_cam[..., 2]
                good = fr.mask & actor_px & (np.abs(z - np.nan_to_num(actor_z)) <= SURFACE_M)
                a["surface"].append(
                    [
                        int(fr.mask.sum()), int(good.sum()), int(actor_px.sum()),
                        int((good & hand_px).sum()), int(hand_px.sum()),
                        int((good & foot_px).sum()), int(foot_px.sum()),
                    ]
                )  # fmt: skip
            ext = cloud[idx]
            a["ranks"].append([_rank(ext, ee[j], radius_m) for j in range(5)])
            a["hand_torso_m"].append(hand_torso)
            first5 = ext[:5]
            if first5.shape[0]:
                dj = np.linalg.norm(first5[:, None, :] - joints[None], axis=-1).min(axis=1)
                db = segment_distance(first5, joints[BONES_A], joints[BONES_B])
                a["speck_joint"].append(int((dj > SPECK_M).sum()))
                a["speck_bone"].append(int((db > SPECK_M).sum()))
            else:
                a["speck_joint"].append(0)
                a["speck_bone"].append(0)
            # every component but the torso with >= 4 nodes: size, gap, bridged, on the body
            if eg.torso >= 0:
                bridged = {int(eg.labels[i]) for i in eg.bridges[:, 0]}
                first5_set = set(idx[:5].tolist())
                torso_tree = cKDTree(cloud[eg.labels == eg.torso])
                for c in np.flatnonzero(eg.sizes >= 4):
                    if c == eg.torso:
                        continue
                    members = np.flatnonzero(eg.labels == c)
                    off = segment_distance(cloud[members], joints[BONES_A], joints[BONES_B])
                    a["components"].append(
                        {
                            "size": int(eg.sizes[c]),
                            "share": float(eg.sizes[c] / fr.n_points),
                            "gap_m": float(torso_tree.query(cloud[members])[0].min()),
                            "bridged": int(c) in bridged,
                            "off_body_m": float(np.median(off)),
                            "in_first5": bool(first5_set.intersection(members.tolist())),
                        }
                    )
    return {
        "name": seq.name,
        "frames": int(seq.depth_m.shape[0]),
        "raw_counts": raw_counts,
        "variants": acc,
    }


def _share(x: NDArray[np.bool_] | np.bool_) -> float:
    a = np.asarray(x)
    return float(np.mean(a)) if a.size else float("nan")


def summarise(results: list[dict[str, Any]], names: list[str]) -> dict[str, dict[str, Any]]:
    """Pooled measures per variant (module docstring)."""
    out: dict[str, dict[str, Any]] = {}
    raw = np.concatenate([np.array(r["raw_counts"]).reshape(-1, 4) for r in results])
    for name in names:
        vs = [r["variants"][name] for r in results]
        kept = np.concatenate([np.array(v["kept"]).reshape(-1, 4) for v in vs])
        ranks = np.concatenate([np.array(v["ranks"]).reshape(-1, 5) for v in vs])
        ht = np.concatenate([np.array(v["hand_torso_m"]).reshape(-1, 2) for v in vs])
        surf = np.array([s for v in vs for s in v["surface"]]).reshape(-1, 7).sum(axis=0)
        hands = ranks[:, :2]
        touch = ht < TOUCH_M
        near = (ht >= TOUCH_M) & (ht < NEAR_TORSO_M)
        free = ht >= NEAR_TORSO_M
        n5 = 5 * ranks.shape[0]
        n_surface = sum(len(v["surface"]) for v in vs)
        comps = [c for v in vs for c in v["components"]]
        s: dict[str, Any] = {
            "frames": int(ranks.shape[0]),
            "hand_pixels_kept": float(kept[:, :2].sum() / max(raw[:, :2].sum(), 1)),
            "foot_pixels_kept": float(kept[:, 2:].sum() / max(raw[:, 2:].sum(), 1)),
            "hand_recall": float(surf[3] / max(surf[4], 1)),
            "foot_recall": float(surf[5] / max(surf[6], 1)),
            "recall": float(surf[1] / max(surf[2], 1)),
            "precision": float(surf[1] / max(surf[0], 1)),
            "bad_points": float((surf[0] - surf[1]) / max(n_surface, 1)),
            "hand_in_first5": _share(hands < 5),
            "hand_touch_in_first5": _share(hands[touch] < 5),
            "hand_near_in_first5": _share(hands[near] < 5),
            "hand_free_in_first5": _share(hands[free] < 5),
            "n_hands_touch_near": f"{int(touch.sum())} + {int(near.sum())}",
            "hand_touch_near_in_20": _share(hands[touch | near] < 20),
            "foot_in_first5": _share(ranks[:, 2:4] < 5),
            "head_in_first5": _share(ranks[:, 4] < 5),
            "all5_in_first5": _share((ranks < 5).all(axis=1)),
            "hand_in_20": _share(hands < 20),
            "speck_share_joint": sum(sum(v["speck_joint"]) for v in vs) / max(n5, 1),
            "speck_share_bone": sum(sum(v["speck_bone"]) for v in vs) / max(n5, 1),
            "bridged_per_frame": sum(c["bridged"] for c in comps) / max(ranks.shape[0], 1),
            "bridged_off_body": sum(c["bridged"] and c["off_body_m"] > SPECK_M for c in comps),
            "prep_ms": float(np.median([t for v in vs for t in v["prep_ms"]])),
            "extrema_ms": float(np.median([t for v in vs for t in v["extrema_ms"]])),
        }
        out[name] = s
    return out


def table(summary: dict[str, dict[str, Any]], names: list[str]) -> str:
    """A Markdown table, one row per measure, one column per variant."""
    keys = list(next(iter(summary.values())))
    lines = ["| measure | " + " | ".join(names) + " |", "| --- |" + " ---: |" * len(names)]
    for key in keys:
        cells = []
        for n in names:
            v = summary[n][key]
            cells.append(f"{v:.3f}" if isinstance(v, float) else str(v))
        lines.append(f"| {key} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """Command line (module docstring)."""
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("sequences", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, default=None, help="JSON file of every number")
    ap.add_argument("--radius", type=float, default=0.15, help="extremum hit radius, metres")
    ap.add_argument("--pixel-radius", type=float, default=0.10, help="metres")
    ap.add_argument("--variants", default="paper,A,B,new", help="built-in variants to run")
    ap.add_argument(
        "--config", action="append", default=[], metavar="NAME=FILE", help="add a variant"
    )
    ap.add_argument("--per-sequence", action="store_true", help="a table per sequence too")
    ap.add_argument("--repeats", type=int, default=1, help="timing: fastest of this many runs")
    args = ap.parse_args(argv)
    builtin = builtin_variants(TrackerParams())
    var = {n: builtin[n] for n in args.variants.split(",") if n}
    for spec in args.config:
        name, _, file = spec.partition("=")
        var[name] = config_variant(Path(file))
    names = list(var)
    results = [
        diagnose_sequence(p, var, args.radius, args.pixel_radius, args.repeats)
        for p in args.sequences
    ]
    summary = summarise(results, names)
    print(f"## all ({len(results)} sequences)\n")
    print(table(summary, names))
    per_seq = {}
    for r in results:
        per_seq[r["name"]] = summarise([r], names)
        if args.per_sequence:
            print(f"\n## {r['name']}\n")
            print(table(per_seq[r["name"]], names))
    if args.out is not None:
        args.out.write_text(
            json.dumps({"summary": summary, "per_sequence": per_seq, "raw": results}, indent=1)
        )


if __name__ == "__main__":
    main()
