"""One Panda alone in PyBullet, torque-controlled: the bench for controller-level checks
(holding a pose, tracking, stiffness realised as F/K) without the saw and the second arm."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from controllers.robot_model import locked_panda_urdf
from sim._pybullet import p, xyzw
from sim.world import ARM_JOINTS, TCP_LINK, _Client


class SingleArmWorld:
    """A Panda on a fixed base at ``base`` (oMb) with joints at ``q0``, stepped at ``dt``."""

    def __init__(
        self,
        base: pin.SE3,
        q0: np.ndarray,
        dt: float = 1e-3,
        gravity: tuple[float, float, float] = (0.0, 0.0, -9.81),
    ):
        self.client = p.connect(p.DIRECT)
        pb = self._pb = _Client(self.client)
        pb.setTimeStep(dt)
        pb.setGravity(*gravity)
        self.robot = pb.loadURDF(
            str(locked_panda_urdf()),
            list(base.translation),
            xyzw(base.rotation),
            useFixedBase=True,
            flags=p.URDF_USE_INERTIA_FROM_FILE,
        )
        for link in range(-1, pb.getNumJoints(self.robot)):
            pb.changeDynamics(
                self.robot, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0
            )
        for j, qj in zip(ARM_JOINTS, q0, strict=True):
            pb.resetJointState(self.robot, j, float(qj), 0.0)
        pb.setJointMotorControlArray(self.robot, ARM_JOINTS, p.VELOCITY_CONTROL, forces=[0.0] * 7)
        self._force: np.ndarray | None = None

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        states = self._pb.getJointStates(self.robot, ARM_JOINTS)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def tcp_position(self) -> np.ndarray:
        return np.array(self._pb.getLinkState(self.robot, TCP_LINK, computeForwardKinematics=1)[4])

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        return np.array(self._pb.calculateMassMatrix(self.robot, [float(x) for x in q]))

    def gravity_torques(self, q: np.ndarray) -> np.ndarray:
        zeros = [0.0] * 7
        return np.array(
            self._pb.calculateInverseDynamics(self.robot, [float(x) for x in q], zeros, zeros)
        )

    def set_tcp_force(self, force: np.ndarray | None) -> None:
        """A constant external force [N] in W at the TCP, applied at every later step."""
        self._force = None if force is None else np.asarray(force, dtype=float)

    def step(self, tau: np.ndarray) -> None:
        self._pb.setJointMotorControlArray(
            self.robot, ARM_JOINTS, p.TORQUE_CONTROL, forces=[float(t) for t in tau]
        )
        if self._force is not None:
            self._pb.applyExternalForce(
                self.robot, TCP_LINK, list(self._force), list(self.tcp_position()), p.WORLD_FRAME
            )
        self._pb.stepSimulation()

    def close(self) -> None:
        if p.isConnected(self.client):
            p.disconnect(self.client)
