r"""Vector representations of 3×3 SPD stiffness matrices, for a Euclidean GMM.

* ``cholesky`` (the paper): :math:`K = L L^T`,
  :math:`\hat L = [l_{11}, l_{21}, l_{22}, l_{31}, l_{32}, l_{33}]`. Decoding is PSD for any
  vector, but GMR far from the data extrapolates L linearly, so K grows quadratically and can
  lose rank where a diagonal entry of L crosses zero — the weakness the paper's conclusion
  names.
* ``spd`` (log-Euclidean Riemannian): :math:`\log K` (symmetric) Mandel-vectorised,
  :math:`[a_{11}, a_{22}, a_{33}, \sqrt2 a_{12}, \sqrt2 a_{13}, \sqrt2 a_{23}]` (an isometry of
  the Frobenius norm); decoding by the matrix exponential is SPD for any vector. Combined with
  GMR's far-field rule (:mod:`learning.gmr`) the result stays bounded far from the data.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from learning.errors import LearningError

Representation = Literal["cholesky", "spd"]
REPRESENTATIONS: tuple[str, ...] = ("cholesky", "spd")

_TRIL = (np.array([0, 1, 1, 2, 2, 2]), np.array([0, 0, 1, 0, 1, 2]))
_MANDEL_I = np.array([0, 1, 2, 0, 0, 1])
_MANDEL_J = np.array([0, 1, 2, 1, 2, 2])
_MANDEL_W = np.array([1.0, 1.0, 1.0, np.sqrt(2.0), np.sqrt(2.0), np.sqrt(2.0)])


def cholesky_vector(K: np.ndarray) -> np.ndarray:
    """(…, 3, 3) SPD → (…, 6) vectors of the lower Cholesky factor."""
    try:
        L = np.linalg.cholesky(np.asarray(K, dtype=float))
    except np.linalg.LinAlgError:
        raise LearningError("stiffness matrix is not positive definite") from None
    return L[..., _TRIL[0], _TRIL[1]]


def cholesky_matrix(v: np.ndarray) -> np.ndarray:
    """(…, 6) → K = L Lᵀ (…, 3, 3)."""
    v = np.asarray(v, dtype=float)
    L = np.zeros((*v.shape[:-1], 3, 3))
    L[..., _TRIL[0], _TRIL[1]] = v
    return L @ np.swapaxes(L, -1, -2)


def _sym_fn(a: np.ndarray, fn) -> np.ndarray:
    w, V = np.linalg.eigh(a)
    return (V * fn(w)[..., None, :]) @ np.swapaxes(V, -1, -2)


def log_vector(K: np.ndarray) -> np.ndarray:
    """(…, 3, 3) SPD → Mandel vector of log K (…, 6)."""
    K = np.asarray(K, dtype=float)
    if np.any(np.linalg.eigvalsh(K) <= 0):
        raise LearningError("stiffness matrix is not positive definite")
    A = _sym_fn(K, np.log)
    return A[..., _MANDEL_I, _MANDEL_J] * _MANDEL_W


def exp_matrix(v: np.ndarray) -> np.ndarray:
    """Mandel vector (…, 6) → exp of the symmetric matrix (…, 3, 3), always SPD."""
    v = np.asarray(v, dtype=float) / _MANDEL_W
    A = np.zeros((*v.shape[:-1], 3, 3))
    A[..., _MANDEL_I, _MANDEL_J] = v
    A[..., _MANDEL_J, _MANDEL_I] = v
    return _sym_fn(A, np.exp)


_CODECS = {"cholesky": (cholesky_vector, cholesky_matrix), "spd": (log_vector, exp_matrix)}


def _codec(representation: str):
    try:
        return _CODECS[representation]
    except KeyError:
        raise LearningError(
            f"unknown representation {representation!r}; use one of {REPRESENTATIONS}"
        ) from None


def encode(K: np.ndarray, representation: Representation) -> np.ndarray:
    """SPD matrices → vectors in ``representation``."""
    return _codec(representation)[0](K)


def decode(v: np.ndarray, representation: Representation) -> np.ndarray:
    """Vectors in ``representation`` → symmetric PSD (cholesky) or SPD (spd) matrices."""
    return _codec(representation)[1](v)
