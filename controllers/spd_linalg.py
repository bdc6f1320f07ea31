"""Small symmetric-matrix kernels for the 1 kHz loop, compiled with Numba.

``numpy.linalg`` costs 3–10 µs per call on a 3×3 or 7×7 matrix, mostly in Python-side checks;
the LAPACK routines behind it cost well under 1 µs. A controller tick makes a dozen such calls,
so these kernels (Numba's ``np.linalg`` goes straight to LAPACK) keep it inside the Panda's
1 ms period. Each is callable from Python and from other Numba kernels alike. Inputs must be
symmetric; only their upper triangle is read. A matrix that is not positive definite raises
``numpy.linalg.LinAlgError``.
"""

from __future__ import annotations

import numpy as np
from numba import njit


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
    """Upper Cholesky factor U with a = Uᵀ U (strict lower triangle zero)."""
    return np.ascontiguousarray(np.linalg.cholesky(symmetric_from_upper(a)).T)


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
    """Inverse of a symmetric positive definite matrix via Cholesky: a⁻¹ = U⁻¹ U⁻ᵀ."""
    upper_inv = triangular_inverse(cholesky_upper(a))
    return upper_inv @ upper_inv.T


@njit(cache=True)
def spd_power(a: np.ndarray, exponent: float) -> np.ndarray:
    """a^exponent of a symmetric positive semidefinite matrix (eigenvalues clipped at 0)."""
    w, v = np.linalg.eigh(symmetric_from_upper(a))
    return (v * np.maximum(w, 0.0) ** exponent) @ v.T


@njit(cache=True)
def spd_sqrt(a: np.ndarray) -> np.ndarray:
    """Principal square root of a symmetric positive semidefinite matrix (eigenvalues clipped at 0)."""
    return spd_power(a, 0.5)
