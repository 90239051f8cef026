"""Named vertex sets: end effectors at the limb extremes, C_chi coverage, marker placement."""

from __future__ import annotations

import numpy as np
import pytest

from posetrack.body.mesh import PART_NAMES, BodyMesh, build_mesh
from posetrack.body.skeleton import END_EFFECTORS, JOINT_INDEX, BodyShape, default_skeleton
from posetrack.body.vertex_sets import (
    MARKER_NAMES,
    MARKERS,
    correspondence_vertices,
    end_effector_vertices,
    marker_vertices,
)

SHAPES = (
    BodyShape(),
    BodyShape(height_scale=1.1, girth_scale=0.9),
    BodyShape(leg_length=1.1),
    BodyShape(height_scale=0.8, girth_scale=1.3, arm_length=1.15, torso_length=0.9),
)
MESHES = [build_mesh(default_skeleton(s)) for s in SHAPES]
IDS = ["default", "tall-thin", "long-legs", "short-stout"]

FRONT = (
    "LFHD",
    "RFHD",
    "CLAV",
    "STRN",
    "LFWT",
    "RFWT",
    "LSHN",
    "RSHN",
    "LTOE",
    "RTOE",
    "LWRA",
    "RWRA",
)
BACK = (
    "LBHD",
    "RBHD",
    "C7",
    "T10",
    "RBAC",
    "LBWT",
    "RBWT",
    "LHEE",
    "RHEE",
    "LUPA",
    "RUPA",
    "LELB",
    "RELB",
    "LWRB",
    "RWRB",
)


def _part_ids(mesh: BodyMesh, *names: str) -> np.ndarray:
    return np.concatenate([mesh.part_vertices(n) for n in names])


@pytest.mark.parametrize("mesh", MESHES, ids=IDS)
def test_end_effectors_are_the_extreme_points(mesh: BodyMesh) -> None:
    ee = end_effector_vertices(mesh)
    assert ee.shape == (5,) and len(set(ee.tolist())) == 5
    v = mesh.rest_vertices_m
    # in END_EFFECTORS order, each on its joint
    joints = mesh.skeleton.rest_joints()
    for vid, name in zip(ee, END_EFFECTORS, strict=True):
        np.testing.assert_allclose(v[vid], joints[JOINT_INDEX[name]], atol=1e-12)
    lh, rh, lf, rf, head = ee
    # top of the head: the highest vertex of the whole rest mesh (unique)
    assert int(np.argmax(v[:, 1])) == head
    assert np.sum(v[:, 1] >= v[head, 1] - 1e-9) == 1
    # finger tips: the most lateral vertices of the T-pose
    assert int(np.argmax(v[:, 0])) == lh
    assert int(np.argmin(v[:, 0])) == rh
    # toe tips: the most forward vertices of their foot (and of both feet)
    feet = _part_ids(mesh, "left_foot", "right_foot")
    left = mesh.part_vertices("left_foot")
    right = mesh.part_vertices("right_foot")
    assert left[np.argmax(v[left, 2])] == lf
    assert right[np.argmax(v[right, 2])] == rf
    assert v[feet, 2].max() == pytest.approx(v[lf, 2])
    # and the toes are the most forward points of the whole body
    assert v[:, 2].max() == pytest.approx(v[lf, 2])


def test_sets_are_the_same_for_every_shape() -> None:
    ref = MESHES[0]
    for m in MESHES[1:]:
        np.testing.assert_array_equal(end_effector_vertices(m), end_effector_vertices(ref))
        np.testing.assert_array_equal(correspondence_vertices(m), correspondence_vertices(ref))
        np.testing.assert_array_equal(marker_vertices(m), marker_vertices(ref))


def _part_areas(mesh: BodyMesh) -> np.ndarray:
    v = mesh.rest_vertices_m
    f = mesh.faces
    a = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    return np.bincount(mesh.part_of_face, weights=a, minlength=len(PART_NAMES))


