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
import pinocchio as pin
import pydantic
from pydantic import Field, NonNegativeFloat, PositiveFloat

from controllers.arm_dynamics import compute_arm_dynamics, pinocchio_pass
from controllers.energy_tank import EnergyTank
from controllers.impedance_law import ImpedanceOutput
from controllers.impedance_tick import TickBuffers, TickSettings, impedance_tick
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
        ).record()
        self._joints = np.zeros((5, 7))
        self._joints[1:] = robot.tau_max, robot.q_min, robot.q_max, robot.dq_max
        self._buffers = buffers = TickBuffers()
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
        self.tau_previous = np.zeros(7)
        self.gravity_previous = np.zeros(7)  # g(q) of the last tick [N·m]
        self._gravity = np.zeros(7)
        self._gravity_data = robot.model.createData()
        self.tank: EnergyTank | None = None
        self.last: ImpedanceTickRecord | None = None
        self._reactive_force = buffers.view("reactive_force")

    def reset(self, state: RobotState) -> None:
        p = self.params
        q = np.array(state.q, dtype=float)
        self._joints[0] = q if p.posture == "initial" else np.array(p.posture)
        dyn = compute_arm_dynamics(self.robot, state.q, state.dq)
        self.tau_previous = np.clip(dyn.gravity, -self.robot.tau_max, self.robot.tau_max)
        self.gravity_previous = dyn.gravity.copy()
        self._buffers.reset()
        tank = p.energy_tank
        self.tank = (
            EnergyTank(tank.initial, tank.floor, tank.ceiling, tank.dissipation_fraction)
            if tank.enabled
            else None
        )
        self.last = None

    @property
    def posture(self) -> np.ndarray:
        """Null-space posture target q_ns [rad] (7,)."""
        return self._joints[0]

    def _tick(self, state: RobotState, reference: CartesianReference, stiffness: np.ndarray):
        """Pinocchio's pass, then the compiled tick: (law, K, K applied, QP problem, n, q̇).

        The law's and the problem's arrays are views into this controller's buffers, valid
        until the next tick.
        """
        buffers, data = self._buffers, self.robot.data
        q = _floats(state.q)
        dq = _floats(state.dq)
        J, oMf = pinocchio_pass(self.robot, q, dq)
        # the rate limit is on the robot's command τ − g(q) (libfranka's convention)
        self._gravity[:] = pin.computeGeneralizedGravity(self.robot.model, self._gravity_data, q)
        rate_reference = self.tau_previous + (self._gravity - self.gravity_previous)
        tank = buffers.tank
        if self.tank is not None:
            t = self.tank
            tank[:] = 1.0, t.level, t.floor, t.ceiling, t.dissipation_fraction
        stiffness = _floats(stiffness)
        feasible = impedance_tick(
            data.M,
            J,
            data.nle,
            q,
            dq,
            oMf.homogeneous,
            _floats(reference.position),
            _floats(reference.rotation),
            _floats(reference.linear_velocity),
            _floats(reference.angular_velocity),
            _floats(reference.wrench),
            stiffness,
            rate_reference,
            self._settings,
            self._joints,
            tank,
            buffers.damping,
            buffers.stiffness_previous,
            buffers.clock,
            buffers.out,
        )
        if self.tank is not None:
            self.tank.level = float(tank[1])
        problem = TorqueQP(*self._qp_views, feasible)
        return self._law, stiffness, buffers.stiffness_previous, problem, data.nle, dq

    def _finish(self, tau, law, stiffness, applied, qp) -> np.ndarray:
        tank_level = self.tank.level if self.tank is not None else math.nan
        self.last = ImpedanceTickRecord(law, stiffness, applied, tank_level, tau, qp)
        self.tau_previous = tau
        self.gravity_previous = self._gravity.copy()
        return tau

    def damping_ratio(self) -> float:
        """ζ of the damping design (:func:`~controllers.impedance_law.damping_matrix`)."""
        return float(self.params.damping_ratio)

    def diagnostics(self) -> ControllerDiagnostics | None:
        last = self.last
        if last is None:
            return None
        return ControllerDiagnostics(
            reactive_force=self._reactive_force,
            stiffness_applied=last.stiffness_applied,
            tank_level=None if self.tank is None else last.tank_level,
            qp_solved=last.qp is not None and last.qp.status == "solved",
            qp_infeasible=last.infeasible,
            tank_empty=None if self.tank is None else self.tank.level <= self.tank.floor,
        )


def _floats(a) -> np.ndarray:
    """``a`` as a float64 array (no copy when it is one): the compiled kernel's argument type."""
    return a if type(a) is np.ndarray and a.dtype == np.float64 else np.asarray(a, dtype=float)


class CartesianImpedanceController(_ImpedanceBase):
    """The impedance law with per-joint torque and torque-rate saturation."""

    Params = ImpedanceParams

    def compute(self, state, reference, stiffness):
        law, stiffness, applied, problem, _, _ = self._tick(state, reference, stiffness)
        tau = np.minimum(np.maximum(law.tau, problem.lb), problem.ub)
        return self._finish(tau, law, stiffness, applied, None)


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
        super().__init__(params, robot, dt)
        self.solver = TorqueQPSolver(fallback_damping=params.fallback_damping)

    def reset(self, state: RobotState) -> None:
        super().reset(state)
        self.solver.reset()

    def compute(self, state, reference, stiffness):
        law, stiffness, applied, problem, nle, dq = self._tick(state, reference, stiffness)
        solution = self.solver.solve(problem, nle, dq)
        return self._finish(solution.tau, law, stiffness, applied, solution)
