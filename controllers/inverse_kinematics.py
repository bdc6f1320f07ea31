r"""Inverse kinematics of the end-effector pose by damped least squares (closed-loop IK).

Iterates :math:`q \leftarrow q + J^T (J J^T + \lambda^2 I)^{-1} e` with the pose error
:math:`e = [x_d - x;\ \log_3(R_d R^T)]` in W, clamped to the joint limits, with a weak pull
toward the seed configuration in the null space (until the error is below 0.1 mm) so that
the solution stays near it.
Used to place the arms on the saw handles at set-up, not in the control loop.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from controllers.robot_model import PandaModel
from framework.core.errors import StiffcastError


class InverseKinematicsError(StiffcastError):
    """The target pose is out of reach from the seed."""


def solve_pose(
    robot: PandaModel,
    position: np.ndarray,
    rotation: np.ndarray,
    seed: np.ndarray,
    tolerance: float = 1e-9,
    max_iterations: int = 500,
    damping: float = 1e-3,
) -> np.ndarray:
    """Joint angles [rad] (7,) placing the end effector at (position [m], rotation) in W.

    Raises:
        InverseKinematicsError: no convergence to ``tolerance`` (error norm, m and rad).
    """
    model, data = robot.model, robot.data
    q = np.array(seed, dtype=float)
    err = np.inf
    for _ in range(max_iterations):
        pin.forwardKinematics(model, data, q)
        oMf = pin.updateFramePlacement(model, data, robot.ee_frame_id)
        e = np.concatenate([position - oMf.translation, pin.log3(rotation @ oMf.rotation.T)])
        err = float(np.linalg.norm(e))
        if err < tolerance:
            return q
        J = pin.computeFrameJacobian(model, data, q, robot.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
        JJt = J @ J.T + damping**2 * np.eye(6)
        J_pinv = J.T @ np.linalg.inv(JJt)
        step = J_pinv @ e
        if err > 1e-4:  # near the solution, converge on the pose alone
            step += 0.05 * (np.eye(7) - J_pinv @ J) @ (seed - q)
        q = np.clip(q + step, robot.q_min, robot.q_max)
    raise InverseKinematicsError(
        f"inverse kinematics did not reach the pose (error {err:.3g} after {max_iterations} "
        f"iterations); target position {np.round(position, 4).tolist()} m"
    )
