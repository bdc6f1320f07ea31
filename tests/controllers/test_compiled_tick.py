"""The controllers' ``compute`` — the compiled tick that runs in every episode — against an
independent computation of the impedance law and of the torque QP.

The hand computation uses Pinocchio's RNEA (the tick uses ``nonLinearEffects``), dense
inverses, SciPy's matrix square roots for the damping designs, the joint-limit formulas of
the documentation, and SciPy's linprog / NNLS for the QP's feasibility and optimality (the
project solves it with its compiled dual active-set method, or ProxQP; both are drawn). Gains, limits and states are drawn, so exchanging any two of the tick's settings
changes a result.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm, sqrtm
from scipy.optimize import linprog, nnls

from controllers.cartesian_impedance import (
    CartesianImpedanceController,
    ImpedanceParams,
    QPImpedanceController,
    QPImpedanceParams,
)
from controllers.robot_model import PandaModel
from framework.core.controller import CartesianReference, RobotState

DT = 1e-3


@pytest.fixture(scope="module")
def panda() -> PandaModel:
    return PandaModel.load()


def _spd_power(a: np.ndarray, power: float) -> np.ndarray:
    w, v = np.linalg.eigh((a + a.T) / 2)
    return (v * w**power) @ v.T


@dataclass
class _Hand:
    """The law (module docstring of controllers.impedance_law) and the QP, by hand."""

    panda: PandaModel
    p: ImpedanceParams
    posture: np.ndarray
    tau_previous: np.ndarray
    gravity_previous: np.ndarray  # g(q) where tau_previous was applied
    damping: tuple[np.ndarray, np.ndarray] | None = None
    designed_for: np.ndarray | None = None
    age: float = np.inf

    def dynamics(self, q, dq):
        model = self.panda.model
        data = model.createData()
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        n = pin.rnea(model, data, q, dq, np.zeros(7))
        pin.framesForwardKinematics(model, data, q)
        frame = self.panda.ee_frame_id
        J = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
        return M, n, J, data.oMf[frame].copy()

    def law(self, q, dq, ref: CartesianReference, K: np.ndarray):
        """τ* of the law, with the damping design refreshed as documented."""
        p = self.p
        M, n, J, oMf = self.dynamics(q, dq)
        M_inv = np.linalg.inv(M)
        mobility = J @ M_inv @ J.T
        self.age += DT
        moved = self.designed_for is not None and np.abs(K - self.designed_for).max() > (
            p.damping_refresh_tolerance * max(np.abs(self.designed_for).max(), 1e-9)
        )
        if self.damping is None or self.age >= p.damping_refresh_period or moved:
            lam_t = np.linalg.inv(mobility[:3, :3])
            root = np.real(sqrtm(lam_t))
            root_inv = np.linalg.inv(root)
            d_t = 2 * p.damping_ratio * root @ np.real(sqrtm(root_inv @ K @ root_inv)) @ root
            d_r = (
                2
                * p.damping_ratio
                * np.sqrt(p.rotational_stiffness)
                * _spd_power(mobility[3:, 3:], -0.5)
            )
            self.damping, self.designed_for, self.age = (d_t, d_r), K.copy(), 0.0
        d_t, d_r = self.damping
        twist = J @ dq
        wrench = (
            np.concatenate(
                [
                    K @ (ref.position - oMf.translation) + d_t @ (ref.linear_velocity - twist[:3]),
                    p.rotational_stiffness * pin.log3(ref.rotation @ oMf.rotation.T)
                    + d_r @ (ref.angular_velocity - twist[3:]),
                ]
            )
            + ref.wrench
        )
        d_ns = 2 * p.nullspace_damping_ratio * np.sqrt(p.nullspace_stiffness)
        tau_ns = p.nullspace_stiffness * (self.posture - q) - d_ns * dq
        projector = np.eye(7) - J.T @ np.linalg.inv(mobility) @ J @ M_inv
        return J.T @ wrench + projector @ tau_ns + n, M_inv, n, J

    def gravity(self, q):
        model = self.panda.model
        return pin.computeGeneralizedGravity(model, model.createData(), q).copy()

    def applied(self, tau, q):
        """``tau`` was applied at ``q``: the next tick's rate box is about it."""
        self.tau_previous, self.gravity_previous = tau, self.gravity(q)

    def box(self, q):
        """The torque box: ±τ_max ∩ the rate box of the command τ − g(q) about the last."""
        tau_max = self.panda.tau_max
        reference = self.tau_previous + self.gravity(q) - self.gravity_previous
        step = self.p.torque_rate_limit * DT
        lower = np.maximum(-tau_max, reference - step)
        upper = np.minimum(tau_max, reference + step)
        outside = lower > upper  # the rate box beyond a limit: the limit
        nearest = np.where(reference > 0, tau_max, -tau_max)
        return np.where(outside, nearest, lower), np.where(outside, nearest, upper)

    def acceleration_bounds(self, q, dq):
        p, r = self.p, self.panda
        ahead = q + dq * p.limit_horizon

        def braking(d):
            return np.sign(d) * np.sqrt(2 * p.braking_acceleration * np.abs(d))

        v_hi = np.clip(braking(r.q_max - p.limit_margin - ahead), -r.dq_max, r.dq_max)
        v_lo = np.clip(-braking(ahead - r.q_min - p.limit_margin), -r.dq_max, r.dq_max)
        return (v_lo - dq) / p.limit_horizon, (v_hi - dq) / p.limit_horizon

    def qp(self, q, dq, M_inv, n, J):
        """(H, rows, bounds, lb, ub): the metric with the task priority, and the constraints as
        rows τ ≤ bounds (q̈ = M⁻¹(τ − n) within the acceleration bounds) and the torque box."""
        A = J @ M_inv
        priority = getattr(self.p, "task_priority", 0.0)
        H = M_inv + priority * np.trace(M_inv) / np.trace(A.T @ A) * (A.T @ A)
        lower, upper = self.acceleration_bounds(q, dq)
        rows = np.vstack([M_inv, -M_inv])
        bounds = np.concatenate([upper + M_inv @ n, -(lower + M_inv @ n)])
        return (H, rows, bounds, *self.box(q))


