"""Franka arms that replay an episode log: the Franka backend's control path, run without robots.

:class:`ReplayedFranka` answers the calls :class:`sim.franka.FrankaBackend` makes of a
``pylibfranka.Robot`` and of its torque control (``read_once``, ``set_collision_behavior``,
``start_torque_control``, ``readOnce``, ``writeOnce``, ``stop``) from a log recorded at the
control rate (``logging.rate_hz: 1000``) of a simulated episode that sensed the saw with its
hands (``backend.saw_sensing: hands``): each tick's joint state, the external wrench on the
hand (the opposite of the hand's logged force on the saw, in the robot's base frame) and the
robot's clock. It keeps every command it receives — the ``pylibfranka.Torques`` the backend
built — and when it received it, so that a test or benchmark can compare them with the torques
the simulator applied and time the tick. ``RobotState`` and ``Duration`` have no Python
constructor in pylibfranka; the replayed state carries the fields the backend reads, with
pylibfranka's own ``Errors`` and ``RobotMode``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from sim.franka import import_pylibfranka


@dataclass(frozen=True)
class Seconds:
    """A libfranka ``Duration`` (only ``to_sec`` is read)."""

    seconds: float

    def to_sec(self) -> float:
        return self.seconds


@dataclass
class ReplayedState:
    """The fields of a ``pylibfranka.RobotState`` the backend reads."""

    q: list[float]
    dq: list[float]
    O_F_ext_hat_K: list[float]
    time: Seconds
    current_errors: object
    robot_mode: object


@dataclass
class ReplayedFranka:
    """One arm replaying the rows of ``log`` for robot ``name`` (module docstring).

    Args:
        log: the episode's log arrays, one row per control tick.
        name: the robot ("A" or "B").
        base_rotation: W from the robot's base frame (3, 3).
        clock_start: its ``RobotState.time`` at the first tick [s] (arms' clocks differ).
        period: the control period [s].
    """

    log: dict[str, np.ndarray]
    name: str
    base_rotation: np.ndarray
    clock_start: float = 0.0
    period: float = 0.001
    commands: list[np.ndarray] = field(default_factory=list)  # tau_J sent, per tick [N·m]
    finished: bool = False  # a command with motion_finished arrived
    stopped: bool = False  # Robot.stop was called
    read_at: list[float] = field(default_factory=list)  # perf_counter when readOnce returned
    written_at: list[float] = field(default_factory=list)  # perf_counter at writeOnce
    collision_behavior: tuple | None = None

    def __post_init__(self):
        self._franka = import_pylibfranka()
        self._row = -1

    @property
    def rows(self) -> int:
        return len(self.log[f"{self.name}_q"])

    def state(self, row: int) -> ReplayedState:
        """The robot's state at ``row``: its joints, the external wrench on its hand in its
        base frame (−(hand on saw), rotated), its clock."""
        n, rotation_t = self.name, self.base_rotation.T
        wrench = -np.concatenate(
            [
                rotation_t @ self.log[f"{n}_grasp_force"][row],
                rotation_t @ self.log[f"{n}_grasp_moment"][row],
            ]
        )
        return ReplayedState(
            q=self.log[f"{n}_q"][row].tolist(),
            dq=self.log[f"{n}_dq"][row].tolist(),
            O_F_ext_hat_K=wrench.tolist(),
            time=Seconds(self.clock_start + row * self.period),
            current_errors=self._franka.Errors(),
            robot_mode=self._franka.RobotMode.Move,
        )

    # -- pylibfranka.Robot ----------------------------------------------------------------------
    def read_once(self) -> ReplayedState:
        return self.state(min(max(self._row, 0), self.rows - 1))

    def set_collision_behavior(self, *thresholds) -> None:
        self.collision_behavior = thresholds

    def start_torque_control(self) -> ReplayedFranka:
        return self

    def stop(self) -> None:
        self.stopped = True

    # -- pylibfranka.ActiveControlBase ----------------------------------------------------------
    def readOnce(self) -> tuple[ReplayedState, Seconds]:
        if self.finished:
            raise self._franka.ControlException("readOnce after the motion finished")
        self._row += 1
        state = self.state(min(self._row, self.rows - 1))  # past the log: the arm holds still
        state.time = Seconds(self.clock_start + self._row * self.period)
        self.read_at.append(time.perf_counter())
        return state, Seconds(self.period if self._row else 0.0)

    def writeOnce(self, command) -> None:
        self.written_at.append(time.perf_counter())
        if not isinstance(command, self._franka.Torques):
            raise TypeError(f"writeOnce got {type(command).__name__}, not pylibfranka.Torques")
        self.commands.append(np.array(command.tau_J))
        self.finished = self.finished or command.motion_finished
