"""The arm model fitted to a recording (``perception.arm_model``): its geometry against an
independent ray tracer, its Jacobian against finite differences, and the fit against drawn arms
seen by a depth sensor with a real sensor's noise — error growing with depth squared, disparity
quantisation, flying pixels at the silhouette, holes — and an occluder in front of the elbow."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from perception.arm_model import (
    ArmFitSettings,
    ArmProblem,
    ArmRecording,
    DepthSamples,
    depth_weight,
    entry_depth,
    entry_depth_gradient,
    sample_depths,
    silhouette_weight,
    solve_banded_spd,
    sphere_entry_depth,
    sphere_entry_gradient,
    surroundings,
)
from perception.arm_model.solver import BANDWIDTH, depth_cost, irls_weight, normal_equations
from perception.arm_model.start import search_along_rays, smoothest_path
from perception.synthetic_recording import _capsule_depth

INTR = (300.0, 300.0, 160.0, 120.0)  # a 320×240 depth camera (Kinect v1 class)
SIZE = (240, 320)


def rays_grid() -> np.ndarray:
    fx, fy, cx, cy = INTR
    v, u = np.mgrid[0 : SIZE[0], 0 : SIZE[1]].astype(float)
    return np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], -1)


RAYS = rays_grid()


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_the_entry_depth_is_where_an_independent_tracer_meets_the_capsule(seed):
    rng = np.random.default_rng(seed)
    a = np.array([rng.uniform(-0.4, 0.4), rng.uniform(-0.3, 0.3), rng.uniform(1.5, 3.5)])
    b = a + rng.normal(size=3) * rng.uniform(0.1, 0.3)
    r = rng.uniform(0.02, 0.06)
    # rays toward the capsule (most hit it, some graze or miss)
    points = a + rng.uniform(0, 1, (400, 1)) * (b - a) + rng.normal(scale=1.5 * r, size=(400, 3))
    ray = points / points[:, 2:3]
    truth = _capsule_depth(ray[:, None], a, b, r)[:, 0]
    got = entry_depth(
        ray, np.tile(a, (len(ray), 1)), np.tile(b, (len(ray), 1)), np.full(len(ray), r)
    )
    hit = np.isfinite(truth)
    np.testing.assert_allclose(got[hit], truth[hit], atol=1e-9 * max(a[2], b[2]))
    # a ray that misses gets the depth of its closest approach to the axis: finite, no NaN
    assert np.isfinite(got).all()


def _differences(f, ray, params, h=1e-7):
    """Central differences of f(ray, *params) in every coordinate of every parameter array."""
    columns = []
    for k, p in enumerate(params):
        for j in range(p.shape[1] if p.ndim == 2 else 1):
            up = [q.copy() for q in params]
            down = [q.copy() for q in params]
            if p.ndim == 2:
                up[k][:, j] += h
                down[k][:, j] -= h
            else:
                up[k] += h
                down[k] -= h
            columns.append((f(ray, *up) - f(ray, *down)) / (2 * h))
    return np.stack(columns, 1)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_the_entry_depth_gradients_are_the_depths_derivatives(seed):
    """The analytic ∂z/∂(a, b, r) and ∂z/∂(c, r) (implicit differentiation of the surface
    equations) against central differences of the depth itself, on rays that hit, graze
    and miss: equal to 1e-5 relative except within a difference step of a branch change
    (a ray grazing the surface, where the derivative is unbounded)."""
    rng = np.random.default_rng(seed)
    n = 400
    a = np.array([rng.uniform(-0.4, 0.4), rng.uniform(-0.3, 0.3), rng.uniform(1.5, 3.5)])
    b = a + rng.normal(size=3) * rng.uniform(0.1, 0.3)
    r = rng.uniform(0.02, 0.06)
    points = a + rng.uniform(-0.2, 1.2, (n, 1)) * (b - a) + rng.normal(scale=1.5 * r, size=(n, 3))
    ray = points / points[:, 2:3]
    A, B, R = np.tile(a, (n, 1)), np.tile(b, (n, 1)), np.full(n, r)
    z, g = entry_depth_gradient(ray, A, B, R)
    np.testing.assert_array_equal(z, entry_depth(ray, A, B, R))
    numeric = _differences(entry_depth, ray, [A, B, R])
    scale = 1.0 + np.abs(numeric).max(axis=1, keepdims=True)
    close = np.all(np.abs(g - numeric) <= 1e-5 * scale, axis=1)
    assert close.mean() > 0.99, close.mean()
    z, g = sphere_entry_gradient(ray, A, R)
    np.testing.assert_array_equal(z, sphere_entry_depth(ray, A, R))
    numeric = _differences(sphere_entry_depth, ray, [A, R])
    scale = 1.0 + np.abs(numeric).max(axis=1, keepdims=True)
    close = np.all(np.abs(g - numeric) <= 1e-5 * scale, axis=1)
    assert close.mean() > 0.99, close.mean()


def drawn_arm(rng: np.random.Generator, T: int, dt: float):
    """A person's arm: lengths and radii drawn, the shoulder 2–3.5 m from the camera, the
    elbow and wrist swinging (a sawing-like stroke, ~0.5 Hz) with the forearm at times toward
    the camera."""
    L_u, L_f = rng.uniform(0.26, 0.34), rng.uniform(0.22, 0.29)
    r_u = rng.uniform(0.035, 0.055)
    r_f = r_u * rng.uniform(0.7, 0.9)  # an adult forearm: 70–90 % of the upper arm (girths)
    S0 = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.0), rng.uniform(2.0, 3.5)])
    t = np.arange(T) * dt
    phase = 2 * np.pi * rng.uniform(0.4, 0.6) * t
    S = S0 + 0.02 * np.stack([np.sin(phase), 0 * t, np.cos(phase)], 1)
    up = np.stack([0.3 * np.sin(phase), np.ones(T), -0.4 + 0.3 * np.cos(phase)], 1)
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    E = S + L_u * up
    fore = np.stack([0.6 * np.cos(phase), 0.3 + 0.2 * np.sin(phase), -0.8 + 0.5 * np.sin(phase)], 1)
    fore /= np.linalg.norm(fore, axis=1, keepdims=True)
    W = E + L_f * fore
    return np.stack([S, E, W], 1), (L_u, L_f, r_u, r_f)


def sensor_depth(
    joints: np.ndarray, radii, rng: np.random.Generator, occluder: bool, girdle: float = 0.0
) -> np.ndarray:
    """The depth a structured-light sensor would give of the arm (and the torso behind its
    shoulder): σ = 1.4e-3 Z² noise, quantised in disparity (1/8 px at a 7.5 cm baseline),
    flying pixels at the silhouette, 5 % holes; an occluding box in front of the elbow when
    ``occluder``; the shoulder's sphere (the deltoid) of radius ``girdle`` when > 0."""
    S, E, W = joints
    r_u, r_f = radii
    depth = np.full(SIZE, np.inf)
    for a, b, r in (
        (S, E, r_u),
        (E, W, r_f),
        (S, S, girdle),
        (S + np.array([0.12, 0.1, 0.15]), S + np.array([0.12, 0.6, 0.15]), 0.16),
    ):
        if r <= 0:
            continue
        depth = np.fmin(depth, np.nan_to_num(_capsule_depth(RAYS, a, b, r), nan=np.inf))
    if occluder:
        box = np.abs(RAYS[..., :2] * (E[2] - 0.25) - E[:2]) < 0.07
        depth[box.all(-1)] = E[2] - 0.25
    background = np.isinf(depth)
    depth[background] = 4.5
    depth = depth + rng.normal(size=SIZE) * 1.4e-3 * depth**2
    disparity = 300.0 * 0.075 / depth
    depth = 300.0 * 0.075 / (np.round(disparity * 8) / 8)
    edge = np.abs(np.diff(depth, axis=1, prepend=depth[:, :1])) > 0.2
    depth[edge & (rng.random(SIZE) < 0.5)] = np.nan  # flying pixels dropped or averaged
    mixed = edge & np.isfinite(depth) & (rng.random(SIZE) < 0.5)
    depth[mixed] = 0.5 * (depth[mixed] + np.roll(depth, 1, axis=1)[mixed])
    depth[rng.random(SIZE) < 0.05] = np.nan
    return depth


