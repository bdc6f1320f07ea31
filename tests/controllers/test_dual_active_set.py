"""The compiled dual active-set QP against ProxQP and against the optimality conditions, on
drawn problems shaped like the torque QP (H = M⁻¹ of a drawn SPD M, C = H, boxes drawn around
a feasible point or not, some bounds infinite, some rows with equal bounds)."""

from __future__ import annotations

import numpy as np
import proxsuite
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import lsq_linear

from controllers.dual_active_set import INFEASIBLE, SOLVED, solve_qp

N = 7


def _problem(seed: int, equal_rows: bool):
    """A torque-QP-shaped problem whose constraints hold at a drawn point x₀, and its target."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(N, N))
    M = a @ a.T + rng.uniform(0.05, 3.0) * np.eye(N)
    H = np.linalg.inv(M)
    H = (H + H.T) / 2
    x0 = rng.normal(scale=20.0, size=N)
    width = rng.uniform(0.0, 10.0, size=N)
    lb, ub = x0 - rng.uniform(0, 1, N) * width, x0 + rng.uniform(0, 1, N) * width
    cx0 = H @ x0
    scale = np.abs(cx0).max() + 1.0
    l, u = cx0 - rng.uniform(0, 0.5, N) * scale, cx0 + rng.uniform(0, 0.5, N) * scale
    lb[rng.random(N) < 0.2] = -np.inf
    u[rng.random(N) < 0.2] = np.inf
    if equal_rows:
        k = rng.integers(N)
        lb[k] = ub[k] = x0[k]
    target = x0 + rng.normal(scale=rng.choice([1.0, 30.0, 300.0]), size=N)
    return H, -(H @ target), H.copy(), l, u, lb, ub


def _proxqp(H, g, C, l, u, lb, ub):
    qp = proxsuite.proxqp.dense.QP(N, 0, N, True)
    qp.settings.eps_abs = 1e-9
    qp.settings.eps_rel = 0.0
    qp.settings.max_iter = 20_000
    # its default infeasibility thresholds call feasible problems here primal infeasible
    # (seed 1: GI's x violates nothing by more than 4e-15)
    qp.settings.eps_primal_inf = qp.settings.eps_dual_inf = 1e-12
    big = 1e6  # ProxQP takes no infinite bounds (and 1e20 spoils its scaling)
    clipped = [np.clip(b, -big, big) for b in (l, u, lb, ub)]
    qp.init(H, g, None, None, C, *clipped)
    qp.solve()
    return qp.results.x.copy(), qp.results.info.status


def _violation(x, C, l, u, lb, ub) -> float:
    cx = C @ x
    return float(max((lb - x).max(), (x - ub).max(), (l - cx).max(), (cx - u).max(), 0.0))


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 2**32 - 1), st.booleans())
def test_feasible_problems_are_solved_to_proxqps_optimum(seed, equal_rows):
    H, g, C, l, u, lb, ub = _problem(seed, equal_rows)
    x, status, _ = solve_qp(H, g, C, l, u, lb, ub)
    assert status == SOLVED
    scale = 1.0 + np.abs(x).max()
    assert _violation(x, C, l, u, lb, ub) <= 1e-9 * scale
    reference, prox_status = _proxqp(H, g, C, l, u, lb, ub)
    if prox_status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
        return  # ProxQP calls some of these infeasible (seed 986930092); x above is feasible
    # ProxQP stops on its residuals, not on x: over 2000 draws its x and this one's differed
    # by > 1e-6 · scale twice (5e-5 · scale; there this x met the KKT conditions to 1e-14 and
    # ProxQP's to 0.2); nor the costs: its x may violate a constraint by its tolerance and so
    # cost 1e-8 less. The KKT test below shows x optimal.
    np.testing.assert_allclose(x, reference, atol=1e-4 * scale)


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 2**32 - 1), st.booleans())
def test_the_solution_meets_the_kkt_conditions(seed, equal_rows):
    """Hx + g = Σ μ_i n_i with μ ≥ 0 over the constraints active at x (stationarity, dual
    feasibility and complementarity): the gradient is a non-negative combination of the
    active normals, found by bounded least squares (SciPy's ``nnls`` hangs on some of these)."""
    H, g, C, l, u, lb, ub = _problem(seed, equal_rows)
    x, status, _ = solve_qp(H, g, C, l, u, lb, ub)
    assert status == SOLVED
    cx = C @ x
    rows = np.vstack([np.eye(N), C])
    value = np.concatenate([x, cx])
    lower = np.concatenate([lb, l])
    upper = np.concatenate([ub, u])
    tol = 1e-8 * (1.0 + np.abs(value))
    normals = [rows[i] for i in range(2 * N) if value[i] - lower[i] <= tol[i]]
    normals += [-rows[i] for i in range(2 * N) if upper[i] - value[i] <= tol[i]]
    gradient = H @ x + g
    if not normals:
        np.testing.assert_allclose(gradient, 0.0, atol=1e-9 * (1 + np.abs(g).max()))
        return
    fit = lsq_linear(np.array(normals).T, gradient, bounds=(0.0, np.inf), method="bvls")
    assert np.linalg.norm(fit.fun) <= 1e-7 * (1.0 + np.linalg.norm(g))


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_inconsistent_constraints_are_reported(seed):
    """The box on x forbids every x that the rows' bounds allow (a row of C pushed past the
    most the box can reach): INFEASIBLE, by construction. (ProxQP takes 70–90 s on each.)"""
    H, g, C, l, u, lb, ub = _problem(seed, equal_rows=False)
    lb, ub = np.where(np.isfinite(lb), lb, ub - 5.0), ub
    k = int(np.random.default_rng(seed).integers(N))
    reach = np.where(C[k] > 0, C[k] * ub, C[k] * lb).sum()  # max of C_k x over the box
    l, u = l.copy(), u.copy()
    l[k], u[k] = reach + 1.0, np.inf
    _, status, _ = solve_qp(H, g, C, l, u, lb, ub)
    assert status == INFEASIBLE


def test_an_unconstrained_optimum_inside_the_limits_takes_no_step():
    H, g, C, *_ = _problem(7, equal_rows=False)
    target = -np.linalg.solve(H, g)
    inf = np.full(N, np.inf)
    x, status, iterations = solve_qp(H, g, C, -inf, inf, target - 1.0, target + 1.0)
    assert (status, iterations) == (SOLVED, 0)
    np.testing.assert_allclose(x, target, rtol=1e-12, atol=1e-9)
