from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given
from hypothesis import strategies as st

from controllers.errors import ControllerError
from controllers.trajectory import QuinticSegment, SegmentSequence, quintic_scaling, stroke_sequence


def test_quintic_boundary_conditions_are_exact():
    assert quintic_scaling(0.0) == (0.0, 0.0, 0.0)
    assert quintic_scaling(1.0) == (1.0, 0.0, 0.0)
    assert quintic_scaling(0.5) == (0.5, 1.875, 0.0)  # symmetric: max speed 15/8, no accel


@given(st.floats(0.01, 0.99))
def test_quintic_derivatives_match_finite_differences(tau):
    h = 1e-6
    s_p, ds_p, _ = quintic_scaling(tau + h)
    s_m, ds_m, _ = quintic_scaling(tau - h)
    _, ds, dds = quintic_scaling(tau)
    assert ds == pytest.approx((s_p - s_m) / (2 * h), abs=1e-6)
    assert dds == pytest.approx((ds_p - ds_m) / (2 * h), abs=1e-5)


def test_segment_positions_velocities_and_rotation():
    R0 = np.eye(3)
    R1 = pin.rpy.rpyToMatrix(0.0, 0.0, 0.6)
    seg = QuinticSegment(np.zeros(3), np.array([0.0, 0.2, -0.1]), 2.0, 1.0, R0, R1)
    start, mid, end = seg.sample(1.0), seg.sample(2.0), seg.sample(3.0)
    np.testing.assert_array_equal(start.position, np.zeros(3))
    np.testing.assert_allclose(end.position, [0.0, 0.2, -0.1])
    np.testing.assert_allclose(mid.position, [0.0, 0.1, -0.05])
    np.testing.assert_allclose(mid.velocity, np.array([0.0, 0.2, -0.1]) * 1.875 / 2.0)
    for s in (start, end):
        np.testing.assert_array_equal(s.velocity, 0.0)
        np.testing.assert_array_equal(s.acceleration, 0.0)
        np.testing.assert_array_equal(s.angular_velocity, 0.0)
    np.testing.assert_allclose(end.rotation, R1, atol=1e-12)
    np.testing.assert_allclose(mid.rotation, pin.rpy.rpyToMatrix(0.0, 0.0, 0.3), atol=1e-12)
    np.testing.assert_allclose(mid.angular_velocity, [0.0, 0.0, 0.6 * 1.875 / 2.0], atol=1e-12)
    # outside the segment: hold the end poses, at rest
    np.testing.assert_array_equal(seg.sample(0.0).position, np.zeros(3))
    np.testing.assert_allclose(seg.sample(9.0).position, [0.0, 0.2, -0.1])
    np.testing.assert_array_equal(seg.sample(9.0).velocity, 0.0)


def test_stroke_sequence_alternates_and_is_contiguous():
    seq = stroke_sequence(np.array([0.0, 0.1, 0.4]), np.array([0.0, 1.0, 0.0]), 0.2, 1.5, 4, 10.0)
    assert seq.start == 10.0 and seq.end == 16.0
    ends = [seg.p1[1] for seg in seq.segments]
    np.testing.assert_allclose(ends, [-0.1, 0.1, -0.1, 0.1])
    assert seq.index_at(10.0) == 0 and seq.index_at(11.6) == 1 and seq.index_at(99.0) == 3
    # velocity is continuous (zero) at every junction
    for t in (11.5, 13.0, 14.5):
        np.testing.assert_allclose(seq.sample(t - 1e-9).velocity, 0.0, atol=1e-6)
        np.testing.assert_allclose(seq.sample(t + 1e-9).velocity, 0.0, atol=1e-6)


def test_sequence_rejects_gaps_and_bad_durations():
    a = QuinticSegment(np.zeros(3), np.ones(3), 1.0, 0.0)
    b = QuinticSegment(np.ones(3), np.zeros(3), 1.0, 1.5)
    with pytest.raises(ControllerError, match="contiguous"):
        SegmentSequence([a, b])
    with pytest.raises(ControllerError, match="positive"):
        QuinticSegment(np.zeros(3), np.ones(3), 0.0)
