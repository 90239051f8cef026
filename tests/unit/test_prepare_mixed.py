"""The mixed-pixel filter and the speck removal of the preparation (``contour = "mixed"``)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from posetrack.camera import Camera
from posetrack.errors import ConfigError
from posetrack.tracking.prepare import PrepParams, prepare

BG = 4.5  # background, metres
TORSO = 2.6
HAND = 2.5
MIXED = PrepParams(median=False)  # the default contour step, no median: masks by hand


def _cam(w: int, h: int) -> Camera:
    return Camera(w, h, 10.0, 10.0, (w - 1) / 2, (h - 1) / 2, 30.0, "z")


def _hand_against_torso() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A 14×10 frame: a torso, a hand hanging in front of it and below it, mixed pixels.

    Returns depth, background, the torso-front pixels, the hand pixels and the mixed
    pixels (boolean masks).  The torso (2.6 m) covers rows 1–7, columns 1–8; the hand
    (2.5 m, two pixels wide: columns 4–5) runs from row 5, in front of the torso, down to
    row 11, over the background (4.5 m).  Mixed pixels, blends of 2.5 or 2.6 m and 4.5 m,
    lie on the outer contour: on background pixels next to the torso and the hand, and
    on two of the torso's own contour pixels.
    """
    d = np.full((14, 10), BG)
    torso = np.zeros(d.shape, dtype=bool)
    torso[1:8, 1:9] = True
    hand = np.zeros(d.shape, dtype=bool)
    hand[5:12, 4:6] = True
    d[torso] = TORSO
    d[hand] = HAND
    mixed_at = {
        (0, 3): 3.0,  # above the torso
        (3, 0): 3.5,  # left of the torso
        (5, 9): 4.0,  # right of the torso
        (8, 2): 3.2,  # below the torso
        (8, 3): 3.9,  # below the torso, next to the hand
        (9, 6): 3.1,  # beside the hand
        (10, 3): 3.4,  # beside the hand, other side
        (12, 4): 3.6,  # below the hand's tip
        (1, 8): 3.3,  # the torso's own corner pixel, mixed
        (7, 1): 2.9,  # the torso's other corner, mixed
    }
    mixed = np.zeros(d.shape, dtype=bool)
    for (v, u), z in mixed_at.items():
        d[v, u] = z
        mixed[v, u] = True
    torso &= ~mixed & ~hand
    return d, np.full(d.shape, BG), torso, hand, mixed


def test_defaults() -> None:
    p = PrepParams()
    assert p.contour == "mixed"
    assert p.mixed_tolerance_m == 0.12
    assert (p.speck_max_pixels, p.speck_step_m) == (16, 0.3)
    assert (p.speck_keep_gap_m, p.speck_keep_area_m2) == (0.5, 0.0)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"contour": "dilate"},
        {"contour": True},
        {"mixed_tolerance_m": 0.0},
        {"mixed_tolerance_m": float("inf")},
        {"mixed_tolerance_m": "0.1"},
        {"speck_max_pixels": -1},
        {"speck_max_pixels": 2.0},
        {"speck_step_m": 0.0},
        {"speck_step_m": float("nan")},
        {"speck_keep_gap_m": -0.1},
        {"speck_keep_gap_m": float("inf")},
        {"speck_keep_area_m2": -1e-4},
        {"speck_keep_area_m2": float("inf")},
    ],
)
def test_bad_params(kwargs: dict[str, object]) -> None:
    with pytest.raises(ConfigError, match="prepare"):
        PrepParams(**kwargs)  # type: ignore[arg-type]


