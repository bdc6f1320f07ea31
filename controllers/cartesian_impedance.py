"""The two registered controllers: ``impedance`` (the law, saturated) and ``qp-impedance``.

Both evaluate :func:`controllers.impedance_law.impedance_torque`; they differ in how they keep
the Panda's limits. ``impedance`` clips the torque to the torque limits and the torque-rate
limit (simple, per joint, may distort the Cartesian behaviour when it bites).
``qp-impedance`` solves :mod:`controllers.torque_qp` for the torque closest to the law's in the
M⁻¹ metric that also respects the joint position and velocity limits. Both may route the
commanded stiffness through an energy tank (:mod:`controllers.energy_tank`).
"""

from __future__ import annotations

import math
from typing import Literal, NamedTuple

import numpy as np
import pydantic
from numba import njit
from pydantic import Field, NonNegativeFloat, PositiveFloat

from controllers.arm_dynamics import ArmDynamics, compute_arm_dynamics
from controllers.base import CartesianReference, Controller, RobotState
from controllers.energy_tank import EnergyTank
from controllers.impedance_law import (
    Damping,
    ImpedanceGains,
    ImpedanceOutput,
    damping_design,
    impedance_torque,
)
from controllers.joint_limits import joint_acceleration_bounds
from controllers.robot_model import PANDA_TORQUE_RATE_LIMIT, PandaModel
from controllers.torque_qp import QPSolution, TorqueQPSolver, build_torque_qp, torque_box
from framework.registry import CONTROLLERS


