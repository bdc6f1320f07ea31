"""The loop-written small linear algebra of the 1 kHz tick against NumPy/SciPy on drawn
matrices: sizes 1–7, conditioning up to 1e8, repeated eigenvalues, zero and diagonal
matrices; non-positive-definite and NaN inputs raise."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import sqrtm

from controllers.spd_linalg import (
    cholesky_solve,
    cholesky_upper,
    congruence,
    matmul,
    matvec,
    matvec_transposed,
    spd_inverse,
    spd_power,
    spd_sqrt,
    symmetric_eigen,
)

seeds = st.integers(0, 2**32 - 1)
sizes = st.integers(1, 7)


def _spd(rng, n: int, condition: float) -> np.ndarray:
    """A random SPD matrix with eigenvalues log-spread over [1, condition]."""
    q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    w = np.exp(rng.uniform(0.0, np.log(condition), n))
    return (q * w) @ q.T


def _symmetric_with_repeats(rng, n: int) -> np.ndarray:
    """A symmetric matrix whose eigenvalues repeat (drawn from a set of two), some zero."""
    q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    w = rng.choice([0.0, rng.normal(scale=5.0)], size=n)
    return (q * w) @ q.T


@settings(max_examples=200, deadline=None)
@given(seeds, sizes, st.sampled_from([1.0, 1e3, 1e8]))
def test_cholesky_inverse_and_solve_match_numpy(seed, n, condition):
    rng = np.random.default_rng(seed)
    a = _spd(rng, n, condition)
    u = cholesky_upper(a)
    np.testing.assert_allclose(u, np.linalg.cholesky(a).T, atol=1e-12 * np.sqrt(condition))
    assert np.all(np.tril(u, -1) == 0.0)
    inverse = spd_inverse(a)
    np.testing.assert_array_equal(inverse, inverse.T)
    np.testing.assert_allclose(inverse @ a, np.eye(n), atol=1e-12 * condition)
    b = rng.normal(size=n)
    np.testing.assert_allclose(a @ cholesky_solve(u, b), b, atol=1e-12 * condition)


@pytest.mark.parametrize(
    "matrix",
    [
        np.array([[1.0, 2.0], [2.0, 1.0]]),  # indefinite
        np.zeros((3, 3)),
        np.diag([1.0, -1e-12, 1.0]),
        np.array([[1.0, np.nan], [np.nan, 1.0]]),
        np.array([[np.nan]]),
    ],
)
def test_cholesky_of_a_matrix_that_is_not_positive_definite_raises(matrix):
    with pytest.raises(np.linalg.LinAlgError):
        cholesky_upper(matrix)


@settings(max_examples=200, deadline=None)
@given(seeds, sizes, st.booleans())
def test_jacobi_eigendecomposition_reconstructs_the_matrix(seed, n, repeats):
    rng = np.random.default_rng(seed)
    a = _symmetric_with_repeats(rng, n) if repeats else rng.normal(size=(n, n))
    a = (a + a.T) / 2
    w, v = symmetric_eigen(a)
    scale = 1.0 + np.abs(a).max()
    np.testing.assert_allclose(v.T @ v, np.eye(n), atol=1e-13)
    np.testing.assert_allclose((v * w) @ v.T, a, atol=1e-13 * scale)
    np.testing.assert_allclose(np.sort(w), np.linalg.eigvalsh(a), atol=1e-13 * scale)


def test_jacobi_eigendecomposition_of_diagonal_and_zero_matrices_is_exact():
    w, v = symmetric_eigen(np.diag([3.0, -1.0, 2.0]))
    np.testing.assert_array_equal(w, [3.0, -1.0, 2.0])
    np.testing.assert_array_equal(v, np.eye(3))
    w, v = symmetric_eigen(np.zeros((3, 3)))
    np.testing.assert_array_equal(w, 0.0)


@settings(max_examples=100, deadline=None)
@given(seeds, st.integers(1, 6), st.sampled_from([1.0, 1e4]))
def test_spd_powers_match_scipy(seed, n, condition):
    rng = np.random.default_rng(seed)
    a = _spd(rng, n, condition)
    np.testing.assert_allclose(spd_sqrt(a), sqrtm(a).real, rtol=1e-10, atol=1e-12)
    root = spd_power(a, -0.5)
    np.testing.assert_allclose(root @ a @ root, np.eye(n), atol=1e-10 * np.sqrt(condition))


def test_spd_power_clips_negative_eigenvalues_at_zero():
    a = np.diag([4.0, -1.0, 9.0])
    np.testing.assert_allclose(spd_sqrt(a), np.diag([2.0, 0.0, 3.0]), atol=1e-15)


@settings(max_examples=100, deadline=None)
@given(seeds, sizes, sizes, sizes)
def test_products_match_numpy(seed, n, m, k):
    rng = np.random.default_rng(seed)
    a, b = rng.normal(size=(n, m)), rng.normal(size=(m, k))
    x, y = rng.normal(size=m), rng.normal(size=n)
    s = rng.normal(size=(m, m))
    np.testing.assert_allclose(matvec(a, x), a @ x, atol=1e-13)
    np.testing.assert_allclose(matvec_transposed(a, y), a.T @ y, atol=1e-13)
    np.testing.assert_allclose(matmul(a, b), a @ b, atol=1e-13)
    np.testing.assert_allclose(matvec(a.T, y), a.T @ y, atol=1e-13)  # any memory layout
    product = a @ s @ a.T
    np.testing.assert_allclose(np.triu(congruence(a, s)), np.triu(product), atol=1e-12)
    np.testing.assert_array_equal(congruence(a, s), congruence(a, s).T)