def test_mixed_filter_keeps_the_hand_and_the_torso_and_deletes_the_mixed_pixels() -> None:
    d, bg, torso, hand, mixed = _hand_against_torso()
    cam = _cam(10, 14)
    raw = prepare(d, bg, cam, dataclasses.replace(MIXED, contour="none"))
    assert raw.mask[mixed].all()  # every mixed pixel passes the foreground test
    out = prepare(d, bg, cam, MIXED)
    assert out.mask[hand].all()  # every hand pixel, the tip over the background too
    assert out.mask[torso].all()  # every torso-front pixel, at the hand's edge too
    assert not out.mask[mixed].any()
    np.testing.assert_array_equal(out.mask, hand | torso)


def test_erosion_would_delete_the_hand() -> None:
    d, bg, _, hand, _ = _hand_against_torso()
    out = prepare(d, bg, _cam(10, 14), dataclasses.replace(MIXED, contour="erode"))
    below = hand.copy()
    below[:8] = False  # the part of the hand that hangs below the torso
    assert not out.mask[below].any()  # the whole tip is gone
    assert out.mask[hand].sum() == 5  # of 14: only pixels in front of the torso survive


def test_both_sides_of_an_edge_stay_and_only_the_pixels_between_go() -> None:
    # one row: arm (2.2 m) | torso (2.6 m) | background (4.5 m), a pixel between each
    cam = _cam(9, 1)
    d = np.array([[2.2, 2.2, 2.4, 2.6, 2.6, 2.6, 3.5, 4.5, 4.5]])
    bg = np.full((1, 9), BG)
    out = prepare(d, bg, cam, dataclasses.replace(MIXED, speck_max_pixels=0))
    # 2.4 lies 0.2 behind the arm and 0.2 in front of the torso: between; 3.5 likewise
    assert out.mask.tolist() == [[True, True, False, True, True, True, False, False, False]]
    # within the tolerance of the near or of the far side: on a surface, kept
    d[0, 2] = 2.29
    d[0, 6] = 2.69
    out = prepare(d, bg, cam, dataclasses.replace(MIXED, speck_max_pixels=0))
    assert out.mask[0, :7].all()
    wide = dataclasses.replace(MIXED, speck_max_pixels=0, mixed_tolerance_m=0.25)
    d[0, 2] = 2.4  # 0.2 from either side: within a 0.25 m tolerance
    assert prepare(d, bg, cam, wide).mask[0, 2]


def test_holes_and_the_image_border_are_not_surfaces() -> None:
    cam = _cam(3, 3)
    bg = np.full((3, 3), BG)
    d = np.array([[0.0, np.nan, 2.0], [2.0, 3.0, np.inf], [2.0, 2.0, 2.0]])
    out = prepare(d, bg, cam, dataclasses.replace(MIXED, speck_max_pixels=0))
    # the centre (3.0) lies 1 m behind its neighbours, but nothing is farther: kept
    assert out.mask[1, 1]
    d[0, 0] = 4.4  # a return behind it (not foreground): now it is between
    out = prepare(d, bg, cam, dataclasses.replace(MIXED, speck_max_pixels=0))
    assert not out.mask[1, 1] and out.mask[2].all()


def test_specks_up_to_the_size_limit_are_deleted() -> None:
    cam = _cam(20, 10)
    bg = np.full((10, 20), BG)
    d = bg.copy()
    d[1:9, 1:6] = 2.0  # the body: 40 pixels
    d[2:6, 10:14] = 4.3  # a speck of 16 pixels (wall noise)
    d[7, 10:17] = 4.3  # a line of 7 pixels ...
    d[8, 17] = 4.36  # ... joined diagonally by an 8th, within the tolerance in depth
    d[1, 18] = 4.35  # a single pixel
    out = prepare(d, bg, cam, MIXED)
    expected = np.zeros(d.shape, dtype=bool)
    expected[1:9, 1:6] = True
    np.testing.assert_array_equal(out.mask, expected)
    # 17 pixels are more than a speck
    d[2, 14] = 4.3
    assert prepare(d, bg, cam, MIXED).mask[2:6, 10:15].sum() == 17
    # speck removal off: everything the mixed-pixel filter keeps stays
    off = prepare(d, bg, cam, dataclasses.replace(MIXED, speck_max_pixels=0))
    np.testing.assert_array_equal(off.mask, d < BG - 0.1)


