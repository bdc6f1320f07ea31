"""Small symmetric-matrix kernels for the 1 kHz loop, straight on LAPACK.

``numpy.linalg`` costs 3–10 µs per call on a 3×3 or 7×7 matrix, mostly in Python-side checks;
the LAPACK routines behind it cost well under 1 µs. A controller tick makes a dozen such calls,
so these wrappers keep it inside the Panda's 1 ms period. The two kernels that the compiled
tick code calls (:func:`symmetric_from_upper`, :func:`cholesky_solve`) are Numba functions,
callable from Python and from other Numba kernels alike. Inputs must be symmetric; only
their upper triangle is read.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.linalg import lapack


@njit(cache=True)
def symmetric_from_upper(a: np.ndarray) -> np.ndarray:
    """New symmetric matrix from the upper triangle of ``a`` (the lower one is ignored)."""
    n = a.shape[0]
    out = np.empty((n, n))
    for i in range(n):
        for j in range(i, n):
            out[i, j] = out[j, i] = a[i, j]
    return out


def cholesky_upper(a: np.ndarray) -> np.ndarray:
    """Upper Cholesky factor U with a = Uᵀ U (strict lower triangle zero)."""
    c, info = lapack.dpotrf(a, lower=0, clean=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"matrix is not positive definite (potrf info {info})")
    return c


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


def spd_inverse(a: np.ndarray) -> np.ndarray:
    """Inverse of a symmetric positive definite matrix via Cholesky (LAPACK potrf/potri)."""
    inv, info = lapack.dpotri(cholesky_upper(a), lower=0)
    if info != 0:
        raise np.linalg.LinAlgError(f"potri failed (info {info})")
    return symmetric_from_upper(inv)


def triangular_inverse(upper: np.ndarray) -> np.ndarray:
    """Inverse of an upper-triangular matrix (LAPACK trtri)."""
    inv, info = lapack.dtrtri(upper, lower=0)
    if info != 0:
        raise np.linalg.LinAlgError(f"singular triangular matrix (trtri info {info})")
    return inv


def spd_power(a: np.ndarray, exponent: float) -> np.ndarray:
    """a^exponent of a symmetric positive semidefinite matrix (eigenvalues clipped at 0)."""
    w, v, info = lapack.dsyevd(a, compute_v=1, lower=0)
    if info != 0:
        raise np.linalg.LinAlgError(f"syevd failed (info {info})")
    return (v * np.maximum(w, 0.0) ** exponent) @ v.T


def spd_sqrt(a: np.ndarray) -> np.ndarray:
    """Principal square root of a symmetric positive semidefinite matrix (eigenvalues clipped at 0)."""
    return spd_power(a, 0.5)