def project(joints: np.ndarray, noise: float, rng) -> np.ndarray:
    fx, fy, cx, cy = INTR
    uv = np.stack(
        [cx + fx * joints[..., 0] / joints[..., 2], cy + fy * joints[..., 1] / joints[..., 2]], -1
    )
    uv = uv + rng.normal(scale=noise, size=uv.shape)
    return np.concatenate([uv, np.ones((*uv.shape[:-1], 1))], -1)


def fit_drawn(
    seed: int,
    occluded_frames: slice = slice(0, 0),
    T: int = 90,
    girdle: float | None = None,
    radius_error: float = 0.0,
    held: tuple[str, ...] = (),
):
    """The drawn arm fitted; the radius priors ``radius_error`` [m] off the drawn radii (σ
    3 mm when 0, else the default 5 mm), the shoulder's depth prior at the upper arm's prior
    radius (the sphere the capsule ends in) or, with a drawn deltoid of radius ``girdle``, an
    adult's 6 ± 1.5 cm; ``held`` the constants held at their prior."""
    rng = np.random.default_rng(seed)
    dt = 1 / 30
    joints, (L_u, L_f, r_u, r_f) = drawn_arm(rng, T, dt)
    sigma = 0.005 if radius_error else 0.003
    settings_ = ArmFitSettings(
        radius_prior={
            "upper_arm_radius": (r_u + radius_error, sigma),
            "forearm_radius": (r_f + radius_error, sigma),
            "shoulder_depth": (r_u + radius_error, 0.005) if girdle is None else (0.06, 0.015),
        },
        held=held,
    )
    recording = ArmRecording(INTR, settings_)
    keypoints = project(joints, 2.0, rng)
    occluded = np.zeros(T, bool)
    occluded[occluded_frames] = True
    for k in range(T):
        recording.add(
            keypoints[k], sensor_depth(joints[k], (r_u, r_f), rng, occluded[k], girdle or 0.0)
        )
    fit = recording.fit(dt)
    return joints, fit, (L_u, L_f), occluded


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_a_drawn_arm_is_recovered_through_a_real_sensors_noise(seed):
    """Joints within 1.5 cm median and 4 cm p95 of the drawn ones (the sensor's own σ at 3 m is
    ≈ 1.3 cm, its disparity step ≈ 5 cm), the bones within 1.5 cm, every frame explained."""
    joints, fit, (L_u, L_f), _ = fit_drawn(seed)
    err = np.linalg.norm(fit.joints - joints, axis=2)
    assert np.median(err) < 0.015, np.median(err, axis=0)
    assert np.percentile(err, 95) < 0.04, np.percentile(err, 95, axis=0)
    assert fit.constants["upper_arm"][0] == pytest.approx(L_u, abs=0.015)
    assert fit.constants["forearm"][0] == pytest.approx(L_f, abs=0.015)
    assert 0 < fit.constants["upper_arm"][1] < 0.01  # its uncertainty is stated, and small
    assert np.nanmin(fit.inlier_fraction) > 0.5


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_the_shoulders_depth_behind_its_deltoid_is_measured(seed):
    """A deltoid 4–8.5 cm (drawn; at least 5 mm past the upper arm's radius) about the shoulder
    joint, the prior an adult's 6 ± 1.5 cm: the fitted depth is the drawn one within 1.2 cm
    and the shoulder within 1.6 cm median (over 20 seeds: ≤ 0.65 cm, shoulders ≤ 1.34 cm;
    held at 6 cm the 8 cm deltoids would be 2 cm off). (Each sample's ray sees the nearest
    of the arm's shapes, so the deltoid over the upper arm's first centimetres tells its
    size; read as the upper arm's capsule it cannot.)"""
    r_u = drawn_arm(np.random.default_rng(seed), 90, 1 / 30)[1][2]
    girdle = max(np.random.default_rng(seed + 1000).uniform(0.04, 0.085), r_u + 0.005)
    joints, fit, _, _ = fit_drawn(seed, girdle=girdle)
    assert fit.constants["shoulder_depth"][0] == pytest.approx(girdle, abs=0.012)
    err = np.linalg.norm(fit.joints[:, 0] - joints[:, 0], axis=1)
    assert np.median(err) < 0.016, np.median(err)


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), error=st.floats(0.01, 0.015))
def test_radii_thicker_in_the_prior_than_the_limbs_are_corrected_by_the_depth(seed, error):
    """The limbs' radii are estimated, not held: from priors 1–1.5 cm thicker than the drawn
    limbs (an adult's, for a thin person whose silhouette widths were not measurable), the
    readings across each limb move both radii at least a third of the way to the drawn ones;
    held at the prior, the elbows and wrists lie deeper than with the drawn radii as the prior
    by more than 0.9 of that error (median over the frames, the same recording) — a ray meets
    the limb at its axis − r —, estimated by less than 0.75 of what held puts them. (Drawn
    seeds 0–11 through this sensor, whose disparity step at 3 m is ≈ 5 cm: radii 44–99 % of
    the way, the elbows and wrists 0.1–0.7 of the error deeper, held 1.0–2.0; an arm at
    3.35 m, its step 6 cm, 0.95 against 1.8. A prior too thin is corrected less: the samples
    across it then lie inside the limb, where the step hides the curvature.)"""
    _, (_, _, r_u, r_f) = drawn_arm(np.random.default_rng(seed), 90, 1 / 30)
    depth = {}
    for key, (offset, held) in {
        "drawn": (0.0, ()),
        "estimated": (error, ()),
        "held": (error, ("upper_arm_radius", "forearm_radius")),
    }.items():
        _, fit, _, _ = fit_drawn(seed, radius_error=offset, held=held)
        depth[key] = np.median(fit.joints[:, 1:, 2], axis=0)  # elbow, wrist
        if key == "estimated":
            for name, drawn in (("upper_arm_radius", r_u), ("forearm_radius", r_f)):
                assert fit.constants[name][0] - drawn < (2 / 3) * error, name
    held_shift = np.mean(depth["held"] - depth["drawn"])
    assert held_shift > 0.9 * error, depth
    assert np.mean(depth["estimated"] - depth["drawn"]) < 0.75 * held_shift, depth