class EnergyTankParams(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid", frozen=True)

    enabled: bool = False
    initial: NonNegativeFloat = 0.5  # [J]
    floor: NonNegativeFloat = 0.01  # [J]
    ceiling: PositiveFloat = 1.0  # [J]
    dissipation_fraction: float = Field(1.0, ge=0.0, le=1.0)


class ImpedanceParams(pydantic.BaseModel):
    """Gains of the Cartesian impedance law (SI units)."""

    model_config = pydantic.ConfigDict(extra="forbid", frozen=True)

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

    def gains(self) -> ImpedanceGains:
        return ImpedanceGains(
            damping_ratio=self.damping_ratio,
            rotational_stiffness=self.rotational_stiffness,
            nullspace_stiffness=self.nullspace_stiffness,
            nullspace_damping_ratio=self.nullspace_damping_ratio,
        )


class QPImpedanceParams(ImpedanceParams):
    limit_horizon: PositiveFloat = 0.02  # [s] look-ahead of the joint limit bounds
    braking_acceleration: PositiveFloat = 10.0  # [rad/s²] assumed available to stop a joint
    limit_margin: NonNegativeFloat = 0.02  # [rad] kept clear of each position limit
    fallback_damping: NonNegativeFloat = 5.0  # [N·m·s/rad] used when the QP is infeasible
    task_priority: NonNegativeFloat = 0.0  # [-] soft priority of the Cartesian task (0 = off)


class ControllerDiagnostics(NamedTuple):
    """What the last :meth:`compute` did, for logs and fault detection.

    Attributes:
        law: The impedance law's output (errors, wrench, damping, unconstrained torque).
        stiffness_commanded: K requested by the stiffness source [N/m] (3, 3).
        stiffness_applied: K actually used (after the energy tank) [N/m] (3, 3).
        tank_level: Energy tank level [J] (NaN when no tank).
        tau: The torque returned [N·m] (7,).
        qp: The QP solution (``qp-impedance`` only).
        dynamics: The arm dynamics the tick used.
    """

    law: ImpedanceOutput
    stiffness_commanded: np.ndarray
    stiffness_applied: np.ndarray
    tank_level: float
    tau: np.ndarray
    qp: QPSolution | None
    dynamics: ArmDynamics

    @property
    def saturated(self) -> bool:
        """True when the limits changed the law's torque."""
        return bool((self.tau != self.law.tau).any())

    @property
    def infeasible(self) -> bool:
        return self.qp is not None and self.qp.infeasible


class _ImpedanceBase(Controller):
    """Shared state handling: posture target, previous torque, energy tank."""

    params: ImpedanceParams

    def __init__(self, params: ImpedanceParams, robot: PandaModel, dt: float):
        super().__init__(params, robot, dt)
        self._gains = params.gains()
        self.posture = np.zeros(7)
        self.tau_previous = np.zeros(7)
        self.stiffness_previous: np.ndarray | None = None
        self.tank: EnergyTank | None = None
        self.last: ControllerDiagnostics | None = None
        self._damping: Damping | None = None
        self._damping_k = np.zeros((3, 3))
        self._damping_age = np.inf

    def reset(self, state: RobotState) -> None:
        p = self.params
        self.posture = (
            np.array(state.q, dtype=float) if p.posture == "initial" else np.array(p.posture)
        )
        dyn = compute_arm_dynamics(self.robot, state.q, state.dq)
        self.tau_previous = np.clip(dyn.gravity, -self.robot.tau_max, self.robot.tau_max)
        self.stiffness_previous = None
        self._damping, self._damping_age = None, np.inf
        tank = p.energy_tank
        self.tank = (
            EnergyTank(tank.initial, tank.floor, tank.ceiling, tank.dissipation_fraction)
            if tank.enabled
            else None
        )
        self.last = None

    def _damping_for(self, dyn: ArmDynamics, stiffness: np.ndarray) -> Damping:
        p = self.params
        self._damping_age += self.dt
        if (
            self._damping is None
            or self._damping_age >= p.damping_refresh_period
            or _moved(stiffness, self._damping_k, p.damping_refresh_tolerance)
        ):
            self._damping = damping_design(dyn, stiffness, self._gains)
            self._damping_k = stiffness.copy()
            self._damping_age = 0.0
        return self._damping

    def _law(
        self, state: RobotState, reference: CartesianReference, stiffness: np.ndarray
    ) -> tuple[ArmDynamics, ImpedanceOutput, np.ndarray, np.ndarray]:
        dyn = compute_arm_dynamics(self.robot, state.q, state.dq)
        stiffness = applied = np.asarray(stiffness, dtype=float)
        if self.tank is not None and self.stiffness_previous is not None:
            e = reference.position - dyn.position
            ev = reference.linear_velocity - dyn.twist[:3]
            applied, _ = self.tank.admit(self.stiffness_previous, applied, e, ev,
                                         self._damping.translational, self.dt)  # fmt: skip
        law = impedance_torque(dyn, reference, applied, self._gains, self.posture,
                               self._damping_for(dyn, applied))  # fmt: skip
        self.stiffness_previous = applied
        return dyn, law, stiffness, applied

    def _finish(self, tau, law, stiffness, applied, qp, dyn) -> np.ndarray:
        tank_level = self.tank.level if self.tank is not None else math.nan
        self.last = ControllerDiagnostics(law, stiffness, applied, tank_level, tau, qp, dyn)
        self.tau_previous = tau
        return tau


@njit(cache=True)
def _moved(stiffness: np.ndarray, reference: np.ndarray, tolerance: float) -> bool:
    """max|K − K_ref| > tolerance · max(max|K_ref|, 1e-9): K has moved since the damping design."""
    return np.abs(stiffness - reference).max() > tolerance * max(np.abs(reference).max(), 1e-9)


@CONTROLLERS.register("impedance")
class CartesianImpedanceController(_ImpedanceBase):
    """The impedance law with per-joint torque and torque-rate saturation."""

    Params = ImpedanceParams

    def compute(self, state, reference, stiffness):
        dyn, law, stiffness, applied = self._law(state, reference, stiffness)
        lb, ub = torque_box(self.robot.tau_max, self.tau_previous, self.params.torque_rate_limit,
                            self.dt)  # fmt: skip
        tau = np.minimum(np.maximum(law.tau, lb), ub)
        return self._finish(tau, law, stiffness, applied, None, dyn)


@CONTROLLERS.register("qp-impedance")
class QPImpedanceController(_ImpedanceBase):
    """The impedance law projected onto the torque, torque-rate and joint limits by a QP."""

    Params = QPImpedanceParams
    params: QPImpedanceParams

    def __init__(self, params: QPImpedanceParams, robot: PandaModel, dt: float):
        super().__init__(params, robot, dt)
        self.solver = TorqueQPSolver(fallback_damping=params.fallback_damping)

    def reset(self, state: RobotState) -> None:
        super().reset(state)
        self.solver.reset()

    def compute(self, state, reference, stiffness):
        p = self.params
        dyn, law, stiffness, applied = self._law(state, reference, stiffness)
        box = torque_box(self.robot.tau_max, self.tau_previous, p.torque_rate_limit, self.dt)
        accel = joint_acceleration_bounds(
            dyn.q, dyn.dq, self.robot.q_min, self.robot.q_max, self.robot.dq_max,
            p.limit_horizon, p.braking_acceleration, p.limit_margin,
        )  # fmt: skip
        problem = build_torque_qp(dyn, law.tau, box, accel, p.task_priority)
        solution = self.solver.solve(problem, dyn)
        return self._finish(solution.tau, law, stiffness, applied, solution, dyn)
