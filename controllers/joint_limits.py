r"""Joint position and velocity limits as joint-acceleration bounds, with a look-ahead horizon.

A joint at distance :math:`d` from its (margin-shrunk) position limit can still stop in time if
its speed toward the limit stays below the braking speed :math:`v_b(d) = \sqrt{2 a_b d}`
(:math:`a_b` the braking acceleration). Both limits become a velocity window

.. math:: \underline v = \max(-\dot q_{max}, -v_b(d_{lo})),\qquad
          \overline v = \min(\dot q_{max}, v_b(d_{hi})),

with :math:`v_b` taken with its sign past a limit (so the bound pulls the joint back), and
the acceleration must bring the velocity into that window within the look-ahead horizon h:
:math:`(\underline v - \dot q)/h \le \ddot q \le (\overline v - \dot q)/h`. The distances are
taken at the predicted position :math:`q + \dot q h`, which compensates the lag of reaching the
window over h (without it a joint braking at the bound overshoots by millimetres). The window
shrinks continuously as the limit nears, so the bound never switches on abruptly (no
chattering), and ``lower <= upper`` always holds. Units: rad, rad/s, rad/s², s.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit


class AccelerationBounds(NamedTuple):
    lower: np.ndarray  # q̈_min [rad/s²] (7,)
    upper: np.ndarray  # q̈_max [rad/s²] (7,)


@njit(cache=True)
def braking_speed(distance: np.ndarray, braking_acceleration: float) -> np.ndarray:
    """Signed √(2 a_b |d|): positive inside the limit, negative past it [rad/s]."""
    return np.copysign(np.sqrt(2.0 * braking_acceleration * np.abs(distance)), distance)


def joint_acceleration_bounds(
    q: np.ndarray,
    dq: np.ndarray,
    q_min: np.ndarray,
    q_max: np.ndarray,
    dq_max: np.ndarray,
    horizon: float,
    braking_acceleration: float,
    margin: float,
) -> AccelerationBounds:
    """Bounds on q̈ that keep every joint able to stop inside its limits (see module docstring)."""
    lower, upper = acceleration_bounds(
        np.asarray(q, dtype=float),
        np.asarray(dq, dtype=float),
        q_min,
        q_max,
        dq_max,
        float(horizon),
        float(braking_acceleration),
        float(margin),
    )
    return AccelerationBounds(lower, upper)


@njit(cache=True)
def acceleration_bounds(q, dq, q_min, q_max, dq_max, horizon, braking_acceleration, margin):
    q_ahead = q + dq * horizon
    v_hi = np.minimum(
        np.maximum(braking_speed(q_max - margin - q_ahead, braking_acceleration), -dq_max), dq_max
    )
    v_lo = np.minimum(
        np.maximum(-braking_speed(q_ahead - q_min - margin, braking_acceleration), -dq_max), dq_max
    )
    return (v_lo - dq) / horizon, (v_hi - dq) / horizon
