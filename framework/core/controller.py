"""The controller plugin contract: ``compute(state, reference, stiffness) -> tau``."""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple, Protocol

import numpy as np
import pydantic


class ArmModel(Protocol):
    """What a controller is given of its arm (the built-in one is
    ``controllers.robot_model.PandaModel``): the Pinocchio model and data of this arm, base
    placed in W, its TCP frame and its limits."""

    model: Any  # pinocchio.Model
    data: Any  # pinocchio.Data
    ee_frame_id: int  # the TCP frame panda_hand_tcp
    q_min: np.ndarray  # [rad] (7,)
    q_max: np.ndarray  # [rad] (7,)
    dq_max: np.ndarray  # [rad/s] (7,)
    tau_max: np.ndarray  # [N·m] (7,)


@dataclass
class RobotState:
    """Measured state of one arm.

    Attributes:
        q: Joint positions [rad] (7,).
        dq: Joint velocities [rad/s] (7,).
        t: Time [s].
    """

    q: np.ndarray
    dq: np.ndarray
    t: float = 0.0


@dataclass
class CartesianReference:
    """Desired end-effector motion in W from the planner/FSM.

    Attributes:
        position: x_d [m] (3,).
        rotation: R_d (3, 3).
        linear_velocity: ẋ_d [m/s] (3,).
        angular_velocity: ω_d [rad/s] (3,).
        wrench: Feed-forward wrench F_ff [N, N·m] (6,), applied by the robot on the environment.
    """

    position: np.ndarray
    rotation: np.ndarray
    linear_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    wrench: np.ndarray = field(default_factory=lambda: np.zeros(6))


class ControllerDiagnostics(NamedTuple):
    """What a controller's last :meth:`Controller.compute` did, for the episode log.

    Every field is optional (``None``: the controller does not know it; the log holds NaN).

    Attributes:
        reactive_force: Impedance force F = K e + D ė [N] (3,) in W, without the feed-forward.
        stiffness_applied: K that acted [N/m] (3, 3), e.g. after an energy tank.
        tank_level: Energy tank level [J].
        qp_solved: True when an optimiser had to solve for the torque this tick.
        qp_infeasible: True when the controller could not meet its own constraints and fell
            back to a safe torque (counted; a long run of them ends the episode).
        tank_empty: True when an energy tank is at its floor (a fault when
            ``safety.stop_on_empty_tank``).
    """

    reactive_force: np.ndarray | None = None
    stiffness_applied: np.ndarray | None = None
    tank_level: float | None = None
    qp_solved: bool | None = None
    qp_infeasible: bool | None = None
    tank_empty: bool | None = None


class Controller(abc.ABC):
    """Joint torques for one Panda from its state, a Cartesian reference and a stiffness.

    The whole contract (the framework calls nothing else and reads nothing else):

    * ``Params``: a pydantic model (``extra="forbid"``) of the controller's config ``params``.
    * ``__init__(params, robot, dt)``: ``robot`` an :class:`ArmModel` (a ``PandaModel``)
      (Pinocchio model of this arm, base placed in W; limits), ``dt`` the control period [s].
    * :meth:`reset` once before the episode, :meth:`compute` every tick (1 kHz), and
      :meth:`diagnostics` right after each :meth:`compute`; :meth:`damping_ratio` (optional)
      for the stability analysis.

    The framework's safety layer sits between :meth:`compute` and the robot: non-finite torques
    stop the episode, and torques are saturated at the Panda's limits and rate limit, so a
    controller need not enforce them to be safe (the built-ins do, and are never corrected).
    An exception raised by a controller ends the episode as a fault naming the plugin.
    """

    Params: ClassVar[type[pydantic.BaseModel]]

    def __init__(self, params: pydantic.BaseModel, robot: ArmModel, dt: float):
        self.params = params
        self.robot = robot
        self.dt = dt

    def reset(self, state: RobotState) -> None:  # noqa: B027 — optional hook
        """Prepare a new episode starting at ``state`` (clear filters, warm starts)."""

    @abc.abstractmethod
    def compute(
        self, state: RobotState, reference: CartesianReference, stiffness: np.ndarray
    ) -> np.ndarray:
        """Joint torque τ [N·m] (7,) for translational stiffness ``stiffness`` (3, 3) [N/m]."""

    def diagnostics(self) -> ControllerDiagnostics | None:
        """What the last :meth:`compute` did (optional; ``None`` logs NaN)."""
        return None

    def damping_ratio(self) -> float | None:
        """The damping ratio ζ the controller designs its Cartesian damping for, if it has one
        (``stiffcast stability`` predicts the poles with it; ``None``, the default: ζ = 1 is
        assumed and said)."""
        return None
