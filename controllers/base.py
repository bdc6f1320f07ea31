"""The controller plugin contract: ``compute(state, reference, stiffness) -> tau``."""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
import pydantic

from controllers.robot_model import PandaModel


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


class Controller(abc.ABC):
    """Joint torques for one Panda from its state, a Cartesian reference and a stiffness.

    Subclasses define ``Params`` (pydantic, ``extra="forbid"``) and :meth:`compute`. The torque
    returned must respect the Panda's torque limits and torque-rate limit.
    """

    Params: ClassVar[type[pydantic.BaseModel]]

    def __init__(self, params: pydantic.BaseModel, robot: PandaModel, dt: float):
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
