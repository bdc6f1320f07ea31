"""The experiment driver behind ``stiffcast run``: one sawing episode, in PyBullet or on two
Franka arms (:mod:`sim.backend`).

Each tick (1 kHz) reads like the method (:meth:`Episode.tick`):
sense → reference (FSM) → stiffness (source, then the safety layer's projection) → control
(controller plugin) → safety (:mod:`sim.safety`) → apply → step physics → cut → log → checks.

Outcome of an episode (``metrics.json``):

* ``stable`` — the saw was sawn (the saw phase was reached) and neither tipped past
  ``safety.max_tilt_deg`` nor diverged (non-finite saw pose, or a hand more than
  ``safety.max_tracking_error`` from its reference). An episode that never reached the saw
  phase (an engage timeout, a plugin fault at the start) is not stable: nothing showed it was.
* ``completed`` — every planned stroke was sawn and the saw retracted, with no fault.
* ``fault`` — why the episode stopped early (``None`` for a clean run): the instability, an
  engage timeout, a controller's QP infeasible too long, an empty energy tank, or a plugin
  that raised or returned a non-finite value (named, with its message); ``fault_kind`` its
  class (:data:`FAULT_KINDS`). In simulation, after a fault the
  FSM holds the saw where it is; a plugin fault also takes the plugin out of the loop (both
  arms get the safety layer's safe-stop torque) and ends the episode ``PLUGIN_FAULT_STOP``
  seconds later. On real robots (a backend with ``stop_on_fault``) any fault ends the control
  of both arms in the tick it is found (zero torque), and the episode ends there; so does
  Ctrl-C.
"""

from __future__ import annotations

import gc
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit
from tqdm import tqdm

from controllers.robot_model import PANDA_TORQUE_RATE_LIMIT, PandaModel
from controllers.sawing_fsm import Phase, SawingFSM, SawReference
from framework.core.compile_notice import compile_notice
from framework.core.config.loader import LoadedConfig
from framework.core.controller import (
    CartesianReference,
    Controller,
    ControllerDiagnostics,
    RobotState,
)
from framework.core.errors import StiffcastError
from framework.core.registry import CONTROLLERS, STIFFNESS_SOURCES
from framework.core.stiffness_source import SourceContext, StiffnessSource
from sim.backend import ArmSensing, RobotFault, Sensing, open_backend
from sim.episode_log import PHASE_INDEX, EpisodeLog, write_robot_row
from sim.measured import add_measured_forces
from sim.metrics import compute_metrics
from sim.safety import SafetyLayer
from sim.setup import Scene, build_scene
from sim.world import ROBOT_NAMES

#: Torque and rate checks allow for float rounding only.
LIMIT_TOLERANCE = 1e-9
#: A joint counts as past its position limit beyond this [rad] (PyBullet's joint solver lets
#: a joint at its stop sink in by a few µrad).
JOINT_TOLERANCE = 1e-4
#: Simulated time [s] an episode goes on (arms in safe stop) after a plugin fault.
PLUGIN_FAULT_STOP = 0.5
_NO_DIAGNOSTICS = ControllerDiagnostics()
_NAN_3, _NAN_3X3 = np.full(3, np.nan), np.full((3, 3), np.nan)  # what a controller did not report
#: ``metrics["fault_kind"]``: what ended the episode early (``None``: nothing did).
FAULT_KINDS = {
    "instability": "the saw tipped or the simulation diverged (stable is false)",
    "plugin": "a controller or stiffness source raised or returned a non-finite value",
    "controller": "a controller reported a QP infeasible too long or an empty energy tank",
    "task": "the task could not be done (engage timeout, duration too short)",
    "robot": "a real arm faulted (a libfranka error or reflex, a late tick, a lost connection)",
}


