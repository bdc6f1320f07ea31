r"""Rotation-matrix logarithm, compiled (the 1 kHz orientation error of the impedance law).

.. math:: \log_3(R) = \frac{\theta}{2\sin\theta}\,(R - R^T)^\vee,\qquad
          \theta = \operatorname{atan2}\big(\tfrac12 |(R - R^T)^\vee|,\ \tfrac12(\operatorname{tr} R - 1)\big)
          \in [0, \pi]

Near θ = 0 the factor is its series ½(1 + θ²/6); near θ = π, where sin θ → 0, the axis a is read
from the symmetric part :math:`\tfrac12(R + R^T) - \cos\theta\, I = (1 - \cos\theta)\, a a^T`
and its sign from :math:`(R - R^T)^\vee = 2\sin\theta\, a`. Units: rad.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from controllers.spd_linalg import matmul

#: Below this angle [rad] the series of θ / (2 sin θ) is used (its error is O(θ⁴) ≈ 1e-16).
_SMALL_ANGLE = 1e-4
#: Within this distance of π [rad] the axis comes from the symmetric part of R.
_NEAR_PI = 1e-3


@njit(cache=True)
def log3(rotation: np.ndarray) -> np.ndarray:
    """Rotation vector θ a [rad] (3,) of the rotation matrix ``rotation`` (3, 3), θ ∈ [0, π]."""
    R = rotation
    vee = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    cos = min(max(0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0), -1.0), 1.0)
    norm = math.sqrt(vee[0] ** 2 + vee[1] ** 2 + vee[2] ** 2)
    theta = math.atan2(0.5 * norm, cos)  # well conditioned at 0 and π
    if theta < _SMALL_ANGLE:
        return 0.5 * (1.0 + theta * theta / 6.0) * vee
    if theta < math.pi - _NEAR_PI:
        return theta / (2.0 * math.sin(theta)) * vee
    k = 0
    for i in range(1, 3):
        if R[i, i] > R[k, k]:
            k = i
    column = np.empty(3)
    for i in range(3):
        column[i] = 0.5 * (R[i, k] + R[k, i]) - (cos if i == k else 0.0)
    axis = column / math.sqrt(column[k] * (1.0 - cos))
    if axis[0] * vee[0] + axis[1] * vee[1] + axis[2] * vee[2] < 0.0:
        axis = -axis
    return theta * axis


@njit(cache=True)
def orientation_error(rotation_desired: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """e_R = log₃(R_d Rᵀ) [rad] (3,) in W: the rotation vector taking R to R_d."""
    return log3(matmul(rotation_desired, rotation.T))


@njit(cache=True)
def jlog3(theta: np.ndarray) -> np.ndarray:
    r"""J_log (3, 3): the derivative of log₃ under a right perturbation, d log₃(R exp(δ)) / dδ,
    at the rotation vector θ [rad] = log₃(R) (Pinocchio's ``Jlog3``):

    .. math:: J = I + \tfrac12 [θ]_× + \Big(\frac{1}{|θ|^2} - \frac{1 + \cos|θ|}{2|θ|\sin|θ|}\Big) [θ]_×^2

    (the coefficient's series 1/12 + |θ|²/720 near 0)."""
    t = math.sqrt(theta @ theta)
    W = np.array(
        [[0.0, -theta[2], theta[1]], [theta[2], 0.0, -theta[0]], [-theta[1], theta[0], 0.0]]
    )
    if t < _SMALL_ANGLE:
        c = 1.0 / 12.0 + t * t / 720.0
    else:
        c = 1.0 / (t * t) - (1.0 + math.cos(t)) / (2.0 * t * math.sin(t))
    return np.eye(3) + 0.5 * W + c * (W @ W)
