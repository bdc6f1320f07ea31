"""Small dense-matrix kernels for the 1 kHz loop, compiled with Numba, written as plain loops.

``numpy.linalg`` costs 3–10 µs per call on a 3×3 or 7×7 matrix, mostly in Python-side checks;
inside a Numba kernel, ``@``, ``np.linalg.cholesky`` and ``np.linalg.eigh`` still go through
BLAS/LAPACK wrappers that copy and check their arguments: 0.27 µs for one 7×7 matrix–vector
product, 0.5 µs for a 7×7 Cholesky factor and 1.6 µs for a 3×3 eigendecomposition, measured,
against a few tens of nanoseconds for the loops below at these sizes. A controller tick makes
a few dozen such operations. Each kernel is callable from Python and from other Numba kernels
alike. Symmetric inputs have only their upper triangle read. A matrix that is not positive
definite raises ``numpy.linalg.LinAlgError``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Jacobi sweeps stop once the off-diagonal Frobenius norm is below this fraction of the
#: matrix's (the eigenvalues are then exact to rounding: the error is second order in it).
_JACOBI_TOLERANCE = 1e-16
_JACOBI_MAX_SWEEPS = 30


@njit(cache=True)
def matvec(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """a x for a (n, m), x (m,) → (n,)."""
    n, m = a.shape
    out = np.empty(n)
    for i in range(n):
        s = 0.0
        for k in range(m):
            s += a[i, k] * x[k]
        out[i] = s
    return out


@njit(cache=True)
def matvec_transposed(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """aᵀ x for a (n, m), x (n,) → (m,)."""
    n, m = a.shape
    out = np.zeros(m)
    for k in range(n):
        xk = x[k]
        for i in range(m):
            out[i] += a[k, i] * xk
    return out


@njit(cache=True)
def matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a b for a (n, k), b (k, m) → (n, m)."""
    n, kk = a.shape
    m = b.shape[1]
    out = np.zeros((n, m))
    for i in range(n):
        for k in range(kk):
            aik = a[i, k]
            for j in range(m):
                out[i, j] += aik * b[k, j]
    return out


@njit(cache=True)
def congruence(a: np.ndarray, s: np.ndarray) -> np.ndarray:
    """The upper triangle of a s aᵀ for a (n, m) and s (m, m), mirrored → (n, n): the
    product itself when s is symmetric, symmetric by construction."""
    n, m = a.shape
    out = np.empty((n, n))
    row = np.empty(m)
    for i in range(n):
        for j in range(m):
            t = 0.0
            for k in range(m):
                t += a[i, k] * s[k, j]
            row[j] = t
        for p in range(i, n):
            t = 0.0
            for j in range(m):
                t += row[j] * a[p, j]
            out[i, p] = out[p, i] = t
    return out


@njit(cache=True)
def symmetric_from_upper(a: np.ndarray) -> np.ndarray:
    """New symmetric matrix from the upper triangle of ``a`` (the lower one is ignored)."""
    n = a.shape[0]
    out = np.empty((n, n))
    for i in range(n):
        for j in range(i, n):
            out[i, j] = out[j, i] = a[i, j]
    return out


@njit(cache=True)
def cholesky_upper(a: np.ndarray) -> np.ndarray:
    """Upper Cholesky factor U with a = Uᵀ U (strict lower triangle zero):
    U_jj = √(a_jj − Σ_{k<j} U_kj²), U_ji = (a_ji − Σ_{k<j} U_kj U_ki) / U_jj for i > j."""
    n = a.shape[0]
    u = np.zeros((n, n))
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s -= u[k, j] * u[k, j]
        if not s > 0.0:  # also NaN
            raise np.linalg.LinAlgError("Matrix is not positive definite.")
        d = math.sqrt(s)
        u[j, j] = d
        for i in range(j + 1, n):
            s = a[j, i]
            for k in range(j):
                s -= u[k, j] * u[k, i]
            u[j, i] = s / d
    return u


