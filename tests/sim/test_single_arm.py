"""The controllers on one simulated Panda: model agreement, holding, tracking, stiffness F/K."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from controllers.robot_model import PANDA_TORQUE_LIMITS, PandaModel, base_placement
from controllers.trajectory import QuinticSegment
from framework.core.controller import CartesianReference, RobotState
from framework.core.registry import CONTROLLERS
from sim.single_arm import SingleArmWorld

DT = 1e-3
Q0 = np.array([0.0, -0.4, 0.0, -2.2, 0.0, 1.8, 0.785])
BASE = base_placement((0.2, -0.3, 0.1), 35.0)


@pytest.fixture
def arm():
    world = SingleArmWorld(BASE, Q0, DT)
    yield world
    world.close()


def controller(model, name="qp-impedance", **params):
    cls = CONTROLLERS.get(name)
    c = cls(cls.Params(**params), model, DT)
    c.reset(RobotState(Q0.copy(), np.zeros(7)))
    return c


def test_pinocchio_and_pybullet_agree_on_dynamics(arm):
    model = PandaModel.load(BASE)
    rng = np.random.default_rng(0)
    for _ in range(10):
        q = rng.uniform(model.q_min, model.q_max)
        M = pin.crba(model.model, model.data, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(arm.mass_matrix(q), M, atol=1e-9)
        g = pin.computeGeneralizedGravity(model.model, model.data, q)
        np.testing.assert_allclose(arm.gravity_torques(q), g, atol=1e-9)
        np.testing.assert_allclose(
            *[x for x in (arm_tcp(arm, q), model.end_effector_placement(q).translation)], atol=1e-9
        )


def arm_tcp(arm, q):
    for j, qj in enumerate(q):
        arm._pb.resetJointState(arm.robot, j, float(qj), 0.0)
    return arm.tcp_position()


def run(arm, ctrl, reference_of_t, stiffness, seconds):
    worst, taus = 0.0, []
    for k in range(int(seconds / DT)):
        t = k * DT
        q, dq = arm.joint_state()
        ref = reference_of_t(t)
        tau = ctrl.compute(RobotState(q, dq, t), ref, stiffness)
        taus.append(tau)
        arm.step(tau)
        worst = max(worst, float(np.linalg.norm(ctrl.last.law.position_error)))
    taus = np.array(taus)
    assert np.all(np.abs(taus) <= PANDA_TORQUE_LIMITS + 1e-9)
    assert np.all(np.abs(np.diff(taus, axis=0)) <= 1000.0 * DT + 1e-9)
    return worst


@pytest.mark.parametrize("name", ["impedance", "qp-impedance"])
def test_holding_a_pose_under_gravity_within_1mm(arm, name):
    model = PandaModel.load(BASE)
    x0 = model.end_effector_placement(Q0)
    ctrl = controller(model, name)
    ref = CartesianReference(x0.translation.copy(), x0.rotation.copy())
    worst = run(arm, ctrl, lambda t: ref, np.diag([800.0, 800.0, 800.0]), 3.0)
    assert worst < 1e-3
    np.testing.assert_allclose(arm.tcp_position(), x0.translation, atol=1e-3)


def test_free_space_quintic_tracking_within_a_few_mm(arm):
    model = PandaModel.load(BASE)
    x0 = model.end_effector_placement(Q0)
    goal = x0.translation + np.array([0.0, 0.15, -0.05])
    seg = QuinticSegment(x0.translation.copy(), goal, 1.5, 0.2, x0.rotation, x0.rotation)

    def reference(t):
        s = seg.sample(t)
        return CartesianReference(s.position, s.rotation, s.velocity, s.angular_velocity)

    ctrl = controller(model, rotational_stiffness=50.0)
    worst = run(arm, ctrl, reference, np.diag([2000.0, 2000.0, 2000.0]), 2.5)
    assert worst < 5e-3
    np.testing.assert_allclose(arm.tcp_position(), goal, atol=1e-3)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_commanded_stiffness_takes_effect(arm, axis):
    """A static force F at the hand deflects it by F/K along that axis.

    At a static equilibrium the dynamically consistent null-space torque produces no task
    force, so Jᵀ(K e + F) = −Nᵀτ_ns implies K e = −F exactly; what remains is the curvature of
    the kinematics over a ~6 mm deflection and the motion left after 3 s of settling, both far
    below 2 % of the deflection — the tolerance used here.
    """
    model = PandaModel.load(BASE)
    x0 = model.end_effector_placement(Q0)
    k = np.diag([400.0, 800.0, 1200.0])
    force = np.zeros(3)
    force[axis] = 5.0 if axis != 2 else 7.0
    ctrl = controller(model, "impedance", rotational_stiffness=60.0)
    ref = CartesianReference(x0.translation.copy(), x0.rotation.copy())
    arm.set_tcp_force(force)
    run(arm, ctrl, lambda t: ref, k, 3.0)
    deflection = arm.tcp_position() - x0.translation
    expected = force / np.diag(k)
    assert deflection[axis] == pytest.approx(expected[axis], rel=0.02)
    off = [i for i in range(3) if i != axis]
    np.testing.assert_allclose(deflection[off], 0.0, atol=0.02 * abs(expected[axis]))
