r"""Energy tank (after Ferraguti et al. 2013) that keeps a variable stiffness passive.

A stiffness change at fixed position error e changes the spring's stored energy by

.. math:: \Delta E = \tfrac12 e^T (K_{new} - K_{old}) e \quad [J],

energy that a real spring would not produce: an *increase* of stiffness injects it. The tank
pays for every increase and is refilled only by energy the damper has dissipated
(:math:`\sigma\, \dot e^T D \dot e\, \Delta t`, σ ≤ 1) and by the energy stiffness *decreases*
give back. When the tank would drop below its floor the change is scaled down,
:math:`K = K_{old} + \beta (K_{new} - K_{old})` with the largest β ∈ [0, 1] that the tank can
pay. Hence the total energy injected by stiffness variation never exceeds the initial tank
level plus what was dissipated: the controlled spring is passive. The level never goes below
the floor (≥ 0) nor above its ceiling.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from controllers.errors import ControllerError


@dataclass
class EnergyTank:
    """Tank state and limits, all in joules.

    Attributes:
        level: Current energy T [J].
        floor: T_min ≥ 0 [J]; below it stiffness increases are blocked.
        ceiling: T_max [J]; energy above it is dropped (bounds what may be injected later).
        dissipation_fraction: σ ∈ [0, 1] of the damping power that refills the tank.
    """

    level: float = 0.5
    floor: float = 0.01
    ceiling: float = 1.0
    dissipation_fraction: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.floor <= self.level <= self.ceiling:
            raise ControllerError(
                f"need 0 <= floor <= level <= ceiling, got {self.floor}, {self.level}, {self.ceiling}"
            )
        if not 0.0 <= self.dissipation_fraction <= 1.0:
            raise ControllerError("dissipation_fraction must be in [0, 1]")

    def admit(
        self,
        k_previous: np.ndarray,
        k_requested: np.ndarray,
        position_error: np.ndarray,
        velocity_error: np.ndarray,
        damping: np.ndarray,
        dt: float,
    ) -> tuple[np.ndarray, float]:
        """Apply one tick: refill from dissipation, then admit as much of the change as paid for.

        Returns:
            (K applied (3, 3) [N/m], β ∈ [0, 1] the admitted fraction of the change).
        """
        applied, self.level, beta = tank_admit(
            self.level,
            self.floor,
            self.ceiling,
            self.dissipation_fraction,
            np.asarray(k_previous, dtype=float),
            np.asarray(k_requested, dtype=float),
            np.asarray(position_error, dtype=float),
            np.asarray(velocity_error, dtype=float),
            np.asarray(damping, dtype=float),
            float(dt),
        )
        return applied, beta


@njit(cache=True)
def tank_admit(level, floor, ceiling, sigma, k_previous, k_requested, e, e_dot, damping, dt):
    """One tick of :meth:`EnergyTank.admit` on plain values (compiled: the controllers call it
    inside their tick): returns (K applied (3, 3) [N/m], new level [J], β [-])."""
    dissipated = (e_dot @ damping @ e_dot) * dt
    level = min(ceiling, level + sigma * max(dissipated, 0.0))
    delta_k = k_requested - k_previous
    delta_e = 0.5 * (e @ delta_k @ e)
    if delta_e <= 0.0:
        return k_requested.copy(), min(ceiling, level - delta_e), 1.0
    available = level - floor
    beta = 1.0 if delta_e <= available else max(0.0, available / delta_e)
    level = max(floor, level - beta * delta_e)
    if beta == 1.0:
        return k_requested.copy(), level, 1.0
    return k_previous + beta * delta_k, level, beta
