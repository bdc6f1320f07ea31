r"""The Configuration-Dependent Stiffness (CDS) model of the human arm (Wu et al. 2020).

From shoulder s, elbow e and wrist w (m, in W): :math:`l = w - s`, :math:`r = e - s`,
:math:`n = r \times l`,

.. math::

    V = \left[\frac{l}{|l|},\ \frac{n \times l}{|n \times l|},\ \frac{n}{|n|}\right],\quad
    D_s = \frac{\mathrm{diag}(1,\ \alpha_1/d_1,\ \alpha_2 d_2)}{(\alpha_1/d_1 \cdot \alpha_2 d_2)^{1/3}},\quad
    K = A_{cc}\, V D_s V^T \ [N/m],

with :math:`d_1 = |l|` and :math:`d_2 = |n|/|l|` the elbow's distance to the shoulder–wrist
line. :math:`\det D_s = 1`, so :math:`A_{cc} = \det(K)^{1/3}` sets the ellipsoid's volume
(the common-mode stiffness, CMS) and :math:`D_s` only its shape. α1 [m] and α2 [1/m] are
subject parameters.

**Regularisation near a straight arm.** As the elbow approaches the shoulder–wrist line,
:math:`d_2 \to 0`: :math:`\alpha_2 d_2 \to 0` and the normalisation blows up, and the
directions of n and n × l become undefined. We use :math:`d_2^\epsilon = \sqrt{d_2^2 + \epsilon^2}`
and blend the two log-eigenvalues of the plane orthogonal to l toward their mean with weight
:math:`w = d_2^2/(d_2^2 + \epsilon^2)`:
:math:`\mu_{2,3}' = w\,\mu_{2,3} + (1 - w)(\mu_2 + \mu_3)/2`. The sum of log-eigenvalues is
unchanged (det D_s = 1 still holds exactly), and at :math:`d_2 = 0` the ellipsoid is round
about l, so the undefined directions no longer matter: K stays finite, SPD and continuous in
time through a straight arm. For :math:`d_2 \gg \epsilon` (default ε = 1 cm) the model is the
paper's. Frames with a segment shorter than ``min_segment`` or non-finite keypoints are marked
invalid and get the isotropic :math:`A_{cc} I` — never NaN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from learning.errors import LearningError


@dataclass(frozen=True)
class CDSParameters:
    """Subject parameters of the model.

    Attributes:
        alpha1: α1 [m] (median/major axis ratio ∝ α1/d1).
        alpha2: α2 [1/m] (minor/major axis ratio ∝ α2·d2).
        acc: A_cc [N/m], the co-contraction index (CMS), = det(K)^(1/3).
        epsilon: ε [m] of the straight-arm regularisation.
        min_segment: Shorter upper arm or shoulder–wrist vectors [m] make a frame invalid.
    """

    alpha1: float = 0.272
    alpha2: float = 1.314
    acc: float = 400.0
    epsilon: float = 0.01
    min_segment: float = 0.05

    def __post_init__(self) -> None:
        for name in ("alpha1", "alpha2", "acc", "epsilon", "min_segment"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise LearningError(f"CDS parameter {name} must be positive, got {value}")


#: Named parameter sets. α values identified per subject in the group's public code
#: (α1 ≈ 0.11–0.40 m, α2 ≈ 1.3–4.5 1/m); A_cc between relaxed (≈95 N/m) and co-contracted
#: (≈4000 N/m) arms. "paper-default" is the set quoted with the model.
SUBJECT_PARAMETERS: dict[str, CDSParameters] = {
    "paper-default": CDSParameters(alpha1=0.272, alpha2=1.314, acc=400.0),
    "relaxed": CDSParameters(alpha1=0.272, alpha2=1.314, acc=95.0),
    "co-contracted": CDSParameters(alpha1=0.272, alpha2=1.314, acc=4000.0),
    "compact-arm": CDSParameters(alpha1=0.11, alpha2=4.5, acc=400.0),
    "long-arm": CDSParameters(alpha1=0.40, alpha2=1.3, acc=400.0),
}


def subject_parameters(name: str) -> CDSParameters:
    try:
        return SUBJECT_PARAMETERS[name]
    except KeyError:
        raise LearningError(
            f"unknown CDS parameter set {name!r}; available: {', '.join(SUBJECT_PARAMETERS)}"
        ) from None


@dataclass(frozen=True)
class CDSResult:
    """CDS of T frames.

    Attributes:
        K: Stiffness (T, 3, 3) [N/m], SPD; A_cc·I on invalid frames.
        eigenvalues: (T, 3) [N/m], in the order of V's columns (l, n × l, n).
        eigenvectors: V (T, 3, 3), columns as in the paper.
        valid: (T,) frames where the model applies.
        d1, d2: Shoulder–wrist distance and elbow-to-line distance [m] (T,).
    """

    K: np.ndarray
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    valid: np.ndarray
    d1: np.ndarray
    d2: np.ndarray


def _unit(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(norm > 1e-12, v / np.maximum(norm, 1e-300), fallback)


def cds_stiffness(
    shoulder: np.ndarray,
    elbow: np.ndarray,
    wrist: np.ndarray,
    params: CDSParameters = CDSParameters(),
) -> CDSResult:
    """The CDS model of this module for (T, 3) keypoint arrays (or single (3,) points)."""
    s, e, w = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (shoulder, elbow, wrist))
    if not (s.shape == e.shape == w.shape and s.shape[-1] == 3):
        raise LearningError(
            f"shoulder, elbow and wrist must have the same (T, 3) shape, got {s.shape}, {e.shape}, {w.shape}"
        )
    finite = np.isfinite(s).all(-1) & np.isfinite(e).all(-1) & np.isfinite(w).all(-1)
    s, e, w = (np.where(finite[:, None], a, 0.0) for a in (s, e, w))
    l, r = w - s, e - s
    d1 = np.linalg.norm(l, axis=-1)
    valid = finite & (d1 >= params.min_segment) & (np.linalg.norm(r, axis=-1) >= params.min_segment)
    n = np.cross(r, l)
    d2 = np.linalg.norm(n, axis=-1) / np.maximum(d1, 1e-12)

    x_axis = np.array([1.0, 0.0, 0.0])
    v1 = _unit(l, x_axis)
    # a direction orthogonal to l for straight arms (its choice does not matter there: see above)
    helper = np.where(np.abs(v1[:, :1]) < 0.9, x_axis, np.array([0.0, 1.0, 0.0]))
    v3 = _unit(n, _unit(np.cross(v1, helper), x_axis))
    v2 = np.cross(v3, v1)  # = (n × l)/|n × l| for a non-degenerate arm
    V = np.stack([v1, v2, v3], axis=-1)

    eps = params.epsilon
    d1_safe = np.maximum(d1, params.min_segment)
    d2_reg = np.sqrt(d2**2 + eps**2)
    mu2 = np.log(params.alpha1 / d1_safe)
    mu3 = np.log(params.alpha2 * d2_reg)
    weight = d2**2 / (d2**2 + eps**2)
    mean = 0.5 * (mu2 + mu3)
    mu2, mu3 = weight * mu2 + (1 - weight) * mean, weight * mu3 + (1 - weight) * mean
    log_shape = np.stack([np.zeros_like(mu2), mu2, mu3], axis=-1)
    log_shape -= log_shape.mean(axis=-1, keepdims=True)  # divide by (1·λ2·λ3)^(1/3)
    eigenvalues = params.acc * np.exp(log_shape)
    K = np.einsum("tij,tj,tkj->tik", V, eigenvalues, V)
    K = 0.5 * (K + np.swapaxes(K, -1, -2))
    K[~valid] = params.acc * np.eye(3)
    eigenvalues[~valid] = params.acc
    V[~valid] = np.eye(3)
    return CDSResult(K, eigenvalues, V, valid, d1, d2)