def test_an_occluder_in_front_of_the_elbow_costs_a_bounded_amount():
    """A box 25 cm in front of the elbow for a third of the frames: those elbows stay where
    the arm's visible surfaces and bones put them (within 4 cm), not on the box; the frames'
    confidence drops."""
    joints, fit, _, occluded = fit_drawn(21, slice(30, 60))
    err = np.linalg.norm(fit.joints[:, 1] - joints[:, 1], axis=1)
    assert np.median(err[occluded]) < 0.04, np.median(err[occluded])
    assert np.nanmedian(fit.inlier_fraction[occluded]) < np.nanmedian(
        fit.inlier_fraction[~occluded]
    )


def test_the_silhouette_weight_is_the_step_back_to_the_nearer_side():
    """A reading r or more in front of both surroundings is the limb's (1); one continuous
    with either side has the floor; no reading beside it is as deep as can be."""
    r, floor = np.full(5, 0.04), 0.1
    z = np.full(5, 2.0)
    context = np.array(
        [[2.5, 2.3], [2.0, 3.0], [np.nan, np.nan], [np.nan, 2.02], [2.02, 2.5]], float
    )
    got = silhouette_weight(z, context, r, floor)
    np.testing.assert_allclose(got, [1.0, floor, 1.0, floor + (1 - floor) * 0.5, 0.55])


