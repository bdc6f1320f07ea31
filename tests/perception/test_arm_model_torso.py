"""The subject's torso (``perception.arm_model.torso``): fitted to readings of a drawn torso
it is not told, and what it does to an arm hidden behind it."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from perception.arm_model.torso import TRUNK_PER_UPPER_ARM, Torso, fit_torso, torso_depth
from perception.synthetic_recording import _capsule_depth

FX = 525.0


def drawn_scene(rng: np.random.Generator):
    """A vertical torso (radius 10–20 cm, axis 8–22 cm from the shoulder in any horizontal
    direction) beside a shoulder 2–3 m away that sways ±3 cm over 40 frames, a camera pitched
    ±20°, a wall 1–2 m behind; readings on a grid of pixels around the shoulder with depth
    noise 3 mm·z². Returns the samples, the shoulders, the drawn torso and ``up``."""
    pitch = rng.uniform(-0.35, 0.35)
    up = np.array([0.0, -np.cos(pitch), np.sin(pitch)])
    forward = np.cross(up, [1.0, 0.0, 0.0])
    side = np.cross(forward, up)
    T, upper_arm = 40, rng.uniform(0.27, 0.34)
    base = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.1), rng.uniform(2.0, 3.0)])
    sway = 0.03 * np.sin(np.linspace(0, 4 * np.pi, T))[:, None] * side
    shoulders = base + sway
    angle, distance = rng.uniform(0, 2 * np.pi), rng.uniform(0.08, 0.22)
    offset = distance * (np.cos(angle) * side + np.sin(angle) * forward)
    truth = Torso(offset, rng.uniform(0.10, 0.20), TRUNK_PER_UPPER_ARM * upper_arm, up, 0.0)
    wall = base[2] + rng.uniform(1.0, 2.0)
    rays, frames, depths, seen = [], [], [], []
    grid = np.linspace(-0.45, 0.45, 15)
    for t in range(T):
        s = shoulders[t]
        u0, v0 = s[0] / s[2], s[1] / s[2]
        du, dv = np.meshgrid(grid / s[2], (grid + 0.25) / s[2])
        ray = np.column_stack([u0 + du.ravel(), v0 + dv.ravel(), np.ones(du.size)])
        top, bottom = truth.axis(s[None])
        z = _capsule_depth(ray[None], top[0], bottom[0], truth.radius)[0]
        hit = np.isfinite(z)
        z = np.where(hit, z, wall)
        z = z + 0.003 * z**2 * rng.normal(size=len(z))
        rays.append(ray), frames.append(np.full(len(z), t)), depths.append(z), seen.append(hit)
    ray, frame, depth = np.concatenate(rays), np.concatenate(frames), np.concatenate(depths)
    return ray, frame, depth, np.concatenate(seen), shoulders, truth, upper_arm


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_the_torso_is_fitted_to_readings_it_is_not_told(seed):
    """From the readings alone (the arm out of the way), the fitted torso covers the pixels
    the drawn one covers (≥ 97 % agree), its surface within 1 cm of the drawn one's where
    both are seen (median), its radius within 2 cm."""
    rng = np.random.default_rng(seed)
    ray, frame, depth, seen, shoulders, truth, upper_arm = drawn_scene(rng)
    away = np.array([0.0, 5.0, 0.0])  # elbow and wrist far below the picture
    joints = np.stack([shoulders, shoulders + away, shoulders + 2 * away], 1)
    radii = np.full(5, 1e-3)  # an arm no ray meets
    sigma = 0.005 + 0.003 * depth**2
    fitted = fit_torso(ray, frame, depth, sigma, joints, radii, upper_arm, truth.up)
    z_fit = torso_depth(fitted, ray, frame, shoulders)
    z_true = torso_depth(truth, ray, frame, shoulders)
    agree = np.isfinite(z_fit) == seen
    assert agree.mean() >= 0.97, agree.mean()
    both = np.isfinite(z_fit) & seen
    assert np.median(np.abs(z_fit[both] - z_true[both])) <= 0.01
    assert abs(fitted.radius - truth.radius) <= 0.02, (fitted.radius, truth.radius)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_the_readings_around_a_shoulder_are_its_grids_pixels_with_depth(seed):
    """:func:`around_shoulder`: the 7 × 6 grid 60 cm across and 10 cm above to 40 cm below the
    shoulder keypoint at its depth, each kept pixel's ray through that pixel and its reading
    the image's there; pixels outside the image or without a reading (NaN, 0) left out; none
    at all without the keypoint or its depth."""
    from perception.arm_model.samples import around_shoulder

    rng = np.random.default_rng(seed)
    intr = (rng.uniform(300, 900), rng.uniform(300, 900), rng.uniform(150, 450), 200.0)
    depth = rng.uniform(0.5, 4.0, (400, 600))
    depth[rng.random(depth.shape) < 0.2] = np.nan
    depth[rng.random(depth.shape) < 0.05] = 0.0
    uv, z = rng.uniform(-100, 700, 2), rng.uniform(0.8, 4.0)
    rays, readings = around_shoulder(uv, z, depth, intr)
    fx, fy, cx, cy = intr
    step = 0.3 * fx / z
    expected = []
    for down in np.linspace(-1 / 3, 4 / 3, 6):
        for across in np.linspace(-1.0, 1.0, 7):
            u, v = uv[0] + across * step, uv[1] + down * step
            iu, iv = int(np.rint(u)), int(np.rint(v))
            if 0 <= iu < 600 and 0 <= iv < 400 and depth[iv, iu] > 0:
                expected.append(((u - cx) / fx, (v - cy) / fy, depth[iv, iu]))
    expected = np.array(expected).reshape(-1, 3)
    np.testing.assert_allclose(rays[:, :2], expected[:, :2], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(rays[:, 2], 1.0)
    np.testing.assert_array_equal(readings, expected[:, 2])
    for missing in ((np.array([np.nan, uv[1]]), z), (uv, np.nan)):
        assert len(around_shoulder(*missing, depth, intr)[1]) == 0
