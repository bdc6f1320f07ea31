"""What an episode needs from the world it runs in: one read and one write per 1 kHz tick.

:class:`RobotBackend` is the interface :class:`sim.episode.Episode` runs on; the PyBullet
world (:class:`sim.world.SawingWorld`) is one backend, and nothing in the controllers, the
stiffness sources, the FSM, the safety layer or the metrics knows which one runs. A tick reads
the world once (:meth:`RobotBackend.sense`: every arm's joint state and, on logged ticks, what
the log records of the hands; the saw's pose and the kerf floor's force where the backend has
them) and writes it once (:meth:`RobotBackend.apply`: every arm's torque, then the world
advances one control period). Two backends: PyBullet (:class:`sim.world.SawingWorld`) and two
Franka arms through libfranka (:class:`sim.franka.FrankaBackend`); :func:`open_backend` picks
the one ``backend.kind`` names.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple, Protocol

import numpy as np

from framework.core.config.schema import ExperimentConfig
from sim.saw_estimate import HeldSaw, SawEstimate

if TYPE_CHECKING:
    from sim.setup import Scene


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


def sensed_by_hands(arms: dict[str, ArmSensing], saw: SawEstimate) -> Sensing:
    """The world as the arms sense it: their joints and wrenches, and the saw estimated from
    them (:mod:`sim.saw_estimate`)."""
    return Sensing(
        arms,
        saw.position,
        saw.tilt_deg,
        saw.rotation,
        saw.normal_force,
        saw.friction_force,
        saw.cut_depth,
    )


class RobotFault(Exception):
    """An arm of the backend faulted (an error, a late tick, a lost connection); the backend
    has already stopped every arm. The message says which and why."""


class RobotBackend(Protocol):
    """The world an episode runs in (module docstring)."""

    dt: float  # control period [s]
    cut_depth: float  # the cut made so far [m], after the last :meth:`apply`
    #: True: any fault of the episode ends control of every arm at once (:meth:`stop`); False
    #: (simulation): the safety layer holds the arms for a while, to show what it does.
    stop_on_fault: bool

    def sense(self, detail: bool) -> Sensing:
        """The world now; ``detail`` also reads what the log records (hands, friction)."""
        ...

    def apply(self, torques: dict[str, np.ndarray], saw_forces: list[np.ndarray]) -> None:
        """Command every arm's torque [N·m] (7,) (and, in simulation, external forces [N] on the
        saw: disturbances), and advance the world one control period."""
        ...

    def stop(self, reason: str) -> None:
        """End every arm's control now (zero torque); later ticks are not run."""
        ...

    def summary(self) -> dict:
        """What ``metrics.json`` records of the backend: ``{"backend": {...}, ...}``."""
        ...

    def close(self) -> None:
        """Release the world (and stop every arm that is still controlled)."""
        ...


def open_backend(config: ExperimentConfig, scene: Scene, connect=None) -> RobotBackend:
    """The backend ``config.backend`` asks for, at the scene's start (``connect``: how the
    Franka backend opens a robot from its address, for tests; default libfranka's)."""
    from sim.world import SawingWorld

    held = None
    if config.backend.kind == "franka" or config.backend.saw_sensing == "hands":
        held = held_saw(config, scene)
    if config.backend.kind == "franka":
        from sim.franka import FrankaBackend

        return FrankaBackend(config, scene.models, scene.initial_q, held, connect)
    return SawingWorld(config, scene.saw_start, scene.initial_q, held)


def held_saw(config: ExperimentConfig, scene: Scene) -> HeldSaw:
    """The saw estimate from the hands (:mod:`sim.saw_estimate`) of this scene."""
    world = config.world
    return HeldSaw(
        scene.models,
        scene.handles,
        mass=world.saw.mass,
        gravity=np.asarray(world.gravity),
        floor_top=world.wood.position[2] - world.wood.initial_kerf_depth,
        edge_below_centre=0.5 * world.saw.blade_height,
    )
