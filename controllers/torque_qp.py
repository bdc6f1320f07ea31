r"""The torque QP: the torque closest to the impedance torque that respects every limit.

.. math::

    \min_\tau\ \tfrac12 (\tau - \tau^*)^T M^{-1} (\tau - \tau^*)
    \quad\text{s.t.}\quad
    \underline\tau \le \tau \le \overline\tau,\qquad
    \ddot q_{min} \le M^{-1}(\tau - n(q,\dot q)) \le \ddot q_{max}

The M⁻¹ metric makes the objective the kinetic-energy norm of the acceleration change,
:math:`\Delta\ddot q^T M \Delta\ddot q`: when a limit bites, the torque is corrected where
it disturbs the motion least. The box :math:`[\underline\tau, \overline\tau]` intersects the
Panda's torque limits with the torque-rate limit :math:`|\tau - \tau_{prev}| \le \dot\tau_{max}
\Delta t`; the general rows are the joint position/velocity limits as acceleration bounds
(:mod:`controllers.joint_limits`). :func:`build_torque_qp` builds the problem; the compiled
tick solves it exactly in the same kernel (:mod:`controllers.dual_active_set`, the default),
or :class:`TorqueQPSolver` with ProxQP (dense, warm-started); the matrices stay inspectable.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import proxsuite
from numba import njit

from controllers.arm_dynamics import ArmDynamics
from controllers.joint_limits import AccelerationBounds
from controllers.spd_linalg import matvec

#: ProxQP's default eps_abs = 1e-3 would allow 1 mN·m errors; torques here are N·m-scale and
#: must sit inside hard limits, so we ask for 1e-9 and clip the result into the box.
EPS_ABS = 1e-9


class TorqueQP(NamedTuple):
    """½ τᵀHτ + gᵀτ subject to l ≤ Cτ ≤ u and lb ≤ τ ≤ ub."""

    H: np.ndarray  # (7, 7)
    g: np.ndarray  # (7,)
    C: np.ndarray  # (7, 7) rows: joint accelerations
    l: np.ndarray  # (7,)
    u: np.ndarray  # (7,)
    lb: np.ndarray  # (7,) torque box lower [N·m]
    ub: np.ndarray  # (7,) torque box upper [N·m]
    tau_target: np.ndarray  # τ* (7,)
    target_feasible: bool  # τ* itself satisfies every constraint: no solve needed

    def slack(self, tau: np.ndarray) -> dict[str, np.ndarray]:
        """Per-constraint slack at ``tau``: min(value − lower, upper − value); < 0 is a violation."""
        rows = self.C @ tau
        return {
            "torque_box": np.minimum(tau - self.lb, self.ub - tau),
            "joint_acceleration": np.minimum(rows - self.l, self.u - rows),
        }


@njit(cache=True)
def _satisfies(tau, lb, ub, C, l, u, tol) -> bool:
    """lb − tol ≤ τ ≤ ub + tol and l − tol ≤ Cτ ≤ u + tol."""
    for i in range(tau.shape[0]):
        if tau[i] < lb[i] - tol or tau[i] > ub[i] + tol:
            return False
    rows = matvec(C, tau)
    for i in range(rows.shape[0]):
        if rows[i] < l[i] - tol or rows[i] > u[i] + tol:
            return False
    return True


@njit(cache=True)
def torque_box(
    tau_max: np.ndarray, tau_previous: np.ndarray, step: float
) -> tuple[np.ndarray, np.ndarray]:
    """Intersection of ±τ_max with the rate box ``tau_previous`` ± ``step`` [N·m] (step =
    τ̇_max Δt; ``tau_previous``: the rate's reference, which may lie a little outside the
    limits — the last torque moved by the change of gravity). Where the rate box lies wholly
    outside the limits, the limit nearest it (the box is never empty). The controllers' box
    and the safety layer's (:func:`sim.safety.limit_torque`) alike."""
    n = tau_max.shape[0]
    lower, upper = np.empty(n), np.empty(n)
    for i in range(n):
        lo = max(-tau_max[i], tau_previous[i] - step)
        hi = min(tau_max[i], tau_previous[i] + step)
        if lo > hi:
            lo = hi = tau_max[i] if tau_previous[i] > 0.0 else -tau_max[i]
        lower[i], upper[i] = lo, hi
    return lower, upper


def build_torque_qp(
    dyn: ArmDynamics,
    tau_target: np.ndarray,
    box: tuple[np.ndarray, np.ndarray],
    accel: AccelerationBounds,
    task_priority: float = 0.0,
) -> TorqueQP:
    r"""Assemble the QP of this module for one tick.

    ``task_priority`` > 0 adds a soft priority of the Cartesian task over the null space: the
    metric becomes :math:`M^{-1} + p\,s\,(J M^{-1})^T (J M^{-1})` (s = tr M⁻¹ / tr((JM⁻¹)ᵀJM⁻¹)
    makes p dimensionless), so when a limit bites the correction goes first into the joint
    motions that leave the end-effector acceleration unchanged. τ* stays the unconstrained
    optimum, so with no active limit the result is the law's torque either way.
    """
    H = qp_metric(dyn.M_inv, dyn.J, float(task_priority))
    lb, ub = box
    g, lower, upper, feasible = qp_vectors(
        H, tau_target, dyn.M_inv, dyn.nle, accel.lower, accel.upper, lb, ub
    )
    return TorqueQP(H, g, dyn.M_inv, lower, upper, lb, ub, tau_target, feasible)


