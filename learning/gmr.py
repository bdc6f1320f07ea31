r"""Gaussian Mixture Regression: the conditional of a GMM, for any input/output split.

For a GMM :math:`p(\xi) = \sum_k \pi_k \mathcal N(\xi | \mu_k, \Sigma_k)` split into input I
and output O dimensions, the conditional :math:`p(\xi^O | \xi^I = x)` is a mixture with

.. math::

    h_k(x) = \frac{\pi_k \mathcal N(x|\mu_k^I, \Sigma_k^{II})}{\sum_j \pi_j \mathcal N(x|\mu_j^I, \Sigma_j^{II})},\quad
    \mu_k(x) = \mu_k^O + \Sigma_k^{OI} (\Sigma_k^{II})^{-1} (x - \mu_k^I),\quad
    \Sigma_k^{O|I} = \Sigma_k^{OO} - \Sigma_k^{OI} (\Sigma_k^{II})^{-1} \Sigma_k^{IO};

GMR returns its mean :math:`\hat\mu = \sum_k h_k \mu_k(x)` and covariance
:math:`\hat\Sigma = \sum_k h_k(\Sigma_k^{O|I} + \mu_k \mu_k^T) - \hat\mu\hat\mu^T` (the paper
uses the mean only; users ask for the variance too).

Numerics: :math:`h_k` is computed from log-densities with log-sum-exp, so it never underflows:
far from every component it tends to a one-hot on the component nearest in
:math:`\log \pi_k - \tfrac12 \text{Mahalanobis}^2 - \tfrac12\log\det`, and the plain mean keeps
extrapolating that component's linear regression (``far_field="extrapolate"``, the paper's
GMR).

**Input floor.** Demonstrations whose inputs lie on a thin curve (a clean wrist path in (y, z))
give components that are thin across it: a query a few millimetres off the curve is then many
Mahalanobis units from every component, and the responsibilities jump between components (or
between the pull and push branches of the curve). Each component's input covariance is
floored, :math:`\Sigma_k^{II} + (f\, s_{max})^2 I`, with :math:`s_{max}` the largest extent of the
demonstrated input box (the inputs share a unit: metres for wrist positions) and
f = ``input_floor`` (0.05: every component is at least 5 % of the demonstrated range wide in
every input direction, 1 cm for a 20 cm stroke). The regression gain
:math:`\Sigma^{OI}(\Sigma^{II})^{-1}` uses the floored marginal.

**Far field.** ``far_field="prior"`` blends toward the prior output distribution (mean
:math:`\bar\mu^O = \sum_k \pi_k \mu_k^O`) with weight β, a smoothstep of the distance of the
query from the demonstrated input box [lo, hi], in units of the box's largest extent
:math:`s_{max}` (the inputs share a unit): :math:`d = \lVert \max(0, lo - x, x - hi) \rVert / s_{max}`.
β = 1 for d ≤ ``near`` (0.25: anywhere inside the box and up to a quarter of its extent
beyond it, 5 cm for a 20 cm stroke — never inside the data), β = 0 for d ≥ ``far`` (1.0), C¹
in between: predictions stay bounded however far the
query, also for the Cholesky representation. The box is the model file's ``input_min`` /
``input_max`` (2nd–98th percentiles of the training inputs), or, for a bare GMM, the hull of
μ_k ± 2σ_k of the input marginals.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numba import njit

from learning.errors import LearningError


@njit(cache=True)
def conditional_terms(x, mu_i, chol_ii_inv, log_norm, mu_o, gain):
    """Everything the conditional needs at queries x (N, I), compiled (queried at 100 Hz per robot).

    Returns (m2 (N, K) squared Mahalanobis distances to the input marginals, log p(x) (N,),
    h (N, K) responsibilities, μ_k(x) (N, K, O) component regressions, GMR mean (N, O)).
    log p and h use log-sum-exp: h never underflows to all-zero for finite x.
    """
    n, n_in = x.shape
    k_count, n_out = mu_o.shape
    m2 = np.zeros((n, k_count))
    log_p = np.empty(n)
    h = np.empty((n, k_count))
    mu_k = np.empty((n, k_count, n_out))
    mean = np.zeros((n, n_out))
    diff = np.empty(n_in)
    for q in range(n):
        top = -np.inf
        for k in range(k_count):
            for a in range(n_in):
                diff[a] = x[q, a] - mu_i[k, a]
            for a in range(n_in):  # z = L⁻¹(x − μ)
                z = 0.0
                for b in range(n_in):
                    z += chol_ii_inv[k, a, b] * diff[b]
                m2[q, k] += z * z
            h[q, k] = log_norm[k] - 0.5 * m2[q, k]  # log π_k N(x | μ_k, Σ_k), for now
            top = max(top, h[q, k])
            for o in range(n_out):
                mu = mu_o[k, o]
                for a in range(n_in):
                    mu += gain[k, o, a] * diff[a]
                mu_k[q, k, o] = mu
        total = 0.0
        for k in range(k_count):
            total += np.exp(h[q, k] - top)
        log_p[q] = top + np.log(total)
        for k in range(k_count):
            h[q, k] = np.exp(h[q, k] - log_p[q])
            for o in range(n_out):
                mean[q, o] += h[q, k] * mu_k[q, k, o]
    return m2, log_p, h, mu_k, mean


@njit(cache=True)
def box_distances(x, lo, hi, extent_max):
    """d (N,): distance of each query x (N, I) from the box [lo, hi], over ``extent_max`` [-]."""
    n, n_in = x.shape
    d = np.empty(n)
    for q in range(n):
        total = 0.0
        for a in range(n_in):
            excess = max(0.0, lo[a] - x[q, a], x[q, a] - hi[a])
            total += excess * excess
        d[q] = np.sqrt(total) / extent_max
    return d


@njit(cache=True)
def smoothstep_weights(d, near, far):
    """β (N,): 1 for d ≤ near, 0 for d ≥ far, s²(3 − 2s) with s = (far − d)/(far − near) between."""
    out = np.empty(d.shape[0])
    for q in range(d.shape[0]):
        s = min(max((far - d[q]) / (far - near), 0.0), 1.0)
        out[q] = s * s * (3.0 - 2.0 * s)
    return out


@njit(cache=True)
def conditional_mean(
    x, mu_i, chol_ii_inv, log_norm, mu_o, gain, lo, hi, extent_max, near, far, prior_out, blend
):
    """The GMR mean (N, O) at queries x (N, I) in one compiled call; with ``blend`` blended
    toward ``prior_out`` by the far-field weight β (module docstring): β μ̂ + (1 − β) μ̄^O."""
    mean = conditional_terms(x, mu_i, chol_ii_inv, log_norm, mu_o, gain)[4]
    if blend:
        beta = smoothstep_weights(box_distances(x, lo, hi, extent_max), near, far)
        for q in range(mean.shape[0]):
            for o in range(mean.shape[1]):
                mean[q, o] = beta[q] * mean[q, o] + (1.0 - beta[q]) * prior_out[o]
    return mean


FarField = Literal["extrapolate", "prior"]


@dataclass(frozen=True)
class GaussianMixtureModel:
    """GMM parameters: priors (K,), means (K, D), covariances (K, D, D)."""

    priors: np.ndarray
    means: np.ndarray
    covariances: np.ndarray

    def __post_init__(self) -> None:
        p, m, c = self.priors, self.means, self.covariances
        if p.ndim != 1 or m.ndim != 2 or c.ndim != 3 or not (len(p) == len(m) == len(c)):
            raise LearningError(
                f"GMM shapes do not match: priors {p.shape}, means {m.shape}, covariances {c.shape}"
            )
        if c.shape[1:] != (m.shape[1], m.shape[1]):
            raise LearningError(
                f"covariances must be (K, D, D) with D = {m.shape[1]}, got {c.shape}"
            )
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(m)) and np.all(np.isfinite(c))):
            raise LearningError("GMM parameters contain non-finite values")
        if np.any(p <= 0) or abs(p.sum() - 1.0) > 1e-6:
            raise LearningError(f"priors must be positive and sum to 1, got sum {p.sum():.6g}")
        if np.any(np.linalg.eigvalsh(0.5 * (c + np.swapaxes(c, 1, 2))) <= 0):
            raise LearningError("every covariance must be symmetric positive definite")

    @property
    def n_components(self) -> int:
        return len(self.priors)

    @property
    def dim(self) -> int:
        return self.means.shape[1]


class GMR:
    """Conditional of a :class:`GaussianMixtureModel` given ``input_dims`` (module docstring).

    Args:
        input_box: (lo, hi) of the demonstrated inputs (I,) each, in input units; default the
            hull of the components' μ ± 2σ.
        input_floor: f of the input-covariance floor (f s_max)² I [-]; 0 = the plain GMM
            conditional.
        near: Where the far-field smoothstep starts, in box extents outside the box [-].
        far: Where it reaches the prior, in box extents [-].
    """

    def __init__(
        self,
        gmm: GaussianMixtureModel,
        input_dims,
        output_dims,
        input_box: tuple[np.ndarray, np.ndarray] | None = None,
        input_floor: float = 0.05,
        near: float = 0.25,
        far: float = 1.0,
    ):
        self.gmm = gmm
        self.input_dims = np.asarray(input_dims, dtype=int).ravel()
        self.output_dims = np.asarray(output_dims, dtype=int).ravel()
        dims = np.concatenate([self.input_dims, self.output_dims])
        if len(set(dims.tolist())) != len(dims) or dims.min() < 0 or dims.max() >= gmm.dim:
            raise LearningError(
                f"input_dims {self.input_dims.tolist()} and output_dims {self.output_dims.tolist()} "
                f"must be disjoint indices below D = {gmm.dim}"
            )
        if not 0 <= near < far:
            raise LearningError(f"need 0 <= near < far, got {near}, {far}")
        if not 0 <= input_floor < 1:
            raise LearningError(f"input_floor must be in [0, 1), got {input_floor}")
        i, o = self.input_dims, self.output_dims
        c = gmm.covariances
        s_ii = c[:, i][:, :, i]
        s_oi = c[:, o][:, :, i]
        s_oo = c[:, o][:, :, o]
        self._mu_i = gmm.means[:, i]
        self._mu_o = gmm.means[:, o]
        if input_box is None:
            sigma = np.sqrt(np.diagonal(s_ii, axis1=1, axis2=2))
            input_box = ((self._mu_i - 2 * sigma).min(axis=0), (self._mu_i + 2 * sigma).max(axis=0))
        lo, hi = (np.asarray(b, dtype=float).reshape(len(i)) for b in input_box)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi >= lo)):
            raise LearningError(f"input box must be finite with hi >= lo, got {lo}, {hi}")
        self.input_lo, self.input_hi = lo, hi
        self.input_extent = np.maximum(hi - lo, 1e-12)  # per input; s_max is its largest
        self._extent_max = float(self.input_extent.max())  # s_max
        s_ii = s_ii + (input_floor * self._extent_max) ** 2 * np.eye(len(i))[None]
        self._chol_ii = np.linalg.cholesky(s_ii)
        self._chol_ii_inv = np.linalg.inv(self._chol_ii)
        self._gain = s_oi @ np.linalg.inv(s_ii)  # Σ_OI Σ_II⁻¹ (K, O, I)
        self._cov_cond = s_oo - self._gain @ np.swapaxes(s_oi, 1, 2)
        log_det = 2.0 * np.sum(np.log(np.diagonal(self._chol_ii, axis1=1, axis2=2)), axis=1)
        self._log_norm = np.log(gmm.priors) - 0.5 * (len(i) * np.log(2 * np.pi) + log_det)
        self.near, self.far = near, far
        self._prior_out = gmm.priors @ self._mu_o

    @property
    def n_inputs(self) -> int:
        return len(self.input_dims)

    def _terms(self, x: np.ndarray) -> tuple[np.ndarray, ...]:
        """:func:`conditional_terms` at queries already validated by :meth:`_as_queries`."""
        return conditional_terms(
            x, self._mu_i, self._chol_ii_inv, self._log_norm, self._mu_o, self._gain
        )

    def box_distance(self, x) -> np.ndarray:
        """d(x) (N,): distance from the demonstrated input box in units of its largest extent
        [-] (0 inside)."""
        return box_distances(self._as_queries(x), self.input_lo, self.input_hi, self._extent_max)

    def far_field_weight(self, x) -> np.ndarray:
        """β(x) ∈ [0, 1] (N,): 1 up to ``near`` box extents from the data, 0 beyond ``far``."""
        return smoothstep_weights(self.box_distance(x), self.near, self.far)

    def _as_queries(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        x = x.reshape(1, -1) if x.ndim == 1 else x
        if x.ndim != 2 or x.shape[1] != self.n_inputs:
            raise LearningError(f"queries must be (N, {self.n_inputs}), got {np.shape(x)}")
        if not np.all(np.isfinite(x)):
            raise LearningError("queries contain NaN or inf")
        return x

    def mean(self, x: np.ndarray, prior: bool) -> np.ndarray:
        """The GMR mean (N, O) at queries x (N, I) already validated (finite float64), blended
        toward the prior far from the data when ``prior`` (:func:`conditional_mean`)."""
        return conditional_mean(
            x,
            self._mu_i,
            self._chol_ii_inv,
            self._log_norm,
            self._mu_o,
            self._gain,
            self.input_lo,
            self.input_hi,
            self._extent_max,
            self.near,
            self.far,
            self._prior_out,
            prior,
        )

    def responsibilities(self, x) -> np.ndarray:
        """h_k(x) (N, K), by log-sum-exp (rows sum to 1, never NaN for finite x)."""
        return self._terms(self._as_queries(x))[2]

    def predict(self, x, return_cov: bool = False, far_field: FarField = "extrapolate"):
        """Conditional mean (N, O) [and covariance (N, O, O)] at queries x (N, I)."""
        x = self._as_queries(x)
        if far_field not in ("prior", "extrapolate"):
            raise LearningError(f"far_field must be 'extrapolate' or 'prior', got {far_field!r}")
        if not return_cov:
            return self.mean(x, far_field == "prior")
        _, _, h, mu_k, mean = self._terms(x)
        if far_field == "prior":
            distance = box_distances(x, self.input_lo, self.input_hi, self._extent_max)
            beta = smoothstep_weights(distance, self.near, self.far)[:, None]
            mean_far = beta * mean + (1 - beta) * self._prior_out
        second = np.einsum("nk,koq->noq", h, self._cov_cond) + np.einsum(
            "nk,nko,nkq->noq", h, mu_k, mu_k
        )
        cov = second - np.einsum("no,nq->noq", mean, mean)
        if far_field == "prior":
            # mixture of the GMR conditional (weight β) and the prior output distribution
            prior_second = np.einsum("k,koq->oq", self.gmm.priors, self._cov_cond) + np.einsum(
                "k,ko,kq->oq", self.gmm.priors, self._mu_o, self._mu_o
            )
            total = (
                beta[..., None] * (cov + np.einsum("no,nq->noq", mean, mean))
                + (1 - beta[..., None]) * prior_second[None]
            )
            cov = total - np.einsum("no,nq->noq", mean_far, mean_far)
            mean = mean_far
        return mean, 0.5 * (cov + np.swapaxes(cov, 1, 2))


@dataclass(frozen=True)
class FitReport:
    """What EM did: the component count chosen, and BIC for each count tried."""

    n_components: int
    bic: dict[int, float]
    log_likelihood: float  # mean per sample [nats]
    converged: bool


def fit_gmm(
    data: np.ndarray,
    n_components: int | range = range(2, 11),
    seed: int = 0,
    reg_covar: float = 1e-6,
    max_iter: int = 500,
    progress=None,
) -> tuple[GaussianMixtureModel, FitReport]:
    """EM (scikit-learn, full covariances, k-means init, seeded); K by BIC over a range unless fixed.

    Args:
        data: (N, D) samples.
        n_components: A count, or the counts to try (the lowest BIC wins).
        progress: Optional callable(str) told about each count tried.
    """
    from sklearn.mixture import GaussianMixture

    data = np.asarray(data, dtype=float)
    if data.ndim != 2 or not np.all(np.isfinite(data)):
        raise LearningError(f"training data must be a finite (N, D) array, got shape {data.shape}")
    counts = [n_components] if isinstance(n_components, int) else list(n_components)
    counts = [k for k in counts if 0 < k <= len(data)]
    if not counts:
        raise LearningError(f"too few samples ({len(data)}) for the requested component counts")
    best, bic = None, {}
    for k in counts:
        gm = GaussianMixture(
            k,
            covariance_type="full",
            reg_covar=reg_covar,
            init_params="kmeans",
            random_state=seed,
            max_iter=max_iter,
        )
        gm.fit(data)
        bic[k] = float(gm.bic(data))
        if progress is not None:
            progress(f"K={k}: BIC {bic[k]:.1f}")
        if best is None or bic[k] < bic[best[0]]:
            best = (k, gm)
    k, gm = best
    model = GaussianMixtureModel(gm.weights_.copy(), gm.means_.copy(), gm.covariances_.copy())
    return model, FitReport(k, bic, float(gm.score(data)), bool(gm.converged_))
