"""The safety layer against its definition: limits never exceeded, interventions counted,
non-finite commands caught, stiffness projected onto the admissible set."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.robot_model import NEUTRAL_Q, PANDA_TORQUE_LIMITS, PandaModel
from framework.core.controller import CartesianReference, RobotState
from framework.core.registry import CONTROLLERS
from sim.safety import SAFE_STOP_DAMPING, SafetyLayer

DT = 1e-3
PANDA = PandaModel.load()
RATE_STEP = 1000.0 * DT


def layer(margin=0.01, k_max=5000.0) -> SafetyLayer:
    safety = SafetyLayer(PANDA, DT, margin, k_max)
    safety.reset(NEUTRAL_Q)
    return safety


torques = st.lists(
    st.one_of(st.floats(-1e4, 1e4), st.sampled_from([np.nan, np.inf, -np.inf])),
    min_size=7,
    max_size=7,
)


@settings(max_examples=200, deadline=None)
@given(st.lists(torques, min_size=1, max_size=20), st.integers(0, 2**32 - 1))
def test_what_leaves_the_layer_never_breaks_a_limit(commands, seed):
    """|τ| ≤ τ_max, and the command a Franka receives, c = τ − g(q), changes by at most
    τ̇_max Δt a tick, along an arm moving at up to 1.2× its velocity limits."""
    rng = np.random.default_rng(seed)
    safety = layer()
    q = rng.uniform(PANDA.q_min, PANDA.q_max)
    previous = safety.tau_previous - safety.gravity(NEUTRAL_Q)
    for command in commands:
        dq = rng.uniform(-1.2, 1.2) * PANDA.dq_max
        q = np.clip(q + dq * DT, PANDA.q_min, PANDA.q_max)
        stopped = safety.safe_stop
        tau, nonfinite = safety.filter(np.array(command), q, dq)
        assert nonfinite == (not stopped and not np.isfinite(command).all())
        assert np.isfinite(tau).all()
        assert np.all(np.abs(tau) <= PANDA_TORQUE_LIMITS + 1e-12)
        robot_command = tau - safety.gravity(q)
        assert np.all(np.abs(robot_command - previous) <= RATE_STEP + 1e-9)
        previous = robot_command


def test_inside_the_limits_the_command_passes_unchanged():
    safety = layer()
    command = safety.tau_previous + 0.5 * RATE_STEP
    tau, nonfinite = safety.filter(command, NEUTRAL_Q, np.zeros(7))
    np.testing.assert_array_equal(tau, command)
    assert not nonfinite
    assert safety.counts.as_dict() == dict.fromkeys(safety.counts.as_dict(), 0)


def test_saturation_and_rate_limit_are_counted_per_tick():
    safety = layer()
    for _ in range(200):  # a constant 10× command: rate limited until it reaches the limit
        tau, _ = safety.filter(10.0 * PANDA_TORQUE_LIMITS, NEUTRAL_Q, np.zeros(7))
    np.testing.assert_allclose(tau, PANDA_TORQUE_LIMITS)
    assert safety.counts.saturated_ticks == 200
    # from g(q) to 87 N·m at 1 N·m per tick takes < 200 ticks, then no more rate limiting
    assert 80 <= safety.counts.rate_limited_ticks < 200


def test_a_non_finite_command_switches_to_the_safe_stop_torque():
    safety = layer()
    q, dq = NEUTRAL_Q, np.full(7, 0.01)
    command = np.zeros(7)
    command[3] = np.nan
    tau, nonfinite = safety.filter(command, q, dq)
    assert nonfinite and safety.safe_stop and safety.counts.nonfinite_ticks == 1
    # held from now on, whatever is commanded: g(q) − d q̇, reached within the rate limit
    for _ in range(50):
        tau, nonfinite = safety.filter(np.zeros(7), q, dq)
        assert not nonfinite
    np.testing.assert_allclose(tau, safety.gravity(q) - SAFE_STOP_DAMPING * dq, atol=1e-9)
    assert safety.counts.safe_stop_ticks == 50


def test_the_joint_guard_brakes_a_joint_running_into_its_limit():
    safety = layer(margin=0.05)
    q = NEUTRAL_Q.copy()
    q[0] = PANDA.q_max[0] - 0.01  # inside the guard zone, moving toward the limit
    dq = np.zeros(7)
    dq[0] = 0.5
    command = safety.tau_previous.copy()
    command[0] += 0.5 * RATE_STEP  # pushes on
    tau, _ = safety.filter(command, q, dq)
    assert safety.counts.guard_ticks == 1
    assert tau[0] < command[0]  # braked (toward g − d q̇ < command), within the rate limit
    np.testing.assert_array_equal(tau[1:], command[1:])  # the other joints pass
    dq[0] = -0.5  # moving away from the limit: no guard
    safety.filter(tau, q, dq)
    assert safety.counts.guard_ticks == 1


def nearest_admissible(K, k_max):
    """Independent reference: symmetric part, eigenvalues clipped to [0, k_max] (scipy-free)."""
    S = 0.5 * (K + K.T)
    w, V = np.linalg.eigh(S)
    return V @ np.diag(np.clip(w, 0.0, k_max)) @ V.T


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-3000.0, 8000.0), min_size=9, max_size=9))
def test_stiffness_is_projected_to_the_nearest_admissible_matrix(entries):
    safety = layer(k_max=5000.0)
    K = np.array(entries).reshape(3, 3)
    projected, fault = safety.stiffness(K)
    assert not fault
    np.testing.assert_allclose(
        projected, nearest_admissible(K, 5000.0), atol=1e-8 * (1 + np.abs(K).max())
    )
    w = np.linalg.eigvalsh(projected)
    assert w.min() >= -1e-8 * (1 + np.abs(K).max()) and w.max() <= 5000.0 * (1 + 1e-12)


@pytest.mark.parametrize(
    "K", [np.diag([0.0, 800.0, 800.0]), np.array([[300.0, 50, 0], [50, 800, 20], [0, 20, 500]])]
)
def test_an_admissible_stiffness_passes_untouched(K):
    safety = layer()
    projected, fault = safety.stiffness(K)
    assert projected is K or np.array_equal(projected, K)
    assert not fault and safety.counts.stiffness_projected_ticks == 0


@pytest.mark.parametrize("K", [np.full((3, 3), np.nan), np.diag([np.inf, 1.0, 1.0]), np.eye(2)])
def test_a_non_finite_or_misshaped_stiffness_is_a_fault(K):
    _, fault = layer().stiffness(K)
    assert fault


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["impedance", "qp-impedance"]))
def test_the_built_in_controllers_are_never_corrected(seed, name):
    """A built-in controller keeps the limits itself, with the same g(q) as the layer: its
    torque leaves the layer bit for bit unchanged and uncounted — also from rest toward a
    far target, where the torque-rate limit binds (computeAllTerms' own g(q), 1e-14 N·m off
    the layer's RNEA, once put 15 ticks of a short E2a 5e-14 N·m outside its rate box)."""
    rng = np.random.default_rng(seed)
    cls = CONTROLLERS.get(name)
    controller = cls(cls.Params(), PANDA, DT)
    safety = SafetyLayer(PANDA, DT, 0.0, 5000.0)
    q = rng.uniform(PANDA.q_min + 0.4, PANDA.q_max - 0.4)
    dq = np.zeros(7)
    controller.reset(RobotState(q, dq))
    safety.reset(q)
    x = PANDA.end_effector_placement(q)
    target = CartesianReference(x.translation + rng.normal(scale=0.1, size=3), x.rotation)
    stiffness = np.diag(rng.uniform(500.0, 3000.0, 3))
    previous = safety.tau_previous - safety.gravity(q)
    binding = 0
    for _ in range(40):
        tau = controller.compute(RobotState(q, dq), target, stiffness)
        applied, nonfinite = safety.filter(tau, q, dq)
        assert not nonfinite
        np.testing.assert_array_equal(applied, tau)
        command = tau - safety.gravity(q)
        binding += bool(np.any(np.abs(command - previous) > RATE_STEP * (1 - 1e-9)))
        previous = command
        dq = dq + DT * rng.normal(scale=0.5, size=7)
        q = q + DT * dq
    assert safety.counts.as_dict() == dict.fromkeys(safety.counts.as_dict(), 0)
    assert binding > 0  # the rate limit bound on some ticks: the edge of the box was tested