def _gains(draw, qp: bool):
    common = dict(
        damping_ratio=draw(st.floats(0.3, 2.0)),
        rotational_stiffness=draw(st.floats(5.0, 80.0)),
        nullspace_stiffness=draw(st.floats(0.5, 20.0)),
        nullspace_damping_ratio=draw(st.floats(0.2, 2.0)),
        torque_rate_limit=draw(st.floats(500.0, 10000.0)),
        damping_refresh_period=draw(st.floats(0.0015, 0.006)),
        damping_refresh_tolerance=draw(st.floats(0.02, 0.3)),
    )
    if not qp:
        return ImpedanceParams(**common)
    return QPImpedanceParams(
        **common,
        limit_horizon=draw(st.floats(0.005, 0.05)),
        braking_acceleration=draw(st.floats(2.0, 30.0)),
        limit_margin=draw(st.floats(0.0, 0.1)),
        task_priority=draw(st.floats(0.0, 5.0)),
        fallback_damping=draw(st.floats(0.5, 20.0)),
        solver=draw(st.sampled_from(["dual-active-set", "proxqp"])),
    )


def _states(rng, panda, ticks: int, near_limits: bool):
    """States, references a few cm and degrees away, and a stiffness that sometimes moves
    more than the tolerance. Without ``near_limits`` the states are unrelated (so a stale
    damping design differs from a fresh one); with it they follow one motion, some joints
    close to a limit and moving toward it, so the joint-limit rows bite."""
    q = rng.uniform(panda.q_min + 0.3, panda.q_max - 0.3)
    dq = rng.normal(0, 0.4, 7)
    if near_limits:
        for j in rng.choice(7, size=3, replace=False):
            upper = rng.random() < 0.5
            gap = rng.uniform(0.0, 0.1)
            q[j] = panda.q_max[j] - gap if upper else panda.q_min[j] + gap
            dq[j] = (1 if upper else -1) * rng.uniform(0.0, 0.6)
    K0 = _spd(rng)
    offset = 0.01 if near_limits else 0.05
    for _ in range(ticks):
        if near_limits:
            q, dq = q + dq * DT, dq + rng.normal(0, 0.01, 7)
        else:
            q = rng.uniform(panda.q_min + 0.3, panda.q_max - 0.3)
            dq = rng.normal(0, 0.4, 7)
        K = K0 * (1 + rng.choice([0.0, 0.005, 0.2, 0.5]))
        tcp = _tcp(panda, q)
        ref = CartesianReference(
            position=tcp.translation + rng.normal(0, offset, 3),
            rotation=tcp.rotation @ expm(_hat(rng.normal(0, 0.1, 3))),
            linear_velocity=rng.normal(0, 0.1, 3),
            angular_velocity=rng.normal(0, 0.2, 3),
            wrench=rng.normal(0, 3.0, 6),
        )
        yield q.copy(), dq.copy(), ref, K


def _tcp(panda, q) -> pin.SE3:
    data = panda.model.createData()
    pin.framesForwardKinematics(panda.model, data, q)
    return data.oMf[panda.ee_frame_id].copy()


def _hat(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def _spd(rng):
    v, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return (v * rng.uniform(50.0, 2000.0, 3)) @ v.T


def _close(got, want, what):
    scale = 1.0 + np.abs(want).max()
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-8 * scale, err_msg=what)


def _start(controller, hand, panda, q0):
    controller.reset(RobotState(q0, np.zeros(7)))
    model = panda.model
    hand.posture = q0
    hand.applied(pin.computeGeneralizedGravity(model, model.createData(), q0), q0)


