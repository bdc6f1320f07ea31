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

# Bits of the code returned by :func:`filter_tick`.
NONFINITE, GUARDED, SATURATED, RATE_LIMITED = 1, 2, 4, 8
_FLOAT64 = np.dtype(np.float64)
_NO_COMMAND = np.zeros(7)  # filter_tick's τ when the arm is held (not read)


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
def filter_tick(tau, q, dq, gravity, previous, limits, rate_step, margin, safe_stop, applied):
    """Steps 1–4 of the module docstring for one tick: the τ to apply [N·m] into ``applied``
    (7,) (passed in: an array a compiled call returns costs more to box); returns the code.

    ``previous`` (2, 7): the last applied torque and g(q) of the last tick [N·m], replaced by
    this tick's; ``limits`` (4, 7): τ_max, q_min, q_max, q̇_max. The rate's reference is
    τ_prev + (g(q) − g(q_prev)). With ``safe_stop`` (or a non-finite τ, code ``NONFINITE``)
    the command is the safe-stop torque g(q) − d q̇; a guarded joint (``GUARDED``) gets its
    braking torque g_i(q) − d q̇_i. Then saturation and rate limiting (:func:`limit_torque`).
    """
    n = tau.shape[0]
    tau_max, q_min, q_max, dq_max = limits[0], limits[1], limits[2], limits[3]
    reference = previous[0] + (gravity - previous[1])
    command = tau.copy()
    code = 0
    if not safe_stop:
        for i in range(n):
            if not np.isfinite(tau[i]):
                code = NONFINITE
    if safe_stop or code:
        for i in range(n):
            command[i] = gravity[i] - SAFE_STOP_DAMPING * dq[i]
    else:
        for i in range(n):
            toward_high = q[i] > q_max[i] - margin and dq[i] > 0.0
            toward_low = q[i] < q_min[i] + margin and dq[i] < 0.0
            if toward_high or toward_low or abs(dq[i]) > dq_max[i]:
                command[i] = gravity[i] - SAFE_STOP_DAMPING * dq[i]
                code |= GUARDED
    limited_command, limited = limit_torque(command, reference, tau_max, rate_step)
    applied[:] = limited_command
    previous[0] = applied
    previous[1] = gravity
    return code | limited


@njit(cache=True)
def project_stiffness(K, k_max, out):
    """Code 0: K is admissible as it is; 1: its projection is written into ``out`` (3, 3);
    2: K is not finite. (An array is returned only when one is made: boxing one costs more
    than the check.)"""
    for i in range(3):
        for j in range(3):
            if not np.isfinite(K[i, j]):
                return 2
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
            return 0
    S = 0.5 * (K + K.T)
    w, V = np.linalg.eigh(S)
    clipped = np.minimum(np.maximum(w, 0.0), k_max)
    changed = not symmetric
    for i in range(3):
        if abs(clipped[i] - w[i]) > SYMMETRY_TOLERANCE * scale:
            changed = True
    if not changed:
        return 0
    out[:] = (V * clipped) @ V.T
    return 1


class SafetyLayer:
    """The layer of the module docstring for one arm; ``counts`` holds its interventions."""

    def __init__(self, robot: PandaModel, dt: float, guard_margin: float, max_stiffness: float):
        self.robot = robot
        self.rate_step = PANDA_TORQUE_RATE_LIMIT * dt
        self.guard_margin = guard_margin
        self.max_stiffness = max_stiffness
        self.counts = SafetyCounts()
        self.safe_stop = False
        self._previous = np.zeros((2, 7))  # the last applied τ, g(q) of the last tick [N·m]
        self._limits = np.array([robot.tau_max, robot.q_min, robot.q_max, robot.dq_max])
        self._data = robot.model.createData()
        self._projected = np.zeros((3, 3))  # project_stiffness's output

    @property
    def tau_previous(self) -> np.ndarray:
        """The torque applied on the last tick [N·m] (7,)."""
        return self._previous[0].copy()

    @property
    def gravity_previous(self) -> np.ndarray:
        """g(q) of the last tick [N·m] (7,), a view valid until the next :meth:`filter`."""
        return self._previous[1]

    def reset(self, q: np.ndarray) -> None:
        """Start from the gravity torque at ``q`` (what the arm holds before the first tick)."""
        gravity = self.gravity(q)
        self._previous[:] = np.clip(gravity, -self.robot.tau_max, self.robot.tau_max), gravity
        self.safe_stop = False

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """g(q) [N·m] (7,) from the arm's own Pinocchio model."""
        return pin.computeGeneralizedGravity(self.robot.model, self._data, q).copy()

    def filter(
        self, tau: np.ndarray | None, q: np.ndarray, dq: np.ndarray
    ) -> tuple[np.ndarray, bool]:
        """The torque to apply for command ``tau`` (7,) (``None``: no command, hold safely);
        returns (τ [N·m] (7,), True when ``tau`` was non-finite — a fault)."""
        # data.g, not a copy: filter_tick copies it into _previous
        gravity = pin.computeGeneralizedGravity(self.robot.model, self._data, q)
        hold = tau is None or self.safe_stop
        applied = np.empty(7)
        code = filter_tick(
            _NO_COMMAND if hold else tau,
            q,
            dq,
            gravity,
            self._previous,
            self._limits,
            self.rate_step,
            self.guard_margin,
            hold,
            applied,
        )
        if hold or code:
            self._count(code, hold)
        return applied, bool(code & NONFINITE)

    def _count(self, code: int, hold: bool) -> None:
        counts = self.counts
        if hold:
            counts.safe_stop_ticks += 1
        if code & NONFINITE:
            counts.nonfinite_ticks += 1
            self.safe_stop = True
        if code & GUARDED:
            counts.guard_ticks += 1
        if code & SATURATED:
            counts.saturated_ticks += 1
        if code & RATE_LIMITED:
            counts.rate_limited_ticks += 1

    def stiffness(self, K: np.ndarray) -> tuple[np.ndarray, bool]:
        """(K projected into the admissible set, True when K was non-finite — a fault)."""
        if type(K) is not np.ndarray or K.dtype != _FLOAT64 or K.shape != (3, 3):
            K = np.asarray(K, dtype=float)
            if K.shape != (3, 3):
                return np.zeros((3, 3)), True
        code = project_stiffness(K, self.max_stiffness, self._projected)
        if code == 0:
            return K, False
        if code == 2:
            return np.zeros((3, 3)), True
        self.counts.stiffness_projected_ticks += 1
        return self._projected.copy(), False
