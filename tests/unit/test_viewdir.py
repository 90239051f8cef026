"""The viewing direction: torso plane fit and adaptive circular smoothing (SPEC "Normalisation")."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from posetrack.body.skeleton import N_DOF, root_rotation
from posetrack.camera import camera_profile
from posetrack.errors import ConfigError
from posetrack.mocap.procedural import ProceduralParams
from posetrack.synth.scene import SceneParams
from posetrack.synth.sensor import sensor_profile
from posetrack.synth.suites import procedural_as_motion
from posetrack.synth.synthesize import SynthParams, synthesize
from posetrack.tracking.prepare import PrepParams, Resolution, prepare
from posetrack.tracking.viewdir import ViewDirectionFilter, ViewDirParams, wrap_angle

PAPER = ViewDirParams(torso_depth_ratio=1.0)  # the plane normal as it is
CENTRE = np.array([0.3, 0.9, -3.0])  # off the optical axis, metres, frame W


def _yaw(heading_deg: float) -> np.ndarray:
    """The body model's root rotation for a yaw (heading) in degrees."""
    th = np.zeros((1, N_DOF))
    th[0, 3] = math.radians(heading_deg)
    rot: np.ndarray = root_rotation(th)[0]
    return rot


def _disc(heading_deg: float, *, n: int = 400, radius: float = 0.13, noise: float = 0.0,
          semi_minor: float | None = None, seed: int = 0) -> np.ndarray:  # fmt: skip
    """A flat disc (or ellipse) facing the body-model direction of ``heading_deg``."""
    rng = np.random.default_rng(seed)
    r = radius * np.sqrt(rng.random(n))
    a = rng.uniform(0, 2 * np.pi, n)
    x = r * np.cos(a)
    y = r * np.sin(a) * ((semi_minor / radius) if semi_minor else 1.0)
    local = np.column_stack([x, y, noise * rng.standard_normal(n)])  # faces +Z at rest
    out: np.ndarray = CENTRE + local @ _yaw(heading_deg).T
    return out


def _ball(n: int = 1000, radius: float = 0.2, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3))
    p *= (radius * rng.random(n) ** (1 / 3) / np.linalg.norm(p, axis=1))[:, None]
    return CENTRE + p


def _deg(x: float) -> float:
    return math.degrees(x)


# --- parameters -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs",
    [
        {"torso_radius_m": 0.0},
        {"centre": "mean"},
        {"min_torso_points": 2},
        {"alpha_max": 0.0},
        {"alpha_max": 1.5},
        {"p_full": 0.3, "p_zero": 0.2},
        {"c_zero": 0.8, "c_full": 0.7},
        {"c_full": 1.2},
        {"min_init_weight": 0.9},
        {"torso_depth_ratio": 0.0},
        {"torso_depth_ratio": 1.5},
        {"alpha_max": float("nan")},
    ],
)
def test_bad_params_raise_config_error(kwargs: dict[str, object]) -> None:
    with pytest.raises(ConfigError):
        ViewDirParams(**kwargs)  # type: ignore[arg-type]


def test_wrap_angle() -> None:
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-0.25) == -0.25


# --- plane fit --------------------------------------------------------------------------


@pytest.mark.parametrize("heading_deg", [-40.0, 0.0, 25.0])
def test_disc_heading(heading_deg: float) -> None:
    est = ViewDirectionFilter(PAPER).update(_disc(heading_deg, noise=0.003))
    assert _deg(est.raw_heading_rad) == pytest.approx(heading_deg, abs=1.0)
    assert _deg(est.heading_rad) == pytest.approx(heading_deg, abs=1.0)
    assert est.initialised and est.weight == pytest.approx(0.5, abs=0.05)
    assert est.n_torso_points == 400
    # the normal is the disc's facing direction, towards the camera (the origin of W)
    facing = _yaw(heading_deg) @ np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(est.normal_w, facing, atol=0.02)
    assert float(est.normal_w @ -CENTRE) > 0


@pytest.mark.parametrize("heading_deg", [-40.0, 25.0])
def test_normal_sign_does_not_matter(heading_deg: float) -> None:
    """The same disc given point-reflected (the eigenvector may flip) and in any order."""
    disc = _disc(heading_deg, noise=0.003)
    flipped = 2 * disc.mean(axis=0) - disc
    rng = np.random.default_rng(5)
    for cloud in (disc, flipped, disc[rng.permutation(len(disc))]):
        est = ViewDirectionFilter(PAPER).update(cloud)
        assert _deg(est.raw_heading_rad) == pytest.approx(heading_deg, abs=1.0)
        assert float(est.normal_w @ -est.normal_w) < 0 < float(est.normal_w @ -CENTRE)


