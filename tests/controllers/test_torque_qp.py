from __future__ import annotations

import numpy as np
import pinocchio as pin
import scipy.optimize
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.arm_dynamics import compute_arm_dynamics
from controllers.joint_limits import AccelerationBounds, joint_acceleration_bounds
from controllers.robot_model import PANDA_TORQUE_LIMITS, PandaModel
from controllers.torque_qp import TorqueQPSolver, build_torque_qp, torque_box
from framework.core.controller import CartesianReference, RobotState
from framework.core.registry import CONTROLLERS

DT = 1e-3
PANDA = PandaModel.load()


def make_controller(name="qp-impedance", **params):
    cls = CONTROLLERS.get(name)
    return cls(cls.Params(**params), PANDA, DT)


def random_spd(rng, kmax):
    a = rng.normal(size=(3, 3))
    w = rng.uniform(0.0, kmax, size=3)
    qm, _ = np.linalg.qr(a)
    return (qm * w) @ qm.T


@settings(max_examples=150, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.floats(0.0, 5000.0),
    st.sampled_from(["qp-impedance", "impedance"]),
)
def test_never_violates_torque_and_rate_limits(seed, kmax, name):
    rng = np.random.default_rng(seed)
    q = rng.uniform(PANDA.q_min, PANDA.q_max)  # anywhere, limits included
    dq = rng.uniform(-PANDA.dq_max, PANDA.dq_max)
    ctrl = make_controller(name)
    state = RobotState(q, dq)
    ctrl.reset(state)
    tau_prev = rng.uniform(-PANDA_TORQUE_LIMITS, PANDA_TORQUE_LIMITS)
    ctrl.tau_previous = tau_prev.copy()
    x = PANDA.end_effector_placement(q)
    ref = CartesianReference(
        x.translation + rng.normal(scale=0.2, size=3),
        pin.exp3(rng.normal(scale=0.5, size=3)) @ x.rotation,
        rng.normal(scale=0.5, size=3),
        rng.normal(scale=0.5, size=3),
        rng.normal(scale=20.0, size=6),
    )
    for _ in range(3):
        tau = ctrl.compute(state, ref, random_spd(rng, kmax))
        assert np.all(np.abs(tau) <= PANDA_TORQUE_LIMITS)
        assert np.all(np.abs(tau - tau_prev) <= 1000.0 * DT + 1e-12)
        tau_prev = tau


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_joint_limits_hold_when_the_qp_is_feasible(seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(PANDA.q_min + 0.02, PANDA.q_max - 0.02)
    dq = rng.uniform(-0.5, 0.5, size=7) * PANDA.dq_max
    ctrl = make_controller()
    state = RobotState(q, dq)
    ctrl.reset(state)
    x = PANDA.end_effector_placement(q)
    ref = CartesianReference(x.translation + rng.normal(scale=0.3, size=3), x.rotation)
    tau = ctrl.compute(state, ref, random_spd(rng, 5000.0))
    sol = ctrl.last.qp
    if not sol.infeasible:
        problem = sol.problem
        for name, slack in problem.slack(tau).items():
            assert np.all(slack >= -1e-6), name
    else:
        assert sol.status != "solved"


def test_qp_equals_plain_law_when_no_limit_is_active():
    rng = np.random.default_rng(0)
    q0 = np.array([0.0, -0.5, 0.0, -2.2, 0.0, 1.7, 0.785])
    state = RobotState(q0, np.zeros(7))
    plain, qp = make_controller("impedance"), make_controller()
    for c in (plain, qp):
        c.reset(state)
    x = PANDA.end_effector_placement(q0)
    ref = CartesianReference(x.translation + np.array([0.0, 0.002, -0.001]), x.rotation)
    K = random_spd(rng, 800.0)
    for _ in range(3):
        a, b = plain.compute(state, ref, K), qp.compute(state, ref, K)
        np.testing.assert_array_equal(a, b)
    assert qp.last.qp.status == "unconstrained"
    assert not qp.last.saturated
    np.testing.assert_allclose(a, qp.last.law.tau)


def test_solution_is_the_m_inverse_projection():
    """Against an independent solver (SLSQP) on a problem where the rate box bites."""
    rng = np.random.default_rng(5)
    q = rng.uniform(PANDA.q_min + 0.3, PANDA.q_max - 0.3)
    dyn = compute_arm_dynamics(PANDA, q, np.zeros(7))
    target = dyn.nle + rng.normal(scale=5.0, size=7)
    box = torque_box(PANDA.tau_max, dyn.nle, 1000.0 * DT)
    accel = joint_acceleration_bounds(
        q, np.zeros(7), PANDA.q_min, PANDA.q_max, PANDA.dq_max, 0.02, 10.0, 0.02
    )
    problem = build_torque_qp(dyn, target, box, accel)
    sol = TorqueQPSolver().solve(problem, dyn.nle, dyn.dq)
    assert sol.status == "solved"
    f = lambda t: 0.5 * (t - target) @ dyn.M_inv @ (t - target)  # noqa: E731
    ref = scipy.optimize.minimize(
        f,
        np.clip(target, *box),
        jac=lambda t: dyn.M_inv @ (t - target),
        bounds=list(zip(*box, strict=True)),
        method="SLSQP",
        options={"ftol": 1e-14, "maxiter": 500},
        constraints=[
            {"type": "ineq", "fun": lambda t: problem.C @ t - problem.l},
            {"type": "ineq", "fun": lambda t: problem.u - problem.C @ t},
        ],
    )
    np.testing.assert_allclose(sol.tau, ref.x, atol=1e-5)
    assert f(sol.tau) <= f(ref.x) * (1 + 1e-7)  # SLSQP's own feasibility tolerance


def test_infeasible_qp_falls_back_and_says_so():
    q = PANDA.q_max - 0.001
    dq = 0.99 * PANDA.dq_max  # racing into every upper limit: the box cannot brake in time
    dyn = compute_arm_dynamics(PANDA, q, dq)
    box = torque_box(PANDA.tau_max, dyn.nle, 1000.0 * DT)
    accel = joint_acceleration_bounds(
        q, dq, PANDA.q_min, PANDA.q_max, PANDA.dq_max, 0.02, 10.0, 0.02
    )
    problem = build_torque_qp(dyn, dyn.nle, box, accel)
    sol = TorqueQPSolver().solve(problem, dyn.nle, dyn.dq)
    assert sol.infeasible
    assert sol.status != "solved"
    assert np.all(sol.tau >= box[0]) and np.all(sol.tau <= box[1])
    assert np.min(sol.slack["joint_acceleration"]) < 0  # the slack shows which rows failed


def test_torque_rate_ramps_from_previous_torque():
    lb, ub = torque_box(PANDA.tau_max, np.full(7, 86.5), 1000.0 * DT)
    np.testing.assert_allclose(lb[:4], 85.5)
    np.testing.assert_allclose(ub[:4], 87.0)
    # the wrist's rate box (85.5–87.5 N·m) lies wholly beyond its 12 N·m: the limit itself
    np.testing.assert_allclose(ub[4:], 12.0)
    np.testing.assert_allclose(lb[4:], 12.0)


def test_a_rate_reference_just_past_a_limit_keeps_the_rate_box():
    """The last torque at a limit, moved past it by gravity's change: the box is the part of
    the rate box inside the limits, not a box about the limit (that would allow a larger
    step of the command τ − g)."""
    lb, ub = torque_box(PANDA.tau_max, np.full(7, 12.25), 1000.0 * DT)
    np.testing.assert_allclose(lb[4:], 11.25)
    np.testing.assert_allclose(ub[4:], 12.0)


def test_task_priority_keeps_the_end_effector_acceleration_when_limits_bite():
    rng = np.random.default_rng(11)
    q = rng.uniform(PANDA.q_min + 0.3, PANDA.q_max - 0.3)
    dyn = compute_arm_dynamics(PANDA, q, np.zeros(7))
    # the law asks the wrist for more than its 12 N·m: only those joints saturate
    target = dyn.nle + np.array([1.0, -0.5, 0.8, 0.5, 12.5, -3.0, 2.0])
    box = (-PANDA_TORQUE_LIMITS, PANDA_TORQUE_LIMITS)
    accel = joint_acceleration_bounds(
        q, np.zeros(7), PANDA.q_min, PANDA.q_max, PANDA.dq_max, 0.02, 10.0, 0.02
    )
    task_error, total_error = {}, {}
    for priority in (0.0, 100.0):
        problem = build_torque_qp(dyn, target, box, accel, task_priority=priority)
        sol = TorqueQPSolver().solve(problem, dyn.nle, dyn.dq)
        assert sol.status == "solved"
        assert np.all(sol.tau >= box[0]) and np.all(sol.tau <= box[1])
        task_error[priority] = np.linalg.norm(dyn.J @ dyn.M_inv @ (sol.tau - target))
        total_error[priority] = (sol.tau - target) @ dyn.M_inv @ (sol.tau - target)
    # the priority trades joint-space closeness for end-effector acceleration
    assert task_error[100.0] < 0.5 * task_error[0.0]
    assert total_error[100.0] > total_error[0.0]
    # with nothing binding, the priority changes nothing: τ* is returned as is
    loose = (np.full(7, -1e3), np.full(7, 1e3))
    free = AccelerationBounds(np.full(7, -1e6), np.full(7, 1e6))
    for priority in (0.0, 100.0):
        sol = TorqueQPSolver().solve(
            build_torque_qp(dyn, target, loose, free, priority), dyn.nle, dyn.dq
        )
        np.testing.assert_array_equal(sol.tau, target)
