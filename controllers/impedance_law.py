r"""The Cartesian impedance law (Albu-Schäffer et al. 2007; franka_ros' example controller).

.. math::

    F = \begin{bmatrix} K_t (x_d - x) + D_t (\dot x_d - \dot x) + f_{ff} \\
                        K_r\, e_R + D_r (\omega_d - \omega) + m_{ff} \end{bmatrix},\qquad
    \tau = J^T F + N^T(q)\,\tau_{ns} + C(q,\dot q)\dot q + g(q)

with the orientation error :math:`e_R = \log_3(R_d R^T)` (a rotation vector in W), the
posture torque :math:`\tau_{ns} = K_{ns}(q_{ns} - q) - D_{ns}\dot q` and the dynamically
consistent null-space projector :math:`N^T = I - J^T \Lambda J M^{-1}`. Units: K [N/m],
D [N·s/m], K_r [N·m/rad], F [N, N·m], τ [N·m].

Damping: a full (non-diagonal) learned stiffness needs a matrix design. We use the
factorisation design (Albu-Schäffer 2003), which for diagonal K and Λ reduces to 2ζ√(kλ):

.. math:: D = 2\zeta\, \Lambda^{1/2} \left(\Lambda^{-1/2} K \Lambda^{-1/2}\right)^{1/2} \Lambda^{1/2}

computed through a Cholesky factor Λ = L Lᵀ as :math:`D = 2ζ L (L^{-1} K L^{-T})^{1/2} L^T`
(the same matrix: both are the unique SPD solution of :math:`D Λ^{-1} D = 4ζ^2 K`), which
costs one 3×3 eigendecomposition instead of two, and no inverse of Λ.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from controllers.arm_dynamics import ArmDynamics
from controllers.so3 import orientation_error
from controllers.spd_linalg import (
    cholesky_solve,
    cholesky_upper,
    congruence,
    matvec,
    spd_inverse,
    spd_power,
    spd_sqrt,
    triangular_inverse,
)
from framework.core.controller import CartesianReference


def damping_matrix(stiffness: np.ndarray, inertia: np.ndarray, zeta: float) -> np.ndarray:
    r"""Factorisation damping design :math:`D = 2ζ Λ^{½}(Λ^{-½} K Λ^{-½})^{½} Λ^{½}` [N·s/m].

    Args:
        stiffness: K (n, n), symmetric positive semidefinite [N/m].
        inertia: Λ (n, n), symmetric positive definite [kg].
        zeta: Damping ratio ζ [-] (1 = critical on every mode of K and Λ).
    """
    return damping_from_mobility(stiffness, spd_inverse(inertia), zeta)


@njit(cache=True)
def damping_from_mobility(stiffness: np.ndarray, mobility: np.ndarray, zeta: float) -> np.ndarray:
    r"""The same design from the mobility :math:`Λ^{-1} = U^T U` without inverting it.

    With :math:`Λ = L L^T`, :math:`L = U^{-1}`:
    :math:`D = 2ζ L (L^{-1} K L^{-T})^{½} L^T = 2ζ U^{-1} (U K U^T)^{½} U^{-T}`.
    """
    upper = cholesky_upper(mobility)
    return (
        2.0 * zeta * congruence(triangular_inverse(upper), spd_sqrt(congruence(upper, stiffness)))
    )


@dataclass(frozen=True)
class ImpedanceGains:
    """Gains of the law other than the (variable) translational stiffness.

    Attributes:
        damping_ratio: ζ of the translational and rotational damping designs [-].
        rotational_stiffness: K_r = k_r I [N·m/rad].
        nullspace_stiffness: K_ns [N·m/rad] on every joint.
        nullspace_damping_ratio: D_ns = 2 ζ_ns √K_ns [N·m·s/rad].
    """

    damping_ratio: float = 1.0
    rotational_stiffness: float = 30.0
    nullspace_stiffness: float = 5.0
    nullspace_damping_ratio: float = 1.0


class ImpedanceOutput(NamedTuple):
    """The law's torque and its parts, for logging and for the QP.

    Attributes:
        tau: Total commanded torque [N·m] (7,) (before any limit).
        wrench: Task wrench F [N, N·m] (6,) in W.
        position_error: x_d − x [m] (3,).
        velocity_error: ẋ_d − ẋ [m/s] (3,).
        orientation_error: e_R [rad] (3,).
        damping: Translational damping D_t [N·s/m] (3, 3).
    """

    tau: np.ndarray
    wrench: np.ndarray
    position_error: np.ndarray
    velocity_error: np.ndarray
    orientation_error: np.ndarray
    damping: np.ndarray


class Damping(NamedTuple):
    translational: np.ndarray  # D_t [N·s/m] (3, 3)
    rotational: np.ndarray  # D_r [N·m·s/rad] (3, 3)


def damping_design(dyn: ArmDynamics, stiffness: np.ndarray, gains: ImpedanceGains) -> Damping:
    """D_t for K_t and Λ_t by the factorisation design; D_r = 2ζ √k_r Λ_r^½ for K_r = k_r I."""
    (stiffness,) = float_arrays(stiffness)
    return Damping(
        *damping_kernel(
            stiffness,
            dyn.mobility,
            float(gains.damping_ratio),
            float(gains.rotational_stiffness),
        )
    )


@njit(cache=True)
def damping_kernel(stiffness, mobility, zeta, k_r):
    d_t = damping_from_mobility(stiffness, mobility[:3, :3], zeta)
    d_r = 2.0 * zeta * np.sqrt(k_r) * spd_power(mobility[3:, 3:], -0.5)  # Λ_r^½ = (J_ω M⁻¹ J_ωᵀ)^-½
    return d_t, d_r


@njit(cache=True)
def stiffness_moved(stiffness: np.ndarray, reference: np.ndarray, tolerance: float) -> bool:
    """max|K − K_ref| > tolerance · max(max|K_ref|, 1e-9): K has moved since the damping design
    (loops: no array allocated every tick)."""
    moved = 0.0
    scale = 0.0
    for i in range(reference.shape[0]):
        for j in range(reference.shape[1]):
            moved = max(moved, abs(stiffness[i, j] - reference[i, j]))
            scale = max(scale, abs(reference[i, j]))
    return moved > tolerance * max(scale, 1e-9)


@njit(cache=True)
def impedance_wrench_and_torque(
    J,
    M_inv,
    mobility_chol,
    nle,
    q,
    dq,
    position,
    twist,
    position_desired,
    velocity_desired,
    angular_velocity_desired,
    wrench_ff,
    stiffness,
    d_t,
    d_r,
    k_r,
    e_r,
    k_ns,
    d_ns,
    posture,
):
    """The law of this module on plain arrays (compiled); returns (τ, F, e_p, e_v).

    The null-space term is :math:`N^T τ_{ns} = τ_{ns} − J^T Λ J M^{-1} τ_{ns}`, evaluated with
    one Cholesky solve of the mobility instead of forming the 7×7 projector. Written as loops
    over the elements (each sum in :func:`~controllers.spd_linalg.matvec`'s order): an array
    expression allocates its result, ≈ 480 instructions from allocation to free.
    """
    n = q.shape[0]
    e_p = np.empty(3)
    e_v = np.empty(3)
    wrench = np.empty(6)
    for i in range(3):
        e_p[i] = position_desired[i] - position[i]
        e_v[i] = velocity_desired[i] - twist[i]
    for i in range(3):
        spring = 0.0
        damper = 0.0
        rotational = 0.0
        for k in range(3):
            spring += stiffness[i, k] * e_p[k]
            damper += d_t[i, k] * e_v[k]
            rotational += d_r[i, k] * (angular_velocity_desired[k] - twist[3 + k])
        wrench[i] = spring + damper + wrench_ff[i]
        wrench[3 + i] = k_r * e_r[i] + rotational + wrench_ff[3 + i]
    tau_ns = np.empty(n)
    for i in range(n):
        tau_ns[i] = k_ns * (posture[i] - q[i]) - d_ns * dq[i]
    projected = cholesky_solve(mobility_chol, matvec(J, matvec(M_inv, tau_ns)))
    tau = np.empty(n)
    for i in range(n):
        back = 0.0  # (Jᵀ projected)_i and (Jᵀ F)_i, as matvec_transposed sums them
        task = 0.0
        for k in range(6):
            back += J[k, i] * projected[k]
            task += J[k, i] * wrench[k]
        tau[i] = task + (tau_ns[i] - back) + nle[i]
    return tau, wrench, e_p, e_v


def impedance_torque(
    dyn: ArmDynamics,
    reference: CartesianReference,
    stiffness: np.ndarray,
    gains: ImpedanceGains,
    posture: np.ndarray,
    damping: Damping | None = None,
) -> ImpedanceOutput:
    """Evaluate the law of this module at one tick.

    Args:
        dyn: Arm dynamics at the measured state.
        reference: Desired pose, twist and feed-forward wrench in W.
        stiffness: Translational stiffness K_t (3, 3) [N/m], symmetric PSD.
        gains: Damping ratio, rotational and null-space gains.
        posture: q_ns, the null-space posture target [rad] (7,).
        damping: Precomputed :func:`damping_design` (a controller may refresh it less often
            than every tick); designed here from ``stiffness`` and ``dyn`` when omitted.
    """
    d_t, d_r = damping if damping is not None else damping_design(dyn, stiffness, gains)
    e_r = orientation_error(reference.rotation, dyn.rotation)
    k_ns = gains.nullspace_stiffness
    position, velocity, angular_velocity, wrench_ff, stiffness, posture = float_arrays(
        reference.position,
        reference.linear_velocity,
        reference.angular_velocity,
        reference.wrench,
        stiffness,
        posture,
    )
    tau, wrench, e_p, e_v = impedance_wrench_and_torque(
        dyn.J,
        dyn.M_inv,
        dyn.mobility_chol,
        dyn.nle,
        dyn.q,
        dyn.dq,
        dyn.position,
        dyn.twist,
        position,
        velocity,
        angular_velocity,
        wrench_ff,
        stiffness,
        d_t,
        d_r,
        float(gains.rotational_stiffness),
        e_r,
        float(k_ns),
        float(2.0 * gains.nullspace_damping_ratio * np.sqrt(k_ns)),
        posture,
    )
    return ImpedanceOutput(tau, wrench, e_p, e_v, e_r, d_t)


_FLOAT64 = np.dtype(np.float64)


def float_arrays(*arrays) -> tuple[np.ndarray, ...]:
    """``arrays`` as float64 arrays (none copied when all are): the compiled kernels' argument
    types. One pass over them (a call per array cost ≈ 0.25 µs each, 8 per controller tick)."""
    for a in arrays:
        # (==, not is: arrays from Numba's cached kernels carry unpickled dtype instances)
        if type(a) is not np.ndarray or a.dtype != _FLOAT64:
            return tuple(np.asarray(a, dtype=float) for a in arrays)
    return arrays
