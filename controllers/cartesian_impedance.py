"""The two registered controllers: ``impedance`` (the law, saturated) and ``qp-impedance``.

Both evaluate the law of :mod:`controllers.impedance_law` (one compiled tick,
:mod:`controllers.impedance_tick`); they differ in how they keep the Panda's limits. ``impedance`` clips the torque to the torque limits and the torque-rate
limit (simple, per joint, may distort the Cartesian behaviour when it bites). The torque rate
is limited on the command a Franka receives, τ − g(q) (libfranka adds gravity itself):
τ ∈ τ_prev + (g(q) − g(q_prev)) ± τ̇_max Δt.
``qp-impedance`` solves :mod:`controllers.torque_qp` for the torque closest to the law's in the
M⁻¹ metric that also respects the joint position and velocity limits. Both may route the
commanded stiffness through an energy tank (:mod:`controllers.energy_tank`).
"""

from __future__ import annotations

import math
from typing import Literal, NamedTuple

import numpy as np
import pydantic
from pydantic import Field, NonNegativeFloat, PositiveFloat

from controllers.arm_dynamics import PassViews, compute_arm_dynamics, pinocchio_pass
from controllers.energy_tank import EnergyTank
from controllers.impedance_law import ImpedanceOutput, float_arrays
from controllers.impedance_tick import (
    CALLER_SOLVES,
    FALLBACK,
    LIMITED,
    SATURATE,
    SOLVE,
    SOLVED,
    UNCONSTRAINED,
    TickBuffers,
    TickSettings,
    impedance_tick,
)
from controllers.robot_model import PANDA_TORQUE_RATE_LIMIT, PandaModel
from controllers.torque_qp import QPSolution, TorqueQP, TorqueQPSolver
from framework.core.controller import (
    CartesianReference,
    Controller,
    ControllerDiagnostics,
    RobotState,
)


