"""The PyBullet world: two Pandas, a rigid two-person saw held by both hands, wood with a kerf.

Frames: W is the task frame (y = sawing direction, z up, x across the blade). The saw frame
has its origin at the blade's centre and is aligned with W when the saw is level. Robot A
stands at the −y end and holds the handle at y = −L/2, robot B at the +y end.

Physics choices (each one a fact of this model, not a tuning knob):

* Both arms load :func:`controllers.robot_model.locked_panda_urdf` — the very file the
  controllers' Pinocchio model is built from — with ``URDF_USE_INERTIA_FROM_FILE`` (PyBullet
  otherwise recomputes inertias from the collision meshes) and PyBullet's default link
  damping removed, so both simulators have the same rigid-body dynamics.
* The velocity motors PyBullet puts on every joint are disabled (force 0); the arms are
  driven in torque control only.
* Each hand holds its handle as ``world.grasp`` says (:mod:`sim.grasp`): a fixed constraint
  with a finite maximum force (``rigid``) or a 6-D spring–damper with slip (``soft-hand``).
  The hand and finger collision meshes would touch the saw; those pairs are filtered.
* The wood is two static walls with a kerf slot between them and a floor at the kerf bottom,
  with a compliant contact (``contact_stiffness``, ``contact_damping``): Bullet's default
  rigid contact makes the thin blade chatter, with normal-force spikes of 10× the load.
  The blade sits in the slot: the walls constrain it in x, the floor carries the normal force,
  and Coulomb friction acts between blade and wood (Bullet multiplies the two bodies'
  coefficients; the blade's is 1, the wood's the configured μ). The cut deepens by the
  Archard-like law :math:`\\dot d = c\\, F_n |v_y|`; the floor moves down with it.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from controllers.robot_model import locked_panda_urdf
from framework.core.config.schema import ExperimentConfig
from sim._pybullet import p, xyzw
from sim.backend import ArmSensing, Sensing, sensed_by_hands
from sim.grasp import build_grasp
from sim.saw_estimate import HeldSaw

ARM_JOINTS = list(range(7))
TCP_LINK = 9  # panda_hand_tcp in the locked URDF (joint order of the file)
HAND_LINKS = (7, 8, 9, 10, 11)  # link8, hand, tcp, fingers: filtered against the saw
ROBOT_NAMES = ("A", "B")


def tilt_deg(quaternion: tuple[float, float, float, float]) -> float:
    """Angle [deg] between a body's z axis and W's z, from its unit quaternion (x, y, z, w):
    R₂₂ = 1 − 2(x² + y²) (no rotation matrix needed)."""
    qx, qy = quaternion[0], quaternion[1]
    return math.degrees(math.acos(min(max(1.0 - 2.0 * (qx * qx + qy * qy), -1.0), 1.0)))


def rotation_matrix(quaternion: tuple[float, float, float, float]) -> np.ndarray:
    """The rotation (3, 3) of PyBullet's unit quaternion (x, y, z, w)."""
    return np.array(p.getMatrixFromQuaternion(quaternion)).reshape(3, 3)


def hand_rotation(base_yaw_deg: float) -> np.ndarray:
    """Orientation in W of a hand gripping a handle from above: R_z(yaw) R_x(π)."""
    return pin.rpy.rpyToMatrix(0.0, 0.0, np.deg2rad(base_yaw_deg)) @ pin.rpy.rpyToMatrix(
        np.pi, 0.0, 0.0
    )


@dataclass(frozen=True)
class SawGeometry:
    """Where things are on the saw (saw frame, metres)."""

    length: float
    blade_height: float
    blade_thickness: float
    handle_offset: float

    @classmethod
    def from_config(cls, saw) -> SawGeometry:
        """From the config's ``world.saw`` block."""
        return cls(saw.length, saw.blade_height, saw.blade_thickness, saw.handle_offset)

    def handle_position(self, robot: str) -> np.ndarray:
        """Handle centre (the hand's TCP) in the saw frame: A at −L/2, B at +L/2, above the blade."""
        y = -0.5 * self.length if robot == "A" else 0.5 * self.length
        return np.array([0.0, y, 0.5 * self.blade_height + self.handle_offset])

    def handle_in_saw(self, robot: str, base_yaw_deg: float) -> pin.SE3:
        """Placement of the robot's TCP in the saw frame when the saw is level."""
        return pin.SE3(hand_rotation(base_yaw_deg), self.handle_position(robot))


