"""Robust Levenberg–Marquardt for the arm model: iteratively reweighted least squares on
banded normal equations bordered by the constants, and the constants' covariance."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from perception.arm_model.problem import ArmProblem

#: Half-bandwidth of the joints' block of the normal equations: a second difference couples a
#: frame's 9 coordinates with those two frames away.
BANDWIDTH = 26


@dataclass
class Solution:
    """The solve's result: parameters ``x``, residuals ``fun``, the reweighted normal
    equations at ``x`` (:class:`NormalEquations`), the robust cost and evaluations."""

    x: np.ndarray
    fun: np.ndarray
    normal: NormalEquations
    cost: float
    nfev: int


@dataclass
class NormalEquations:
    """JᵀWJ and JᵀWr of the arm model, W the IRLS weights, in the shape
    :func:`solve_bordered_banded` solves: the joints' block banded (LAPACK's upper form,
    ``band[BANDWIDTH + i − j, j]`` = A[i, j], i ≤ j), the joints × constants border, the
    constants' corner; held parameters' rows and columns 0."""

    band: np.ndarray
    border: np.ndarray
    corner: np.ndarray
    gradient: np.ndarray

    def damped(self, lam: float, held: np.ndarray) -> NormalEquations:
        """A + diag(λ max(diag A, 1e-9)) (+ 1 on a held parameter's diagonal: its step 0)."""
        n = self.band.shape[1]
        band, corner = self.band.copy(), self.corner.copy()
        band[BANDWIDTH] += lam * np.maximum(band[BANDWIDTH], 1e-9)
        corner[np.diag_indices_from(corner)] += lam * np.maximum(np.diag(corner), 1e-9) + held[n:]
        return NormalEquations(band, self.border, corner, self.gradient)

    def diagonal(self) -> np.ndarray:
        return np.concatenate([self.band[BANDWIDTH], np.diag(self.corner)])


def depth_weight(r: np.ndarray, silhouette: np.ndarray) -> np.ndarray:
    """How much a depth residual r = (ẑ − z)/σ_z counts: a reading in front of the model's
    surface (r > 0) may be of something between the camera and the limb — it counts its
    silhouette weight (:func:`perception.arm_model.samples.silhouette_weight`); a reading
    behind it (r < 0) says the ray went on through where the model puts the limb, which no
    occluder explains — it counts fully. (Measured on the drawn sawing, seeds 1–5, with the
    surroundings then read at fixed radii: the silhouette weight both ways left the elbows of
    B's arms, half behind their own torso, 1.8–2.9 cm off, pulled onto it, and the wrists p95
    up to 9.3 cm; counting readings behind fully, 0.9–1.7 cm and up to 7.6 cm; half,
    elbows 1.2–2.2 cm.)"""
    return np.where(r < 0.0, 1.0, silhouette)


def depth_cost(r: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Each depth residual's robust cost w log(1 + r²) (Cauchy's, times its
    :func:`depth_weight` w from the silhouette weight ``weight``); its IRLS weight is
    w / (1 + r²)."""
    return depth_weight(r, weight) * np.log1p(r**2)


def irls_weight(r: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """The IRLS weight of each depth residual under :func:`depth_cost`: w / (1 + r²)."""
    return depth_weight(r, weight) / (1.0 + r**2)


def robust_cost(r: np.ndarray, weight: np.ndarray) -> float:
    """½ [Σ :func:`depth_cost` over the depth residuals (the first ``len(weight)``, w their
    silhouette weights) + Σ r_i² over the rest]."""
    n = len(weight)
    return 0.5 * float(np.sum(depth_cost(r[:n], weight)) + np.sum(r[n:] ** 2))


def solve_irls(
    problem: ArmProblem,
    x0,
    lower,
    upper,
    max_iter: int = 60,
    tol: float = 1e-7,
    step_tol: float = 0.0,
):
    """Levenberg–Marquardt on iteratively reweighted least squares: each step weighs the depth
    residuals by :func:`irls_weight` (Cauchy's, times :func:`depth_weight`) and solves the
    damped normal equations (A + λ diag A) δ = −g (:func:`solve_bordered_banded`); λ follows
    the gain ratio ϱ of the cost's actual to its predicted decrease (Nielsen's rule:
    λ ← λ max(1/3, 1 − (2ϱ − 1)³) on success, λ ← νλ, ν ← 2ν on failure). Stops when a step
    lowers the cost by less than ``tol`` (relative) or moves no joint coordinate by more
    than ``step_tol`` [m].

    A held parameter (equal bounds) is out of the step: its Jacobian column dropped, its step
    0. (Solved for and clipped back, each step minimised a model the clipped step was not: the
    cost fell by a fifth of the prediction, λ grew, the fit stopped short of its minimum.)"""
    v = problem.s.weight
    x = np.clip(x0, lower, upper)
    r = problem.residuals(x)
    cost = robust_cost(r, v)
    lam, nu, nfev = 1e-3, 2.0, 1
    held = (lower >= upper).astype(float)
    normal = normal_equations(problem, x, r, held)
    for _ in range(max_iter):
        g = normal.gradient
        improved = False
        for _ in range(8):
            damped = normal.damped(lam, held)
            step, _ = solve_bordered_banded(damped, -g)
            x_new = np.clip(x + step, lower, upper)
            r_new = problem.residuals(x_new)
            nfev += 1
            cost_new = robust_cost(r_new, v)
            if cost_new < cost:
                improved = True
                break
            lam *= nu
            nu *= 2.0
        if not improved:
            break
        decrease = (cost - cost_new) / max(cost, 1e-12)
        moved = float(np.abs(x_new - x)[: 9 * problem.T].max(initial=0.0))
        scale = lam * np.maximum(normal.diagonal(), 1e-9)
        predicted = 0.5 * float(step @ (scale * step - g))
        gain = (cost - cost_new) / max(predicted, 1e-300)
        x, r, cost = x_new, r_new, cost_new
        lam, nu = max(lam * max(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3), 1e-9), 2.0
        normal = normal_equations(problem, x, r, held)
        if decrease < tol or moved <= step_tol:
            break
    return Solution(x, r, normal, cost, nfev)


def normal_equations(
    problem: ArmProblem, x: np.ndarray, r: np.ndarray, held: np.ndarray
) -> NormalEquations:
    """JᵀWJ and JᵀWr at ``x`` (residuals ``r``), W the IRLS weights (the depth residuals'
    :func:`irls_weight`, the rest 1), accumulated row by row from the Jacobian's blocks
    (:meth:`ArmProblem.jacobian_rows`) straight into the banded form; the ``held`` (1)
    parameters' columns left out."""
    n, T = problem.n_depth, problem.T
    w = np.ones(len(r))
    w[:n] = irls_weight(r[:n], problem.s.weight)
    m = 9 * T
    k = len(held) - m
    out = NormalEquations(
        np.zeros((BANDWIDTH + 1, m)), np.zeros((m, k)), np.zeros((k, k)), np.zeros(m + k)
    )
    skip = held.astype(np.bool_)
    for rows, cols, vals in problem.jacobian_rows(x):
        _accumulate(
            np.ascontiguousarray(rows),
            np.ascontiguousarray(cols),
            np.ascontiguousarray(vals, dtype=float),
            problem.chain,
            problem.rho_column,
            w,
            r,
            skip,
            out.band,
            out.border,
            out.corner,
            out.gradient,
        )
    return out


@njit(cache=True, nogil=True)
def _accumulate(rows, cols, vals, chain, rho, w, r, held, band, border, corner, gradient):
    """Add the rows' w J_iᵀJ_i to (``band``, ``border``, ``corner``) and w J_iᵀ r_i to
    ``gradient`` (:class:`NormalEquations`), the rows ``vals`` at ``cols`` given with respect
    to the joints and chained here to the parameters (an entry v at column c adds
    v ``chain``[c] at column ``rho``, :attr:`ArmProblem.chain`); columns where ``held``
    skipped."""
    kd, m = band.shape[0] - 1, band.shape[1]
    k = cols.shape[1]
    ci = np.empty(k + 1, np.int64)
    vi = np.empty(k + 1)
    for i in range(len(rows)):
        ci[k], vi[k] = rho, 0.0
        for a in range(k):
            ci[a], vi[a] = cols[i, a], vals[i, a]
            vi[k] += vals[i, a] * chain[cols[i, a]]
        wi = w[rows[i]]
        for a in range(k + 1):
            ca, va = ci[a], vi[a]
            if held[ca] or va == 0.0:
                continue
            wv = wi * va
            gradient[ca] += wv * r[rows[i]]
            for b in range(k + 1):
                cb = ci[b]
                if held[cb]:
                    continue
                if ca < m and cb < m:
                    if ca <= cb:
                        if cb - ca > kd:
                            raise ValueError("a Jacobian row reaches past the band")
                        band[kd + ca - cb, cb] += wv * vi[b]
                elif ca < m:
                    border[ca, cb - m] += wv * vi[b]
                elif cb >= m:
                    corner[ca - m, cb - m] += wv * vi[b]


def solve_bordered_banded(A: NormalEquations, g: np.ndarray):
    """Solve A x = g for the normal equations of the arm model (:class:`NormalEquations`): the
    joints' block A_jj is banded (:data:`BANDWIDTH`), the constants border it. By the Schur
    complement S = A_cc − A_cj A_jj⁻¹ A_jc, with banded Cholesky solves. Returns (x, S⁻¹):
    S⁻¹ is the constants' block of A⁻¹ (their covariance when A is JᵀJ)."""
    n = A.band.shape[1]
    solved = solve_banded_spd(A.band, np.column_stack([g[:n], A.border]))
    y, Z = solved[:, 0], solved[:, 1:]
    cov = np.linalg.inv(A.corner - A.border.T @ Z)
    dc = cov @ (g[n:] - A.border.T @ y)
    return np.concatenate([y - Z @ dc, dc]), cov


@njit(cache=True, nogil=True)
def solve_banded_spd(upper: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """x with A x = rhs for a symmetric positive definite banded A, given in LAPACK's upper
    form (``upper[kd + i − j, j] = A[i, j]``, i ≤ j ≤ i + kd): the banded Cholesky
    factorisation A = L Lᵀ (n·kd²/2 multiply-adds, L's rows stored contiguously), then two
    triangular solves per column of ``rhs`` (n, m). LAPACK's unblocked ``pbtrf`` took 2–6×
    longer at this band width. Raises ``np.linalg.LinAlgError`` when A is not positive
    definite."""
    kd, n = upper.shape[0] - 1, upper.shape[1]
    rows = np.zeros((n, kd + 1))  # rows[i, kd − (i − k)] = L[i, k], k = i − kd … i
    for i in range(n):
        for k in range(max(0, i - kd), i + 1):
            rows[i, kd - i + k] = upper[kd + k - i, i]  # A[k, i], k ≤ i
    for i in range(n):
        for j in range(max(0, i - kd), i + 1):
            s = rows[i, kd - i + j]
            lo = max(0, i - kd)
            for k in range(lo, j):
                s -= rows[i, kd - i + k] * rows[j, kd - j + k]
            if j < i:
                rows[i, kd - i + j] = s / rows[j, kd]
            elif s > 0.0:
                rows[i, kd] = np.sqrt(s)
            else:
                raise np.linalg.LinAlgError("the banded matrix is not positive definite")
    m = rhs.shape[1]
    x = rhs.copy()
    acc = np.empty(m)  # row i of every column at once: x is row-major
    for i in range(n):  # L y = b
        acc[:] = x[i]
        for k in range(max(0, i - kd), i):
            lik = rows[i, kd - i + k]
            for c in range(m):
                acc[c] -= lik * x[k, c]
        x[i] = acc / rows[i, kd]
    for i in range(n - 1, -1, -1):  # Lᵀ x = y
        acc[:] = x[i]
        for k in range(i + 1, min(n, i + kd + 1)):
            lki = rows[k, kd - k + i]
            for c in range(m):
                acc[c] -= lki * x[k, c]
        x[i] = acc / rows[i, kd]
    return x


def constant_std(result: Solution, held: list[bool]) -> np.ndarray:
    """Standard deviations of the constants: the diagonal of their block of (JᵀWJ)⁻¹ at the
    solution (the Gauss–Newton covariance, the depth residuals weighted as in the last step);
    a held constant's is 0 (it was not estimated: its row and column are out of the normal
    equations, a 1 on its diagonal keeps them solvable)."""
    held = np.asarray(held)
    n = result.normal.band.shape[1]
    unit = np.concatenate([np.zeros(n), held.astype(float)])
    out = np.zeros(len(held))
    try:
        _, cov = solve_bordered_banded(result.normal.damped(0.0, unit), np.zeros(n + len(held)))
    except (np.linalg.LinAlgError, ValueError):
        out[~held] = np.nan
        return out
    out[~held] = np.sqrt(np.maximum(np.diag(cov)[~held], 0.0))
    return out
