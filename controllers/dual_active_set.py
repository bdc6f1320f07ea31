r"""A small dense strictly convex QP solved exactly by Goldfarb & Idnani's dual active-set
method, compiled: the torque QP of :mod:`controllers.torque_qp` inside the 1 kHz tick.

.. math::

    \min_x\ \tfrac12 x^T H x + g^T x \quad\text{s.t.}\quad
    \underline x \le x \le \overline x,\qquad l \le C x \le u

Each two-sided row is two one-sided constraints :math:`n_i^T x \ge b_i` (infinite bounds are
never violated). The method (Goldfarb & Idnani 1983, "A numerically stable dual method for
solving strictly convex quadratic programs") starts from the unconstrained minimum
:math:`x = -H^{-1} g` and adds the most violated constraint p at a time, moving along the
primal direction :math:`z = H^{-1} n_p - H^{-1} N r` (N: the active normals) and the dual one
:math:`r = (N^T H^{-1} N)^{-1} N^T H^{-1} n_p`, dropping an active constraint whose multiplier
would turn negative (a partial step); every iterate is the optimum of the constraints active
so far, so it ends in finitely many steps at the exact optimum, or proves the constraints
inconsistent (a violated constraint that no step can reach). The active normals stay linearly
independent, so :math:`N^T H^{-1} N` is positive definite; with at most 7 of them, it is
formed and factorised anew at each step (a few hundred flops) instead of updated.

ProxQP (``proxsuite``), an augmented-Lagrangian solver to a tolerance, solves the same
problems; this one is exact and runs inside the compiled tick: a tick that solves costs
≈ 3.5 µs (median) more than one that does not, with ProxQP through Python 70–90 µs more,
measured (``benchmarks/controller_tick.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from controllers.spd_linalg import (
    cholesky_solve,
    cholesky_upper,
    matmul,
    matvec,
    matvec_transposed,
    spd_inverse,
)

SOLVED = 0
INFEASIBLE = 1
MAX_ITERATIONS = 2
#: A constraint counts as violated below −(this × (1 + |b|)): rounding of an exactly active
#: constraint must not re-enter it.
VIOLATION_TOLERANCE = 1e-12
#: A constraint is linearly dependent on the active ones when its remaining primal direction's
#: curvature zᵀn_p is below this fraction of n_pᵀH⁻¹n_p.
DEPENDENCE_TOLERANCE = 1e-12


@njit(cache=True)
def _normal(k: int, n: int, C: np.ndarray) -> np.ndarray:
    """n_k: constraint k's row of [I; C], negated for an upper bound."""
    m = C.shape[0]
    row = k % (n + m)
    sign = 1.0 if k < n + m else -1.0
    normal = np.zeros(n)
    if row < n:
        normal[row] = sign
    else:
        for j in range(n):
            normal[j] = sign * C[row - n, j]
    return normal


@njit(cache=True)
def _bound(k: int, n: int, lb, ub, l, u) -> float:
    """b_k of constraint k: lb, l (lower rows) or −ub, −u (upper rows)."""
    m = l.shape[0]
    row = k % (n + m)
    if k < n + m:
        return lb[row] if row < n else l[row - n]
    return -(ub[row] if row < n else u[row - n])


@njit(cache=True)
def _most_violated(x, n, C, lb, ub, l, u, is_active) -> tuple[int, float]:
    """(k, slack n_kᵀx − b_k) of the most violated inactive constraint, or (−1, 0)."""
    m = C.shape[0]
    cx = matvec(C, x)
    worst, worst_k = 0.0, -1
    for k in range(2 * (n + m)):
        if is_active[k]:
            continue
        b = _bound(k, n, lb, ub, l, u)
        if not math.isfinite(b):
            continue
        row = k % (n + m)
        value = x[row] if row < n else cx[row - n]
        slack = value - b if k < n + m else -value - b
        if slack < -VIOLATION_TOLERANCE * (1.0 + abs(b)) and slack < worst:
            worst, worst_k = slack, k
    return worst_k, worst


@njit(cache=True)
def _directions(H_inv, normals, q, n_p) -> tuple[np.ndarray, np.ndarray]:
    """(z, r): primal z = H⁻¹n_p − H⁻¹N r and dual r = (NᵀH⁻¹N)⁻¹ NᵀH⁻¹n_p over the q active
    normals (columns of ``normals``)."""
    h_np = matvec(H_inv, n_p)
    if q == 0:
        return h_np, np.zeros(0)
    N = normals[:, :q]
    h_N = matmul(H_inv, N)  # H⁻¹N
    r = cholesky_solve(cholesky_upper(matmul(N.T, h_N)), matvec_transposed(N, h_np))
    return h_np - matvec(h_N, r), r


@njit(cache=True)
def solve_qp(H, g, C, l, u, lb, ub, max_iterations: int = 100) -> tuple[np.ndarray, int, int]:
    """(x, status, iterations) of the QP of this module: status :data:`SOLVED`,
    :data:`INFEASIBLE` (x: the last iterate, the optimum of a subset of the constraints) or
    :data:`MAX_ITERATIONS`. H must be symmetric positive definite (upper triangle read)."""
    n = g.shape[0]
    total = 2 * (n + C.shape[0])
    H_inv = spd_inverse(H)
    x = -matvec(H_inv, g)
    is_active = np.zeros(total, dtype=np.bool_)
    active = np.empty(n, dtype=np.int64)  # at most n independent active constraints
    multipliers = np.zeros(n)
    normals = np.empty((n, n))
    q = 0
    iterations = 0
    while iterations < max_iterations:
        p, slack = _most_violated(x, n, C, lb, ub, l, u, is_active)
        if p < 0:
            return x, SOLVED, iterations
        n_p = _normal(p, n, C)
        b_p = _bound(p, n, lb, ub, l, u)
        u_p = 0.0
        h_np = matvec(H_inv, n_p)
        h_pp = 0.0  # n_pᵀH⁻¹n_p: the scale of the dependence test
        for k in range(n):
            h_pp += n_p[k] * h_np[k]
        while iterations < max_iterations:  # steps until p is active
            iterations += 1
            z, r = _directions(H_inv, normals, q, n_p)
            curvature = 0.0
            for k in range(n):
                curvature += z[k] * n_p[k]
            # n active normals span the space: p depends on them, whatever rounding says
            independent = q < n and curvature > DEPENDENCE_TOLERANCE * h_pp
            full = -slack / curvature if independent else np.inf
            partial, drop = np.inf, -1
            for j in range(q):
                if r[j] > 0.0 and multipliers[j] / r[j] < partial:
                    partial, drop = multipliers[j] / r[j], j
            step = min(full, partial)
            if step == np.inf:
                return x, INFEASIBLE, iterations
            if full < np.inf:
                for k in range(n):
                    x[k] += step * z[k]
            for j in range(q):
                multipliers[j] -= step * r[j]
            u_p += step
            if step == full:  # p becomes active
                active[q] = p
                multipliers[q] = u_p
                normals[:, q] = n_p
                is_active[p] = True
                q += 1
                break
            is_active[active[drop]] = False  # partial step: drop, then go on with p
            for j in range(drop, q - 1):
                active[j] = active[j + 1]
                multipliers[j] = multipliers[j + 1]
                normals[:, j] = normals[:, j + 1]
            q -= 1
            value = 0.0
            for k in range(n):
                value += n_p[k] * x[k]
            slack = value - b_p
    return x, MAX_ITERATIONS, iterations