class SawingWorld:
    """Builds and steps the PyBullet scene of one experiment: the episode's
    :class:`~sim.backend.RobotBackend` in simulation."""

    #: The simulated arms are held by the safety layer after a fault (to show what it does).
    stop_on_fault = False

    def __init__(
        self,
        config: ExperimentConfig,
        saw_position: np.ndarray,
        initial_q: dict[str, np.ndarray],
        held_saw: HeldSaw | None = None,
    ):
        """``held_saw``: sense the saw as the hands measure it (``backend.saw_sensing:
        hands``) instead of reading PyBullet's saw body and kerf contact."""
        world = config.world
        self.config = config
        self.held_saw = held_saw
        self.dt = world.time_step
        self.client = p.connect(p.GUI if world.gui else p.DIRECT)
        pb = self._pb = _Client(self.client)
        pb.setTimeStep(self.dt)
        pb.setGravity(*world.gravity)
        self.robots: dict[str, int] = {}
        urdf = str(locked_panda_urdf())
        for name in ROBOT_NAMES:
            rc = getattr(config.robots, name)
            rid = pb.loadURDF(
                urdf,
                rc.base_position,
                xyzw(pin.rpy.rpyToMatrix(0, 0, np.deg2rad(rc.base_yaw_deg))),
                useFixedBase=True,
                flags=p.URDF_USE_INERTIA_FROM_FILE,
            )
            for link in range(-1, pb.getNumJoints(rid)):
                pb.changeDynamics(
                    rid, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0
                )
            for j, qj in zip(ARM_JOINTS, initial_q[name], strict=True):
                pb.resetJointState(rid, j, float(qj), 0.0)
            pb.setJointMotorControlArray(rid, ARM_JOINTS, p.VELOCITY_CONTROL, forces=[0.0] * 7)
            self.robots[name] = rid
        self._build_saw(saw_position, config.disturbances.payload_mass_error)
        self._build_wood()
        self.cut_depth = 0.0
        self._normal_force = 0.0  # the kerf floor's force as last sensed [N]
        self._floor_depth = 0.0  # the cut depth the floor body is at
        self._floor_top = world.wood.position[2] - world.wood.initial_kerf_depth

    # -- construction ---------------------------------------------------------------------
    def _build_saw(self, position: np.ndarray, mass_error: float) -> None:
        """The saw body: (1 + mass_error) × the configured mass (the error is the model's)."""
        pb, g, cfg = self._pb, SawGeometry.from_config(self.config.world.saw), self.config
        half = [0.5 * g.blade_thickness, 0.5 * g.length, 0.5 * g.blade_height]
        shape = pb.createCollisionShape(p.GEOM_BOX, halfExtents=half)
        mass = cfg.world.saw.mass * (1.0 + mass_error)
        self.saw = pb.createMultiBody(mass, shape, -1, list(position), [0, 0, 0, 1])
        pb.changeDynamics(self.saw, -1, lateralFriction=1.0, linearDamping=0.0, angularDamping=0.0)
        for rid in self.robots.values():
            for link in HAND_LINKS:
                pb.setCollisionFilterPair(rid, self.saw, link, -1, 0)
        handles = {n: g.handle_in_saw(n, getattr(cfg.robots, n).base_yaw_deg) for n in ROBOT_NAMES}
        hands = {n: (rid, TCP_LINK) for n, rid in self.robots.items()}
        self.grasp = build_grasp(cfg, pb, hands, self.saw, handles)

    def _build_wood(self) -> None:
        pb, wood = self._pb, self.config.world.wood
        sx, sy, sz = wood.size
        px, py, pz = wood.position
        wall_w = 0.5 * (sx - wood.kerf_width)
        wall = pb.createCollisionShape(p.GEOM_BOX, halfExtents=[0.5 * wall_w, 0.5 * sy, 0.5 * sz])
        self.walls = []
        for side in (-1.0, 1.0):
            x = px + side * (0.5 * wood.kerf_width + 0.5 * wall_w)
            self.walls.append(pb.createMultiBody(0.0, wall, -1, [x, py, pz - 0.5 * sz]))
        floor = pb.createCollisionShape(
            p.GEOM_BOX, halfExtents=[0.5 * wood.kerf_width, 0.5 * sy, 0.5 * sz]
        )
        top = pz - wood.initial_kerf_depth
        self.floor = pb.createMultiBody(0.0, floor, -1, [px, py, top - 0.5 * sz])
        for body in (*self.walls, self.floor):
            pb.changeDynamics(
                body,
                -1,
                lateralFriction=wood.friction,
                contactStiffness=wood.contact_stiffness,
                contactDamping=wood.contact_damping,
            )

    # -- sensing --------------------------------------------------------------------------
    def sense(self, detail: bool) -> Sensing:
        """The world at the start of a tick (:class:`~sim.backend.Sensing`)."""
        if self.held_saw is not None:
            return self._sense_with_hands()
        position, quaternion = self.saw_pose_quaternion()
        tilt = tilt_deg(quaternion)
        if detail:
            normal, friction = self.floor_contact()
            rotation = rotation_matrix(quaternion)
        else:
            normal, friction, rotation = self.floor_normal_force(), None, None
        self._normal_force = normal  # the cut advances by this tick's force (apply)
        arms = {}
        for name in ROBOT_NAMES:
            q, dq = self.joint_state(name)
            wrench = self.grasp_wrench(name) if detail else None
            tcp = self.tcp_position(name) if detail else None
            arms[name] = ArmSensing(q, dq, wrench, tcp)
        return Sensing(arms, position, tilt, rotation, normal, friction, self.cut_depth)

    def _sense_with_hands(self) -> Sensing:
        """The saw from the arms' joints and the hands' wrenches (:mod:`sim.saw_estimate`)."""
        arms = {}
        for name in ROBOT_NAMES:
            q, dq = self.joint_state(name)
            arms[name] = ArmSensing(q, dq, self.grasp_wrench(name), self.tcp_position(name))
        external = -sum(arm.grasp_wrench[:3] for arm in arms.values())  # F_ext = −(hand on saw)
        saw = self.held_saw.estimate({n: a.q for n, a in arms.items()}, external)
        self._normal_force = self.floor_normal_force()  # the simulated cut advances by it
        return sensed_by_hands(arms, saw)

    # The reads of every tick pass the client positionally (a bound partial's keyword costs
    # ≈ 0.15 µs a call).
    def joint_state(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(q [rad], q̇ [rad/s]) of the arm's 7 joints."""
        states = p.getJointStates(self.robots[name], ARM_JOINTS, self.client)
        q, dq, _, _ = zip(*states, strict=False)
        return np.array(q), np.array(dq)

    def saw_pose_quaternion(self) -> tuple[np.ndarray, tuple[float, float, float, float]]:
        """(position [m] of the saw frame in W, its orientation as PyBullet's unit quaternion
        (x, y, z, w))."""
        position, quaternion = p.getBasePositionAndOrientation(self.saw, self.client)
        return np.array(position), quaternion

    def floor_normal_force(self) -> float:
        """Normal force [N] of the kerf floor on the blade (the sum over contact points)."""
        normal = 0.0
        for contact in self._pb.getContactPoints(self.saw, self.floor):
            normal += contact[9]
        return normal

    def floor_contact(self) -> tuple[float, np.ndarray]:
        """(normal force [N] of the kerf floor on the blade, friction force on the blade [N] (3,))."""
        normal = fx = fy = fz = 0.0
        for c in self._pb.getContactPoints(self.saw, self.floor):
            f1, d1, f2, d2 = c[10], c[11], c[12], c[13]
            normal += c[9]
            fx += f1 * d1[0] + f2 * d2[0]
            fy += f1 * d1[1] + f2 * d2[1]
            fz += f1 * d1[2] + f2 * d2[2]
        return normal, np.array([fx, fy, fz])

    def grasp_wrench(self, name: str) -> np.ndarray:
        """Wrench [N, N·m] (6,) that the hand applies to the saw, W axes (:mod:`sim.grasp`)."""
        return self.grasp.wrench(name)

    def tcp_position(self, name: str) -> np.ndarray:
        """Simulated TCP position [m] in W (for cross-checks against Pinocchio)."""
        # the link states PyBullet keeps are those of the last step: the current state
        state = self._pb.getLinkState(self.robots[name], TCP_LINK)
        return np.array(state[4])

    # -- acting ---------------------------------------------------------------------------
    def apply(self, torques: dict[str, np.ndarray], saw_forces: list[np.ndarray]) -> None:
        """Every arm's torque [N·m] and the external forces [N] on the saw, one physics step,
        then the cut advances by the normal force :meth:`sense` read and the saw's speed."""
        for name, tau in torques.items():
            self.apply_torques(name, tau)
        for force in saw_forces:
            self.push_saw(force)
        self.step()
        (_, sliding_speed, _), _ = p.getBaseVelocity(self.saw, self.client)
        self.advance_cut(self._normal_force, sliding_speed)

    def apply_torques(self, name: str, tau: np.ndarray) -> None:
        self._pb.setJointMotorControlArray(
            self.robots[name], ARM_JOINTS, p.TORQUE_CONTROL, forces=tau.tolist()
        )

    def push_saw(self, force: np.ndarray) -> None:
        """External force [N] on the saw centre for the next step."""
        pos, _ = self._pb.getBasePositionAndOrientation(self.saw)
        self._pb.applyExternalForce(self.saw, -1, list(force), pos, p.WORLD_FRAME)

    #: The floor follows the cut in steps of this much [m]: moving a body every tick would make
    #: Bullet rebuild its contacts every tick, and 20 µm is 4 % of the contact's compression.
    FLOOR_STEP = 2e-5

    def advance_cut(self, normal_force: float, sliding_speed: float) -> None:
        """d += c·F_n·|v|·Δt; move the kerf floor down to the new depth (in FLOOR_STEP steps)."""
        rate = self.config.world.wood.cut_coefficient * max(normal_force, 0.0) * abs(sliding_speed)
        if rate <= 0.0:
            return
        self.cut_depth += rate * self.dt
        if self.cut_depth - self._floor_depth < self.FLOOR_STEP:
            return
        self.move_floor(self.cut_depth)

    def move_floor(self, cut_depth: float) -> None:
        """Put the kerf floor ``cut_depth`` [m] below where it started."""
        self._floor_depth = cut_depth
        wood = self.config.world.wood
        top = self._floor_top - cut_depth
        self._pb.resetBasePositionAndOrientation(
            self.floor, [wood.position[0], wood.position[1], top - 0.5 * wood.size[2]], [0, 0, 0, 1]
        )

    def step(self) -> None:
        self.grasp.before_step()
        self._pb.stepSimulation()

    def stop(self, reason: str) -> None:
        """Zero torque on every arm (the episode runs no further tick)."""
        for name in self.robots:
            self.apply_torques(name, np.zeros(7))

    def summary(self) -> dict:
        """``metrics.json``'s ``backend`` and ``grasp`` (each hand's slip)."""
        sensing = "hands" if self.held_saw is not None else "simulator"
        return {
            "backend": {"kind": "pybullet", "saw_sensing": sensing},
            "grasp": self.grasp.summary(),
        }

    def close(self) -> None:
        if p.isConnected(self.client):
            p.disconnect(self.client)


class _Client:
    """PyBullet's module functions bound to one physics client."""

    def __init__(self, client: int):
        self._client = client

    def __getattr__(self, name: str):
        fn = functools.partial(getattr(p, name), physicsClientId=self._client)
        setattr(self, name, fn)  # cached: later calls skip __getattr__
        return fn
