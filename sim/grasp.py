r"""How the hands hold the saw: ``world.grasp`` selects a :class:`Grasp`.

* ``rigid`` (:class:`RigidGrasp`) — a fixed constraint per hand with a finite maximum force
  (``safety.grasp_max_force``): an overload shows as a yielding constraint, not an explosion.
* ``soft-hand`` (:class:`SoftHandGrasp`) — a 6-D spring–damper per hand between a frame G
  fixed to the hand and the handle frame S fixed to the saw (origin at the handle point, axes
  the saw's: x across the blade, y along it, z up), with slip. At the start G ≡ S. With the
  deflection :math:`p = R_G^T (x_S - x_G)` [m] and :math:`θ = \log_3(R_G^T R_S)` [rad], both
  in S's axes, the coupling stores

  .. math:: U = \tfrac12 p^T K_t p + \tfrac12 θ^T K_r θ \quad [J]

  and applies to the saw, at the handle point, the force and moment (W axes)

  .. math:: F = -R_G (K_t p + D_t \dot p), \qquad
            M = -R_S \big(J_{\log}(R_G^T R_S)^T K_r θ + D_r ω_{rel}\big)

  with :math:`\dot p = R_G^T (v_S - v_H(x_S))` and :math:`ω_{rel} = R_S^T (ω_{saw} - ω_{hand})`;
  the hand gets −F at the same point and −M. F and M are the exact gradient of U (the
  :math:`J_{\log}^T` factor), so the springs conserve energy and the dampers only dissipate:
  the power the bodies put in is :math:`\dot U + \dot p^T D_t \dot p + ω_{rel}^T D_r ω_{rel}`.
  **Slip**: when :math:`|K_t p|` exceeds ``max_force`` (or :math:`|K_r θ|` exceeds
  ``max_moment``) the rest frame G moves along with the handle so that the spring's force (moment)
  stays at the limit — an elasto-plastic grasp; each such tick is counted, the slid distance and
  angle summed. The wrench is applied to both bodies before every physics step from their
  current pose and twist (PyBullet integrates semi-implicitly); with the default gains the
  fastest coupling mode (the blade's roll, inertia ≈ 4e-4 kg·m²) has ω·Δt ≈ 0.2 at 1 kHz.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numba import njit

from controllers.so3 import jlog3, log3
from framework.core.config.schema import SoftHandGraspConfig
from sim._pybullet import p, xyzw


class FrameMotion(NamedTuple):
    """Pose and twist of a body at one of its points (W axes)."""

    position: np.ndarray  # [m] the point
    rotation: np.ndarray  # (3, 3) the body's frame at that point
    velocity: np.ndarray  # [m/s] of that point
    angular_velocity: np.ndarray  # [rad/s]


@dataclass(frozen=True)
class CouplingGains:
    """Per-axis gains of the soft coupling, in the handle frame's axes (SI units)."""

    stiffness: np.ndarray  # [N/m] (3,)
    rotational_stiffness: np.ndarray  # [N·m/rad] (3,)
    damping: np.ndarray  # [N·s/m] (3,)
    rotational_damping: np.ndarray  # [N·m·s/rad] (3,)

    @classmethod
    def from_config(cls, config: SoftHandGraspConfig) -> CouplingGains:
        return cls(
            *(
                np.array(v, dtype=float)
                for v in (
                    config.stiffness,
                    config.rotational_stiffness,
                    config.damping,
                    config.rotational_damping,
                )
            )
        )


class CouplingWrench(NamedTuple):
    """What :func:`coupling_wrench` returns (W axes unless said)."""

    force: np.ndarray  # [N] on the saw at the handle point (the hand gets −force there)
    moment: np.ndarray  # [N·m] on the saw (the hand gets −moment)
    deflection: np.ndarray  # p [m] in the handle frame's axes
    rotation: np.ndarray  # θ [rad] in the handle frame's axes
    energy: float  # U [J] stored in the springs
    dissipation: float  # ṗᵀD_tṗ + ω_relᵀD_rω_rel [W] ≥ 0


def coupling_wrench(hand: FrameMotion, handle: FrameMotion, gains: CouplingGains) -> CouplingWrench:
    """The spring–damper wrench between the hand's frame G (``hand``: G's pose, the hand body's
    velocity *at the handle point* and its angular velocity) and the handle frame S."""
    force, moment, deflection, theta, energy, dissipation = _coupling(
        hand.rotation,
        hand.position,
        hand.velocity,
        hand.angular_velocity,
        handle.rotation,
        handle.position,
        handle.velocity,
        handle.angular_velocity,
        gains.stiffness,
        gains.rotational_stiffness,
        gains.damping,
        gains.rotational_damping,
    )
    return CouplingWrench(force, moment, deflection, theta, energy, dissipation)