def test_a_small_piece_far_in_front_of_the_background_can_be_kept() -> None:
    # a hand seen beside the body while its arm is hidden: a piece of its own, 1.2 m in
    # front of the wall; wall noise 15 cm in front of it
    cam = _cam(20, 10)
    bg = np.full((10, 20), BG)
    d = bg.copy()
    d[1:9, 1:6] = 2.0  # the body: 40 pixels
    d[2:5, 10:13] = 3.3  # the hand: 9 pixels, gap 1.2 m
    d[7:9, 15:18] = 4.35  # noise: 6 pixels, gap 0.15 m
    hand = np.zeros(d.shape, dtype=bool)
    hand[2:5, 10:13] = True
    body = np.zeros(d.shape, dtype=bool)
    body[1:9, 1:6] = True
    off = dataclasses.replace(MIXED, speck_keep_gap_m=0.0)
    assert prepare(d, bg, cam, off).mask.sum() == 40  # both pieces go
    keep = dataclasses.replace(MIXED, speck_keep_gap_m=0.5)
    assert keep == MIXED  # the default
    np.testing.assert_array_equal(prepare(d, bg, cam, keep).mask, body | hand)
    # the gap is the piece's mean, 1.2 m
    assert prepare(d, bg, cam, dataclasses.replace(keep, speck_keep_gap_m=1.25)).mask.sum() == 40
    assert prepare(d, bg, cam, dataclasses.replace(keep, speck_keep_gap_m=1.15)).mask[hand].all()
    # the surface test: 9 pixels of (3.3 m / 10 px)^2 = 0.98 m^2
    area = 9 * 3.3**2 / 100.0
    small = dataclasses.replace(keep, speck_keep_area_m2=area * 1.01)
    assert prepare(d, bg, cam, small).mask.sum() == 40
    big = dataclasses.replace(keep, speck_keep_area_m2=area * 0.99)
    np.testing.assert_array_equal(prepare(d, bg, cam, big).mask, body | hand)
    # no background return: no gap, the piece goes
    bg[2:5, 10:13] = 0.0
    assert prepare(d, bg, cam, keep).mask.sum() == 40


def test_a_depth_step_beyond_speck_step_splits_a_piece() -> None:
    # no background return: nothing lies behind, so the mixed-pixel test keeps all
    cam = _cam(8, 5)
    bg = np.zeros((5, 8))
    d = np.zeros((5, 8))
    d[1:4, 1:4] = 2.0  # 9 pixels
    d[1:4, 4:7] = 2.25  # 9 pixels, 25 cm behind: one piece of 18 > 16
    assert prepare(d, bg, cam, MIXED).mask.sum() == 18
    d[1:4, 4:7] = 2.35  # 35 cm behind (speck_step_m 0.3): two pieces of 9, both specks
    assert not prepare(d, bg, cam, MIXED).mask.any()
    assert prepare(d, bg, cam, dataclasses.replace(MIXED, speck_max_pixels=8)).mask.sum() == 18
    assert prepare(d, bg, cam, dataclasses.replace(MIXED, speck_step_m=0.4)).mask.sum() == 18


def test_mixed_is_the_default_and_ends_in_the_cloud() -> None:
    d, bg, torso, hand, _ = _hand_against_torso()
    cam = _cam(10, 14)
    out = prepare(d, bg, cam)  # default: mixed filter, then the median
    assert out.n_points == int((torso | hand).sum())
    np.testing.assert_array_equal(np.flatnonzero(out.mask), out.pixel_index)
    z = out.points_cam[..., 2][out.mask]
    assert z.min() >= HAND - 1e-12 and z.max() <= TORSO + 1e-12  # no mixed depth mixed in