def test_torso_points_are_those_within_the_radius_of_the_median() -> None:
    disc = _disc(10.0, n=300, radius=0.1)
    far = (
        CENTRE
        + np.array([1.0, 0.0, 0.0])
        + np.random.default_rng(2).normal(scale=0.05, size=(60, 3))
    )  # a stray blob 1 m to the side
    cloud = np.vstack([disc, far])
    est = ViewDirectionFilter(PAPER).update(cloud)
    assert est.n_torso_points == 300
    assert _deg(est.raw_heading_rad) == pytest.approx(10.0, abs=1.0)
    # the mean is pulled 1/6 m towards the blob and loses part of the disc
    mean = ViewDirectionFilter(ViewDirParams(torso_depth_ratio=1.0, centre="centroid"))
    assert mean.update(cloud).n_torso_points < 250


def test_thick_blob_gets_no_weight() -> None:
    f = ViewDirectionFilter()
    est = f.update(_ball())
    l0, l1, _ = est.eigenvalues
    assert l0 / l1 > 0.8  # round in all directions
    assert est.weight < 0.05 and est.planarity == 0.0
    assert not est.initialised and est.heading_rad == 0.0


def test_hemisphere_gets_no_weight() -> None:
    """What a camera sees of a ball: r_p = λ₀/λ₁ = 0.25 (z uniform on [0, R])."""
    rng = np.random.default_rng(4)
    p = rng.normal(size=(2000, 3))
    p /= np.linalg.norm(p, axis=1)[:, None]
    p[:, 2] = np.abs(p[:, 2])  # the half facing the camera (+Z of W)
    est = ViewDirectionFilter().update(CENTRE + 0.14 * p)
    assert est.eigenvalues[0] / est.eigenvalues[1] == pytest.approx(0.25, abs=0.03)
    assert est.weight < 0.05


def test_elongated_patch_gets_less_weight() -> None:
    # semi-axes 0.13 and 0.0975: λ₁/λ₂ = 0.5625, C = (0.5625 − 0.4) / 0.3 = 0.54
    est = ViewDirectionFilter(PAPER).update(_disc(0.0, n=2000, semi_minor=0.0975))
    assert est.circularity == pytest.approx(0.54, abs=0.05)
    assert est.weight == pytest.approx(0.5 * est.circularity * est.planarity)
    assert 0.2 < est.weight < 0.3


def _elliptic_torso(heading_deg: float, a: float = 0.165, b: float = 0.10) -> np.ndarray:
    """The visible surface of an upright elliptic cylinder (width 2a, depth 2b)."""
    t = np.linspace(-np.pi, np.pi, 721)[:-1]
    y = np.linspace(-0.3, 0.3, 61)
    tt, yy = np.meshgrid(t, y)
    local = np.column_stack([a * np.sin(tt).ravel(), yy.ravel(), b * np.cos(tt).ravel()])
    normal = np.column_stack([np.sin(tt).ravel() / a, 0 * yy.ravel(), np.cos(tt).ravel() / b])
    rot = _yaw(heading_deg)
    p = CENTRE + local @ rot.T
    visible = np.einsum("ij,ij->i", normal @ rot.T, -p) > 0  # convex: facing the camera
    out: np.ndarray = p[visible]
    return out


@pytest.mark.parametrize(("heading_deg", "rho"), [(20.0, 0.67), (-35.0, 0.67), (10.0, 0.5)])
def test_torso_shape_correction_formula_on_a_disc(heading_deg: float, rho: float) -> None:
    """A plane's heading ψ seen at azimuth γ becomes γ + atan2(sin φ, ρ² cos φ), φ = ψ − γ."""
    est = ViewDirectionFilter(ViewDirParams(torso_depth_ratio=rho)).update(_disc(heading_deg))
    gamma = math.atan2(-CENTRE[0], -CENTRE[2])  # −5.71°: the disc is right of the axis
    phi = math.radians(heading_deg) - gamma
    expected = gamma + math.atan2(math.sin(phi), rho**2 * math.cos(phi))
    assert _deg(est.raw_heading_rad) == pytest.approx(_deg(expected), abs=0.2)
    # e.g. 20° → 41.3°: a plane at 20° is what a torso turned 41° looks like
    if heading_deg == 20.0:
        assert _deg(est.raw_heading_rad) == pytest.approx(41.3, abs=0.3)


