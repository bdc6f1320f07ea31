from __future__ import annotations

import dataclasses

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from perception.synthetic_recording import (
    RenderSpec,
    _capsule_depth,
    covered_fractions,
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
