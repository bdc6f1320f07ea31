"""Everything a Cartesian controller needs about one arm at one tick, computed once.

Pinocchio's ``computeAllTerms`` fills M, the nonlinear effects and the joint Jacobians in one
pass; the end-effector Jacobian is read in ``LOCAL_WORLD_ALIGNED`` (origin velocity and angular
velocity, both expressed in W), so every Cartesian quantity here is in W.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from controllers.robot_model import PandaModel
from controllers.spd_linalg import spd_inverse, symmetrize_upper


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
        Lambda: Task-space inertia :math:`Λ = (J M^{-1} J^T)^{-1}` (6, 6) [kg, kg·m²].
        Lambda_translational: Apparent mass of the translation alone,
            :math:`(J_v M^{-1} J_v^T)^{-1}` (3, 3) [kg].
        Lambda_rotational: Apparent inertia of the rotation alone,
            :math:`(J_ω M^{-1} J_ω^T)^{-1}` (3, 3) [kg·m²].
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
    Lambda: np.ndarray
    Lambda_translational: np.ndarray
    Lambda_rotational: np.ndarray


def compute_arm_dynamics(robot: PandaModel, q: np.ndarray, dq: np.ndarray) -> ArmDynamics:
    """Compute :class:`ArmDynamics` with one Pinocchio pass (``computeAllTerms``)."""
    model, data = robot.model, robot.data
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    pin.computeAllTerms(model, data, q, dq)
    pin.updateFramePlacements(model, data)
    M = symmetrize_upper(data.M)  # Pinocchio fills the upper triangle
    M_inv = symmetrize_upper(pin.computeMinverse(model, data, q))
    J = pin.getFrameJacobian(model, data, robot.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
    oMf = data.oMf[robot.ee_frame_id]
    mobility = J @ M_inv @ J.T  # Λ⁻¹ (6, 6)
    return ArmDynamics(
        q=q,
        dq=dq,
        M=M,
        M_inv=M_inv,
        nle=data.nle.copy(),
        gravity=data.g.copy(),
        J=J,
        position=oMf.translation.copy(),
        rotation=oMf.rotation.copy(),
        twist=J @ dq,
        Lambda=spd_inverse(mobility),
        Lambda_translational=spd_inverse(mobility[:3, :3]),
        Lambda_rotational=spd_inverse(mobility[3:, 3:]),
    )
