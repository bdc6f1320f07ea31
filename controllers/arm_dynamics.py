"""Everything a Cartesian controller needs about one arm at one tick, computed once.

Pinocchio's ``computeAllTerms`` fills M, the nonlinear effects and the joint Jacobians in one
pass; the end-effector Jacobian is read in ``LOCAL_WORLD_ALIGNED`` (origin velocity and angular
velocity, both expressed in W), so every Cartesian quantity here is in W. The task-space
inertia Λ = (J M⁻¹ Jᵀ)⁻¹ is kept factorised (Cholesky of the mobility J M⁻¹ Jᵀ) and only
inverted on request: the tick itself needs solves, not inverses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from controllers.robot_model import PandaModel
from controllers.spd_linalg import cholesky_solve, cholesky_upper, spd_inverse, symmetrize_upper


@dataclass(frozen=True)
class ArmDynamics:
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

    @property
    def Lambda_rotational(self) -> np.ndarray:
        """Apparent inertia of the rotation alone, (J_ω M⁻¹ J_ωᵀ)⁻¹ (3, 3) [kg·m²]."""
        return spd_inverse(self.mobility[3:, 3:])

    def solve_Lambda_inverse(self, b: np.ndarray) -> np.ndarray:
        """Λ b, i.e. the solution x of (J M⁻¹ Jᵀ) x = b."""
        return cholesky_solve(self.mobility_chol, b)


def compute_arm_dynamics(robot: PandaModel, q: np.ndarray, dq: np.ndarray) -> ArmDynamics:
    """Compute :class:`ArmDynamics` with one Pinocchio pass (``computeAllTerms``)."""
    model, data = robot.model, robot.data
    pin.computeAllTerms(model, data, q, dq)
    pin.updateFramePlacements(model, data)
    M_inv = symmetrize_upper(pin.computeMinverse(model, data, q))
    J = pin.getFrameJacobian(model, data, robot.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
    oMf = data.oMf[robot.ee_frame_id]
    mobility = J @ M_inv @ J.T
    return ArmDynamics(
        q=q,
        dq=dq,
        M=symmetrize_upper(data.M),  # Pinocchio fills the upper triangle
        M_inv=M_inv,
        nle=data.nle.copy(),
        gravity=data.g.copy(),
        J=J,
        position=oMf.translation,
        rotation=oMf.rotation,
        twist=J @ dq,
        mobility=mobility,
        mobility_chol=cholesky_upper(mobility),
    )