@pytest.mark.parametrize("heading_deg", [-40.0, 30.0])
def test_torso_shape_correction_on_an_elliptic_cylinder(heading_deg: float) -> None:
    """The visible front of an elliptic torso faces the camera more than the body does."""
    cloud = _elliptic_torso(heading_deg)  # depth/width 0.61, centred 0.3 m right
    paper = ViewDirectionFilter(PAPER).update(cloud)
    fixed = ViewDirectionFilter().update(cloud)  # default ρ = 0.67
    err_paper = abs(_deg(paper.raw_heading_rad) - heading_deg)
    err_fixed = abs(_deg(fixed.raw_heading_rad) - heading_deg)
    assert err_paper > 15.0  # 21°, 29° off: about half the turn is lost
    assert err_fixed < 0.5 * err_paper and err_fixed < 8.0
    assert np.sign(paper.raw_heading_rad) == np.sign(heading_deg)


# --- smoothing --------------------------------------------------------------------------


def test_constant_input_converges() -> None:
    f = ViewDirectionFilter(PAPER)
    f.update(_disc(0.0))
    errs = [abs(_deg(f.update(_disc(25.0, seed=k)).heading_rad) - 25.0) for k in range(20)]
    assert errs[0] == pytest.approx(12.5, abs=1.0)  # α = 0.5: half the way
    assert all(b <= a + 0.2 for a, b in itertools.pairwise(errs))
    assert errs[-1] < 0.5


def test_outlier_with_a_bad_fit_moves_the_estimate_little() -> None:
    f = ViewDirectionFilter(PAPER)
    for k in range(5):
        f.update(_disc(0.0, seed=k))
    before = f.heading_rad
    assert before is not None
    bad = f.update(_disc(60.0, n=2000, semi_minor=0.0975, noise=0.004))
    jump = abs(wrap_angle(bad.raw_heading_rad - before))
    moved = abs(wrap_angle(bad.heading_rad - before))
    assert 0 < bad.weight < 0.3
    assert moved <= bad.weight * jump + 1e-12
    assert moved == pytest.approx(bad.weight * jump, rel=1e-9)
    blob = f.update(_ball())  # no trust at all: no move
    assert blob.weight < 1e-3
    assert abs(wrap_angle(blob.heading_rad - bad.heading_rad)) <= blob.weight * math.pi


def test_wrap_around_averages_on_the_circle() -> None:
    """Headings near ±180° (which a camera-facing normal cannot give: the step alone)."""
    f = ViewDirectionFilter()
    rad = math.radians
    assert f.smooth(rad(179.0), 0.5) == pytest.approx(rad(179.0), abs=1e-12)  # first: as is
    assert f.smooth(rad(-179.0), 0.5) == pytest.approx(math.pi, abs=1e-12)  # +1°, not −179°
    assert f.smooth(rad(179.0), 0.5) == pytest.approx(rad(179.5), abs=1e-12)
    assert f.smooth(rad(-179.0), 0.5) == pytest.approx(rad(-179.75), abs=1e-12)
    for k in range(40):
        new = f.smooth(rad(179.0 if k % 2 == 0 else -179.0), 0.5)
        assert new is not None
        assert abs(math.degrees(wrap_angle(new - math.pi))) < 1.0  # near ±180°, never 0
    with pytest.raises(ValueError, match="weight"):
        f.smooth(0.0, 1.5)


def test_too_few_points_keep_the_estimate_with_weight_zero() -> None:
    f = ViewDirectionFilter(PAPER)
    first = f.update(_disc(20.0))
    for cloud in (_disc(-30.0, n=10), np.zeros((0, 3)), np.full((500, 3), np.nan)):
        est = f.update(cloud)
        assert est.weight == 0.0 and math.isnan(est.raw_heading_rad)
        assert est.heading_rad == first.heading_rad and est.initialised


def test_non_finite_rows_are_ignored() -> None:
    disc = _disc(-15.0)
    cloud = np.vstack([disc, np.full((20, 3), np.nan), [[np.inf, 0.0, -3.0]]])
    est = ViewDirectionFilter(PAPER).update(cloud)
    assert est.n_torso_points == 400
    assert _deg(est.raw_heading_rad) == pytest.approx(-15.0, abs=1.0)


def test_first_update_and_reset() -> None:
    f = ViewDirectionFilter(PAPER)
    assert f.heading_rad is None
    est = f.update(_ball())  # weight tiny: not initialised
    assert not est.initialised and f.heading_rad is None
    est = f.update(_disc(25.0))
    assert est.initialised and _deg(est.heading_rad) == pytest.approx(
        _deg(est.raw_heading_rad), abs=1e-9
    )
    f.update(_disc(-10.0))
    f.reset()
    assert f.heading_rad is None
    est = f.update(_disc(-35.0))  # takes the raw value again
    assert est.heading_rad == pytest.approx(est.raw_heading_rad, abs=1e-12)


def test_bad_shape_raises() -> None:
    with pytest.raises(ValueError, match="shape"):
        ViewDirectionFilter().update(np.zeros((10, 2)))


