from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.energy_tank import EnergyTank
from controllers.errors import ControllerError


def test_stiffness_step_is_blocked_when_the_tank_is_empty():
    tank = EnergyTank(level=0.02, floor=0.01, ceiling=1.0)
    e = np.array([0.0, 0.05, 0.0])  # 5 cm error
    k0, k1 = np.diag([0.0, 100.0, 800.0]), np.diag([0.0, 2000.0, 800.0])
    # the step would inject ½·0.05²·1900 = 2.375 J; the tank holds 0.01 J above its floor
    k, beta = tank.admit(k0, k1, e, np.zeros(3), np.zeros((3, 3)), 1e-3)
    assert beta == pytest.approx(0.01 / 2.375)
    np.testing.assert_allclose(k, k0 + beta * (k1 - k0))
    assert tank.level == pytest.approx(0.01)
    k2, beta2 = tank.admit(k, k1, e, np.zeros(3), np.zeros((3, 3)), 1e-3)
    assert beta2 == 0.0  # empty: no further increase
    np.testing.assert_array_equal(k2, k)


def test_decrease_is_always_admitted_and_refills():
    tank = EnergyTank(level=0.1, floor=0.01, ceiling=5.0)
    e = np.array([0.1, 0.0, 0.0])
    k, beta = tank.admit(
        np.eye(3) * 500.0, np.eye(3) * 100.0, e, np.zeros(3), np.zeros((3, 3)), 1e-3
    )
    assert beta == 1.0
    np.testing.assert_array_equal(k, np.eye(3) * 100.0)
    assert tank.level == pytest.approx(0.1 + 0.5 * 0.01 * 400.0)


def test_dissipation_refills_up_to_the_ceiling():
    tank = EnergyTank(level=0.5, floor=0.0, ceiling=0.6)
    d = np.eye(3) * 50.0
    for _ in range(1000):
        tank.admit(np.eye(3), np.eye(3), np.zeros(3), np.array([1.0, 0.0, 0.0]), d, 1e-3)
    assert tank.level == pytest.approx(0.6)


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_never_negative_and_injection_bounded(seed):
    """Random stiffness and errors: the level stays in [floor, ceiling] and the energy injected
    by stiffness changes never exceeds the initial level plus what was dissipated."""
    rng = np.random.default_rng(seed)
    tank = EnergyTank(level=0.2, floor=0.0, ceiling=0.5)
    k = np.eye(3) * 100.0
    injected = dissipated = 0.0
    d = np.eye(3) * 20.0
    for _ in range(300):
        e, ev = rng.normal(scale=0.05, size=3), rng.normal(scale=0.1, size=3)
        request = np.diag(rng.uniform(0.0, 3000.0, size=3))
        dissipated += float(ev @ d @ ev) * 1e-3
        new, _ = tank.admit(k, request, e, ev, d, 1e-3)
        injected += 0.5 * float(e @ (new - k) @ e)
        k = new
        assert 0.0 <= tank.level <= 0.5
    assert injected <= 0.2 + dissipated + 1e-9


def test_invalid_tank_rejected():
    with pytest.raises(ControllerError):
        EnergyTank(level=2.0, floor=0.0, ceiling=1.0)
