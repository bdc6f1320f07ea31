r"""Fifth-order (quintic) point-to-point segments and sequences of them.

With :math:`\tau = (t - t_0)/T \in [0, 1]` the time scaling

.. math:: s(\tau) = 10\tau^3 - 15\tau^4 + 6\tau^5

has zero velocity and acceleration at both ends; position is
:math:`p(t) = p_0 + s(\tau)(p_1 - p_0)` [m], velocity :math:`\dot s/T`, acceleration
:math:`\ddot s/T^2`. Orientation follows the same scaling by slerp,
:math:`R(t) = R_0 \exp(s(\tau) \log(R_0^T R_1))`, with angular velocity in W.
"""

from __future__ import annotations

import bisect
import itertools
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numba import njit

from controllers.errors import ControllerError


@njit(cache=True)
def quintic_scaling(tau: float) -> tuple[float, float, float]:
    """(s, ds/dτ, d²s/dτ²) of the quintic at τ, clamped to [0, 1]."""
    tau = min(max(tau, 0.0), 1.0)
    t2 = tau * tau
    t3 = t2 * tau
    s = t3 * (10.0 - 15.0 * tau + 6.0 * t2)
    ds = 30.0 * t2 * (1.0 - 2.0 * tau + t2)
    dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2)
    return s, ds, dds


@njit(cache=True)
def quintic_point(p0, delta, duration, start, t, position, velocity, acceleration):
    """p0 + s(τ) δ at t, τ = (t − start)/duration, held still outside: its position,
    velocity and acceleration into the (3,) arrays passed; returns (s, ṡ)."""
    s, ds, dds = quintic_scaling((t - start) / duration)
    if not start <= t <= start + duration:
        ds = dds = 0.0
    ds = ds / duration
    position[:] = p0 + s * delta
    velocity[:] = ds * delta
    acceleration[:] = (dds / duration**2) * delta
    return s, ds


class PoseSample(NamedTuple):
    """Desired pose and its derivatives at one instant, all in W."""

    position: np.ndarray  # [m] (3,)
    velocity: np.ndarray  # [m/s] (3,)
    acceleration: np.ndarray  # [m/s²] (3,)
    rotation: np.ndarray  # (3, 3)
    angular_velocity: np.ndarray  # [rad/s] (3,)


@dataclass(frozen=True)
class QuinticSegment:
    """Quintic motion from pose 0 to pose 1 over ``duration`` seconds starting at ``start``."""

    p0: np.ndarray
    p1: np.ndarray
    duration: float
    start: float = 0.0
    R0: np.ndarray | None = None
    R1: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not self.duration > 0.0:
            raise ControllerError(f"segment duration must be positive, got {self.duration}")
        R0 = np.eye(3) if self.R0 is None else np.asarray(self.R0, dtype=float)
        axis_angle = np.zeros(3) if self.R1 is None else pin.log3(R0.T @ self.R1)  # R0 frame
        object.__setattr__(self, "_R0", R0)
        object.__setattr__(self, "_axis_angle", axis_angle)
        object.__setattr__(self, "_rotates", bool(np.any(axis_angle != 0.0)))
        object.__setattr__(self, "_p0", np.asarray(self.p0, float))
        object.__setattr__(self, "_delta", np.asarray(self.p1, float) - self._p0)
        object.__setattr__(self, "_timing", (float(self.duration), float(self.start)))
        object.__setattr__(self, "_end", self.start + self.duration)

    @property
    def end(self) -> float:
        return self._end

    def sample(self, t: float) -> PoseSample:
        position, velocity, acceleration = np.empty(3), np.empty(3), np.empty(3)
        s, ds = quintic_point(
            self._p0, self._delta, *self._timing, float(t), position, velocity, acceleration
        )
        if self._rotates:
            R = self._R0 @ pin.exp3(s * self._axis_angle)
            w = self._R0 @ self._axis_angle * ds
        else:
            R, w = self._R0, np.zeros(3)
        return PoseSample(position, velocity, acceleration, R, w)


class SegmentSequence:
    """Consecutive segments; before the first and after the last, the end poses hold still."""

    def __init__(self, segments: list[QuinticSegment]):
        if not segments:
            raise ControllerError("a sequence needs at least one segment")
        for a, b in itertools.pairwise(segments):
            if abs(a.end - b.start) > 1e-12 or not np.allclose(a.p1, b.p0):
                raise ControllerError("segments must be contiguous in time and position")
        self.segments = segments
        self._starts = [s.start for s in segments]
        self.end: float = segments[-1].end  # [s]

    @property
    def start(self) -> float:
        return self.segments[0].start

    def index_at(self, t: float) -> int:
        """Index of the segment active at ``t`` (clamped to the first/last)."""
        i = bisect.bisect_right(self._starts, t) - 1
        return min(max(i, 0), len(self.segments) - 1)

    def sample(self, t: float) -> PoseSample:
        return self.segments[self.index_at(t)].sample(t)


def stroke_sequence(
    start: np.ndarray,
    axis: np.ndarray,
    length: float,
    period: float,
    strokes: int,
    t0: float,
    rotation: np.ndarray | None = None,
) -> SegmentSequence:
    """``strokes`` back-and-forth quintic strokes of ``length`` [m] along ``axis``, each ``period`` [s].

    Stroke 0 moves from ``start`` by −length·axis, stroke 1 back, and so on.
    """
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    points = [np.asarray(start, dtype=float)]
    for i in range(strokes):
        points.append(points[-1] + (-1.0 if i % 2 == 0 else 1.0) * length * axis)
    return SegmentSequence(
        [
            QuinticSegment(points[i], points[i + 1], period, t0 + i * period, rotation, rotation)
            for i in range(strokes)
        ]
    )