@njit(cache=True)
def check_arm(
    violations, tau, last, gravity, q, limits, rate_step, hand, x, x_measured, offset, held
):
    """The framework's own check of what reaches one arm: counts in ``violations`` (3,) the
    ticks with |τ| > τ_max on some joint, with the rate of the command c = τ − g(q) beyond
    τ̇_max Δt on some joint (:mod:`sim.safety`; the safety layer keeps both at zero), both to
    LIMIT_TOLERANCE, and with some joint past its position limit by more than JOINT_TOLERANCE;
    returns the tracking error |p_ref − x| [m] of the ``hand``'s reference p_ref, x the true
    TCP.

    ``last`` (2, 7): τ and g(q) of the last tick [N·m], replaced by this tick's; ``limits``
    (3, 7): τ_max, q_min, q_max. Adds to ``held`` where this arm measures the saw, the TCP
    it measured (``x_measured``) − its handle's ``offset`` [m].
    """
    over_limit = over_rate = outside = False
    for i in range(tau.shape[0]):
        reference = last[0, i] + (gravity[i] - last[1, i])
        over_limit |= abs(tau[i]) > limits[0, i] + LIMIT_TOLERANCE
        over_rate |= abs(tau[i] - reference) > rate_step + LIMIT_TOLERANCE
        outside |= q[i] < limits[1, i] - JOINT_TOLERANCE or q[i] > limits[2, i] + JOINT_TOLERANCE
        last[0, i] = tau[i]
        last[1, i] = gravity[i]
    violations[0] += over_limit
    violations[1] += over_rate
    violations[2] += outside
    squared = 0.0
    for i in range(3):
        squared += (hand[i] - x[i]) ** 2
        held[i] += x_measured[i] - offset[i]
    return math.sqrt(squared)


#: Ticks run before the progress bar starts: the first ticks compile the 1 kHz kernels on a
#: fresh install (≈ 40 s here, once; later runs load them from the cache).
WARM_UP_TICKS = 2


def warm_up(loaded: LoadedConfig) -> None:
    """Build an episode of ``loaded`` and run its first ticks, so that the kernels it needs are
    compiled and cached before parallel workers (or a progress bar) start."""
    with compile_notice():
        episode = Episode(loaded)
    try:
        episode.start()
    finally:
        episode.close()


class PluginFault(Exception):
    """A plugin raised or returned something unusable; the message names it."""


