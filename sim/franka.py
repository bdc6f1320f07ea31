r"""The Franka backend: the episode on two Franka arms (Panda, FR3) through libfranka.

The same episode, controllers, stiffness sources, FSM and safety layer as in simulation run on
:class:`FrankaBackend`, a :class:`~sim.backend.RobotBackend` over ``pylibfranka`` (libfranka's
official Python bindings; ``pip install 'stiffcast[franka]'``, imported only here). What it
does differently from PyBullet, and why:

* **one torque-control connection per arm** (``Robot.start_torque_control``; libfranka allows
  one per robot), both driven from the episode's loop: a tick reads each arm's state
  (``readOnce``, which waits for that arm's next 1 kHz packet) and writes each arm's command
  (``writeOnce``). The robots' internal joint and Cartesian impedance controllers are not used
  (torque control bypasses them).
* **gravity is the robot's**: libfranka adds its own g(q) to every command, so the backend
  sends τ − g(q), g from the controller's Pinocchio model (the one the controller added).
  The difference between Franka's gravity model and Pinocchio's is not corrected.
* **the saw is measured by the hands** (:mod:`sim.saw_estimate`): its pose from the joints,
  the kerf force and friction from ``O_F_ext_hat_K`` (the external wrench on the hand, base
  frame O, mapped into W by the base's placement); the hand's force on the saw, what the log
  and metrics use, is its opposite.
* **clocks**: each arm's ``RobotState.time`` counts from its own first tick; the two may
  differ by ``backend.max_clock_skew``, a tick's period by ``backend.max_period_ticks`` control
  periods (libfranka's communication constraints; a late tick means a lost command).
* **limits**: every command is the safety layer's (torque limit, the 1000 N·m/s torque rate of
  τ − g(q), joint-limit braking), as in simulation; the rate of what is written is checked
  once more and clipped, counted in ``rate_clips`` (0 when the backend's g(q) and the safety
  layer's agree, as they do with the same model).
* **faults stop both arms**: a libfranka error or reflex on either arm, a late tick, a clock
  skew, a lost connection, a non-finite command, any fault of the episode, Ctrl-C — the next
  command of every arm is zero torque with ``motion_finished`` (within one tick), then
  ``Robot.stop``. libfranka's collision thresholds (``backend.collision``) stay in force.

It has not run on hardware in this project: what is verified without robots is the control
path (a replay of a simulated episode's robot states commands the simulator's torques), its
timing, and the fault handling (tests/sim/test_franka.py, benchmarks/franka_callback.py).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from controllers.robot_model import PANDA_TORQUE_RATE_LIMIT, PandaModel, base_placement
from framework.core.config.schema import FRANKA_PERIOD, ExperimentConfig
from framework.core.errors import StiffcastError
from framework.core.extras import import_extra
from sim.backend import ArmSensing, RobotFault, Sensing, sensed_by_hands
from sim.saw_estimate import HeldSaw


def import_pylibfranka():
    """The ``pylibfranka`` module, or a one-line error naming the extra that installs it."""
    return import_extra("pylibfranka", "franka", "backend.kind franka")


class _Arm:
    """One Franka arm: its connection, its control, what the backend keeps between ticks."""

    __slots__ = (
        "base_rotation",
        "command",
        "control",
        "lost",
        "model",
        "name",
        "q",
        "robot",
        "started_at",
        "unanswered",
    )

    def __init__(self, name: str, robot: Any, model: PandaModel, base_rotation: np.ndarray):
        self.name = name
        self.robot = robot  # pylibfranka.Robot
        self.model = model
        self.base_rotation = base_rotation  # W from the robot's base frame O
        self.control: Any = None  # pylibfranka.ActiveControlBase while in torque control
        self.unanswered = False  # its state of this cycle was read, no command written yet
        self.lost = False  # its connection failed: nothing more can be sent
        self.started_at: float | None = None  # RobotState.time of its first tick [s]
        self.q = np.zeros(7)
        self.command = np.zeros(7)  # the last command sent, gravity removed [N·m]


class FrankaBackend:
    """Two Franka arms as the episode's world (module docstring).

    Args:
        config: the experiment (``backend`` names the robots).
        models: each arm's Pinocchio model, base placed in W.
        start_q: the joint angles the scene starts from (the hands on the handles) [rad].
        held_saw: the saw estimate from the hands.
        connect: opens one robot from its address (default: ``pylibfranka.Robot``).
    """

    stop_on_fault = True

    def __init__(
        self,
        config: ExperimentConfig,
        models: dict[str, PandaModel],
        start_q: dict[str, np.ndarray],
        held_saw: HeldSaw,
        connect: Callable[[str], Any] | None = None,
    ):
        self._franka = import_pylibfranka()
        settings = config.backend
        if settings.robots is None:
            raise StiffcastError(
                "backend.robots: the Franka backend needs each arm's address "
                "(backend.robots.A.ip, backend.robots.B.ip)"
            )
        self.dt = FRANKA_PERIOD
        self.settings = settings
        self.held_saw = held_saw
        self.cut_depth = 0.0
        self.stopped: str | None = None  # why control ended (None: still running)
        self.rate_clips = 0
        self.arms: dict[str, _Arm] = {}
        self._clock: dict[str, float] = {}  # each arm's time since its first tick [s]
        try:
            for name, model in models.items():
                robot = self._connect(name, connect)
                base = base_placement(*_base(config, name)).rotation
                self.arms[name] = _Arm(name, robot, model, base)
                self._check_start(self.arms[name], start_q[name])
            for arm in self.arms.values():
                arm.control = arm.robot.start_torque_control()
        except BaseException:
            self.stop("start-up failed")
            raise

    # -- start-up -----------------------------------------------------------------------------
    def _connect(self, name: str, connect: Callable[[str], Any] | None) -> Any:
        ip = getattr(self.settings.robots, name).ip
        franka = self._franka
        if connect is None:
            realtime = franka.RealtimeConfig
            mode = realtime.kEnforce if self.settings.require_realtime else realtime.kIgnore
            connect = lambda address: franka.Robot(address, mode)  # noqa: E731
        try:
            robot = connect(ip)
            torque, force = self.settings.collision.torque, self.settings.collision.force
            robot.set_collision_behavior(list(torque), list(torque), list(force), list(force))
        except Exception as exc:  # libfranka's NetworkException, IncompatibleVersion, …
            raise StiffcastError(
                f"backend.robots.{name}.ip {ip}: {type(exc).__name__}: {exc}"
            ) from exc
        return robot

    def _check_start(self, arm: _Arm, start_q: np.ndarray) -> None:
        """The arm must already be at the scene's start pose: its hand on its handle."""
        q = np.asarray(arm.robot.read_once().q, dtype=float)
        error = np.abs(q - start_q)
        worst = int(np.argmax(error))
        if error[worst] > self.settings.start_tolerance:
            raise StiffcastError(
                f"robot {arm.name} is not at the start pose: joint {worst + 1} is at "
                f"{q[worst]:.3f} rad, the scene starts at {start_q[worst]:.3f} rad "
                f"(backend.start_tolerance {self.settings.start_tolerance} rad); move it there "
                f"(the hand on its handle) first"
            )

    # -- the tick -----------------------------------------------------------------------------
    def sense(self, detail: bool) -> Sensing:
        """Every arm's next state (waits for it), checked; the saw from the hands."""
        arms, external = {}, np.zeros(3)
        for name, arm in self.arms.items():
            state = self._read(arm)
            q, dq = np.array(state.q), np.array(state.dq)
            if not (np.isfinite(q).all() and np.isfinite(dq).all()):
                self._fault(f"robot {name}: non-finite joint state")
            arm.q = q
            f_ext = np.array(state.O_F_ext_hat_K)  # on the hand, in O
            wrench = np.concatenate([arm.base_rotation @ f_ext[:3], arm.base_rotation @ f_ext[3:]])
            external += wrench[:3]
            tcp = arm.model.end_effector_position(q) if detail else None
            arms[name] = ArmSensing(q, dq, -wrench, tcp)
        self._check_clocks()
        saw = self.held_saw.estimate({n: a.q for n, a in arms.items()}, external)
        self.cut_depth = saw.cut_depth
        return sensed_by_hands(arms, saw)

    def _read(self, arm: _Arm):
        """One arm's state of this cycle, checked for libfranka's errors and a late tick."""
        try:
            state, period = arm.control.readOnce()
        except Exception as exc:  # ControlException, NetworkException: the arm is gone
            arm.lost = True
            self._fault(f"robot {arm.name}: {type(exc).__name__}: {exc}")
        arm.unanswered = True
        if state.current_errors:
            self._fault(f"robot {arm.name}: libfranka reports {state.current_errors}")
        if state.robot_mode != self._franka.RobotMode.Move:
            self._fault(f"robot {arm.name}: in mode {state.robot_mode.name}, not Move")
        now, elapsed = state.time.to_sec(), period.to_sec()
        if arm.started_at is None:
            arm.started_at = now
        elif elapsed > self.settings.max_period_ticks * self.dt:
            self._fault(
                f"robot {arm.name}: late tick, {elapsed * 1e3:.1f} ms since the last "
                f"(backend.max_period_ticks {self.settings.max_period_ticks})"
            )
        self._clock[arm.name] = now - arm.started_at
        return state

    def _check_clocks(self) -> None:
        """The arms' times since their first tick agree to ``backend.max_clock_skew``."""
        times = self._clock.values()
        skew = max(times) - min(times)
        if skew > self.settings.max_clock_skew:
            self._fault(
                f"the arms' clocks differ by {skew * 1e3:.1f} ms "
                f"(backend.max_clock_skew {self.settings.max_clock_skew * 1e3:g} ms)"
            )

    def apply(self, torques: dict[str, np.ndarray], saw_forces: list[np.ndarray]) -> None:
        """Each arm's τ − g(q), rate-checked, written for this cycle."""
        if saw_forces:
            raise StiffcastError("disturbances.impulses: a real saw cannot be pushed by config")
        rate_step = PANDA_TORQUE_RATE_LIMIT * self.dt
        for name, arm in self.arms.items():
            command = self.robot_command(arm.model, arm.q, torques[name])
            if not np.isfinite(command).all():
                self._fault(f"robot {name}: non-finite torque command")
            step = np.clip(command - arm.command, -rate_step, rate_step)
            if (step != command - arm.command).any():
                self.rate_clips += 1
                command = arm.command + step
            self._write(arm, command)

    @staticmethod
    def robot_command(model: PandaModel, q: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """What the robot is sent for a full torque τ [N·m]: τ − g(q) (libfranka adds g)."""
        return tau - pin.computeGeneralizedGravity(model.model, model.data, q)

    def _write(self, arm: _Arm, command: np.ndarray) -> None:
        try:
            arm.control.writeOnce(self._franka.Torques(command.tolist()))
        except Exception as exc:
            arm.lost = True
            self._fault(f"robot {arm.name}: {type(exc).__name__}: {exc}")
        arm.unanswered = False
        arm.command = command

    # -- ending -------------------------------------------------------------------------------
    def _fault(self, reason: str) -> None:
        self.stop(reason)
        raise RobotFault(reason)

    def stop(self, reason: str) -> None:
        """End every arm's control now: zero torque with ``motion_finished`` as its next
        command (an arm not yet read this cycle is read first), then ``Robot.stop``."""
        if self.stopped is not None:
            return
        self.stopped = reason
        interrupted: KeyboardInterrupt | None = None
        for arm in self.arms.values():
            try:
                self._stop_arm(arm)
            except KeyboardInterrupt as exc:  # a second Ctrl-C: stop the other arm first
                interrupted = exc
        if interrupted is not None:
            raise interrupted

    def _stop_arm(self, arm: _Arm) -> None:
        if arm.control is not None and not arm.lost:
            try:
                if not arm.unanswered:
                    arm.control.readOnce()
                last = self._franka.Torques([0.0] * 7)
                last.motion_finished = True
                arm.control.writeOnce(last)
            except Exception:  # the arm is gone; libfranka's own reflex holds it
                arm.lost = True
        arm.control = None
        arm.unanswered = False
        try:
            arm.robot.stop()
        except Exception:
            pass

    def summary(self) -> dict:
        """``metrics.json["backend"]``: the robots, why control ended, the rate clips."""
        return {
            "backend": {
                "kind": "franka",
                "robots": {name: getattr(self.settings.robots, name).ip for name in self.arms},
                "stopped": self.stopped,
                "rate_clips": self.rate_clips,
            }
        }

    def close(self) -> None:
        self.stop("episode closed")


def _base(config: ExperimentConfig, name: str) -> tuple[tuple[float, float, float], float]:
    robot = getattr(config.robots, name)
    return robot.base_position, robot.base_yaw_deg
