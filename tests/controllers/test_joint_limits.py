from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.joint_limits import joint_acceleration_bounds

Q_MIN, Q_MAX, DQ_MAX = np.full(7, -1.0), np.full(7, 1.0), np.full(7, 2.0)
H, A_B = 0.02, 20.0


def bounds(q, dq, margin=0.0):
    return joint_acceleration_bounds(
        np.full(7, q), np.full(7, dq), Q_MIN, Q_MAX, DQ_MAX, H, A_B, margin
    )


def test_far_from_limits_only_the_velocity_limit_counts():
    lo, hi = bounds(0.0, 0.0)
    np.testing.assert_allclose(hi, 2.0 / H)  # √(2·20·1) = 6.3 > 2: the velocity limit binds
    np.testing.assert_allclose(lo, -2.0 / H)


def test_near_a_limit_the_braking_speed_binds():
    lo, hi = bounds(0.9, 0.0)
    np.testing.assert_allclose(hi, np.sqrt(2 * A_B * 0.1) / H)
    lo, hi = bounds(0.93, 1.0)  # predicted 0.95: √(2·20·0.05) = 1.41 > 1.0, may speed up
    assert np.all(hi > 0)
    lo, hi = bounds(0.97, 1.0)  # predicted 0.99: √(0.4) = 0.63 < 1.0, must decelerate
    assert np.all(hi < 0) and np.all(lo <= hi)


@settings(max_examples=60, deadline=None)
@given(st.floats(-0.9, 0.9), st.floats(-1.9, 1.9), st.booleans())
def test_following_the_bounds_never_crosses_a_limit(q0, dq0, push_up):
    """Always take the extreme admissible acceleration: the joint stays inside its limits."""
    dt = 1e-3
    q, dq = q0, dq0
    for _ in range(3000):
        lo, hi = joint_acceleration_bounds(
            np.array([q]), np.array([dq]), Q_MIN[:1], Q_MAX[:1], DQ_MAX[:1], H, A_B, 0.0
        )
        assert lo[0] <= hi[0]
        dq += (hi[0] if push_up else lo[0]) * dt
        q += dq * dt
        assert -1.0 - 1e-5 <= q <= 1.0 + 1e-5
        assert abs(dq) <= 2.0 + 1e-9


def test_past_a_limit_both_bounds_pull_back():
    lo, hi = bounds(1.2, 1.5)
    assert np.all(hi < 0)
    np.testing.assert_allclose(hi, (-2.0 - 1.5) / H)  # back in at up to the velocity limit
    np.testing.assert_allclose(lo, hi)
    assert np.all(lo <= hi)