class _Arm:
    """One robot in the loop: its plugins, its safety layer and what the loop keeps of it
    from tick to tick (every attribute declared here; ``__slots__`` refuses others)."""

    __slots__ = (
        "checked",
        "controller",
        "controller_name",
        "diagnostics",
        "goal_offset",
        "handle",
        "handle_offset",
        "infeasible_run",
        "limits",
        "model",
        "name",
        "offset",
        "safety",
        "setup_fault",
        "source",
        "source_name",
        "start_offset",
        "stiffness_commanded",
        "table",
        "tau",
    )
    name: str
    model: PandaModel
    controller_name: str  # the registered names of its plugins
    source_name: str
    source: StiffnessSource | None  # None when it failed to construct (setup_fault says why)
    controller: Controller | None
    #: A plugin that failed to construct (not for a stiffcast error: a missing model file is
    #: the config's fault and stops the run): the arm starts in safe stop.
    setup_fault: PluginFault | None
    safety: SafetyLayer
    table: np.ndarray  # this robot's table of the episode log (sim.episode_log)
    handle: tuple[np.ndarray, np.ndarray]  # the grasp in the saw frame: position [m], rotation
    handle_offset: np.ndarray  # [m] in W, the handle from the saw centre with the saw level
    goal_offset: np.ndarray | None  # the planner's goal error [m], None: none
    #: ``task.stroke_start: each_hand``: this hand's pose at contact minus its share of the saw
    #: reference [m], added to its reference from then on (None: not yet, or not used)
    start_offset: np.ndarray | None
    offset: np.ndarray | None  # goal + start offsets, what the reference gets [m]
    tau: np.ndarray  # the torque applied on the last tick [N·m]
    #: What the framework's own check (:func:`check_arm`) keeps: τ and g(q) of the last tick
    #: [N·m] (2, 7) (a Franka's command is τ − g)
    checked: np.ndarray
    limits: np.ndarray  # τ_max, q_min, q_max (3, 7), as check_arm reads them
    diagnostics: ControllerDiagnostics  # the controller's last report
    stiffness_commanded: np.ndarray  # K passed to the controller [N/m]; 0 before the first
    infeasible_run: int  # consecutive ticks the controller reported its QP infeasible

    def __init__(
        self,
        name: str,
        loaded: LoadedConfig,
        scene: Scene,
        dt: float,
        table: np.ndarray,
    ):
        cfg = loaded.config
        self.name = name
        self.model = scene.models[name]
        self.controller_name = cfg.controller.plugin
        self.source_name = getattr(cfg.stiffness, name).plugin
        controller_cls = CONTROLLERS.get(self.controller_name)
        source_cls = STIFFNESS_SOURCES.get(self.source_name)
        self.setup_fault = self.source = self.controller = None
        stage = "stiffness source"
        try:
            context = SourceContext(name, loaded.config_dir, dt, scene.planned_paths[name])
            self.source = source_cls(loaded.plugin_params[f"stiffness.{name}"], context)
            stage = "controller"
            self.controller = controller_cls(loaded.plugin_params["controller"], self.model, dt)
        except StiffcastError:
            raise
        except Exception as exc:  # a plugin's failure is a fault
            self.setup_fault = self.fault(stage, exc)
        self.safety = SafetyLayer(self.model, dt, cfg.safety.guard_margin, cfg.safety.max_stiffness)
        self.table = table
        self.handle = (scene.handles[name].translation, scene.handles[name].rotation)
        self.handle_offset = scene.plan.rotation @ self.handle[0]
        goal = scene.goal_offsets[name]
        self.goal_offset = self.offset = goal if goal.any() else None
        self.start_offset = None
        self.tau = np.zeros(7)
        self.checked = np.zeros((2, 7))
        self.limits = np.array([self.model.tau_max, self.model.q_min, self.model.q_max])
        self.diagnostics = _NO_DIAGNOSTICS
        self.stiffness_commanded = np.zeros((3, 3))
        self.infeasible_run = 0

    def fault(self, stage: str, exc: BaseException) -> PluginFault:
        """The fault of a plugin that raised ``exc`` during ``stage`` ("controller" or
        "stiffness source"), naming it and the exception."""
        plugin = self.controller_name if stage == "controller" else self.source_name
        return PluginFault(
            f"robot {self.name}: {stage} plugin {plugin!r} raised {type(exc).__name__}: {exc}"
        )


def _as_torque(command, arm: _Arm) -> np.ndarray:
    """A controller's return value as a float (7,) array, or a :class:`PluginFault`."""
    if type(command) is np.ndarray and command.dtype == np.float64 and command.shape == (7,):
        return command
    try:
        tau = np.asarray(command, dtype=float)
    except (TypeError, ValueError) as exc:
        raise arm.fault("controller", exc) from exc
    if tau.shape != (7,):
        raise PluginFault(
            f"robot {arm.name}: controller plugin {arm.controller_name!r} "
            f"returned a torque of shape {tau.shape}, not (7,)"
        )
    return tau