def test_correspondence_set_covers_every_part() -> None:
    mesh = MESHES[0]
    c = correspondence_vertices(mesh)
    assert 100 <= c.size <= 200
    assert np.all(np.diff(c) > 0)  # sorted, unique
    counts = np.bincount(mesh.part_of_vertex[c], minlength=len(PART_NAMES))
    assert np.all(counts >= 3), dict(zip(PART_NAMES, counts.tolist(), strict=True))
    # limbs are sampled more densely than the torso (samples per square metre)
    density = counts / _part_areas(mesh)
    torso = density[PART_NAMES.index("torso")]
    for name in PART_NAMES:
        if name.startswith(("left_", "right_")):
            assert density[PART_NAMES.index(name)] > 1.5 * torso, name
    # limbs together hold most of the set
    limbs = sum(counts[i] for i, n in enumerate(PART_NAMES) if n.startswith(("left_", "right_")))
    assert limbs > 0.6 * c.size
    # both ends of the hand and the foot are sampled (their tips are extrema)
    ee = end_effector_vertices(mesh)
    assert set(ee.tolist()) <= set(c.tolist())


def test_correspondence_points_are_spread_around_each_limb() -> None:
    mesh = MESHES[0]
    c = correspondence_vertices(mesh)
    v = mesh.rest_vertices_m
    for name in ("left_upper_arm", "right_thigh", "left_shin"):
        sel = c[mesh.part_of_vertex[c] == PART_NAMES.index(name)]
        lay = mesh.part(name)
        centre = v[mesh.part_vertices(name)].mean(axis=0)
        d = v[sel] - centre
        # directions around the axis: at least one sample on each side of e1 and e2
        for e in (np.array(lay.e1), np.array(lay.e2)):
            assert (d @ e).max() > 0.0 and (d @ e).min() < 0.0, name


@pytest.mark.parametrize("mesh", MESHES, ids=IDS)
def test_markers_sit_where_a_suit_puts_them(mesh: BodyMesh) -> None:
    m = marker_vertices(mesh)
    assert 30 <= m.size <= 40
    assert len(MARKER_NAMES) == m.size == len(MARKERS)
    assert len(set(MARKER_NAMES)) == m.size and len(set(m.tolist())) == m.size
    v = mesh.rest_vertices_m
    pos = dict(zip(MARKER_NAMES, v[m], strict=True))
    torso_z = v[mesh.part_vertices("torso"), 2].mean()
    for name in FRONT:
        assert pos[name][2] > torso_z + 0.02, name
    for name in BACK:
        assert pos[name][2] < torso_z - 0.02, name
    for name, p in pos.items():
        if name[0] == "L":  # left on +X, and the right marker is its mirror image
            assert p[0] > 0.02, name
            mirror = pos["R" + name[1:]]
            np.testing.assert_allclose(mirror, p * [-1.0, 1.0, 1.0], atol=1e-12)
        elif name[0] == "R":
            assert p[0] < -0.02, name
        else:  # C7, T10, CLAV, STRN on the midline
            assert p[0] == pytest.approx(0.0, abs=1e-12), name
    # heights: head markers above C7 above the sternum above the waist above the knees
    assert pos["LFHD"][1] > pos["C7"][1] > pos["STRN"][1] > pos["LFWT"][1] > pos["LKNE"][1]
    sole = v[:, 1].min()
    assert pos["LKNE"][1] > pos["LANK"][1] > sole + 0.02
    assert sole < pos["LHEE"][1] < sole + 0.05  # the back of the heel, low on the foot
    assert pos["LHEE"][2] < pos["LANK"][2] - 0.03 < pos["LTOE"][2]
    # arm markers in order along the left arm (+X)
    xs = [pos[n][0] for n in ("LSHO", "LUPA", "LELB", "LFRM", "LWRA", "LFIN")]
    assert np.all(np.diff(xs) > 0.0)
    # markers are on the surface parts one expects
    part = {n: PART_NAMES[mesh.part_of_vertex[i]] for n, i in zip(MARKER_NAMES, m, strict=True)}
    assert part["LFHD"] == part["RBHD"] == "head"
    assert part["C7"] == part["STRN"] == part["LBWT"] == "torso"
    assert part["LTOE"] == part["LHEE"] == "left_foot"
    assert part["RFIN"] == "right_hand"
