"""Small symmetric-matrix kernels for the 1 kHz loop, straight on LAPACK.

``numpy.linalg`` costs 3–10 µs per call on a 3×3 or 7×7 matrix, mostly in Python-side checks;
the LAPACK routines behind it cost well under 1 µs. A controller tick makes a dozen such calls,
so these wrappers keep it inside the Panda's 1 ms period. Inputs must be symmetric; only
their upper triangle is read.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

_LOWER = {n: np.tril_indices(n, -1) for n in (3, 6, 7)}


def symmetrize_upper(a: np.ndarray) -> np.ndarray:
    """Copy of ``a`` with its strict lower triangle replaced by the upper one's mirror."""
    out = np.array(a, dtype=float, copy=True)
    lower = _LOWER.get(out.shape[0]) or np.tril_indices(out.shape[0], -1)
    out[lower] = out.T[lower]
    return out


def spd_inverse(a: np.ndarray) -> np.ndarray:
    """Inverse of a symmetric positive definite matrix via Cholesky (LAPACK potrf/potri)."""
    c, info = lapack.dpotrf(a, lower=0, clean=0)
    if info != 0:
        raise np.linalg.LinAlgError(f"matrix is not positive definite (potrf info {info})")
    inv, info = lapack.dpotri(c, lower=0)
    if info != 0:
        raise np.linalg.LinAlgError(f"potri failed (info {info})")
    return symmetrize_upper(inv)


def cholesky_upper(a: np.ndarray) -> np.ndarray:
    """Upper Cholesky factor U with a = Uᵀ U."""
    c, info = lapack.dpotrf(a, lower=0, clean=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"matrix is not positive definite (potrf info {info})")
    return c


def triangular_inverse(upper: np.ndarray) -> np.ndarray:
    """Inverse of an upper-triangular matrix (LAPACK trtri)."""
    inv, info = lapack.dtrtri(upper, lower=0)
    if info != 0:
        raise np.linalg.LinAlgError(f"singular triangular matrix (trtri info {info})")
    return inv


def spd_sqrt(a: np.ndarray) -> np.ndarray:
    """Principal square root of a symmetric positive semidefinite matrix (eigenvalues clipped at 0)."""
    w, v, info = lapack.dsyevd(a, compute_v=1, lower=0)
    if info != 0:
        raise np.linalg.LinAlgError(f"syevd failed (info {info})")
    return (v * np.sqrt(np.maximum(w, 0.0))) @ v.T