@settings(max_examples=25, deadline=None)
@given(data=st.data(), seed=st.integers(0, 2**32 - 1))
def test_impedance_compute_is_the_law_clipped_to_the_torque_box(panda, data, seed):
    params = _gains(data.draw, qp=False)
    rng = np.random.default_rng(seed)
    controller = CartesianImpedanceController(params, panda, DT)
    hand = _Hand(panda, params, np.zeros(7), np.zeros(7), np.zeros(7))
    states = list(_states(rng, panda, 8, near_limits=False))
    _start(controller, hand, panda, rng.uniform(panda.q_min + 0.3, panda.q_max - 0.3))
    for tick, (q, dq, ref, K) in enumerate(states):
        tau = controller.compute(RobotState(q, dq), ref, K)
        want, *_ = hand.law(q, dq, ref, K)
        _close(controller.last.law.tau, want, f"τ* of the law, tick {tick}")
        _close(tau, np.clip(want, *hand.box(q)), f"τ clipped to the box, tick {tick}")
        hand.applied(tau, q)


@settings(max_examples=25, deadline=None)
@given(data=st.data(), seed=st.integers(0, 2**32 - 1))
def test_qp_compute_is_the_closest_torque_inside_every_limit(panda, data, seed):
    params = _gains(data.draw, qp=True)
    rng = np.random.default_rng(seed)
    controller = QPImpedanceController(params, panda, DT)
    hand = _Hand(panda, params, np.zeros(7), np.zeros(7), np.zeros(7))
    states = list(_states(rng, panda, 6, near_limits=True))
    _start(controller, hand, panda, states[0][0])
    for tick, (q, dq, ref, K) in enumerate(states):
        tau = controller.compute(RobotState(q, dq), ref, K)
        target, M_inv, n, J = hand.law(q, dq, ref, K)
        _close(controller.last.law.tau, target, f"τ* of the law, tick {tick}")
        H, rows, bounds, lb, ub = hand.qp(q, dq, M_inv, n, J)
        feasible = linprog(
            np.zeros(7), A_ub=rows, b_ub=bounds, bounds=list(zip(lb, ub, strict=True))
        ).status
        if feasible == 2:  # infeasible: the documented fallback, saturate and damp
            assert controller.last.infeasible, f"tick {tick}: the QP is infeasible"
            want = np.clip(n - params.fallback_damping * dq, lb, ub)
            _close(tau, want, f"fallback torque, tick {tick}")
        else:
            assert not controller.last.infeasible, f"tick {tick}: a feasible QP was given up"
            _assert_optimal(tau, target, f"QP torque, tick {tick}", H, rows, bounds, lb, ub)
        hand.applied(tau, q)


def _assert_optimal(tau, target, what, H, rows, bounds, lb, ub):
    """τ solves min ½(τ−τ*)ᵀH(τ−τ*) s.t. rows τ ≤ bounds, lb ≤ τ ≤ ub: it is feasible and
    the KKT conditions hold — multipliers λ ≥ 0 on the active constraints with
    H(τ−τ*) + Aᵀλ = 0 (found by NNLS; sufficient for this convex QP)."""
    A = np.vstack([rows, np.eye(7), -np.eye(7)])
    b = np.concatenate([bounds, ub, -lb])
    scale = 1.0 + np.abs(b).max()
    slack = b - A @ tau
    assert slack.min() > -1e-7 * scale, f"{what}: a constraint is violated by {-slack.min():.3g}"
    active = slack < 1e-6 * scale
    gradient = H @ (tau - target)
    if not active.any():
        _close(tau, target, what)
        return
    _, residual = nnls(A[active].T, -gradient)
    size = 1e-6 * (1.0 + np.abs(H).max() * np.abs(tau - target).max())
    assert residual < size, f"{what}: not optimal (KKT residual {residual:.3g})"


def test_a_feasible_qp_after_a_warm_start_is_solved_not_given_up(panda):
    """The case the property above found: after five solved ticks, ProxQP warm-started from
    the previous solution reported this tick's QP primal infeasible, though a torque 0.28 N·m
    inside every bound exists; the solver retries cold and solves it."""
    params = QPImpedanceParams(
        damping_ratio=1.0,
        rotational_stiffness=5.0,
        nullspace_stiffness=1.0,
        nullspace_damping_ratio=1.0,
        torque_rate_limit=527.0,
        damping_refresh_period=0.00390625,
        damping_refresh_tolerance=0.25,
        limit_horizon=0.046875,
        braking_acceleration=2.0,
        limit_margin=0.0,
        task_priority=0.0,
        solver="proxqp",
    )
    controller = QPImpedanceController(params, panda, DT)
    hand = _Hand(panda, params, np.zeros(7), np.zeros(7), np.zeros(7))
    states = list(_states(np.random.default_rng(46668), panda, 6, near_limits=True))
    _start(controller, hand, panda, states[0][0])
    for tick, (q, dq, ref, K) in enumerate(states):
        tau = controller.compute(RobotState(q, dq), ref, K)
        assert controller.last.qp.status in ("solved", "unconstrained"), tick
        target, M_inv, n, J = hand.law(q, dq, ref, K)
        _assert_optimal(tau, target, f"tick {tick}", *hand.qp(q, dq, M_inv, n, J))
        hand.applied(tau, q)
