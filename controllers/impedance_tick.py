r"""One control tick of the Cartesian impedance controllers as a single compiled call.

After Pinocchio's pass (:func:`controllers.arm_dynamics.pinocchio_pass`: M, n(q, q̇), g(q),
the joint Jacobians in W and the end-effector's parent joint placement, read through
:class:`~controllers.arm_dynamics.PassViews`), :func:`impedance_tick` composes the kernels
that the Python API exposes one by one — the end-effector's placement and Jacobian
(:func:`controllers.arm_dynamics.end_effector_terms`), task-space terms (:func:`controllers.arm_dynamics.task_space_terms`), orientation error
(:func:`controllers.so3.orientation_error`), energy tank (:func:`controllers.energy_tank.tank_admit`),
damping design (:func:`controllers.impedance_law.damping_kernel`), the law
(:func:`controllers.impedance_law.impedance_wrench_and_torque`), torque box
(:func:`controllers.torque_qp.torque_box`), joint-limit acceleration bounds
(:func:`controllers.joint_limits.acceleration_bounds`), the QP vectors
(:func:`controllers.torque_qp.qp_vectors`) and, when τ* breaks a limit, the QP's solve
(:func:`controllers.dual_active_set.solve_qp`) or the clip into the torque box
(:data:`SATURATE`, :data:`SOLVE`, :data:`CALLER_SOLVES`). It computes nothing of its own: one
call instead of a dozen keeps the Python and dispatch overhead of a 1 kHz, two-arm loop to one
call per arm.

``M_upper`` is Pinocchio's ``data.M`` (only its upper triangle, which CRBA fills, is read),
``gravity`` g(q) [N·m].

Arguments built once per controller:

* ``settings``: :meth:`TickSettings.record` (the gains and limits, by name, SI units).
* ``state``: the controller's state from tick to tick, one array (:data:`STATE_LAYOUT`;
  :class:`TickBuffers` holds named views into it), updated in place:

  - ``joints`` (5, 7): q_ns (posture target) [rad], τ_max [N·m], q_min, q_max [rad], q̇_max [rad/s];
  - ``frame`` (4, 3): the end-effector frame in its parent joint (PassViews.frame);
  - ``tank`` (5,): enabled (0/1), level, floor, ceiling [J], dissipation fraction σ [-];
  - ``damping`` (3, 3, 3): D_t, D_r and the K they were designed for, refreshed by the kernel;
  - ``stiffness_previous`` (3, 3): K applied on the previous tick [N/m];
  - ``clock`` (2,): the damping design's age [s], 1 once a previous K exists;
  - ``rate`` (2, 7): the last torque τ_prev and the gravity g(q_prev) it was applied at [N·m].
    The torque-rate limit is on the robot's command τ − g(q) (libfranka's convention), so the
    rate box is centred on τ_prev + g(q) − g(q_prev); the kernel then stores this tick's g(q)
    in ``rate[1]`` and, when it decides the command, the command in ``rate[0]`` (with
    :data:`CALLER_SOLVES` and τ* outside the limits the caller stores the torque it applies).
* ``out``: this tick's results (:data:`OUTPUT_LAYOUT`), overwritten every tick.

One state array instead of seven keeps the call's arguments (≈ 50 ns each to dispatch) to 17.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from controllers.arm_dynamics import end_effector_terms, task_space_terms
from controllers.dual_active_set import SOLVED as QP_SOLVED
from controllers.dual_active_set import solve_qp
from controllers.energy_tank import tank_admit
from controllers.impedance_law import damping_kernel, impedance_wrench_and_torque, stiffness_moved
from controllers.joint_limits import acceleration_bounds
from controllers.so3 import orientation_error
from controllers.torque_qp import qp_metric, qp_vectors, torque_box
from framework.core.packed_layout import field_view, packed_layout

#: Layout of the output buffer ``out`` (float64): name → shape, in order. The kernel writes
#: every entry each tick; :class:`TickBuffers` holds named views into it.
_FIELDS = (
    ("tau", (7,)),  # τ*, the law's torque [N·m]
    ("wrench", (6,)),  # F [N, N·m]
    ("reactive_force", (3,)),  # K e_p + D_t e_v [N]: F without the feed-forward
    ("position_error", (3,)),  # e_p = x_d − x [m]
    ("velocity_error", (3,)),  # e_v = ẋ_d − ẋ [m/s]
    ("orientation_error", (3,)),  # e_R [rad]
    ("stiffness_applied", (3, 3)),  # K after the tank [N/m]
    ("damping", (3, 3)),  # D_t [N·s/m]
    ("H", (7, 7)),  # QP metric
    ("g", (7,)),
    ("C", (7, 7)),  # M⁻¹: τ ↦ q̈
    ("l", (7,)),  # joint-acceleration rows, shifted by the drift
    ("u", (7,)),
    ("lb", (7,)),  # torque box [N·m]
    ("ub", (7,)),
    ("command", (7,)),  # the torque to apply [N·m] (see :data:`SATURATE`, :data:`SOLVE`, …)
    ("qp_iterations", (1,)),  # dual active-set steps of the in-kernel solve (0: none)
)

OUTPUT_LAYOUT, OUTPUT_SIZE = packed_layout(_FIELDS)
#: Layout of the state array ``state`` (float64), as ``OUTPUT_LAYOUT`` (module docstring).
STATE_LAYOUT, STATE_SIZE = packed_layout(
    (
        ("joints", (5, 7)),
        ("frame", (4, 3)),
        ("tank", (5,)),
        ("damping", (3, 3, 3)),
        ("stiffness_previous", (3, 3)),
        ("clock", (2,)),
        ("rate", (2, 7)),
    )
)
_JOINTS, _FRAME, _TANK, _DAMPING, _STIFFNESS_PREVIOUS, _CLOCK, _RATE = (
    offset for offset, _ in STATE_LAYOUT.values()
)
# offsets as plain module constants: Numba freezes them into the kernel
(
    _TAU,
    _WRENCH,
    _REACTIVE,
    _E_P,
    _E_V,
    _E_R,
    _K,
    _D_T,
    _H,
    _G,
    _C,
    _L,
    _U,
    _LB,
    _UB,
    _COMMAND,
    _ITERATIONS,
) = (OUTPUT_LAYOUT[name][0] for name, _ in _FIELDS)


#: How the kernel keeps the limits (``TickSettings.limits``): clip τ* into the torque box
#: (the ``impedance`` controller); solve the torque QP in the kernel
#: (:func:`controllers.dual_active_set.solve_qp`); or leave a QP to the caller (ProxQP).
SATURATE, SOLVE, CALLER_SOLVES = 0, 1, 2
#: What a tick did (its return value): τ* met every limit; the QP was solved; it was
#: infeasible or not solved, and the fallback τ = clip(n − d q̇, lb, ub) is the command; τ*
#: violates a limit and the caller is to solve the QP (``CALLER_SOLVES``) or has been clipped
#: (``SATURATE``).
UNCONSTRAINED, SOLVED, FALLBACK, LIMITED = 0, 1, 2, 3


class TickBuffers:
    """The state and output arrays of one controller's :func:`impedance_tick`, preallocated,
    with named views into the state (``joints``, ``tank``, ``damping``, ``stiffness_previous``,
    ``clock``, ``rate``: module docstring) and the output (``buffers.view("tau")``, valid until
    the next tick)."""

    def __init__(self) -> None:
        self.out = np.zeros(OUTPUT_SIZE)
        self.state = np.zeros(STATE_SIZE)
        views = {
            name: field_view(self.state, offset, shape)
            for name, (offset, shape) in STATE_LAYOUT.items()
        }
        self.joints = views["joints"]
        self.frame = views["frame"]
        self.tank = views["tank"]
        self.damping = views["damping"]
        self.stiffness_previous = views["stiffness_previous"]
        self.clock = views["clock"]
        self.rate = views["rate"]
        self.reset()

    def reset(self) -> None:
        self.clock[:] = np.inf, 0.0

    def view(self, name: str) -> np.ndarray:
        offset, shape = OUTPUT_LAYOUT[name]
        return field_view(self.out, offset, shape)


class TickSettings(NamedTuple):
    """The constant arguments of :func:`impedance_tick`, by name (SI units, all floats). The
    kernel takes them as :meth:`record`: Numba's dispatcher types a tuple argument anew at
    every call (≈ 5 µs of a ≈ 30 µs tick), an array by its dtype alone."""

    damping_ratio: float  # ζ of the damping designs [-]
    rotational_stiffness: float  # k_r [N·m/rad]
    nullspace_stiffness: float  # K_ns [N·m/rad]
    nullspace_damping: float  # D_ns [N·m·s/rad]
    damping_refresh_period: float  # the damping design is redone at least this often [s]
    damping_refresh_tolerance: float  # ... and when K moves by more than this × max|K| [-]
    dt: float  # control period Δt [s]
    torque_rate_limit: float  # τ̇_max [N·m/s]
    limit_horizon: float  # look-ahead h of the joint-limit bounds [s]
    braking_acceleration: float  # a_b assumed available to stop a joint [rad/s²]
    limit_margin: float  # kept clear of each position limit [rad]
    task_priority: float  # p of the QP metric [-] (0: M⁻¹ alone)
    limits: float  # SATURATE, SOLVE or CALLER_SOLVES
    fallback_damping: float  # d of the fallback torque [N·m·s/rad]

    def record(self) -> np.ndarray:
        """These settings as a (1,) structured array with the same field names."""
        dtype = np.dtype([(name, np.float64) for name in self._fields])
        return np.array([tuple(float(v) for v in self)], dtype=dtype)


@njit(cache=True)
def impedance_tick(
    M_upper,
    J_world,
    nle,
    gravity,
    parent_rotation,
    parent_translation,
    q,
    dq,
    position_desired,
    rotation_desired,
    velocity_desired,
    angular_velocity_desired,
    wrench_ff,
    stiffness,
    settings,
    state,
    out,
) -> int:
    """One tick (module docstring): writes ``out`` (:data:`OUTPUT_LAYOUT`), updates the state
    arrays in place, and returns what it did (:data:`UNCONSTRAINED`, :data:`SOLVED`,
    :data:`FALLBACK` or :data:`LIMITED`)."""
    settings = settings[0]  # the record (TickSettings.record)
    joints = state[_JOINTS : _JOINTS + 35].reshape((5, 7))
    frame = state[_FRAME : _FRAME + 12].reshape((4, 3))
    tank = state[_TANK : _TANK + 5]
    damping = state[_DAMPING : _DAMPING + 27].reshape((3, 3, 3))
    stiffness_previous = state[_STIFFNESS_PREVIOUS : _STIFFNESS_PREVIOUS + 9].reshape((3, 3))
    clock = state[_CLOCK : _CLOCK + 2]
    rate = state[_RATE : _RATE + 14].reshape((2, 7))
    zeta, k_r, dt = settings.damping_ratio, settings.rotational_stiffness, settings.dt
    rotation, position, J = end_effector_terms(J_world, parent_rotation, parent_translation, frame)
    _, M_inv, mobility, chol, twist = task_space_terms(M_upper, J, dq)
    applied = stiffness
    if tank[0] > 0.0 and clock[1] > 0.0:
        e = position_desired - position
        e_dot = velocity_desired - twist[:3]
        applied, tank[1], _ = tank_admit(
            tank[1],
            tank[2],
            tank[3],
            tank[4],
            stiffness_previous,
            stiffness,
            e,
            e_dot,
            damping[0],
            dt,
        )
    clock[0] += dt
    if clock[0] >= settings.damping_refresh_period or stiffness_moved(
        applied, damping[2], settings.damping_refresh_tolerance
    ):
        d_t, d_r = damping_kernel(applied, mobility, zeta, k_r)
        damping[0] = d_t
        damping[1] = d_r
        damping[2] = applied
        clock[0] = 0.0
    stiffness_previous[:] = applied
    clock[1] = 1.0
    e_r = orientation_error(rotation_desired, rotation)
    tau, wrench, e_p, e_v = impedance_wrench_and_torque(
        J,
        M_inv,
        chol,
        nle,
        q,
        dq,
        position,
        twist,
        position_desired,
        velocity_desired,
        angular_velocity_desired,
        wrench_ff,
        applied,
        damping[0],
        damping[1],
        k_r,
        e_r,
        settings.nullspace_stiffness,
        settings.nullspace_damping,
        joints[0],
    )
    rate_reference = np.empty(gravity.shape[0])  # τ_prev + (g(q) − g(q_prev))
    for i in range(gravity.shape[0]):
        rate_reference[i] = rate[0, i] + (gravity[i] - rate[1, i])
    rate[1] = gravity
    lb, ub = torque_box(joints[1], rate_reference, settings.torque_rate_limit * dt)
    accel_lower, accel_upper = acceleration_bounds(
        q,
        dq,
        joints[2],
        joints[3],
        joints[4],
        settings.limit_horizon,
        settings.braking_acceleration,
        settings.limit_margin,
    )
    H = qp_metric(M_inv, J, settings.task_priority)
    g, lower, upper, feasible = qp_vectors(H, tau, M_inv, nle, accel_lower, accel_upper, lb, ub)
    out[_TAU : _TAU + 7] = tau
    out[_WRENCH : _WRENCH + 6] = wrench
    for i in range(3):
        out[_REACTIVE + i] = wrench[i] - wrench_ff[i]
    out[_E_P : _E_P + 3] = e_p
    out[_E_V : _E_V + 3] = e_v
    out[_E_R : _E_R + 3] = e_r
    out[_G : _G + 7] = g
    out[_L : _L + 7] = lower
    out[_U : _U + 7] = upper
    out[_LB : _LB + 7] = lb
    out[_UB : _UB + 7] = ub
    _put_matrix(out, _K, applied)
    _put_matrix(out, _D_T, damping[0])
    _put_matrix(out, _H, H)
    _put_matrix(out, _C, M_inv)
    status = _command(out, feasible, settings, tau, H, g, M_inv, lower, upper, lb, ub, nle, dq)
    if not (status == LIMITED and int(settings.limits) == CALLER_SOLVES):
        rate[0] = out[_COMMAND : _COMMAND + 7]
    return status


@njit(cache=True)
def _command(out, feasible, settings, tau, H, g, M_inv, lower, upper, lb, ub, nle, dq) -> int:
    """Write the torque to apply into ``out`` and return what the tick did (:data:`SOLVED`, …)."""
    out[_ITERATIONS] = 0.0
    mode = int(settings.limits)
    if feasible or mode == CALLER_SOLVES:
        out[_COMMAND : _COMMAND + 7] = tau
        return UNCONSTRAINED if feasible else LIMITED
    status = LIMITED
    command = tau
    if mode == SOLVE:
        x, result, iterations = solve_qp(H, g, M_inv, lower, upper, lb, ub)
        out[_ITERATIONS] = iterations
        if result == QP_SOLVED:
            command, status = x, SOLVED
        else:
            command, status = nle - settings.fallback_damping * dq, FALLBACK
    for i in range(7):  # inside the torque box (the solve's rounding; the fallback; τ*)
        out[_COMMAND + i] = min(max(command[i], lb[i]), ub[i])
    return status


@njit(cache=True)
def _put_matrix(out: np.ndarray, offset: int, a: np.ndarray) -> None:
    """Write ``a`` row-major into ``out[offset:]``."""
    n, m = a.shape
    for i in range(n):
        for j in range(m):
            out[offset + i * m + j] = a[i, j]
