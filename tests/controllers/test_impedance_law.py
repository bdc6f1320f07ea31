from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.arm_dynamics import (
    PassViews,
    compute_arm_dynamics,
    end_effector_terms,
    pinocchio_pass,
)
from controllers.impedance_law import (
    ImpedanceGains,
    damping_matrix,
    impedance_torque,
    orientation_error,
)
from controllers.robot_model import NEUTRAL_Q, PandaModel, base_placement
from framework.core.controller import CartesianReference
from tests.controllers.conftest import random_q


def spd(rng, n=3, scale=1000.0):
    a = rng.normal(size=(n, n))
    return scale * (a @ a.T / n + 0.1 * np.eye(n))


def test_dynamics_match_pinocchio_reference(panda):
    rng = np.random.default_rng(1)
    q, dq = random_q(rng, panda), rng.normal(size=7)
    dyn = compute_arm_dynamics(panda, q, dq)
    data = panda.model.createData()
    M = pin.crba(panda.model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    np.testing.assert_allclose(dyn.M, M, atol=1e-12)
    np.testing.assert_allclose(dyn.M_inv, np.linalg.inv(M), atol=1e-9)
    np.testing.assert_allclose(dyn.nle, pin.rnea(panda.model, data, q, dq, np.zeros(7)), atol=1e-10)
    np.testing.assert_allclose(
        dyn.gravity, pin.computeGeneralizedGravity(panda.model, data, q), atol=1e-12
    )
    J = dyn.J
    np.testing.assert_allclose(dyn.Lambda, np.linalg.inv(J @ np.linalg.inv(M) @ J.T), rtol=1e-8)
    # Jacobian against finite differences of the forward kinematics
    eps = 1e-7
    for i in range(7):
        dqi = np.zeros(7)
        dqi[i] = eps
        dp = (
            panda.end_effector_placement(q + dqi).translation
            - panda.end_effector_placement(q - dqi).translation
        ) / (2 * eps)
        np.testing.assert_allclose(J[:3, i], dp, atol=1e-7)


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.floats(-180.0, 180.0),
    st.tuples(*[st.floats(-1.0, 1.0)] * 3),
)
def test_end_effector_terms_are_pinocchios_bit_for_bit(seed, yaw, base):
    """The end-effector's placement and LOCAL_WORLD_ALIGNED Jacobian from its parent joint
    (what the compiled tick uses) equal Pinocchio's updateFramePlacement / getFrameJacobian
    exactly, on a drawn base placement and arm state."""
    robot = PandaModel.load(base_placement(base, yaw))
    rng = np.random.default_rng(seed)
    q, dq = rng.uniform(robot.q_min, robot.q_max), rng.normal(size=7)
    views = PassViews.of(robot)  # views: taken before the pass, read after it
    pinocchio_pass(robot, q, dq)
    rotation, position, J = end_effector_terms(*views[3:])
    frame = robot.ee_frame_id
    placement = pin.updateFramePlacement(robot.model, robot.data, frame)
    np.testing.assert_array_equal(rotation, placement.rotation)
    np.testing.assert_array_equal(position, placement.translation)
    reference = pin.getFrameJacobian(robot.model, robot.data, frame, pin.LOCAL_WORLD_ALIGNED)
    np.testing.assert_array_equal(J, reference)
    np.testing.assert_array_equal(
        views.gravity, pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
    )


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.2, 2.0))
def test_damping_design_equals_factorisation_formula(seed, zeta):
    rng = np.random.default_rng(seed)
    k, lam = spd(rng), spd(rng, scale=3.0)
    d = damping_matrix(k, lam, zeta)
    lam_h = np.real(scipy.linalg.sqrtm(lam))
    lam_ih = np.linalg.inv(lam_h)
    expected = 2 * zeta * lam_h @ np.real(scipy.linalg.sqrtm(lam_ih @ k @ lam_ih)) @ lam_h
    np.testing.assert_allclose(d, expected, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(d, d.T, atol=1e-9)
    np.testing.assert_allclose(d @ np.linalg.inv(lam) @ d, 4 * zeta**2 * k, rtol=1e-6, atol=1e-6)
    assert np.linalg.eigvalsh(d)[0] > 0


def test_damping_diagonal_case_is_two_zeta_sqrt_k_m():
    k, m = np.diag([0.0, 800.0, 200.0]), np.diag([2.0, 3.0, 5.0])
    np.testing.assert_allclose(
        damping_matrix(k, m, 0.7), np.diag(2 * 0.7 * np.sqrt(np.diag(k) * np.diag(m))), atol=1e-12
    )


def test_orientation_error_is_the_rotation_vector():
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    R = pin.rpy.rpyToMatrix(0.3, -0.2, 1.0)
    Rd = pin.exp3(0.4 * axis) @ R
    np.testing.assert_allclose(orientation_error(Rd, R), 0.4 * axis, atol=1e-12)


def test_law_against_hand_computation(panda):
    rng = np.random.default_rng(7)
    q, dq = random_q(rng, panda), 0.3 * rng.normal(size=7)
    dyn = compute_arm_dynamics(panda, q, dq)
    gains = ImpedanceGains(damping_ratio=0.8, rotational_stiffness=40.0, nullspace_stiffness=3.0)
    K = spd(rng)
    ref = CartesianReference(
        position=dyn.position + np.array([0.01, -0.02, 0.015]),
        rotation=pin.exp3(np.array([0.02, -0.01, 0.03])) @ dyn.rotation,
        linear_velocity=np.array([0.0, 0.05, 0.0]),
        angular_velocity=np.array([0.0, 0.0, 0.1]),
        wrench=np.array([0.0, 0.0, -8.0, 0.0, 0.0, 0.0]),
    )
    posture = q + 0.1
    out = impedance_torque(dyn, ref, K, gains, posture)

    # hand computation with plain numpy / scipy, independent of the module's kernels
    M = dyn.M
    Minv = np.linalg.inv(M)
    J = dyn.J
    Lam = np.linalg.inv(J @ Minv @ J.T)
    lam_t = np.linalg.inv(J[:3] @ Minv @ J[:3].T)
    lam_r = np.linalg.inv(J[3:] @ Minv @ J[3:].T)
    sq = lambda a: np.real(scipy.linalg.sqrtm(a))  # noqa: E731
    Dt = (
        2
        * 0.8
        * sq(lam_t)
        @ sq(np.linalg.inv(sq(lam_t)) @ K @ np.linalg.inv(sq(lam_t)))
        @ sq(lam_t)
    )
    Dr = 2 * 0.8 * np.sqrt(40.0) * sq(lam_r)
    x = dyn.position
    v = J @ dq
    e_r = pin.log3(ref.rotation @ dyn.rotation.T)
    F = np.concatenate(
        [
            K @ (ref.position - x) + Dt @ (ref.linear_velocity - v[:3]) + ref.wrench[:3],
            40.0 * e_r + Dr @ (ref.angular_velocity - v[3:]),
        ]
    )
    tau_ns = 3.0 * (posture - q) - 2 * np.sqrt(3.0) * dq
    N_T = np.eye(7) - J.T @ Lam @ J @ Minv
    tau = (
        J.T @ F + N_T @ tau_ns + pin.rnea(panda.model, panda.model.createData(), q, dq, np.zeros(7))
    )
    np.testing.assert_allclose(out.wrench, F, rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(out.tau, tau, rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(out.damping, Dt, rtol=1e-7)


def test_at_rest_on_target_the_law_is_gravity_plus_feedforward(panda):
    dyn = compute_arm_dynamics(panda, NEUTRAL_Q, np.zeros(7))
    wrench = np.array([0.0, 0.0, -10.0, 0.0, 0.0, 0.0])
    ref = CartesianReference(dyn.position.copy(), dyn.rotation.copy(), wrench=wrench)
    out = impedance_torque(dyn, ref, np.diag([0.0, 800.0, 800.0]), ImpedanceGains(), NEUTRAL_Q)
    np.testing.assert_allclose(out.tau, dyn.gravity + dyn.J.T @ wrench, atol=1e-9)


def test_nullspace_torque_produces_no_task_acceleration(panda):
    rng = np.random.default_rng(3)
    q = random_q(rng, panda)
    dyn = compute_arm_dynamics(panda, q, np.zeros(7))
    ref = CartesianReference(dyn.position.copy(), dyn.rotation.copy())
    gains = ImpedanceGains(rotational_stiffness=0.0, nullspace_stiffness=10.0)
    out = impedance_torque(dyn, ref, np.zeros((3, 3)), gains, q + 0.5)
    tau_ns = out.tau - dyn.nle
    assert np.linalg.norm(tau_ns) > 0.1
    np.testing.assert_allclose(dyn.J @ dyn.M_inv @ tau_ns, 0.0, atol=1e-9)


@pytest.mark.parametrize("zeta", [0.5, 1.0])
def test_damping_scales_with_sqrt_of_stiffness(zeta):
    lam = np.diag([2.0, 2.0, 2.0])
    d1 = damping_matrix(np.diag([100.0] * 3), lam, zeta)
    d4 = damping_matrix(np.diag([400.0] * 3), lam, zeta)
    np.testing.assert_allclose(d4, 2 * d1)