@njit(cache=True)
def _coupling(R_g, x_g, v_g, w_g, R_s, x_s, v_s, w_s, k_t, k_r, d_t, d_r):
    """The module's equations, compiled (1 kHz, per hand)."""
    deflection = R_g.T @ (x_s - x_g)
    relative = R_g.T @ R_s
    theta = log3(relative)
    deflection_rate = R_g.T @ (v_s - v_g)
    omega = R_s.T @ (w_s - w_g)
    force = -(R_g @ (k_t * deflection + d_t * deflection_rate))
    moment = -(R_s @ (jlog3(theta).T @ (k_r * theta) + d_r * omega))
    energy = 0.5 * (deflection @ (k_t * deflection) + theta @ (k_r * theta))
    dissipation = deflection_rate @ (d_t * deflection_rate) + omega @ (d_r * omega)
    return force, moment, deflection, theta, energy, dissipation


@dataclass
class SlipRecord:
    """Slip of one hand over an episode."""

    ticks: int = 0  # physics steps on which the grasp slipped (force or moment at its limit)
    distance: float = 0.0  # [m] summed translational slip
    angle: float = 0.0  # [rad] summed rotational slip

    def as_dict(self) -> dict[str, float]:
        return {
            "slip_ticks": self.ticks,
            "slip_distance_m": self.distance,
            "slip_angle_rad": self.angle,
        }


class Grasp(ABC):
    """How each hand (a robot's TCP link) holds its handle on the saw body."""

    model: str

    def __init__(self) -> None:
        self.slips: dict[str, SlipRecord] = {}

    @abstractmethod
    def before_step(self) -> None:
        """Called before every physics step (a soft grasp applies its wrench here)."""

    @abstractmethod
    def wrench(self, name: str) -> np.ndarray:
        """Wrench [N, N·m] (6,) the hand of robot ``name`` applies to the saw, W axes."""

    def summary(self) -> dict:
        """``metrics.json["grasp"]``: the model and each hand's slip."""
        return {"model": self.model, "robots": {n: s.as_dict() for n, s in self.slips.items()}}


class RigidGrasp(Grasp):
    """A fixed constraint per hand, giving way above ``max_force`` [N]."""

    model = "rigid"

    def __init__(
        self,
        pb,
        hands: dict[str, tuple[int, int]],
        saw: int,
        handles: dict[str, pin.SE3],
        max_force: float,
    ):
        super().__init__()
        self._pb = pb
        self.constraints: dict[str, int] = {}
        for name, (body, link) in hands.items():
            handle = handles[name]
            cid = pb.createConstraint(
                body,
                link,
                saw,
                -1,
                p.JOINT_FIXED,
                [0, 0, 0],
                parentFramePosition=[0, 0, 0],
                childFramePosition=list(handle.translation),
                parentFrameOrientation=[0, 0, 0, 1],
                childFrameOrientation=xyzw(handle.rotation),
            )
            pb.changeConstraint(cid, maxForce=max_force)
            self.constraints[name] = cid
            self.slips[name] = SlipRecord()

    def before_step(self) -> None:
        """Nothing: PyBullet's constraint solver holds the hands."""

    def wrench(self, name: str) -> np.ndarray:
        """PyBullet reports the constraint's reaction on the parent (the hand) in W axes; the
        hand's wrench on the saw is its opposite (checked against the saw's weight at rest)."""
        return -np.array(self._pb.getConstraintState(self.constraints[name]))


@dataclass
class _SoftHand:
    """One hand's coupling: its bodies and the rest placement of G in the hand's TCP frame."""

    body: int
    link: int
    handle_point: np.ndarray  # [m] in the saw frame
    rest_translation: np.ndarray  # G's origin in the TCP frame [m]
    rest_rotation: np.ndarray  # G's axes in the TCP frame
    last: CouplingWrench | None = None
    slip: SlipRecord = field(default_factory=SlipRecord)