class Episode:
    """One episode of an experiment config: build with the config, then :meth:`run`."""

    def __init__(self, loaded: LoadedConfig, connect=None):
        """``connect``: how the Franka backend opens a robot (tests; default libfranka's)."""
        cfg = self.config = loaded.config
        self.dt = cfg.world.time_step
        self.scene = build_scene(cfg)
        self.world = open_backend(cfg, self.scene, connect)
        self.rng = np.random.default_rng(cfg.seed)
        #: Where the robots measure the saw [m]: the mean over the hands of TCP − handle offset
        #: (the plan's orientation), from the last tick's joint readings — what the planner reads
        #: (the simulator's own saw pose is for the checks and the log only; they differ by the
        #: grasps' deflection).
        self.held_saw = self.scene.saw_start.copy()
        self.fsm = SawingFSM(self.scene.plan)
        self.n_ticks = round(cfg.duration / self.dt)
        self.log_every = max(1, round(1.0 / (cfg.logging.rate_hz * self.dt)))
        self.log = EpisodeLog(self.n_ticks // self.log_every + 1, ROBOT_NAMES)
        self.arms = [_Arm(n, loaded, self.scene, self.dt, self.log.table(n)) for n in ROBOT_NAMES]
        self.each_hand = cfg.task.stroke_start == "each_hand"
        noise = cfg.disturbances
        self.noisy_sensing = bool(noise.joint_position_noise)  # x measured at a noisy q
        self.sensor_noise = self.noisy_sensing or bool(noise.joint_velocity_noise)
        self.p_drop = noise.dropped_tick_probability
        self.check_tank = cfg.safety.stop_on_empty_tank
        self.impulses = [
            (i.time, i.time + i.duration, np.array(i.force)) for i in cfg.disturbances.impulses
        ]
        self.rate_step = PANDA_TORQUE_RATE_LIMIT * self.dt
        self.infeasible_ticks = 0
        #: ticks an arm was past its torque limit, its torque-rate limit, a joint limit
        self.violations = np.zeros(3, dtype=np.int64)
        self.strokes_done = 0
        self.fault: str | None = None
        self.fault_kind: str | None = None
        self.plugin_fault_at: float | None = None
        self.ticks_run = 0
        self._timed_from = 0  # the first tick the real-time factor counts

    def close(self) -> None:
        """Release the world (a real robot's control ends with zero torque)."""
        self.world.close()

    # -- the loop -----------------------------------------------------------------------------
    def run(self, progress: bool = False) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Run every tick (or until ``PLUGIN_FAULT_STOP`` after a plugin fault); (log, metrics)."""
        warm = self.start()
        start = time.perf_counter()
        # the objects that exist before the loop (modules, models, the log) out of the
        # collector's scans: a full collection during the loop costs the ticks around it
        gc.freeze()
        try:
            self._loop(warm, progress)
        except KeyboardInterrupt:
            self.world.stop("interrupted (Ctrl-C)")
            raise
        finally:
            gc.unfreeze()
        return self._results(time.perf_counter() - start)

    def _loop(self, warm: int, progress: bool) -> None:
        for k in tqdm(
            range(warm, self.n_ticks),
            desc=self.config.name,
            unit="tick",
            unit_scale=True,
            mininterval=0.5,
            disable=not progress,
            leave=False,
            initial=warm,
            total=self.n_ticks,
        ):
            if not self.tick(k):
                break
            self.ticks_run = k + 1
            if self.plugin_fault_at is not None and k * self.dt >= (
                self.plugin_fault_at + PLUGIN_FAULT_STOP
            ):
                break

    def start(self) -> int:
        """Reset, then run the first :data:`WARM_UP_TICKS` ticks (where a fresh install compiles
        the kernels, said by :func:`compile_notice`); returns how many ran. The real-time factor
        counts the ticks after them."""
        warm = min(WARM_UP_TICKS, self.n_ticks)
        with compile_notice():
            for k in range(warm):
                if not self.tick(k):
                    warm = k
                    break
        self.ticks_run = self._timed_from = warm
        return warm

    def _reset(self, world: Sensing) -> None:
        """At tick 0, from its reading of the world: the safety layers, the FSM, the plugins."""
        for arm in self.arms:
            arm.safety.reset(world.arms[arm.name].q)
            arm.tau = arm.safety.tau_previous
            arm.checked[:] = arm.tau, arm.safety.gravity_previous
        self.fsm.start(0.0, world.saw_position, world.saw_rotation)
        for arm in self.arms:
            if arm.setup_fault is not None:
                self._plugin_fault(0.0, str(arm.setup_fault))
                continue
            q, dq = world.arms[arm.name].q, world.arms[arm.name].dq
            stage = "stiffness source"
            try:
                arm.source.reset()
                stage = "controller"
                arm.controller.reset(RobotState(q, dq, 0.0))
            except Exception as exc:  # a plugin's failure is a fault
                self._plugin_fault(0.0, str(arm.fault(stage, exc)))

    def tick(self, k: int) -> bool:
        """One control period: the method, step by step — one read of the world, one write.
        False: the world stopped (a real arm faulted, or a fault stopped them), no more ticks."""
        t = k * self.dt
        logged = k % self.log_every == 0
        try:
            world = self.world.sense(detail=logged)
        except RobotFault as exc:
            self._set_fault(str(exc), "robot")
            return False
        if k == 0:
            self._reset(world)
        row = self.log.next_row() if logged else None
        reference = self.fsm.step(t, self.held_saw, world.normal_force, world.cut_depth)
        if reference.phase is Phase.SAW:
            self.strokes_done = max(self.strokes_done, reference.stroke)
        worst_error = 0.0
        held = np.zeros(3)  # check_arm adds each hand's x − handle offset
        torques = {}
        for arm in self.arms:
            sensed = world.arms[arm.name]
            q_true = q = sensed.q
            dq = sensed.dq
            if self.sensor_noise:
                q, dq = self._sensed(q, dq)
            x = arm.model.end_effector_position(q)
            if self.each_hand and arm.start_offset is None and reference.phase is Phase.SAW:
                self._start_from_hand(arm, reference, x)
            hand = reference.hand(*arm.handle, arm.offset)
            tau, dropped = self._control(arm, t, q, dq, x, hand)
            torques[arm.name] = arm.tau = tau
            x_true = x
            if self.noisy_sensing:  # the error the framework judges is the true one
                x_true = arm.model.end_effector_position(q_true)
            # the framework's own check of what reached the arm (also on a dropped tick): the
            # violation counts, held += x − handle offset, the true TCP's tracking error [m]
            error = check_arm(
                self.violations,
                tau,
                arm.checked,
                arm.safety.gravity_previous,
                q_true,
                arm.limits,
                self.rate_step,
                hand.position,
                x_true,
                x,
                arm.handle_offset,
                held,
            )
            worst_error = max(worst_error, error)
            if row is not None:
                self._log_arm(row, arm, sensed, x_true, hand, dropped, world)
        held /= len(self.arms)
        self.held_saw = held
        self._check(t, world.saw_position, world.tilt_deg, worst_error)
        if self.fault is not None and self.world.stop_on_fault:
            self.world.stop(self.fault)
            stopped = True
        else:
            try:
                pushes = [f for t0, t1, f in self.impulses if t0 <= t < t1] if self.impulses else []
                self.world.apply(torques, pushes)
                stopped = False
            except RobotFault as exc:
                self._set_fault(str(exc), "robot")
                stopped = True
        if row is not None:
            self._log_world(row, t, reference, world)
        return not stopped

    # -- the steps ----------------------------------------------------------------------------
    def _start_from_hand(self, arm: _Arm, reference: SawReference, x: np.ndarray) -> None:
        """The paper's planner: each robot's strokes start from its own measured TCP (plus its
        goal error), not from its share of the saw's level reference."""
        shared = reference.hand(*arm.handle).position
        arm.start_offset = x - shared
        arm.offset = arm.start_offset + (0.0 if arm.goal_offset is None else arm.goal_offset)

    def _sensed(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q, q̇) as the controller measures them: the true ones plus the configured noise
        (``sensor_noise``)."""
        dist = self.config.disturbances
        if dist.joint_position_noise:
            q = q + self.rng.normal(scale=dist.joint_position_noise, size=7)
        if dist.joint_velocity_noise:
            dq = dq + self.rng.normal(scale=dist.joint_velocity_noise, size=7)
        return q, dq

    def _control(self, arm: _Arm, t, q, dq, x, hand: CartesianReference):
        """Stiffness → controller → safety layer: (τ to apply, True when the tick was dropped)."""
        p_drop = self.p_drop
        if p_drop and self.rng.random() < p_drop:
            return arm.tau, True  # the command did not arrive: the arm keeps the last one
        if arm.safety.safe_stop:
            return arm.safety.filter(None, q, dq)[0], False
        stage, command = "stiffness source", None
        try:
            stiffness, nonfinite = arm.safety.stiffness(arm.source.stiffness(x, t))
            arm.stiffness_commanded = stiffness
            if nonfinite:
                raise PluginFault(
                    f"robot {arm.name}: stiffness source plugin {arm.source_name!r} "
                    f"returned a non-finite or non-3×3 stiffness"
                )
            stage = "controller"
            command = _as_torque(arm.controller.compute(RobotState(q, dq, t), hand, stiffness), arm)
            arm.diagnostics = arm.controller.diagnostics() or _NO_DIAGNOSTICS
        except Exception as exc:  # a plugin's failure is a fault, not a crash
            fault = exc if isinstance(exc, PluginFault) else arm.fault(stage, exc)
            self._plugin_fault(t, str(fault))
            command = None  # the safety layer holds the arm
        tau, nonfinite = arm.safety.filter(command, q, dq)  # once per tick: it rate-limits
        if nonfinite:
            self._plugin_fault(
                t,
                f"robot {arm.name}: controller plugin "
                f"{arm.controller_name!r} returned a non-finite torque",
            )
        elif command is not None:
            diag = arm.diagnostics
            if diag.qp_infeasible or arm.infeasible_run or (self.check_tank and diag.tank_empty):
                self._controller_checks(arm)
        return tau, False

    def _controller_checks(self, arm: _Arm) -> None:
        diag, safety = arm.diagnostics, self.config.safety
        if diag.qp_infeasible:
            self.infeasible_ticks += 1
            arm.infeasible_run += 1
            if arm.infeasible_run >= safety.max_qp_infeasible_ticks:
                self._set_fault(
                    f"robot {arm.name}: QP infeasible for {arm.infeasible_run} ticks", "controller"
                )
        else:
            arm.infeasible_run = 0
        if safety.stop_on_empty_tank and diag.tank_empty:
            self._set_fault(
                f"robot {arm.name}: energy tank empty ({diag.tank_level:.3g} J)", "controller"
            )

    def _check(self, t: float, saw_position: np.ndarray, tilt: float, worst_error: float) -> None:
        safety = self.config.safety
        if not math.isfinite(saw_position @ saw_position):  # NaN and inf propagate
            self._set_fault("simulation diverged (non-finite saw pose)", "instability")
        elif tilt > safety.max_tilt_deg:
            self._set_fault(f"saw tilt {tilt:.1f} deg > {safety.max_tilt_deg} deg", "instability")
        elif worst_error > safety.max_tracking_error:
            self._set_fault(
                f"tracking error {worst_error:.3f} m > {safety.max_tracking_error} m", "instability"
            )
        if self.fault is None and self.fsm.phase is Phase.SAFE_STOP:
            self._set_fault(self.fsm.transitions[-1].reason, "task")  # the FSM's (engage timeout)
        if self.fault is not None:
            self.fsm.fault(t, self.fault, self.held_saw)

    def _set_fault(self, reason: str, kind: str) -> None:
        """Record the episode's first fault; ``kind`` is one of :data:`FAULT_KINDS`."""
        if self.fault is None:
            self.fault, self.fault_kind = reason, kind

    def _plugin_fault(self, t: float, reason: str) -> None:
        self._set_fault(reason, "plugin")
        if self.plugin_fault_at is None:
            self.plugin_fault_at = t
        if self.fsm.phase is not None:
            self.fsm.fault(t, reason, self.held_saw)
        for arm in self.arms:
            arm.safety.safe_stop = True

    # -- logging and results ------------------------------------------------------------------
    def _log_arm(
        self,
        row: int,
        arm: _Arm,
        sensed: ArmSensing,
        x: np.ndarray,
        hand: CartesianReference,
        dropped: bool,
        world: Sensing,
    ) -> None:
        """One log row of ``arm``: what the world measured and the framework commanded, and
        beside it what the controller reports (its last diagnostics, also on a dropped tick;
        NaN where it reports nothing)."""
        diag = arm.diagnostics
        write_robot_row(
            arm.table,
            row,
            sensed.q,
            sensed.dq,
            x,
            hand.position,
            hand.wrench,
            arm.tau,
            sensed.grasp_wrench,
            sensed.tcp_position,
            world.saw_rotation @ arm.handle[0] + world.saw_position,
            arm.stiffness_commanded,
            _NAN_3X3 if diag.stiffness_applied is None else diag.stiffness_applied,
            _NAN_3 if diag.reactive_force is None else diag.reactive_force,
            math.nan if diag.tank_level is None else diag.tank_level,
            math.nan if diag.qp_solved is None else diag.qp_solved,
            dropped,
            arm.safety.safe_stop,
        )

    def _log_world(self, row: int, t: float, reference: SawReference, world: Sensing) -> None:
        """The row's common columns: time, FSM state, saw and wood (the cut after the step)."""
        columns = self.log.common
        columns["t"][row] = t
        columns["phase"][row] = PHASE_INDEX[reference.phase]
        columns["stroke"][row] = reference.stroke
        columns["direction"][row] = reference.direction
        columns["saw_position"][row] = world.saw_position
        columns["saw_rotation"][row] = world.saw_rotation
        columns["tilt_deg"][row] = world.tilt_deg
        columns["normal_force"][row] = world.normal_force
        columns["friction_force"][row] = world.friction_force
        columns["cut_depth"][row] = self.world.cut_depth

    def _results(self, wall: float) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        arrays = self.log.arrays()
        add_measured_forces(arrays, {arm.name: arm.model for arm in self.arms})
        retracted = any(tr.target is Phase.RETRACT for tr in self.fsm.transitions)
        strokes = self.strokes_done + 1 if retracted else self.strokes_done
        completed = self.fault is None and self.fsm.phase is Phase.DONE
        if self.fault is None and not completed:
            self._set_fault(
                f"episode ended in phase {self.fsm.phase.value} after {strokes} of "
                f"{self.config.task.strokes} strokes (duration too short)",
                "task",
            )
        simulated = self.ticks_run * self.dt
        timed = (self.ticks_run - self._timed_from) * self.dt
        safety = {"robots": {a.name: a.safety.counts.as_dict() for a in self.arms}}
        for key in self.arms[0].safety.counts.as_dict():
            safety[key] = sum(a.safety.counts.as_dict()[key] for a in self.arms)
        transitions = [
            {
                "t": round(tr.t, 4),
                "from": tr.source.value,
                "to": tr.target.value,
                "reason": tr.reason,
            }
            for tr in self.fsm.transitions
        ]
        metrics = compute_metrics(
            arrays,
            stable=self.fault_kind != "instability",
            strokes_done=strokes,
            real_time_factor=timed / wall if wall > 0 else math.inf,
            torque_limit_violations=int(self.violations[0]),
            torque_rate_violations=int(self.violations[1]),
            qp_infeasible_ticks=self.infeasible_ticks,
            extra={
                "completed": completed,
                "plugins": {
                    "controller": self.config.controller.plugin,
                    "stiffness": {a.name: a.source_name for a in self.arms},
                },
                "joint_limit_violations": int(self.violations[2]),
                "fault": self.fault,
                "fault_kind": self.fault_kind,
                "safety": safety,
                **self.world.summary(),
                "goal_offsets": {n: o.tolist() for n, o in self.scene.goal_offsets.items()},
                "final_phase": self.fsm.phase.value,
                "transitions": transitions,
                "simulated_time_s": simulated,
                "wall_time_s": wall,
            },
        )
        return arrays, metrics


def simulate(loaded: LoadedConfig, progress: bool = False) -> tuple[dict[str, np.ndarray], dict]:
    """Run one episode; return (log arrays, metrics)."""
    with compile_notice():
        episode = Episode(loaded)
    try:
        return episode.run(progress)
    finally:
        episode.close()


def run_episode(loaded: LoadedConfig, run_dir: Path, progress: bool = True) -> dict[str, Any]:
    """The runner's backend: simulate, write ``log.npz`` and the figures, return the metrics."""
    from sim.figures import draw_episode_figures

    arrays, metrics = simulate(loaded, progress=progress)
    np.savez_compressed(run_dir / "log.npz", **arrays)
    if loaded.config.outputs.figures:
        draw_episode_figures(arrays, run_dir / "figures", title=loaded.config.name)
    return metrics