def strip_scene(rng, radius_px: float, width_radii: float, behind: float | None, fx: float):
    """A depth image of a straight surface ``width_radii`` radii wide (a limb: 2) at 1.5–3.5 m
    across the image in a drawn direction, in front of a plane ``behind`` radii deeper (None:
    no reading there, as a sensor with the background removed); returns the image, a pixel on
    the surface's axis, the unit normal across it and the surface's depth."""
    size = (240, 320)
    z = rng.uniform(1.5, 3.5)
    behind = None if behind is None else behind * radius_px * z / fx
    angle = rng.uniform(0, np.pi)
    normal = np.array([-np.sin(angle), np.cos(angle)])
    centre = np.array([rng.uniform(120, 200), rng.uniform(90, 150)])
    v, u = np.mgrid[0 : size[0], 0 : size[1]].astype(float)
    across = (u - centre[0]) * normal[0] + (v - centre[1]) * normal[1]
    image = np.full(size, np.nan if behind is None else z + behind)
    on = np.abs(across) <= 0.5 * width_radii * radius_px
    image[on] = z + 0.002 * rng.normal(size=on.sum())
    return image, centre, normal, z


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    radius_px=st.floats(3.0, 12.0),
    offset=st.floats(-0.9, 0.9),
    behind=st.one_of(st.none(), st.floats(1.2, 30.0)),
)
def test_the_surroundings_of_a_limb_are_past_its_edges_wherever_the_sample_is(
    seed, radius_px, offset, behind
):
    """A limb 2 radii wide in front of a plane by more than its radius (a limb touching a
    surface is a diameter in front of it) or of nothing: from any sample across it —
    a keypoint off the limb's axis by up to 0.9 radii — both sides are what is past its edges
    (the plane, NaN for no reading), and its silhouette weight is 1; a surface 8 radii wide
    (a torso) under the same sample is continuous (weight the floor)."""
    assume(abs(offset) * radius_px + 0.75 <= radius_px)  # the sample's pixel is on the limb
    rng = np.random.default_rng(seed)
    fx, floor = 300.0, 0.1
    image, centre, normal, z = strip_scene(rng, radius_px, 2.0, behind, fx)
    nx, ny = radius_px * normal
    u, v = centre + offset * radius_px * normal
    sides = surroundings(image, u, v, nx, ny, radius_px, fx, 1.0, 4.0)
    if behind is None:
        assert np.isnan(sides).all()
    else:
        np.testing.assert_allclose(sides, z + behind * radius_px * z / fx, rtol=1e-9)
    r = radius_px * z / fx
    reading = image[int(np.rint(v)), int(np.rint(u))]
    assert silhouette_weight(np.array([reading]), sides[None], np.array([r]), floor)[0] == 1.0
    wide, centre, normal, z = strip_scene(rng, radius_px, 8.0, behind, fx)
    u, v = centre + offset * radius_px * normal
    sides = surroundings(wide, u, v, *(radius_px * normal), radius_px, fx, 1.0, 4.0)
    reading = wide[int(np.rint(v)), int(np.rint(u))]
    assert sides[0] == sides[1] == reading
    assert silhouette_weight(np.array([reading]), sides[None], np.array([r]), floor)[0] == floor


def test_a_curved_surface_without_an_edge_is_not_a_limb():
    """A torso-like cylinder of radius R seen face on (no step anywhere across it, only its
    curvature): a sample on it, where a limb of radius r ≤ R/3 hidden behind it would be, is
    continuous with it even where its curvature carries it r deeper within 2 limb radii."""
    fx, z, R = 300.0, 2.5, 0.16
    u = np.broadcast_to(np.arange(320.0), (240, 320))
    x = (u - 160.0) * z / fx
    image = np.where(np.abs(x) < R, z + R - np.sqrt(np.maximum(R**2 - x**2, 0.0)), np.nan)
    for r in (0.03, 0.045, 0.053):
        radius_px = r * fx / z
        for offset in (-0.1, 0.0, 0.05, 0.1):  # metres from the cylinder's front line
            u0 = 160.0 + offset * fx / z
            sides = surroundings(image, u0, 120.0, radius_px, 0.0, radius_px, fx, 1.0, 4.0)
            reading = image[120, int(np.rint(u0))]
            w = silhouette_weight(np.array([reading]), sides[None], np.array([r]), 0.1)[0]
            assert w == pytest.approx(0.1), (r, offset, sides, reading)


