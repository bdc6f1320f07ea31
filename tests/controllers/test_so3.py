"""The compiled rotation logarithm and its Jacobian against Pinocchio's."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.so3 import jlog3, log3

angles = st.floats(1e-7, np.pi - 1e-3)
axes = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).filter(
    lambda v: np.linalg.norm(v) > 1e-3
)


@settings(max_examples=200, deadline=None)
@given(angle=angles, axis=axes)
def test_log3_and_its_jacobian_are_pinocchios(angle, axis):
    theta = angle * np.asarray(axis) / np.linalg.norm(axis)
    R = pin.exp3(theta)
    np.testing.assert_allclose(log3(R), pin.log3(R), atol=1e-9)
    np.testing.assert_allclose(
        jlog3(log3(R)), pin.Jlog3(R), atol=1e-8 * max(1.0, 1.0 / (np.pi - angle))
    )


def test_jlog3_is_the_derivative_of_log3():
    """Central differences of log₃(R exp(δ)) along each axis at a random rotation."""
    rng = np.random.default_rng(3)
    R = pin.exp3(rng.normal(size=3))
    h = 1e-6
    numeric = np.column_stack(
        [
            (pin.log3(R @ pin.exp3(h * e)) - pin.log3(R @ pin.exp3(-h * e))) / (2 * h)
            for e in np.eye(3)
        ]
    )
    np.testing.assert_allclose(jlog3(log3(R)), numeric, atol=1e-6)