@njit(cache=True)
def qp_metric(M_inv: np.ndarray, J: np.ndarray, task_priority: float) -> np.ndarray:
    """H = M⁻¹ + p s (J M⁻¹)ᵀ(J M⁻¹), s = tr M⁻¹ / tr((JM⁻¹)ᵀJM⁻¹) (:func:`build_torque_qp`)."""
    if task_priority <= 0.0:
        return M_inv
    A = J @ M_inv  # τ ↦ task acceleration
    AtA = A.T @ A
    return M_inv + task_priority * (np.trace(M_inv) / np.trace(AtA)) * AtA


@njit(cache=True)
def qp_vectors(H, tau_target, M_inv, nle, accel_lower, accel_upper, lb, ub):
    """g = −Hτ*, the acceleration bounds shifted by the drift M⁻¹n (q̈ = M⁻¹τ − M⁻¹n), and
    whether τ* is feasible."""
    drift = matvec(M_inv, nle)
    lower, upper = accel_lower + drift, accel_upper + drift
    feasible = _satisfies(tau_target, lb, ub, M_inv, lower, upper, 0.0)
    return -matvec(H, tau_target), lower, upper, feasible


class QPSolution(NamedTuple):
    """What the solver returned and what was done with it.

    Attributes:
        tau: The torque to apply [N·m] (7,), always inside the torque box.
        status: "unconstrained" (τ* was feasible, no solve needed), "solved", "infeasible"
            (the in-kernel solve found no torque), or the ProxQP status name when it failed.
        infeasible: True when the fallback torque was used.
        iterations: ProxQP iterations, or the dual active-set's steps (0: no solve needed).
        problem: The QP that was solved, to inspect its matrices.
    """

    tau: np.ndarray
    status: str
    infeasible: bool
    iterations: int
    problem: TorqueQP

    @property
    def slack(self) -> dict[str, np.ndarray]:
        """Per-constraint slack of ``tau`` (see :meth:`TorqueQP.slack`); < 0 marks a violated row."""
        return self.problem.slack(self.tau)


class TorqueQPSolver:
    """Dense ProxQP for :class:`TorqueQP`, warm-started from the previous tick; a warm-started
    solve that does not succeed is solved again cold (warm-started from the previous tick's
    solution and multipliers, ProxQP can report a problem with a margin of 0.28 N·m primal
    infeasible — found by ``tests/controllers/test_compiled_tick.py``).

    Fallback when ProxQP does not report success (primal infeasible: the torque box cannot
    produce the accelerations the joint limits demand): *saturate and damp* —
    τ = clip(n(q, q̇) − d q̇, lb, ub), i.e. compensate gravity/Coriolis, brake the joints with
    damping ``fallback_damping`` [N·m·s/rad], and stay inside the torque box.
    """

    def __init__(self, fallback_damping: float = 5.0, eps_abs: float = EPS_ABS):
        self.fallback_damping = fallback_damping
        self._qp = proxsuite.proxqp.dense.QP(7, 0, 7, True)
        self._qp.settings.eps_abs = eps_abs
        self._qp.settings.eps_rel = 0.0
        self._qp.settings.max_iter = 200
        self._qp.settings.verbose = False
        self._initialised = False

    def reset(self) -> None:
        self._initialised = False

    def solve(self, problem: TorqueQP, nle: np.ndarray, dq: np.ndarray) -> QPSolution:
        """Solve ``problem``; ``nle`` = n(q, q̇) [N·m] and ``dq`` [rad/s] give the fallback."""
        if problem.target_feasible:
            tau = problem.tau_target.copy()
            return QPSolution(tau, "unconstrained", False, 0, problem)
        qp = self._qp
        args = (
            problem.H,
            problem.g,
            None,
            None,
            problem.C,
            problem.l,
            problem.u,
            problem.lb,
            problem.ub,
        )
        solved = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        warm = self._initialised
        self._solve(args, warm)
        status = qp.results.info.status
        iterations = int(qp.results.info.iter)
        if status != solved and warm:  # a warm start can end in a false infeasibility: cold
            self._solve(args, warm=False)
            status = qp.results.info.status
            iterations += int(qp.results.info.iter)
        if status == solved:
            tau = np.clip(qp.results.x, problem.lb, problem.ub)
            return QPSolution(tau, "solved", False, iterations, problem)
        self._initialised = False  # do not warm-start from a failed solve
        tau = np.clip(nle - self.fallback_damping * dq, problem.lb, problem.ub)
        return QPSolution(tau, str(status).split(".")[-1], True, iterations, problem)

    def _solve(self, args: tuple, warm: bool) -> None:
        """One ProxQP solve of ``args``: warm-started from the previous result, or cold (init)."""
        qp = self._qp
        if warm:
            qp.settings.initial_guess = (
                proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            )
            qp.update(*args)
        else:
            qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
            qp.init(*args)
            self._initialised = True
        qp.solve()