@njit(cache=True)
def cholesky_solve(upper: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x (n,) with (Uᵀ U) x = b (n,), from an upper factor U: Uᵀ y = b forward, U x = y back."""
    n = b.shape[0]
    y = np.empty(n)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= upper[k, i] * y[k]
        y[i] = s / upper[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= upper[i, k] * x[k]
        x[i] = s / upper[i, i]
    return x


@njit(cache=True)
def triangular_inverse(upper: np.ndarray) -> np.ndarray:
    """Inverse of a non-singular upper-triangular matrix (back substitution, upper triangular)."""
    n = upper.shape[0]
    inv = np.zeros((n, n))
    for j in range(n):
        inv[j, j] = 1.0 / upper[j, j]
        for i in range(j - 1, -1, -1):
            s = 0.0
            for k in range(i + 1, j + 1):
                s += upper[i, k] * inv[k, j]
            inv[i, j] = -s / upper[i, i]
    return inv


@njit(cache=True)
def spd_inverse(a: np.ndarray) -> np.ndarray:
    """Inverse of a symmetric positive definite matrix via Cholesky: a⁻¹ = U⁻¹ U⁻ᵀ
    (symmetric by construction)."""
    w = triangular_inverse(cholesky_upper(a))
    n = w.shape[0]
    out = np.empty((n, n))
    for i in range(n):
        for j in range(i, n):
            s = 0.0
            for k in range(j, n):  # w is upper triangular: w_ik w_jk ≠ 0 only for k ≥ max(i, j)
                s += w[i, k] * w[j, k]
            out[i, j] = out[j, i] = s
    return out


@njit(cache=True)
def symmetric_eigen(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues w (n,) and orthonormal eigenvectors V (n, n) (columns) of a symmetric
    matrix, a = V diag(w) Vᵀ, by cyclic Jacobi rotations (Golub & Van Loan §8.5): each zeroes
    one off-diagonal entry; sweeps until the off-diagonal norm is below
    ``_JACOBI_TOLERANCE`` × ‖a‖_F. Eigenvalues unsorted."""
    A = symmetric_from_upper(a)
    n = A.shape[0]
    V = np.eye(n)
    total = 0.0
    for i in range(n):
        for j in range(n):
            total += A[i, j] * A[i, j]
    for _ in range(_JACOBI_MAX_SWEEPS):
        off = 0.0
        for p in range(n - 1):
            for q in range(p + 1, n):
                off += 2.0 * A[p, q] * A[p, q]
        if off <= _JACOBI_TOLERANCE * _JACOBI_TOLERANCE * total:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = A[p, q]
                if apq == 0.0:
                    continue
                tau = (A[q, q] - A[p, p]) / (2.0 * apq)
                t = (1.0 if tau >= 0.0 else -1.0) / (abs(tau) + math.sqrt(1.0 + tau * tau))
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = t * c
                for k in range(n):  # A ← A G (columns p, q)
                    akp, akq = A[k, p], A[k, q]
                    A[k, p] = c * akp - s * akq
                    A[k, q] = s * akp + c * akq
                for k in range(n):  # A ← Gᵀ A (rows p, q)
                    apk, aqk = A[p, k], A[q, k]
                    A[p, k] = c * apk - s * aqk
                    A[q, k] = s * apk + c * aqk
                for k in range(n):
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq
    w = np.empty(n)
    for i in range(n):
        w[i] = A[i, i]
    return w, V


@njit(cache=True)
def spd_power(a: np.ndarray, exponent: float) -> np.ndarray:
    """a^exponent = V diag(max(w, 0)^exponent) Vᵀ of a symmetric positive semidefinite matrix
    (eigenvalues clipped at 0)."""
    w, V = symmetric_eigen(a)
    n = w.shape[0]
    scaled = np.empty(n)
    for i in range(n):
        scaled[i] = max(w[i], 0.0) ** exponent
    out = np.empty((n, n))
    for i in range(n):
        for j in range(i, n):
            s = 0.0
            for k in range(n):
                s += V[i, k] * scaled[k] * V[j, k]
            out[i, j] = out[j, i] = s
    return out


@njit(cache=True)
def spd_sqrt(a: np.ndarray) -> np.ndarray:
    """Principal square root of a symmetric positive semidefinite matrix (eigenvalues clipped at 0)."""
    return spd_power(a, 0.5)