class SoftHandGrasp(Grasp):
    """A 6-D spring–damper per hand, with slip (the module's equations)."""

    model = "soft-hand"

    def __init__(
        self,
        pb,
        hands: dict[str, tuple[int, int]],
        saw: int,
        handles: dict[str, pin.SE3],
        config: SoftHandGraspConfig,
    ):
        super().__init__()
        self._pb, self.saw = pb, saw
        self.gains = CouplingGains.from_config(config)
        self.max_force, self.max_moment = config.max_force, config.max_moment
        self.hands: dict[str, _SoftHand] = {}
        saw_motion = self._saw_motion()
        for name, (body, link) in hands.items():
            point = np.array(handles[name].translation)
            handle = self._handle_motion(saw_motion, point)
            tcp = self._link_motion(body, link, handle.position)
            # G ≡ S now: G's placement in the TCP frame is the handle frame's, seen from the TCP
            rest_t = tcp.rotation.T @ (handle.position - tcp.position)
            rest_r = tcp.rotation.T @ handle.rotation
            hand = _SoftHand(body, link, point, rest_t, rest_r)
            self.hands[name] = hand
            self.slips[name] = hand.slip

    # -- motion of the frames -----------------------------------------------------------------
    def _saw_motion(self) -> FrameMotion:
        pb = self._pb
        position, quat = pb.getBasePositionAndOrientation(self.saw)
        velocity, omega = pb.getBaseVelocity(self.saw)
        rotation = np.array(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)
        return FrameMotion(np.array(position), rotation, np.array(velocity), np.array(omega))

    @staticmethod
    def _handle_motion(saw: FrameMotion, point: np.ndarray) -> FrameMotion:
        """The handle frame S: at the handle point, the saw's axes (the base is at its COM)."""
        r = saw.rotation @ point
        velocity = saw.velocity + _cross(saw.angular_velocity, r)
        return FrameMotion(saw.position + r, saw.rotation, velocity, saw.angular_velocity)

    def _link_motion(self, body: int, link: int, at: np.ndarray) -> FrameMotion:
        """The hand frame's pose and its body's velocity at the W point ``at`` (link −1: the
        base, whose frame is its centre of mass)."""
        pb = self._pb
        if link == -1:
            position, quat = pb.getBasePositionAndOrientation(body)
            v_com, omega = (np.array(v) for v in pb.getBaseVelocity(body))
            com = frame = np.array(position)
        else:
            state = pb.getLinkState(body, link, computeLinkVelocity=1, computeForwardKinematics=1)
            com, frame, quat, v_com, omega = (np.array(state[i]) for i in (0, 4, 5, 6, 7))
        rotation = np.array(self._pb.getMatrixFromQuaternion(quat)).reshape(3, 3)
        return FrameMotion(frame, rotation, v_com + _cross(omega, at - com), omega)

    # -- the coupling -------------------------------------------------------------------------
    def before_step(self) -> None:
        saw = self._saw_motion()
        for hand in self.hands.values():
            self._couple(hand, saw)

    def _couple(self, hand: _SoftHand, saw: FrameMotion) -> None:
        pb = self._pb
        handle = self._handle_motion(saw, hand.handle_point)
        tcp = self._link_motion(hand.body, hand.link, handle.position)
        grasp = self._grasp_frame(hand, tcp)
        wrench = coupling_wrench(grasp, handle, self.gains)
        if self._slip(hand, tcp, grasp, handle, wrench):
            wrench = coupling_wrench(self._grasp_frame(hand, tcp), handle, self.gains)
        hand.last = wrench
        at = handle.position.tolist()
        pb.applyExternalForce(self.saw, -1, wrench.force.tolist(), at, p.WORLD_FRAME)
        pb.applyExternalTorque(self.saw, -1, wrench.moment.tolist(), p.WORLD_FRAME)
        pb.applyExternalForce(hand.body, hand.link, (-wrench.force).tolist(), at, p.WORLD_FRAME)
        pb.applyExternalTorque(hand.body, hand.link, (-wrench.moment).tolist(), p.WORLD_FRAME)

    @staticmethod
    def _grasp_frame(hand: _SoftHand, tcp: FrameMotion) -> FrameMotion:
        """G from the TCP: its pose, and the hand's velocity at the handle point (``tcp``'s)."""
        position = tcp.position + tcp.rotation @ hand.rest_translation
        return FrameMotion(
            position, tcp.rotation @ hand.rest_rotation, tcp.velocity, tcp.angular_velocity
        )

    def _slip(
        self,
        hand: _SoftHand,
        tcp: FrameMotion,
        grasp: FrameMotion,
        handle: FrameMotion,
        wrench: CouplingWrench,
    ) -> bool:
        """Move G's rest placement so that the springs' force and moment stay within the limits;
        True when it moved."""
        gains = self.gains
        force = float(np.linalg.norm(gains.stiffness * wrench.deflection))
        moment = float(np.linalg.norm(gains.rotational_stiffness * wrench.rotation))
        slipped = False
        if force > self.max_force:
            kept = wrench.deflection * (self.max_force / force)
            origin = handle.position - grasp.rotation @ kept
            hand.rest_translation = tcp.rotation.T @ (origin - tcp.position)
            hand.slip.distance += float(np.linalg.norm(wrench.deflection - kept))
            slipped = True
        if moment > self.max_moment:
            kept = wrench.rotation * (self.max_moment / moment)
            rotation = handle.rotation @ pin.exp3(kept).T  # G such that log3(GᵀS) = kept
            hand.rest_rotation = tcp.rotation.T @ rotation
            hand.slip.angle += float(np.linalg.norm(wrench.rotation - kept))
            slipped = True
        hand.slip.ticks += slipped
        return slipped

    def wrench(self, name: str) -> np.ndarray:
        last = self.hands[name].last
        if last is None:
            return np.zeros(6)
        return np.concatenate([last.force, last.moment])

    def deflection(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(p [m], θ [rad]) of the last step, in the handle frame's axes."""
        last = self.hands[name].last
        return (np.zeros(3), np.zeros(3)) if last is None else (last.deflection, last.rotation)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b of two (3,) vectors (np.cross costs ≈ 40 µs of axis handling per call)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def build_grasp(
    config, pb, hands: dict[str, tuple[int, int]], saw: int, handles: dict[str, pin.SE3]
) -> Grasp:
    """The grasp the experiment's ``world.grasp`` names."""
    grasp = config.world.grasp
    if grasp.model == "soft-hand":
        return SoftHandGrasp(pb, hands, saw, handles, grasp)
    return RigidGrasp(pb, hands, saw, handles, config.safety.grasp_max_force)