@settings(max_examples=50, deadline=None)
@given(
    r=st.lists(st.floats(-30.0, 30.0), min_size=1, max_size=20),
    weight=st.floats(0.0, 1.0),
)
def test_a_reading_behind_the_model_counts_fully_one_in_front_its_silhouette_weight(r, weight):
    """r = (ẑ − z)/σ: a reading in front of the model's surface (r > 0) may be an occluder's
    and counts the silhouette weight; one behind it (r < 0) contradicts the limb being there
    and counts fully — in the cost and in the IRLS weights alike (their ratio is Cauchy's
    ψ(r)/r = 2/(1 + r²) times ½ the cost's derivative)."""
    r = np.array(r)
    w = np.full(len(r), weight)
    expected = np.where(r < 0, 1.0, weight)
    np.testing.assert_array_equal(depth_weight(r, w), expected)
    np.testing.assert_allclose(depth_cost(r, w), expected * np.log1p(r**2), rtol=1e-12)
    np.testing.assert_allclose(irls_weight(r, w), expected / (1 + r**2), rtol=1e-12)
    h = 1e-7 * np.maximum(np.abs(r), 1.0)  # central differences, on r's side of 0 unless r ≈ 0
    slope = (depth_cost(r + h, w) - depth_cost(r - h, w)) / (2 * h)
    np.testing.assert_allclose(0.5 * slope, irls_weight(r, w) * r, rtol=1e-5, atol=1e-7)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    T=st.integers(1, 5),
    K=st.integers(1, 4),
    sigma=st.floats(0.01, 1.0),
)
def test_the_smoothest_path_is_the_best_of_all_paths(seed, T, K, sigma):
    """Viterbi's path costs what the cheapest of all K^T paths does, checked exhaustively."""
    import itertools

    rng = np.random.default_rng(seed)
    cost = rng.uniform(0, 5, (T, K))
    candidates = rng.normal(size=(T, K, 3)) * 0.3

    def total(path) -> float:
        points = candidates[np.arange(T), list(path)]
        steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
        return float(cost[np.arange(T), list(path)].sum() + np.sum((steps / sigma) ** 2))

    best = min(total(p) for p in itertools.product(range(K), repeat=T))
    path = smoothest_path(cost, candidates, sigma)
    assert total(path) == pytest.approx(best, rel=1e-12, abs=1e-12)


def board_depth(joints, radii, rng, board: bool) -> np.ndarray:
    """:func:`sensor_depth` of the arm in front of a wall, with (``board``) a board 40 cm
    wide 12 cm in front of the forearm's middle, hiding it — a torso the arm is behind."""
    depth = sensor_depth(joints, radii, rng, False)
    if board:
        mid = 0.5 * (joints[1] + joints[2])
        z = mid[2] - 0.12
        inside = (np.abs(RAYS[..., :2] * z - mid[:2]) < 0.2).all(-1)
        depth[inside] = z + rng.normal(size=inside.sum()) * 1.4e-3 * z**2
    return depth


