r"""Linear stability of the two-arm sawing system along the sawing axis (python-control).

Three bodies on the y axis: hand A (apparent mass :math:`m_A = Λ_{yy,A}`), the saw (mass
:math:`m_s`) and hand B. Each hand's impedance pulls it toward its reference,
:math:`k_i (y_{d} - y_i) - d_i \dot y_i`; each grasp couples hand and saw through a stiff
spring–damper (:math:`k_g, d_g`); the blade's Coulomb friction is linearised as a viscous
drag :math:`c_f` [N·s/m] on the saw. State :math:`[y_A, y_s, y_B, \dot y_A, \dot y_s, \dot y_B]`,
input :math:`y_d`, outputs the three positions. The continuous model is the physics; the
*discrete* model adds what a 1 kHz torque loop really does — zero-order hold and a one-tick
computation delay — and is what decides stability at high stiffness.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np


@dataclass(frozen=True)
class SawAxisModel:
    """Parameters of the linearisation (SI units)."""

    mass_a: float  # Λ_yy of arm A [kg]
    mass_b: float  # Λ_yy of arm B [kg]
    stiffness_a: float  # K_yy of A [N/m]
    stiffness_b: float  # K_yy of B [N/m]
    damping_a: float  # D_yy of A [N·s/m]
    damping_b: float  # D_yy of B [N·s/m]
    saw_mass: float = 0.8  # [kg]
    friction_viscous: float = 5.0  # linearised blade friction [N·s/m]
    grasp_stiffness: float = 5e4  # [N/m]
    grasp_damping: float = 200.0  # [N·s/m]

    def state_space(self) -> control.StateSpace:
        """Continuous-time model, input y_d (both hands share the saw's reference)."""
        ma, mb, ms = self.mass_a, self.mass_b, self.saw_mass
        kg, dg = self.grasp_stiffness, self.grasp_damping
        ka, kb, da, db = self.stiffness_a, self.stiffness_b, self.damping_a, self.damping_b
        k = np.array([[ka + kg, -kg, 0.0], [-kg, 2 * kg, -kg], [0.0, -kg, kb + kg]])
        d = np.array(
            [[da + dg, -dg, 0.0], [-dg, 2 * dg + self.friction_viscous, -dg], [0.0, -dg, db + dg]]
        )
        m_inv = np.diag([1.0 / ma, 1.0 / ms, 1.0 / mb])
        a = np.block([[np.zeros((3, 3)), np.eye(3)], [-m_inv @ k, -m_inv @ d]])
        b = np.concatenate([np.zeros(3), m_inv @ np.array([ka, 0.0, kb])])[:, None]
        c = np.hstack([np.eye(3), np.zeros((3, 3))])
        return control.ss(a, b, c, np.zeros((3, 1)))


@dataclass(frozen=True)
class StabilityReport:
    """Poles and damping of one operating point.

    Attributes:
        poles: Continuous-time poles [rad/s] (complex).
        damping_ratios: ζ of each continuous pole [-].
        discrete_poles: Poles of the sampled loop with a one-tick delay (z-plane).
        stable: All continuous poles in the open left half-plane and all discrete poles inside
            the unit circle.
    """

    poles: np.ndarray
    damping_ratios: np.ndarray
    discrete_poles: np.ndarray
    stable: bool

    @property
    def min_damping_ratio(self) -> float:
        return float(np.min(self.damping_ratios))

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(self.discrete_poles)))


def _sampled_with_delay(model: SawAxisModel, dt: float) -> np.ndarray:
    """z-plane poles of the impedance loop sampled at ``dt`` with one tick of delay.

    The plant (bodies + grasps + friction) is discretised with ZOH on the hand forces; the
    impedance force of tick k is computed from the state at k and applied during tick k+1.
    """
    ma, mb, ms = model.mass_a, model.mass_b, model.saw_mass
    kg, dg = model.grasp_stiffness, model.grasp_damping
    k = np.array([[kg, -kg, 0.0], [-kg, 2 * kg, -kg], [0.0, -kg, kg]])
    d = np.array([[dg, -dg, 0.0], [-dg, 2 * dg + model.friction_viscous, -dg], [0.0, -dg, dg]])
    m_inv = np.diag([1.0 / ma, 1.0 / ms, 1.0 / mb])
    a = np.block([[np.zeros((3, 3)), np.eye(3)], [-m_inv @ k, -m_inv @ d]])
    b = np.vstack([np.zeros((3, 2)), m_inv @ np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])])
    plant = control.c2d(control.ss(a, b, np.eye(6), np.zeros((6, 2))), dt, method="zoh")
    ad, bd = plant.A, plant.B
    gain = np.zeros((2, 6))  # u = −G x (impedance forces on the hands)
    gain[0, 0], gain[0, 3] = model.stiffness_a, model.damping_a
    gain[1, 2], gain[1, 5] = model.stiffness_b, model.damping_b
    # augmented state [x_k, u_{k-1}]:  x_{k+1} = A x + B u_{k-1},  u_k = −G x_k
    closed = np.block([[ad, bd], [-gain, np.zeros((2, 2))]])
    return np.linalg.eigvals(closed)


def analyse(model: SawAxisModel, dt: float = 1e-3) -> StabilityReport:
    """Poles, damping ratios and stability of ``model`` (continuous and sampled at ``dt``)."""
    sys = model.state_space()
    poles = control.poles(sys)
    _, zeta, _ = control.damp(sys, doprint=False)
    discrete = _sampled_with_delay(model, dt)
    stable = bool(np.all(poles.real < 0.0) and np.all(np.abs(discrete) < 1.0))
    return StabilityReport(poles, np.asarray(zeta), discrete, stable)


def critical_damping(stiffness: float, mass: float, zeta: float = 1.0) -> float:
    """d = 2ζ√(k m) [N·s/m], the scalar case of the controller's damping design."""
    return 2.0 * zeta * np.sqrt(max(stiffness, 0.0) * mass)
