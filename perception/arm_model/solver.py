"""Robust Levenberg–Marquardt for the arm model: iteratively reweighted least squares on
banded normal equations bordered by the constants, and the constants' covariance."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse
from numba import njit

from perception.arm_model.problem import ArmProblem


@dataclass
class Solution:
    x: np.ndarray
    fun: np.ndarray
    jac: scipy.sparse.csr_matrix
    cost: float
    nfev: int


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
    n, v = problem.n_depth, problem.s.weight
    x = np.clip(x0, lower, upper)
    r = problem.residuals(x)
    cost = robust_cost(r, v)
    lam, nu, nfev = 1e-3, 2.0, 1
    held = (lower >= upper).astype(float)
    jac = _drop_columns(problem.jacobian(x), held)
    for _ in range(max_iter):
        Jw, rw = _reweighted(r, jac, n, v)
        A = (Jw.T @ Jw).tocsc()
        g = Jw.T @ rw
        diag = A.diagonal()
        improved = False
        for _ in range(8):
            scale = lam * np.maximum(diag, 1e-9)
            damped = A + scipy.sparse.diags(scale + held)  # held: a row δ = 0
            step, _ = solve_bordered_banded(damped.tocsc(), -g, problem.T)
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
        predicted = 0.5 * float(step @ (scale * step - g))
        gain = (cost - cost_new) / max(predicted, 1e-300)
        x, r, cost = x_new, r_new, cost_new
        lam, nu = max(lam * max(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3), 1e-9), 2.0
        jac = _drop_columns(problem.jacobian(x), held)
        if decrease < tol or moved <= step_tol:
            break
    return Solution(x, r, _reweighted(r, jac, n, v)[0], cost, nfev)


def _drop_columns(jac: scipy.sparse.csr_matrix, held: np.ndarray) -> scipy.sparse.csr_matrix:
    """``jac`` with the columns where ``held`` is 1 zeroed (in place, on its stored values)."""
    jac.data *= (1.0 - held)[jac.indices]
    return jac


def _reweighted(r: np.ndarray, jac, n: int, silhouette: np.ndarray):
    """(√W J, √W r): the Jacobian and residuals weighted by the IRLS weights W (the first
    ``n``, the depth residuals, by :func:`irls_weight`; the rest 1)."""
    w = np.ones(len(r))
    w[:n] = irls_weight(r[:n], silhouette)
    return scipy.sparse.diags(np.sqrt(w)) @ jac, np.sqrt(w) * r


#: Half-bandwidth of the joints' block of the normal equations: a second difference couples a
#: frame's 9 coordinates with those two frames away.
BANDWIDTH = 26


def solve_bordered_banded(A: scipy.sparse.csc_matrix, g: np.ndarray, T: int):
    """Solve A x = g for the normal equations of the arm model: the joints' block A_jj (9T
    unknowns) is banded (:data:`BANDWIDTH`), the constants border it. By the Schur
    complement S = A_cc − A_cj A_jj⁻¹ A_jc, with banded Cholesky solves. Returns (x, S⁻¹):
    S⁻¹ is the constants' block of A⁻¹ (their covariance when A is JᵀJ)."""
    n = 9 * T
    coo = A.tocoo()
    inner = (coo.row < n) & (coo.col < n) & (coo.row <= coo.col)
    band = np.zeros((BANDWIDTH + 1, n))
    i, j = coo.row[inner], coo.col[inner]
    band[BANDWIDTH + i - j, j] = coo.data[inner]
    Ajc = A[:n, n:].toarray()
    Acc = A[n:, n:].toarray()
    rhs = np.column_stack([g[:n], Ajc])
    solved = solve_banded_spd(band, rhs)
    y, Z = solved[:, 0], solved[:, 1:]
    schur = Acc - Ajc.T @ Z
    cov = np.linalg.inv(schur)
    dc = cov @ (g[n:] - Ajc.T @ y)
    return np.concatenate([y - Z @ dc, dc]), cov


@njit(cache=True)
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
    x = rhs.copy()
    for c in range(x.shape[1]):
        for i in range(n):  # L y = b
            s = x[i, c]
            for k in range(max(0, i - kd), i):
                s -= rows[i, kd - i + k] * x[k, c]
            x[i, c] = s / rows[i, kd]
        for i in range(n - 1, -1, -1):  # Lᵀ x = y
            s = x[i, c]
            for k in range(i + 1, min(n, i + kd + 1)):
                s -= rows[k, kd - k + i] * x[k, c]
            x[i, c] = s / rows[i, kd]
    return x


def constant_std(result, T: int, held: list[bool]) -> np.ndarray:
    """Standard deviations of the constants: the diagonal of their block of (JᵀJ)⁻¹ at the
    solution (the Gauss–Newton covariance, the depth residuals weighted as in the last step),
    the held constants' columns removed (their std is 0: they were not estimated)."""
    jac = scipy.sparse.csc_matrix(result.jac)
    keep = np.ones(jac.shape[1], bool)
    keep[9 * T :][np.asarray(held)] = False
    normal = (jac[:, keep].T @ jac[:, keep]).tocsc()
    out = np.zeros(5)
    free = ~np.asarray(held)
    try:
        _, cov = solve_bordered_banded(normal, np.zeros(int(keep.sum())), T)
    except (np.linalg.LinAlgError, ValueError):
        out[free] = np.nan
        return out
    out[free] = np.sqrt(np.maximum(np.diag(cov), 0.0))
    return out
