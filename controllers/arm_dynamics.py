"""Everything a Cartesian controller needs about one arm at one tick, computed once.

One Pinocchio pass (:func:`pinocchio_pass`: ``computeAllTerms`` — M, the nonlinear effects,
the joint Jacobians and placements —, g(q) by RNEA, then the end-effector frame's placement
and Jacobian read from it) gives what the tick needs; the Jacobian is read in
``LOCAL_WORLD_ALIGNED`` (origin velocity and angular
velocity, both expressed in W), so every Cartesian quantity here is in W. The task-space
inertia Λ = (J M⁻¹ Jᵀ)⁻¹ is kept factorised (Cholesky of the mobility J M⁻¹ Jᵀ) and only
inverted on request: the tick itself needs solves, not inverses. The matrix products after
Pinocchio's pass are one compiled kernel (:func:`task_space_terms`): in NumPy they were a dozen
3–5 µs calls of mostly Python overhead, at 1 kHz on two arms.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numba import njit

from controllers.robot_model import PandaModel
from controllers.spd_linalg import (
    cholesky_upper,
    congruence,
    matvec,
    spd_inverse,
    symmetric_from_upper,
)


class ArmDynamics(NamedTuple):
    r"""Joint-space and task-space dynamics of one arm at (q, q̇).

    Attributes:
        q, dq: Joint position [rad] and velocity [rad/s] (7,).
        M: Joint inertia (7, 7) [kg·m²].
        M_inv: M⁻¹ (7, 7).
        nle: Coriolis, centrifugal and gravity torques C(q, q̇)q̇ + g(q) [N·m] (7,).
        gravity: g(q) [N·m] (7,).
        J: End-effector Jacobian (6, 7), rows [v; ω] in W.
        position: End-effector position x [m] (3,) in W.
        rotation: End-effector orientation R (3, 3) in W.
        twist: [ẋ; ω] = J q̇ (6,) in W.
        mobility: :math:`Λ^{-1} = J M^{-1} J^T` (6, 6).
        mobility_chol: Upper Cholesky factor of ``mobility``.
    """

    q: np.ndarray
    dq: np.ndarray
    M: np.ndarray
    M_inv: np.ndarray
    nle: np.ndarray
    gravity: np.ndarray
    J: np.ndarray
    position: np.ndarray
    rotation: np.ndarray
    twist: np.ndarray
    mobility: np.ndarray
    mobility_chol: np.ndarray

    @property
    def Lambda(self) -> np.ndarray:
        """Task-space inertia Λ = (J M⁻¹ Jᵀ)⁻¹ (6, 6) [kg, kg·m²]."""
        return spd_inverse(self.mobility)

    @property
    def Lambda_translational(self) -> np.ndarray:
        """Apparent mass of the translation alone, (J_v M⁻¹ J_vᵀ)⁻¹ (3, 3) [kg]."""
        return spd_inverse(self.mobility[:3, :3])


@njit(cache=True)
def task_space_terms(M_upper: np.ndarray, J: np.ndarray, dq: np.ndarray):
    """(M, M⁻¹, mobility J M⁻¹ Jᵀ, its upper Cholesky factor U (mobility = UᵀU), twist J q̇).

    ``M_upper``: Pinocchio's CRBA result, of which only the upper triangle is read. M⁻¹ by
    Cholesky (7×7). Raises ``LinAlgError`` when M or the mobility is not positive definite
    (J rank-deficient).
    """
    M = symmetric_from_upper(M_upper)
    M_inv = spd_inverse(M)
    mobility = congruence(J, M_inv)
    return M, M_inv, mobility, cholesky_upper(mobility), matvec(J, dq)


def pinocchio_pass(robot: PandaModel, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, pin.SE3]:
    """What the controllers need from Pinocchio at (q, q̇): ``computeAllTerms`` — M (upper
    triangle, ``robot.data.M``), n(q, q̇) (``robot.data.nle``) —, g(q) (``robot.data.g``,
    by RNEA), then the end-effector frame's placement and its Jacobian in
    ``LOCAL_WORLD_ALIGNED``; returns (J (6, 7), oMf)."""
    model, data, frame = robot.model, robot.data, robot.ee_frame_id
    pin.computeAllTerms(model, data, q, dq)
    # g(q) by RNEA, as the framework's safety layer computes it (sim/safety.py), bit for bit:
    # computeAllTerms' own g differs by ~1e-14 N·m, and a command on the edge of the rate box
    # (τ_prev + g(q) − g(q_prev) ± τ̇_max Δt) was then outside the safety layer's by as much
    # (15 ticks "rate limited" in a short E2a)
    pin.computeGeneralizedGravity(model, data, q)
    placement = pin.updateFramePlacement(model, data, frame)
    return pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED), placement


def compute_arm_dynamics(robot: PandaModel, q: np.ndarray, dq: np.ndarray) -> ArmDynamics:
    """Compute :class:`ArmDynamics` from :func:`pinocchio_pass` and :func:`task_space_terms`."""
    data = robot.data
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    J, oMf = pinocchio_pass(robot, q, dq)
    M, M_inv, mobility, mobility_chol, twist = task_space_terms(data.M, J, dq)
    gravity = data.g.copy()
    return ArmDynamics(
        q,
        dq,
        M,
        M_inv,
        data.nle.copy(),
        gravity,
        J,
        oMf.translation.copy(),
        oMf.rotation.copy(),
        twist,
        mobility,
        mobility_chol,
    )