def board_recording(joints: np.ndarray, radii, rng: np.random.Generator):
    """The arm ``joints`` (T, 3, 3) of limb ``radii`` seen through :func:`board_depth` with
    the board in the middle third of the frames (those ``hidden``), 2 px keypoint noise."""
    r_u, r_f = radii
    prior = {"upper_arm_radius": (r_u, 0.003), "forearm_radius": (r_f, 0.003)}
    recording = ArmRecording(
        INTR, ArmFitSettings(radius_prior={**prior, "shoulder_depth": (r_u, 0.005)})
    )
    T = len(joints)
    keypoints = project(joints, 2.0, rng)
    hidden = (np.arange(T) >= T // 3) & (np.arange(T) < 2 * T // 3)
    for k in range(T):
        recording.add(keypoints[k], board_depth(joints[k], radii, rng, hidden[k]))
    return recording, hidden


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_a_forearm_behind_a_wide_surface_is_not_pulled_onto_it(seed):
    """The forearm hidden behind a board wider than itself for a third of the frames: its
    samples lose their weight (the board has no edge a limb's width apart) and the elbow and
    wrist stay near where the visible frames, the bones and smooth motion put them — within
    6 cm median through a second hidden, short of the board 12 cm in front (measured on 20
    draws: elbows 1.4–4.0 cm, wrists 1.4–4.7; with the surroundings read at fixed radii from
    the keypoints and readings behind the model weighted as those in front, 27 draws: up to
    8.4 cm; Cauchy's loss alone, every sample weighted 1: 15–22 cm) — and the visible frames'
    joints within 1.5 cm median, as without the board."""
    rng = np.random.default_rng(seed)
    T, dt = 90, 1 / 30
    joints, (_, _, r_u, r_f) = drawn_arm(rng, T, dt)
    recording, hidden = board_recording(joints, (r_u, r_f), rng)
    samples = recording._samples
    fore = lambda frames: np.concatenate(  # noqa: E731
        [samples[k].weight[samples[k].part == 1] for k in np.flatnonzero(frames)]
    )
    assert np.median(fore(hidden)) <= 0.2 < np.median(fore(~hidden))
    fit = recording.fit(dt)
    err = np.linalg.norm(fit.joints - joints, axis=2)
    assert (np.median(err[hidden], axis=0) < 0.06).all(), np.median(err[hidden], axis=0)
    assert np.median(err[~hidden]) < 0.015, np.median(err[~hidden], axis=0)


def sawing_arm(rng: np.random.Generator, T: int, dt: float):
    """An arm whose wrist runs on a saw: in the plane z = Z_w (the kerf seen face-on), back
    and forth along x (±12 cm, ~0.5 Hz) with a small dip; the forearm going away from the
    camera toward it (its direction's z 0.3–0.5, swinging with the stroke), the upper arm
    rising from the elbow to the shoulder (drawn lengths)."""
    L_u, L_f = rng.uniform(0.27, 0.33), rng.uniform(0.23, 0.28)
    r_u = rng.uniform(0.035, 0.055)
    r_f = r_u * rng.uniform(0.7, 0.9)  # an adult forearm: 70–90 % of the upper arm (girths)
    z_w = rng.uniform(2.4, 3.2)
    t = np.arange(T) * dt
    phase = 2 * np.pi * rng.uniform(0.4, 0.6) * t
    W = np.stack([0.12 * np.sin(phase), 0.1 + 0.01 * np.cos(2 * phase), np.full(T, z_w)], 1)
    fore = np.stack(
        [0.5 + 0.3 * np.sin(phase), np.full(T, 0.6), np.full(T, rng.uniform(0.35, 0.6))], 1
    )
    E = W - L_f * fore / np.linalg.norm(fore, axis=1, keepdims=True)
    up = np.array([0.3, -0.9, 0.2]) + rng.normal(scale=0.05, size=3)
    S = E + L_u * up / np.linalg.norm(up)
    return np.stack([S, E, W], 1), (L_u, L_f, r_u, r_f), z_w


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_a_hidden_wrist_stays_on_its_saws_plane(seed):
    """The forearm and wrist behind a board for a third of the frames, going away from the
    camera: with the plane its wrist runs in, the hidden wrists stay on it — within 2.5 cm
    median of the drawn ones (30 draws: 0.7–1.7 cm; without the plane 3–18 cm, on the near
    root the board's readings pull toward) — and the visible ones within 1.5 cm (≤ 1.1)."""
    rng = np.random.default_rng(seed)
    T, dt = 90, 1 / 30
    joints, (_, _, r_u, r_f), z_w = sawing_arm(rng, T, dt)
    recording, hidden = board_recording(joints, (r_u, r_f), rng)
    normal = np.array([0.0, 0.0, 1.0])
    on_plane = recording.fit(dt, plane=(normal, z_w))
    err = np.linalg.norm(on_plane.joints[:, 2] - joints[:, 2], axis=1)
    assert np.median(err[hidden]) < 0.025, np.median(err[hidden])
    assert np.median(err[~hidden]) < 0.015, np.median(err[~hidden])


def drawn_problem(seed: int, T: int = 6) -> tuple[ArmProblem, np.ndarray]:
    """An arm problem of ``T`` frames of a drawn arm seen by the sensor, its wrist near a
    drawn plane, and parameters near the drawn arm; in half the problems the model's limbs
    taper (to 55–100 % at their distal joints)."""
    rng = np.random.default_rng(seed)
    joints, (L_u, L_f, r_u, r_f) = drawn_arm(rng, T, 1 / 30)
    keypoints = project(joints, 1.0, rng)
    depths = [sensor_depth(joints[k], (r_u, r_f), rng, False) for k in range(T)]
    tapers = np.random.default_rng([seed, 1]).uniform(0.55, 1.0, 3)
    s = ArmFitSettings(taper=tuple(tapers[:2]) if tapers[2] < 0.775 else (1.0, 1.0))
    radius_px = np.full((T, 2), 4.0)
    samples = sample_depths(keypoints, depths, *INTR, s, radius_px)
    normal = rng.normal(size=3)
    normal /= np.linalg.norm(normal)
    plane = (normal, float(np.mean(joints[:, 2] @ normal)))  # the wrist near a drawn plane
    problem = ArmProblem(
        keypoints, samples, INTR, 1 / 30, s, {**s.length_prior, **s.radius_prior}, plane
    )
    x = np.concatenate([joints.ravel(), [L_u, L_f, r_u, r_f, 0.05]]) + rng.normal(
        0, 0.003, 9 * T + 5
    )
    return problem, x


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_the_jacobian_is_the_residuals_derivative(seed):
    problem, x = drawn_problem(seed)
    analytic = problem.jacobian(x).toarray()
    numeric = np.empty_like(analytic)
    for i in range(len(x)):
        e = np.zeros(len(x))
        e[i] = 1e-6
        numeric[:, i] = (problem.residuals(x + e) - problem.residuals(x - e)) / 2e-6
    scale = np.abs(numeric).max()
    # a sample whose ray grazes its capsule changes branch within the difference step
    close = np.isclose(analytic, numeric, rtol=1e-4, atol=1e-6 * scale)
    assert close.mean() > 0.999


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), held=st.sets(st.integers(0, 4), max_size=3))
def test_the_normal_equations_are_the_jacobians(seed, held):
    """The normal equations accumulated row by row into the band (chained to ρ_s, the held
    constants left out) against JᵀWJ and JᵀWr of the sparse Jacobian with the held columns
    dropped."""
    problem, x = drawn_problem(seed, T=7)
    r = problem.residuals(x)
    mask = np.zeros(len(x))
    mask[9 * problem.T + np.array(sorted(held), int)] = 1.0
    got = normal_equations(problem, x, r, mask)
    w = np.ones(len(r))
    w[: problem.n_depth] = irls_weight(r[: problem.n_depth], problem.s.weight)
    jac = problem.jacobian(x).toarray() * (1.0 - mask)
    A = jac.T @ (w[:, None] * jac)
    m = 9 * problem.T
    band = np.zeros_like(got.band)
    for d in range(BANDWIDTH + 1):
        band[BANDWIDTH - d, d:] = np.diagonal(A[:m, :m], d)
    assert np.abs(np.triu(A[:m, :m], BANDWIDTH + 1)).max() == 0.0  # nothing past the band
    scale = np.abs(A).max()
    np.testing.assert_allclose(got.band, band, rtol=1e-10, atol=1e-12 * scale)
    np.testing.assert_allclose(got.border, A[:m, m:], rtol=1e-10, atol=1e-12 * scale)
    np.testing.assert_allclose(got.corner, A[m:, m:], rtol=1e-10, atol=1e-12 * scale)
    g = jac.T @ (w * r)
    np.testing.assert_allclose(got.gradient, g, rtol=1e-10, atol=1e-12 * np.abs(g).max())


