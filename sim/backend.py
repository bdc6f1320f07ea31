"""What an episode needs from the world it runs in: one read and one write per 1 kHz tick.

:class:`RobotBackend` is the interface :class:`sim.episode.Episode` runs on; the PyBullet
world (:class:`sim.world.SawingWorld`) is one backend, and nothing in the controllers, the
stiffness sources, the FSM, the safety layer or the metrics knows which one runs. A tick reads
the world once (:meth:`RobotBackend.sense`: every arm's joint state and, on logged ticks, what
the log records of the hands; the saw's pose and the kerf floor's force where the backend has
them) and writes it once (:meth:`RobotBackend.apply`: every arm's torque, then the world
advances one control period).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np


class ArmSensing(NamedTuple):
    """One arm at the start of a tick."""

    q: np.ndarray  # joint positions [rad] (7,)
    dq: np.ndarray  # joint velocities [rad/s] (7,)
    grasp_wrench: np.ndarray | None  # the hand's wrench on the saw [N, N·m] (6,), W axes
    tcp_position: np.ndarray | None  # the TCP as the world has it [m] (3,) in W


class Sensing(NamedTuple):
    """The world at the start of a tick (the ``None`` fields are read on logged ticks only)."""

    arms: dict[str, ArmSensing]
    saw_position: np.ndarray  # saw centre [m] in W
    tilt_deg: float  # angle between the saw's z axis and W's z [deg]
    saw_rotation: np.ndarray | None  # saw frame orientation (3, 3) in W
    normal_force: float  # of the kerf floor on the blade [N]
    friction_force: np.ndarray | None  # of the wood on the blade [N] (3,)
    cut_depth: float  # [m]


class RobotBackend(Protocol):
    """The world an episode runs in (module docstring)."""

    dt: float  # control period [s]
    cut_depth: float  # the cut made so far [m], after the last :meth:`apply`

    def sense(self, detail: bool) -> Sensing:
        """The world now; ``detail`` also reads what the log records (hands, friction)."""
        ...

    def apply(self, torques: dict[str, np.ndarray], saw_forces: list[np.ndarray]) -> None:
        """Command every arm's torque [N·m] (7,) (and, in simulation, external forces [N] on the
        saw: disturbances), and advance the world one control period."""
        ...

    def close(self) -> None: ...
