"""Everything a Cartesian controller needs about one arm at one tick, computed once.

One Pinocchio pass (:func:`pinocchio_pass`: ``computeAllTerms`` — M, the nonlinear effects,
the joint Jacobians and placements —, then g(q) by RNEA) gives what the tick needs, read
through views into Pinocchio's data (:class:`PassViews`); the end-effector frame's placement
and Jacobian follow from its parent joint's in one compiled step
(:func:`end_effector_terms`, bit for bit Pinocchio's ``updateFramePlacement`` and
``getFrameJacobian``). The Jacobian is in ``LOCAL_WORLD_ALIGNED`` (the frame origin's
velocity and the angular velocity, both expressed in W), so every Cartesian quantity here is
in W. The task-space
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


def pinocchio_pass(robot: PandaModel, q: np.ndarray, dq: np.ndarray) -> None:
    """What the controllers need from Pinocchio at (q, q̇), into ``robot.data``:
    ``computeAllTerms`` — M (upper triangle), n(q, q̇), the joint Jacobians in W, the joint
    placements —, then g(q) by RNEA (as the framework's safety layer computes it,
    :mod:`sim.safety`, bit for bit: ``computeAllTerms``' own g(q) differs by ~1e-14 N·m, and a
    command on the edge of the rate box τ_prev + g(q) − g(q_prev) ± τ̇_max Δt was then outside
    the safety layer's by as much — 15 ticks "rate limited" in a short E2a)."""
    pin.computeAllTerms(robot.model, robot.data, q, dq)
    pin.computeGeneralizedGravity(robot.model, robot.data, q)


class PassViews(NamedTuple):
    """The arrays :func:`pinocchio_pass` refreshes, as views into ``robot.data`` (taken once:
    reading them from ``data`` cost 0.3 µs apiece a tick), and the end-effector frame's fixed
    placement in its parent joint."""

    M_upper: np.ndarray  # M (7, 7), upper triangle [kg·m²]
    nle: np.ndarray  # n(q, q̇) (7,) [N·m]
    gravity: np.ndarray  # g(q) (7,) [N·m]
    J_world: np.ndarray  # the joint Jacobians (6, 7), Pinocchio's WORLD convention
    parent_rotation: np.ndarray  # the frame's parent joint in W: rotation (3, 3)
    parent_translation: np.ndarray  # ... and position (3,) [m]
    frame: np.ndarray  # (4, 3): the frame in its parent joint, rotation then translation [m]

    @classmethod
    def of(cls, robot: PandaModel) -> PassViews:
        data, frame = robot.data, robot.model.frames[robot.ee_frame_id]
        parent = data.oMi[frame.parentJoint]
        placement = np.vstack([frame.placement.rotation, frame.placement.translation])
        return cls(data.M, data.nle, data.g, data.J, parent.rotation, parent.translation, placement)


@njit(cache=True)
def end_effector_terms(J_world, parent_rotation, parent_translation, frame):
    """(R (3, 3), p [m] (3,), J (6, 7)) of the end-effector frame from its parent joint's
    placement (R_i, p_i) and the joint Jacobians: R = R_i R_f, p = p_i + R_i p_f (``frame``:
    R_f, p_f), and in ``LOCAL_WORLD_ALIGNED`` J = [J_v − p × J_ω; J_ω] column by column (the
    WORLD convention's linear rows are the velocity of the point at W's origin). The same
    operations in the same order as Pinocchio's, so equal to its results bit for bit."""
    R = np.empty((3, 3))
    p = np.empty(3)
    for i in range(3):
        for j in range(3):
            R[i, j] = (
                parent_rotation[i, 0] * frame[0, j]
                + parent_rotation[i, 1] * frame[1, j]
                + parent_rotation[i, 2] * frame[2, j]
            )
        p[i] = parent_translation[i] + (
            parent_rotation[i, 0] * frame[3, 0]
            + parent_rotation[i, 1] * frame[3, 1]
            + parent_rotation[i, 2] * frame[3, 2]
        )
    J = np.empty((6, J_world.shape[1]))
    for c in range(J_world.shape[1]):
        wx, wy, wz = J_world[3, c], J_world[4, c], J_world[5, c]
        J[0, c] = J_world[0, c] - (p[1] * wz - p[2] * wy)
        J[1, c] = J_world[1, c] - (p[2] * wx - p[0] * wz)
        J[2, c] = J_world[2, c] - (p[0] * wy - p[1] * wx)
        J[3, c] = wx
        J[4, c] = wy
        J[5, c] = wz
    return R, p, J


def compute_arm_dynamics(robot: PandaModel, q: np.ndarray, dq: np.ndarray) -> ArmDynamics:
    """Compute :class:`ArmDynamics` from :func:`pinocchio_pass`, :func:`end_effector_terms`
    and :func:`task_space_terms`."""
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    pinocchio_pass(robot, q, dq)
    views = PassViews.of(robot)
    rotation, position, J = end_effector_terms(*views[3:])
    M, M_inv, mobility, mobility_chol, twist = task_space_terms(views.M_upper, J, dq)
    return ArmDynamics(
        q,
        dq,
        M,
        M_inv,
        views.nle.copy(),
        views.gravity.copy(),
        J,
        position,
        rotation,
        twist,
        mobility,
        mobility_chol,
    )