def test_no_depth_reading_is_an_error_not_nan():
    recording = ArmRecording(INTR)
    kp = np.array([[100.0, 100.0, 1.0], [120.0, 130.0, 1.0], [140.0, 150.0, 1.0]])
    recording.add(kp, np.full(SIZE, np.nan))
    with pytest.raises(ValueError, match="no frame has a keypoint with a depth reading"):
        recording.fit(1 / 30)


def test_samples_skip_holes_and_pixels_outside_the_image():
    kp = np.array([[[5.0, 5.0, 1.0], [-40.0, 60.0, 1.0], [150.0, 100.0, 1.0]]])
    depth = np.full(SIZE, 2.0)
    depth[:, :10] = np.nan
    got = sample_depths(kp, [depth], *INTR, ArmFitSettings(), np.full((1, 2), 4.0))
    assert isinstance(got, DepthSamples) and np.isfinite(got.depth).all() and len(got.depth)


def test_the_extractor_runs_the_arm_model_on_a_recording(recording):
    """``extract`` end to end: every frame valid, the fitted constants in ``S_body``, the joints
    within 4 cm of the truth in median (the accuracy itself: test_extraction.py)."""
    from perception.pipeline import extract_recording

    folder, truth = recording
    tracks, report = extract_recording(folder, progress=False)
    for name in ("A", "B"):
        s, g = tracks.subjects[name], truth.subjects[name]
        assert s.valid.mean() >= 0.9
        for kp in ("shoulder", "elbow", "wrist"):
            e = np.linalg.norm(getattr(s, kp)[s.valid] - getattr(g, kp)[s.valid], axis=1)
            assert np.median(e) < 0.04, (name, kp, np.median(e))
        lengths = s.body["arm_model_m"]
        assert set(lengths) >= {"upper_arm", "forearm"} and lengths["upper_arm"][1] > 0
        assert "arm model" in report.subjects[name].line(name)


def test_a_subject_without_any_depth_has_no_valid_frame(recording, tmp_path):
    """A recording whose depth images hold no reading: nothing to fit, every frame of every
    subject invalid — an outcome the summary states (``extract --min-valid``
    then exits 1), not a crash; the summary prints no NaN lengths."""
    import shutil

    import cv2

    from perception.pipeline import extract_recording

    folder = tmp_path / "no-depth"
    shutil.copytree(recording[0], folder)
    for png in (folder / "depth").glob("*.png"):
        cv2.imwrite(str(png), 0 * cv2.imread(str(png), cv2.IMREAD_UNCHANGED))
    tracks, report = extract_recording(folder, progress=False)
    for name in ("A", "B"):
        assert not tracks.subjects[name].valid.any()
        assert report.subjects[name].valid == 0 < report.subjects[name].frames
    assert "nan" not in report.summary().lower()


