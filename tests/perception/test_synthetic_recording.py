from __future__ import annotations

import dataclasses

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from perception.synthetic_recording import (
    BodyShape,
    RenderSpec,
    _capsule_depth,
    _forearm_parts,
    covered_fractions,
    draw_render_spec,
    turned_camera,
)


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    s = np.clip((points - a) @ ab / max(ab @ ab, 1e-300), 0.0, 1.0)
    return np.linalg.norm(points - (a + s[:, None] * ab), axis=1)


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.02, 0.2), st.booleans())
def test_rendered_depth_is_the_first_point_of_the_capsule_on_each_ray(seed, r, sphere):
    """The hit lies on the surface (distance r to the segment) and every point before it on the
    ray is outside: the exact intersection, also for segments slanted toward the camera."""
    rng = np.random.default_rng(seed)
    a = np.array([0.0, 0.0, 2.0]) + rng.uniform(-0.3, 0.3, 3)
    b = a if sphere else a + rng.uniform(-0.4, 0.4, 3)
    rays = np.concatenate([rng.uniform(-0.25, 0.25, (400, 2)), np.ones((400, 1))], axis=1)
    z = _capsule_depth(rays[None], a, b, r)[0]
    hit = np.isfinite(z)
    points = z[hit, None] * rays[hit]
    np.testing.assert_allclose(_segment_distance(points, a, b), r, atol=1e-9)
    for f in np.linspace(0.5, 0.999, 12):  # points before the hit are outside the capsule
        assert (_segment_distance(f * points, a, b) > r - 1e-9).all()
    missed = rays[~hit]  # a missed ray stays outside everywhere in front of the camera
    for depth in np.linspace(1.0, 3.5, 60):
        assert (_segment_distance(depth * missed, a, b) > r - 1e-6).all()


def _round_cone_excess(points, a, b, r_a, r_b, n=4001):
    """min over λ ∈ [0, 1] of |p − c_λ| − r_λ, c_λ, r_λ the spheres between (a, r_a) and
    (b, r_b): the round cone is their convex hull, the union of those spheres (a convex
    combination of two balls is a ball); ≤ 0 inside. λ on a grid of ``n``."""
    lam = np.linspace(0.0, 1.0, n)
    centres = a + lam[:, None] * (b - a)
    radii = r_a + lam * (r_b - r_a)
    out = np.full(len(points), np.inf)
    for centre, radius in zip(centres, radii, strict=True):
        out = np.minimum(out, np.linalg.norm(points - centre, axis=1) - radius)
    return out


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.02, 0.08), st.floats(0.3, 1.5))
def test_a_tapered_limb_is_drawn_where_a_ray_first_meets_its_round_cone(seed, r, ratio):
    """With two radii the drawn part is the convex hull of its end spheres: every hit lies on
    it, the ray is outside before the hit, a missed ray stays outside; and near-equal radii
    draw the capsule."""
    rng = np.random.default_rng(seed)
    a = np.array([0.0, 0.0, 2.0]) + rng.uniform(-0.2, 0.2, 3)
    b = a + rng.uniform(-0.4, 0.4, 3)
    if np.linalg.norm(b - a) < 0.1:  # a limb, not a sphere inside the other
        b = b + np.array([0.15, 0.0, 0.0])
    r_b = r * ratio
    rays = np.concatenate([rng.uniform(-0.2, 0.2, (300, 2)), np.ones((300, 1))], axis=1)
    z = _capsule_depth(rays[None], a, b, (r, r_b))[0]
    hit = np.isfinite(z)
    points = z[hit, None] * rays[hit]
    # the λ grid overestimates the excess (a min over fewer spheres), by at most the sagitta
    # of half a grid step over the smallest sphere
    grid = (0.5 * np.linalg.norm(b - a) / 4000) ** 2 / min(r, r_b)
    excess = _round_cone_excess(points, a, b, r, r_b)
    assert (excess > -1e-12).all() and (excess < grid + 1e-12).all()
    assert (_round_cone_excess(0.999 * points, a, b, r, r_b) > 0.0).all()
    missed = rays[~hit][::5]
    for depth in np.linspace(1.2, 3.0, 40):
        assert (_round_cone_excess(depth * missed, a, b, r, r_b) > 0.0).all()
    capsule = _capsule_depth(rays[None], a, b, r)[0]
    near_capsule = _capsule_depth(rays[None], a, b, (r, r * (1 + 1e-9)))[0]
    np.testing.assert_allclose(near_capsule, capsule, atol=1e-8)


def test_a_tapered_recording_differs_from_its_untapered_twin_in_the_limbs_only():
    """``tapered`` narrows each limb toward its distal joint and leaves the rest of the drawn
    recording (people, stance, camera, the limbs' proximal radii) as it was."""
    plain, tapered = draw_render_spec(11), draw_render_spec(11, tapered=True)
    assert dataclasses.replace(tapered, bodies=plain.bodies) == plain
    for name, body in tapered.bodies.items():
        assert (
            dataclasses.replace(body, upper_arm_at_elbow=None, forearm_at_wrist=None)
            == plain.bodies[name]
        )
        assert 0.75 * body.upper_arm <= body.upper_arm_at_elbow <= 0.95 * body.upper_arm
        assert 0.55 * body.forearm <= body.forearm_at_wrist <= 0.75 * body.forearm


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(1.0, 1.6))
def test_a_flat_forearm_is_as_wide_as_its_radius_and_thinner_across(seed, kappa):
    """A forearm of flatness κ: across its middle it spans 2r in the vertical plane through it
    and 2r/κ horizontally (the limbs' union, sampled), whatever its direction."""
    rng = np.random.default_rng(seed)
    e = rng.uniform(-0.3, 0.3, 3)
    w = e + rng.normal(size=3) * np.array([1.0, 1.0, 0.3])
    w = e + 0.25 * (w - e) / np.linalg.norm(w - e)
    r = rng.uniform(0.025, 0.05)
    parts = _forearm_parts(e, w, BodyShape(forearm=r, forearm_flatness=kappa))
    assert len(parts) == (1 if kappa == 1.0 else 3)
    axis = (w - e) / np.linalg.norm(w - e)
    side = np.cross(axis, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    up = np.cross(side, axis)
    middle = 0.5 * (e + w)
    offsets = np.linspace(-1.2 * r, 1.2 * r, 2401)

    def extent(direction):
        points = middle + offsets[:, None] * direction
        inside = np.zeros(len(points), bool)
        for a, b, radius in parts:
            radius = radius[0] if isinstance(radius, tuple) else radius
            inside |= _segment_distance(points, a, b) <= radius
        return offsets[inside].max() - offsets[inside].min()

    step = offsets[1] - offsets[0]
    assert abs(extent(up) - 2 * r) <= 3 * step
    assert abs(extent(side) - 2 * r / kappa) <= 3 * step


def test_one_subject_covers_the_other_only_where_the_camera_looks_along_the_saw():
    """Seen across the saw (the default camera) neither subject hides the other; turned about
    the vertical until the camera looks along the saw's line, the near one hides most of the
    far one, and which is near follows the turn's sign."""
    spec = dataclasses.replace(
        RenderSpec(), motion=dataclasses.replace(RenderSpec().motion, duration=2.0)
    )
    assert max(covered_fractions(spec, every=15).values()) == 0.0
    behind_b = covered_fractions(turned_camera(spec, 88.0), every=15)
    behind_a = covered_fractions(turned_camera(spec, -88.0), every=15)
    assert behind_b["A"] > 0.8 and behind_b["B"] == 0.0
    assert behind_a["B"] > 0.8 and behind_a["A"] == 0.0
