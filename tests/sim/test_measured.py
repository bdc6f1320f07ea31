"""What the framework measures: the TCP force of an applied torque, and where a controller's
account of itself disagrees with it."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.robot_model import PandaModel, base_placement
from controllers.sawing_fsm import Phase
from framework.core.controller import CartesianReference, RobotState
from framework.core.registry import CONTROLLERS
from sim.episode_log import PHASE_INDEX
from sim.measured import disagreements, tcp_wrench_from_torque
from sim.single_arm import SingleArmWorld

BASE = base_placement((0.2, -0.3, 0.1), 35.0)


@pytest.fixture(scope="module")
def panda() -> PandaModel:
    return PandaModel.load(BASE)


def independent_terms(panda: PandaModel, q, dq):
    """M, n(q, q̇), J from Pinocchio's own calls (not the code under test's pass)."""
    model, data = panda.model, panda.model.createData()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    n = pin.rnea(model, data, q, dq, np.zeros(7))
    J = pin.computeFrameJacobian(model, data, q, panda.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
    return M, n, J


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_the_wrench_of_an_impedance_torque_is_recovered_whatever_its_null_space(panda, seed):
    """τ = Jᵀ F + Nᵀ τ_ns + n with the dynamically consistent N: F_τ = F for any τ_ns."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(panda.q_min + 0.3, panda.q_max - 0.3)
    dq = rng.normal(scale=0.5, size=7)
    M, n, J = independent_terms(panda, q, dq)
    Lambda = np.linalg.inv(J @ np.linalg.solve(M, J.T))
    J_bar = np.linalg.solve(M, J.T) @ Lambda  # dynamically consistent generalised inverse
    N = np.eye(7) - J_bar @ J
    F = rng.normal(scale=[20, 20, 20, 3, 3, 3])
    tau_ns = rng.normal(scale=10.0, size=7)
    tau = J.T @ F + N.T @ tau_ns + n
    got = tcp_wrench_from_torque(panda, q[None], dq[None], tau[None])[0]
    np.testing.assert_allclose(got, F, rtol=1e-7, atol=1e-7 * np.abs(F).max())


def test_a_held_arm_pushing_against_a_known_force_measures_it(panda):
    """PyBullet: an arm held still by the impedance law against a constant 6 N push at the TCP
    exerts −6 N there (static balance: Jᵀ F_τ = −Jᵀ F_ext)."""
    q0 = np.array([0.0, -0.4, 0.0, -2.2, 0.0, 1.8, 0.785])
    world = SingleArmWorld(BASE, q0, 1e-3)
    try:
        cls = CONTROLLERS.get("impedance")
        ctrl = cls(cls.Params(rotational_stiffness=60.0), panda, 1e-3)
        ctrl.reset(RobotState(q0.copy(), np.zeros(7)))
        x0 = panda.end_effector_placement(q0)
        reference = CartesianReference(x0.translation.copy(), x0.rotation.copy())
        push = np.array([0.0, 6.0, -3.0])
        world.set_tcp_force(push)
        for k in range(3000):
            q, dq = world.joint_state()
            tau = ctrl.compute(RobotState(q, dq, k * 1e-3), reference, np.diag([600.0, 800, 900]))
            world.step(tau)
        q, dq = world.joint_state()
        wrench = tcp_wrench_from_torque(panda, q[None], dq[None], tau[None])[0]
    finally:
        world.close()
    np.testing.assert_allclose(wrench[:3], -push, atol=0.02 * np.linalg.norm(push))


def test_non_finite_rows_give_nan_not_an_error(panda):
    q = np.tile(np.array([0.0, -0.4, 0.0, -2.2, 0.0, 1.8, 0.785]), (3, 1))
    tau = np.zeros((3, 7))
    tau[1, 2] = np.nan
    wrench = tcp_wrench_from_torque(panda, q, np.zeros((3, 7)), tau)
    assert np.isfinite(wrench[[0, 2]]).all() and np.isnan(wrench[1]).all()


def stroke_log(force_a, reported_a, k_cmd, k_reported, rows=40):
    """A two-stroke log of robot A with given per-stroke |F_y| (measured, reported) and K_yy."""
    n = 2 * rows
    stroke = np.repeat([0, 1], rows)
    log = {"phase": np.full(n, PHASE_INDEX[Phase.SAW], dtype=float), "stroke": stroke.astype(float)}
    log["A_reactive_force"] = np.zeros((n, 3))
    log["A_reactive_force"][:, 1] = np.repeat(force_a, rows)
    log["A_reactive_force_reported"] = np.full((n, 3), np.nan)
    if reported_a is not None:
        log["A_reactive_force_reported"][:, 1] = np.repeat(reported_a, rows)
    log["A_stiffness_commanded"] = np.repeat(np.diag([0.0, k_cmd, 800.0])[None], n, 0)
    log["A_stiffness_reported"] = np.full((n, 3, 3), np.nan)
    if k_reported is not None:
        log["A_stiffness_reported"] = np.repeat(np.diag([0.0, k_reported, 800.0])[None], n, 0)
    return log


def test_disagreements_name_the_stroke_and_the_quantity():
    assert disagreements(stroke_log([4.0, 3.0], [4.1, 3.05], 800.0, 800.0), "A") == []
    assert disagreements(stroke_log([4.0, 3.0], None, 800.0, None), "A") == []  # nothing reported
    found = disagreements(stroke_log([4.0, 3.0], [20.0, 3.0], 800.0, 400.0), "A")
    assert len(found) == 3
    assert found[0].startswith("stroke 0: mean |F_y| reported 20 N, measured 4 N")
    assert any("K_yy reported 400 N/m, commanded 800 N/m" in f for f in found)
    # below the absolute floor a relative gap is not a disagreement (0.1 N of 0.3 N)
    assert disagreements(stroke_log([0.3, 0.3], [0.4, 0.4], 800.0, None), "A") == []
