r"""The safety layer between every controller (and stiffness source) and the robot.

Modelled on libfranka, which limits or rejects a command before it reaches the joints. Every
tick, for each arm, in this order:

1. **Non-finite torque** (NaN/inf from a controller): a fault. From then on the arm gets the
   *safe-stop torque* :math:`\tau = \mathrm{clip}(g(q) - d\,\dot q)` — gravity compensation
   with joint damping ``SAFE_STOP_DAMPING`` — and the controller is no longer called.
2. **Joint guard**: a joint within ``guard_margin`` of a position limit and moving toward it,
   or faster than its velocity limit, gets the braking torque :math:`g_i(q) - d\,\dot q_i`
   instead of the command (a controller that keeps its joints clear never meets it).
3. **Saturation** at the Panda's torque limits (87, 87, 87, 87, 12, 12, 12 N·m).
4. **Rate limiting** at τ̇_max = 1000 N·m/s of the command a Franka receives, c = τ − g(q)
   (libfranka adds gravity itself and limits the rate of c):
   :math:`|c - c_{prev}| \le \dot\tau_{max}\Delta t`, i.e. τ within
   τ_prev + (g(q) − g(q_prev)) ± τ̇_max Δt. The box of 3 ∩ 4 is not empty while
   |g(q) − g(q_prev)| ≤ τ̇_max Δt (1 N·m a tick; a Panda's gravity changes by ≲ 0.1 N·m a tick
   at its velocity limits); where it is, the torque limit wins.

Each intervention is counted (:class:`SafetyCounts`, ``metrics.json["safety"]``).

Stiffness sources are checked too (:func:`project_stiffness`): a non-finite matrix is a fault;
a non-symmetric or indefinite one, or one with an eigenvalue above ``max_stiffness``, is
replaced by the nearest symmetric matrix with eigenvalues in [0, max_stiffness] (Frobenius
norm: the symmetric part with its eigenvalues clipped) and counted.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pinocchio as pin
from numba import njit

from controllers.robot_model import PANDA_TORQUE_RATE_LIMIT, PandaModel
from controllers.torque_qp import torque_box

#: Joint damping of the safe-stop and braking torques [N·m·s/rad].
SAFE_STOP_DAMPING = 5.0
#: Relative asymmetry |K − Kᵀ| / max(1, max|K|) accepted as rounding.
SYMMETRY_TOLERANCE = 1e-9

# Bits of the code returned by :func:`filter_torque`.
NONFINITE, GUARDED, SATURATED, RATE_LIMITED = 1, 2, 4, 8


@dataclass
class SafetyCounts:
    """Ticks on which the layer intervened, per kind."""

    saturated_ticks: int = 0
    rate_limited_ticks: int = 0
    nonfinite_ticks: int = 0
    guard_ticks: int = 0
    stiffness_projected_ticks: int = 0
    safe_stop_ticks: int = 0

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


@njit(cache=True)
def limit_torque(tau, tau_previous, tau_max, rate_step):
    """Steps 3–4: (τ clipped to ±τ_max ∩ ``tau_previous`` ± rate_step, code of SATURATED |
    RATE_LIMITED). ``tau_previous`` is the rate's reference (the last torque moved by the
    change of gravity: it may lie a little outside the limits); where the rate box lies
    wholly outside them, the limit nearest it. SATURATED: the command was beyond a limit;
    RATE_LIMITED: the rate box moved it further than the limits did."""
    n = tau.shape[0]
    out = np.empty(n)
    code = 0
    lower, upper = torque_box(tau_max, tau_previous, rate_step)
    for i in range(n):
        value, limit = tau[i], tau_max[i]
        if value > limit or value < -limit:
            code |= SATURATED
        saturated = min(max(value, -limit), limit)
        out[i] = min(max(value, lower[i]), upper[i])
        if out[i] != saturated:
            code |= RATE_LIMITED
    return out, code


@njit(cache=True)
def filter_torque(tau, tau_previous, q, dq, tau_max, rate_step, q_min, q_max, dq_max, margin):
    """Steps 1–4 of the module docstring, gravity aside: (τ out, code, guard mask).

    Guarded joints are flagged in the mask (the caller replaces their command by the braking
    torque and limits again; only then is g(q) computed). A non-finite τ sets
    ``code & NONFINITE`` (the caller switches to the safe-stop torque).
    """
    n = tau.shape[0]
    guard = np.zeros(n, dtype=np.bool_)
    code = 0
    for i in range(n):
        if not np.isfinite(tau[i]):
            return tau_previous.copy(), NONFINITE, guard
    for i in range(n):
        toward_high = q[i] > q_max[i] - margin and dq[i] > 0.0
        toward_low = q[i] < q_min[i] + margin and dq[i] < 0.0
        if toward_high or toward_low or abs(dq[i]) > dq_max[i]:
            guard[i] = True
            code |= GUARDED
    out, limited = limit_torque(tau, tau_previous, tau_max, rate_step)
    return out, code | limited, guard


@njit(cache=True)
def project_stiffness_kernel(K, k_max):
    """(K projected, code): code 0 K unchanged, 1 projected, 2 non-finite (K returned as zeros)."""
    for i in range(3):
        for j in range(3):
            if not np.isfinite(K[i, j]):
                return np.zeros((3, 3)), 2
    scale = 1.0
    for i in range(3):
        for j in range(3):
            scale = max(scale, abs(K[i, j]))
    diagonal = True
    symmetric = True
    for i in range(3):
        for j in range(3):
            if i != j and K[i, j] != 0.0:
                diagonal = False
            if abs(K[i, j] - K[j, i]) > SYMMETRY_TOLERANCE * scale:
                symmetric = False
    if diagonal:
        inside = True
        for i in range(3):
            if K[i, i] < 0.0 or K[i, i] > k_max:
                inside = False
        if inside:
            return K, 0
    S = 0.5 * (K + K.T)
    w, V = np.linalg.eigh(S)
    clipped = np.minimum(np.maximum(w, 0.0), k_max)
    changed = not symmetric
    for i in range(3):
        if abs(clipped[i] - w[i]) > SYMMETRY_TOLERANCE * scale:
            changed = True
    if not changed:
        return K, 0
    return (V * clipped) @ V.T, 1


class SafetyLayer:
    """The layer of the module docstring for one arm; ``counts`` holds its interventions."""

    def __init__(self, robot: PandaModel, dt: float, guard_margin: float, max_stiffness: float):
        self.robot = robot
        self.rate_step = PANDA_TORQUE_RATE_LIMIT * dt
        self.guard_margin = guard_margin
        self.max_stiffness = max_stiffness
        self.counts = SafetyCounts()
        self.safe_stop = False
        self.tau_previous = np.zeros(7)
        self.gravity_previous = np.zeros(7)  # g(q) of the last tick [N·m]
        self._data = robot.model.createData()

    def reset(self, q: np.ndarray) -> None:
        """Start from the gravity torque at ``q`` (what the arm holds before the first tick)."""
        self.gravity_previous = self.gravity(q)
        self.tau_previous = np.clip(self.gravity_previous, -self.robot.tau_max, self.robot.tau_max)
        self.safe_stop = False

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """g(q) [N·m] (7,) from the arm's own Pinocchio model."""
        return pin.computeGeneralizedGravity(self.robot.model, self._data, q).copy()

    @staticmethod
    def safe_stop_torque(gravity: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """g(q) − d q̇ [N·m], before saturation and rate limiting."""
        return gravity - SAFE_STOP_DAMPING * dq

    def filter(
        self, tau: np.ndarray | None, q: np.ndarray, dq: np.ndarray
    ) -> tuple[np.ndarray, bool]:
        """The torque to apply for command ``tau`` (7,) (``None``: no command, hold safely);
        returns (τ [N·m] (7,), True when ``tau`` was non-finite — a fault)."""
        robot, counts = self.robot, self.counts
        nonfinite = False
        gravity = self.gravity(q)
        reference = self.tau_previous + (gravity - self.gravity_previous)  # c_prev + g(q)
        if tau is None or self.safe_stop:
            counts.safe_stop_ticks += 1
            applied, code = self._limit(self.safe_stop_torque(gravity, dq), reference)
        else:
            applied, code, guard = filter_torque(
                tau,
                reference,
                q,
                dq,
                robot.tau_max,
                self.rate_step,
                robot.q_min,
                robot.q_max,
                robot.dq_max,
                self.guard_margin,
            )
            if code & NONFINITE:
                counts.nonfinite_ticks += 1
                nonfinite = self.safe_stop = True
                applied, code = self._limit(self.safe_stop_torque(gravity, dq), reference)
            elif code & GUARDED:
                counts.guard_ticks += 1
                braking = np.where(guard, self.safe_stop_torque(gravity, dq), tau)
                applied, code = self._limit(braking, reference)
        if code & SATURATED:
            counts.saturated_ticks += 1
        if code & RATE_LIMITED:
            counts.rate_limited_ticks += 1
        self.tau_previous, self.gravity_previous = applied, gravity
        return applied, nonfinite

    def _limit(self, command: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, int]:
        return limit_torque(command, reference, self.robot.tau_max, self.rate_step)

    def stiffness(self, K: np.ndarray) -> tuple[np.ndarray, bool]:
        """(K projected into the admissible set, True when K was non-finite — a fault)."""
        K = np.asarray(K, dtype=float)
        if K.shape != (3, 3):
            return np.zeros((3, 3)), True
        projected, code = project_stiffness_kernel(K, self.max_stiffness)
        if code == 1:
            self.counts.stiffness_projected_ticks += 1
        return projected, code == 2