class EnergyTankParams(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    enabled: bool = False
    initial: NonNegativeFloat = 0.5  # [J]
    floor: NonNegativeFloat = 0.01  # [J]
    ceiling: PositiveFloat = 1.0  # [J]
    dissipation_fraction: float = Field(1.0, ge=0.0, le=1.0)


class ImpedanceParams(pydantic.BaseModel):
    """Gains of the Cartesian impedance law (SI units)."""

    model_config = pydantic.ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    damping_ratio: PositiveFloat = 1.0  # ζ [-]
    rotational_stiffness: NonNegativeFloat = 30.0  # [N·m/rad]
    nullspace_stiffness: NonNegativeFloat = 5.0  # [N·m/rad]
    nullspace_damping_ratio: NonNegativeFloat = 1.0  # [-]
    posture: Literal["initial"] | tuple[float, float, float, float, float, float, float] = (
        "initial"  # null-space target: the episode's initial q, or 7 joint angles [rad]
    )
    torque_rate_limit: PositiveFloat = PANDA_TORQUE_RATE_LIMIT  # [N·m/s], Panda: 1000
    # The damping design (two 3×3 eigendecompositions) is redone whenever an entry of K moves by
    # more than damping_refresh_tolerance × max|K| and at least every damping_refresh_period;
    # Λ(q) changes on the time scale of the motion, far slower than this.
    damping_refresh_period: NonNegativeFloat = 0.01  # [s]; 0 = every tick
    damping_refresh_tolerance: NonNegativeFloat = 0.01  # [-]
    energy_tank: EnergyTankParams = EnergyTankParams()


class QPImpedanceParams(ImpedanceParams):
    limit_horizon: PositiveFloat = 0.02  # [s] look-ahead of the joint limit bounds
    braking_acceleration: PositiveFloat = 10.0  # [rad/s²] assumed available to stop a joint
    limit_margin: NonNegativeFloat = 0.02  # [rad] kept clear of each position limit
    fallback_damping: NonNegativeFloat = 5.0  # [N·m·s/rad] used when the QP is infeasible
    task_priority: NonNegativeFloat = 0.0  # [-] soft priority of the Cartesian task (0 = off)
    # the QP's solver: Goldfarb–Idnani's exact dual active-set method inside the compiled tick
    # (controllers.dual_active_set), or ProxQP (proxsuite) called from Python after it
    solver: Literal["dual-active-set", "proxqp"] = "dual-active-set"


class ImpedanceTickRecord(NamedTuple):
    """What the last :meth:`compute` of a built-in controller did (tests and debugging; the
    framework reads :meth:`~framework.core.controller.Controller.diagnostics`).

    Attributes:
        law: The impedance law's output (errors, wrench, damping, unconstrained torque).
        stiffness_commanded: K requested by the stiffness source [N/m] (3, 3).
        stiffness_applied: K actually used (after the energy tank) [N/m] (3, 3).
        tank_level: Energy tank level [J] (NaN when no tank).
        tau: The torque returned [N·m] (7,).
        qp: The QP solution (``qp-impedance`` only).
    """

    law: ImpedanceOutput
    stiffness_commanded: np.ndarray
    stiffness_applied: np.ndarray
    tank_level: float
    tau: np.ndarray
    qp: QPSolution | None

    @property
    def saturated(self) -> bool:
        """True when the limits changed the law's torque."""
        return bool((self.tau != self.law.tau).any())

    @property
    def infeasible(self) -> bool:
        return self.qp is not None and self.qp.infeasible


class _ImpedanceBase(Controller):
    """Shared state: posture target, previous torque, damping design, energy tank.

    Each tick is one Pinocchio pass and one compiled :func:`~controllers.impedance_tick.impedance_tick`.
    """

    params: ImpedanceParams
    _task_priority = 0.0
    _limit_settings = (0.02, 10.0, 0.02)  # look-ahead, braking, margin (unused by ``impedance``)
    _limits = SATURATE  # how the tick keeps the limits (controllers.impedance_tick)
    _fallback_damping = 0.0

    def __init__(self, params: ImpedanceParams, robot: PandaModel, dt: float):
        super().__init__(params, robot, dt)
        p = params
        horizon, braking, margin = self._limit_settings
        self._settings = TickSettings(
            damping_ratio=float(p.damping_ratio),
            rotational_stiffness=float(p.rotational_stiffness),
            nullspace_stiffness=float(p.nullspace_stiffness),
            nullspace_damping=float(
                2.0 * p.nullspace_damping_ratio * math.sqrt(p.nullspace_stiffness)
            ),
            damping_refresh_period=float(p.damping_refresh_period),
            damping_refresh_tolerance=float(p.damping_refresh_tolerance),
            dt=float(dt),
            torque_rate_limit=float(p.torque_rate_limit),
            limit_horizon=float(horizon),
            braking_acceleration=float(braking),
            limit_margin=float(margin),
            task_priority=float(self._task_priority),
            limits=float(self._limits),
            fallback_damping=float(self._fallback_damping),
        ).record()
        self._buffers = buffers = TickBuffers()
        self._joints = buffers.joints
        self._joints[1:] = robot.tau_max, robot.q_min, robot.q_max, robot.dq_max
        self._law = ImpedanceOutput(
            *(
                buffers.view(name)
                for name in (
                    "tau",
                    "wrench",
                    "position_error",
                    "velocity_error",
                    "orientation_error",
                    "damping",
                )
            )
        )
        self._qp_views = tuple(
            buffers.view(n) for n in ("H", "g", "C", "l", "u", "lb", "ub", "tau")
        )
        self._rate = buffers.rate  # τ_prev, g(q_prev) [N·m] (impedance_tick's ``rate``)
        self.tank: EnergyTank | None = None
        self._reactive_force = buffers.view("reactive_force")
        self._command = buffers.view("command")
        self._views = PassViews.of(robot)  # Pinocchio's results, views into robot.data
        buffers.frame[:] = self._views.frame
        # the last tick: K as given, the torque returned, what the kernel did (SOLVED, …),
        # ProxQP's solution when it solved (``solver: proxqp``)
        self._stiffness = np.zeros((3, 3))
        self._tau: np.ndarray | None = None
        self._status = UNCONSTRAINED
        self._solution: QPSolution | None = None
        #: the diagnostics of a tick without an energy tank or ProxQP's solution, by status:
        #: its arrays are this controller's buffers, its flags the status's (built once each)
        self._diagnostics_of_status: dict[int, ControllerDiagnostics] = {}

    def reset(self, state: RobotState) -> None:
        p = self.params
        q = np.array(state.q, dtype=float)
        self._joints[0] = q if p.posture == "initial" else np.array(p.posture)
        dyn = compute_arm_dynamics(self.robot, state.q, state.dq)
        self._rate[0] = np.clip(dyn.gravity, -self.robot.tau_max, self.robot.tau_max)
        self._rate[1] = dyn.gravity
        self._buffers.reset()
        tank = p.energy_tank
        self.tank = (
            EnergyTank(tank.initial, tank.floor, tank.ceiling, tank.dissipation_fraction)
            if tank.enabled
            else None
        )
        self._tau = self._solution = None

    @property
    def last(self) -> ImpedanceTickRecord | None:
        """What the last :meth:`compute` did (None before the first); its arrays are valid
        until the next tick."""
        if self._tau is None:
            return None
        tank_level = self.tank.level if self.tank is not None else math.nan
        applied = self._buffers.stiffness_previous
        return ImpedanceTickRecord(
            self._law, self._stiffness, applied, tank_level, self._tau, self._qp_solution()
        )

    def _qp_solution(self) -> QPSolution | None:
        return None

    @property
    def tau_previous(self) -> np.ndarray:
        """The last torque returned [N·m] (7,): the torque-rate limit's reference."""
        return self._rate[0]

    @tau_previous.setter
    def tau_previous(self, tau: np.ndarray) -> None:
        self._rate[0] = tau

    @property
    def posture(self) -> np.ndarray:
        """Null-space posture target q_ns [rad] (7,)."""
        return self._joints[0]

    def _tick(self, state: RobotState, reference: CartesianReference, stiffness: np.ndarray):
        """Pinocchio's pass, then the compiled tick; returns (what it did — UNCONSTRAINED,
        SOLVED, FALLBACK or LIMITED —, q̇). Its results are in this controller's buffers
        (views valid until the next tick)."""
        buffers = self._buffers
        q, dq, stiffness, position, rotation, velocity, angular_velocity, wrench = float_arrays(
            state.q,
            state.dq,
            stiffness,
            reference.position,
            reference.rotation,
            reference.linear_velocity,
            reference.angular_velocity,
            reference.wrench,
        )
        pinocchio_pass(self.robot, q, dq)
        views = self._views
        tank = buffers.tank
        if self.tank is not None:
            t = self.tank
            tank[:] = 1.0, t.level, t.floor, t.ceiling, t.dissipation_fraction
        self._stiffness = stiffness
        status = impedance_tick(
            views.M_upper,
            views.J_world,
            views.nle,
            views.gravity,
            views.parent_rotation,
            views.parent_translation,
            q,
            dq,
            position,
            rotation,
            velocity,
            angular_velocity,
            wrench,
            stiffness,
            self._settings,
            buffers.state,
            buffers.out,
        )
        if self.tank is not None:
            self.tank.level = float(tank[1])
        return status, dq

    def _finish(self, tau: np.ndarray, status: int, solution: QPSolution | None) -> np.ndarray:
        """Keep what the tick did; with ProxQP's ``solution`` its torque becomes τ_prev (the
        kernel stores the commands it decides itself)."""
        self._tau, self._status, self._solution = tau, status, solution
        if solution is not None:
            self._rate[0] = tau
        return tau

    def damping_ratio(self) -> float:
        """ζ of the damping design (:func:`~controllers.impedance_law.damping_matrix`)."""
        return float(self.params.damping_ratio)

    def diagnostics(self) -> ControllerDiagnostics | None:
        if self._tau is None:
            return None
        status, solution, tank = self._status, self._solution, self.tank
        if solution is None and tank is None:  # the record depends on the status alone
            record = self._diagnostics_of_status.get(status)
            if record is None:
                record = self._diagnostics_of_status[status] = self._diagnostics(
                    status == SOLVED, status == FALLBACK
                )
            return record
        if solution is not None:  # ProxQP's
            return self._diagnostics(solution.status == "solved", solution.infeasible)
        return self._diagnostics(status == SOLVED, status == FALLBACK)

    def _diagnostics(self, solved: bool, infeasible: bool) -> ControllerDiagnostics:
        tank = self.tank
        return ControllerDiagnostics(  # positional: a NamedTuple's keywords cost 1 µs a tick
            self._reactive_force,  # reactive_force
            self._buffers.stiffness_previous,  # stiffness_applied
            None if tank is None else tank.level,  # tank_level
            solved,  # qp_solved
            infeasible,  # qp_infeasible
            None if tank is None else tank.level <= tank.floor,  # tank_empty
        )


class CartesianImpedanceController(_ImpedanceBase):
    """The impedance law with per-joint torque and torque-rate saturation."""

    Params = ImpedanceParams

    def compute(self, state, reference, stiffness):
        status, _ = self._tick(state, reference, stiffness)
        return self._finish(self._command.copy(), status, None)


class QPImpedanceController(_ImpedanceBase):
    """The impedance law projected onto the torque, torque-rate and joint limits by a QP."""

    Params = QPImpedanceParams
    params: QPImpedanceParams

    def __init__(self, params: QPImpedanceParams, robot: PandaModel, dt: float):
        self._limit_settings = (
            params.limit_horizon,
            params.braking_acceleration,
            params.limit_margin,
        )
        self._task_priority = params.task_priority
        self._limits = SOLVE if params.solver == "dual-active-set" else CALLER_SOLVES
        self._fallback_damping = params.fallback_damping
        super().__init__(params, robot, dt)
        self.solver = TorqueQPSolver(fallback_damping=params.fallback_damping)

    def reset(self, state: RobotState) -> None:
        super().reset(state)
        self.solver.reset()

    def compute(self, state, reference, stiffness):
        status, dq = self._tick(state, reference, stiffness)
        if status != LIMITED:  # τ* met every limit, or the kernel solved the QP
            return self._finish(self._command.copy(), status, None)
        solution = self.solver.solve(TorqueQP(*self._qp_views, False), self._views.nle, dq)
        return self._finish(solution.tau, status, solution)

    def _qp_solution(self) -> QPSolution | None:
        if self._solution is not None:
            return self._solution
        status = self._status
        problem = TorqueQP(*self._qp_views, status == UNCONSTRAINED)
        name = {UNCONSTRAINED: "unconstrained", SOLVED: "solved", FALLBACK: "infeasible"}[status]
        iterations = int(self._buffers.view("qp_iterations")[0])
        return QPSolution(self._tau, name, status == FALLBACK, iterations, problem)