@settings(max_examples=30, deadline=None)
@given(
    n=st.integers(1, 80),
    kd=st.integers(0, 30),
    columns=st.integers(1, 7),
    seed=st.integers(0, 2**32 - 1),
)
def test_the_banded_solver_is_lapacks(n, kd, columns, seed):
    """The normal equations' banded Cholesky against LAPACK's on random SPD band matrices."""
    import scipy.linalg

    rng = np.random.default_rng(seed)
    kd = min(kd, n - 1)
    B = np.triu(np.tril(rng.normal(size=(n, n)), kd), -kd)
    A = B @ B.T + n * np.eye(n)  # SPD, band 2·kd: keep the upper kd diagonals of its band
    A = np.triu(np.tril(A, kd), -kd) + n * kd * np.eye(n)  # diagonally dominant: still SPD
    upper = np.zeros((kd + 1, n))
    for d in range(kd + 1):
        upper[kd - d, d:] = np.diagonal(A, d)
    rhs = rng.normal(size=(n, columns))
    want = scipy.linalg.solveh_banded(upper, rhs, lower=False)
    got = solve_banded_spd(upper, rhs)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12 * np.abs(want).max())
    np.testing.assert_allclose(A @ got, rhs, rtol=1e-8, atol=1e-9 * np.abs(rhs).max())


def test_the_banded_solver_refuses_a_matrix_that_is_not_positive_definite():
    upper = np.array([[0.0, 2.0], [1.0, 1.0]])  # [[1, 2], [2, 1]]: eigenvalues 3, −1
    with pytest.raises(np.linalg.LinAlgError):
        solve_banded_spd(upper, np.ones((2, 1)))


def test_a_frame_without_its_keypoint_moves_with_its_neighbours():
    """A refit's start (``follow``): the wrist of frames 10–20 started 25 cm along the camera
    axis from where it is (an earlier fit's other root), its keypoint missing in frame 15. The
    search puts the frames with the keypoint back on the ray where the arm is; frame 15 moves
    as its neighbours did — without ``follow`` it stays where it was started (left there, a
    wrist behind its own back slid the next fit to it: 16 cm)."""
    rng = np.random.default_rng(5)
    T = 30
    joints, (L_u, L_f, r_u, r_f) = drawn_arm(rng, T, 1 / 30)
    keypoints = project(joints, 1.0, rng)
    keypoints[15, 2, :2] = np.nan  # the wrist not detected in frame 15
    depths = [sensor_depth(joints[k], (r_u, r_f), rng, False) for k in range(T)]
    s = ArmFitSettings()
    samples = sample_depths(keypoints, depths, *INTR, s, np.full((T, 2), 4.0))
    priors = {**s.length_prior, **s.radius_prior}
    problem = ArmProblem(keypoints, samples, INTR, 1 / 30, s, priors)
    start = joints.copy()
    start[10:21, 2] += (0.0, 0.0, -0.25)
    c = np.array([L_u, L_f, r_u, r_f, r_u])
    followed = search_along_rays(problem, start, c, 1, (2,), follow=True)
    left = search_along_rays(problem, start, c, 1, (2,))
    seen = np.r_[10:15, 16:21]
    assert np.median(np.linalg.norm(followed[seen, 2] - joints[seen, 2], axis=1)) < 0.03
    assert np.linalg.norm(followed[15, 2] - joints[15, 2]) < 0.05
    assert np.linalg.norm(left[15, 2] - start[15, 2]) == 0.0


def test_the_other_person_in_front_is_an_occluder():
    """A sample whose ray meets the other subject's fitted forearm (a horizontal capsule 1 m
    in front of the camera, radius 4 cm) is occluded at the capsule's front, 0.96 m; a ray
    that misses the other subject, and the other subject in a frame where it has no joints
    (NaN), occlude nothing."""
    from perception.arm_model import ArmFit
    from perception.arm_model.fit import occluder_depth
    from perception.arm_model.torso import Torso

    T = 2
    other = np.full((T, 3, 3), np.nan)
    other[0] = [(-0.5, -0.3, 1.0), (-0.2, 0.0, 1.0), (0.2, 0.0, 1.0)]  # forearm across the axis
    constants = {
        "upper_arm": (0.3, 0.0),
        "forearm": (0.4, 0.0),
        "upper_arm_radius": (0.05, 0.0),
        "forearm_radius": (0.04, 0.0),
        "shoulder_depth": (0.05, 0.0),
    }
    fit = ArmFit(other, constants, np.ones(T), np.ones(T), 0.0, 0, 2.0)
    far_torso = Torso(np.array([50.0, 0.0, 0.0]), 0.15, 0.5, np.array([0.0, -1.0, 0.0]), 0.0)
    rays = np.array([(0.0, 0.0, 1.0), (0.0, 0.5, 1.0), (0.0, 0.0, 1.0)])
    samples = DepthSamples(np.array([0, 0, 1]), np.zeros(3, int), rays, np.full(3, 2.0), np.ones(3))
    start = ArmFit(np.full((T, 3, 3), 5.0), constants, np.ones(T), np.ones(T), 0.0, 0, 2.0)
    z = occluder_depth(samples, start, None, ((fit, far_torso),))
    assert z[0] == pytest.approx(0.96, abs=1e-9)
    assert np.isinf(z[1]) and np.isinf(z[2])
