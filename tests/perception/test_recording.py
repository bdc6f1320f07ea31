"""Colour–depth pairing by time (the one pairing of every recording reader)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from perception.recording import pair_by_time


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**16),
    n_color=st.integers(1, 40),
    n_depth=st.integers(1, 40),
    rate=st.sampled_from([6.0, 15.0, 30.0, 90.0]),
    jitter=st.floats(0.0, 0.8),
)
def test_each_colour_frame_takes_the_nearest_depth_frame_within_half_a_period(
    seed, n_color, n_depth, rate, jitter
):
    """Against a direct search: depth frames at another rate and phase, shuffled, some lost."""
    rng = np.random.default_rng(seed)
    period = 1.0 / rate
    color_t = np.cumsum(np.full(n_color, period)) + rng.uniform(0, 10)
    depth_t = (
        color_t[0]
        + rng.uniform(-1, 1) * period
        + np.cumsum(rng.uniform(0.5, 1.5, n_depth) * period)
        + rng.normal(0, jitter * period / 4, n_depth)
    )
    rng.shuffle(depth_t)
    pairs = pair_by_time(color_t, depth_t)
    tolerance = 0.5 * period if n_color > 1 else 1.0
    want = []
    for i, t in enumerate(color_t):
        gaps = np.abs(depth_t - t)
        if gaps.min() <= tolerance:
            want.append((i, gaps))
    assert [i for i, _ in pairs] == [i for i, _ in want]
    for (_, j), (_, gaps) in zip(pairs, want, strict=True):
        assert gaps[j] == gaps.min()  # the nearest (any of them on an exact tie)


def test_an_explicit_tolerance_and_the_empty_cases():
    color_t = np.array([0.0, 0.1, 0.2])
    assert pair_by_time(color_t, np.array([0.03, 0.19]), tolerance=0.02) == [(2, 1)]
    assert pair_by_time(color_t, np.array([0.03, 0.19])) == [(0, 0), (2, 1)]  # 0.1: none
    assert pair_by_time(color_t, np.array([])) == []
    assert pair_by_time(np.array([5.0]), np.array([5.4])) == [(0, 0)]