# --- rendered sequences -----------------------------------------------------------------


@pytest.mark.parametrize(
    ("heading_deg", "resolution"), [(0.0, "full"), (30.0, "full"), (30.0, "half")]
)
def test_rendered_wave_heading(heading_deg: float, resolution: Resolution) -> None:
    """SR4000 sensor effects; the synth's heading sign is the body model's (yaw about +Y)."""
    cam = camera_profile("sr4000")
    motion = procedural_as_motion("wave", ProceduralParams(seconds=1.0))
    seq = synthesize(
        motion,
        cam,
        SynthParams(max_seconds=1.0, heading_deg=heading_deg),
        sensor_profile("sr4000"),
        SceneParams(),
        name="wave",
    )
    assert seq.depth_m is not None
    f = ViewDirectionFilter()
    err = []
    for k in range(seq.depth_m.shape[0]):
        cloud = prepare(seq.depth_m[k], seq.background_m, cam, PrepParams(resolution=resolution))
        est = f.update(cloud.cloud_w)
        err.append(abs(_deg(wrap_angle(est.heading_rad - math.radians(heading_deg)))))
    assert np.mean(np.array(err) < 10.0) >= 0.9
    assert np.median(err) < 7.0


# --- heading through a full turn (heading_sign = "continuous") ---------------------------


def _turn(params: ViewDirParams, lag_deg: float | None) -> tuple[np.ndarray, np.ndarray]:
    """A torso turning on the spot through 360° in 5° steps: (true, estimated) degrees.

    The reference is the true heading lagging by ``lag_deg`` (a tracked pose that
    follows the body a little late), or no reference at all.
    """
    true = np.arange(0.0, 365.0, 5.0)
    f = ViewDirectionFilter(params)
    est = []
    for h in true:
        ref = None if lag_deg is None else math.radians(h - lag_deg)
        est.append(_deg(f.update(_elliptic_torso(float(h)), ref).heading_rad))
    return true, np.array(est)


def _err_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(np.degrees(np.angle(np.exp(1j * np.radians(a - b)))))


def test_continuous_heading_follows_a_full_turn() -> None:
    true, est = _turn(ViewDirParams(), lag_deg=10.0)
    err = _err_deg(est, true)
    # never flipped, at any of the 73 frames (the lag is the smoothing's, at 150°/s)
    assert err.max() < 30.0
    assert np.median(err) < 12.0
    # the estimate goes once round the circle: its unwrapped steps add up to 360°
    steps = np.degrees(np.angle(np.exp(1j * np.radians(np.diff(est)))))
    assert steps.sum() == pytest.approx(360.0, abs=15.0)


def test_camera_rule_flips_a_body_seen_from_behind() -> None:
    """The paper's sign rule: every frame with the back to the camera is off by ~180°."""
    true, est = _turn(ViewDirParams(heading_sign="camera"), lag_deg=10.0)
    err = _err_deg(est, true)
    back = (true > 120.0) & (true < 240.0)
    assert err[back].min() > 120.0
    assert err[(true < 45.0) | (true > 330.0)].max() < 25.0


def test_reference_picks_the_sign_of_the_axis() -> None:
    cloud = _disc(170.0)  # a disc has no front or back: the axis alone is measured
    cam = ViewDirectionFilter(ViewDirParams(torso_depth_ratio=1.0, heading_sign="camera"))
    assert _deg(cam.update(cloud, math.radians(160.0)).raw_heading_rad) == pytest.approx(
        -10.0, abs=0.5
    )
    cont = ViewDirectionFilter(ViewDirParams(torso_depth_ratio=1.0))
    assert _deg(cont.update(cloud, math.radians(160.0)).raw_heading_rad) == pytest.approx(
        170.0, abs=0.5
    )
    other = ViewDirectionFilter(ViewDirParams(torso_depth_ratio=1.0))
    assert _deg(other.update(cloud, math.radians(-20.0)).raw_heading_rad) == pytest.approx(
        -10.0, abs=0.5
    )


def test_follow_pose_pulls_the_estimate_without_a_plane_fit() -> None:
    f = ViewDirectionFilter(ViewDirParams(follow_pose=0.5))
    f.set_heading(0.0)
    est = f.update(_ball(), math.radians(40.0))  # no trusted fit: only the pull moves it
    assert est.weight < 1e-3
    assert _deg(est.heading_rad) == pytest.approx(20.0, abs=0.1)
    still = ViewDirectionFilter(ViewDirParams(follow_pose=0.5, heading_sign="camera"))
    still.set_heading(0.0)
    assert _deg(still.update(_ball(), math.radians(40.0)).heading_rad) == pytest.approx(
        0.0, abs=0.1
    )
