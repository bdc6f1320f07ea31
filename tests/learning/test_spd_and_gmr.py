from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from learning.errors import LearningError
from learning.gmr import GMR, GaussianMixtureModel, fit_gmm
from learning.spd import cholesky_vector, decode, encode, exp_matrix, log_vector


def random_spd(rng, n=3):
    a = rng.normal(size=(n, n))
    return a @ a.T + 0.1 * np.eye(n)


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["cholesky", "spd"]))
def test_round_trips(seed, rep):
    K = random_spd(np.random.default_rng(seed)) * 500.0
    np.testing.assert_allclose(decode(encode(K, rep), rep), K, rtol=1e-9, atol=1e-9)


def test_cholesky_vector_layout_and_mandel_isometry():
    L = np.array([[2.0, 0, 0], [0.5, 3.0, 0], [-1.0, 0.25, 4.0]])
    np.testing.assert_allclose(cholesky_vector(L @ L.T), [2.0, 0.5, 3.0, -1.0, 0.25, 4.0])
    rng = np.random.default_rng(0)
    A, B = random_spd(rng), random_spd(rng)
    la, lb = log_vector(A), log_vector(B)
    from scipy.linalg import logm

    assert np.linalg.norm(la - lb) == pytest.approx(
        np.linalg.norm(np.real(logm(A) - logm(B))), rel=1e-9
    )
    assert np.all(np.linalg.eigvalsh(exp_matrix(rng.normal(size=6) * 5)) > 0)
    with pytest.raises(LearningError, match="positive definite"):
        encode(-np.eye(3), "spd")


def single_gaussian(rng, d=4):
    mean = rng.normal(size=d)
    cov = random_spd(rng, d)
    return GaussianMixtureModel(np.array([1.0]), mean[None], cov[None]), mean, cov


def test_single_gaussian_gives_the_analytic_conditional():
    rng = np.random.default_rng(1)
    gmm, mu, S = single_gaussian(rng)
    i, o = [0, 2], [1, 3]
    g = GMR(gmm, i, o, input_floor=0.0)  # the plain conditional
    x = rng.normal(size=(5, 2))
    mean, cov = g.predict(x, return_cov=True)
    gain = S[np.ix_(o, i)] @ np.linalg.inv(S[np.ix_(i, i)])
    np.testing.assert_allclose(mean, mu[o] + (x - mu[i]) @ gain.T, atol=1e-12)
    expected = S[np.ix_(o, o)] - gain @ S[np.ix_(i, o)]
    np.testing.assert_allclose(cov, np.broadcast_to(expected, (5, 2, 2)), atol=1e-12)


def test_linear_gaussian_model_is_recovered_by_em():
    rng = np.random.default_rng(2)
    x = rng.uniform(-1, 1, size=(3000, 1))
    y = 2.0 * x[:, 0] - 0.5 + 0.05 * rng.normal(size=3000)
    gmm, report = fit_gmm(np.column_stack([x, y]), 1, seed=0)
    mean, cov = GMR(gmm, [0], [1], input_floor=0.0).predict(
        np.array([[0.3], [-0.7]]), return_cov=True
    )
    np.testing.assert_allclose(mean[:, 0], [0.1, -1.9], atol=0.01)
    np.testing.assert_allclose(np.sqrt(cov[:, 0, 0]), 0.05, rtol=0.1)
    assert report.n_components == 1 and report.converged


def test_sine_is_recovered_with_small_error_and_bic_picks_several_components():
    rng = np.random.default_rng(3)
    t = rng.uniform(0, 2 * np.pi, 2000)
    y = np.sin(t) + 0.02 * rng.normal(size=t.size)
    gmm, report = fit_gmm(np.column_stack([t, y]), range(1, 12), seed=0)
    q = np.linspace(0.2, 2 * np.pi - 0.2, 200)[:, None]
    pred = GMR(gmm, [0], [1], input_floor=0.0).predict(q)[:, 0]
    assert np.sqrt(np.mean((pred - np.sin(q[:, 0])) ** 2)) < 0.03
    assert report.n_components >= 5
    # the chosen model's BIC, computed here from its parameters alone (scipy's densities, the
    # free-parameter count of a full-covariance mixture), is the one reported, and the lowest
    from scipy.stats import multivariate_normal

    data = np.column_stack([t, y])
    density = sum(
        w * multivariate_normal(m, c).pdf(data)
        for w, m, c in zip(gmm.priors, gmm.means, gmm.covariances, strict=True)
    )
    k, d = report.n_components, data.shape[1]
    free = (k - 1) + k * d + k * d * (d + 1) // 2
    bic = -2.0 * np.sum(np.log(density)) + free * np.log(len(data))
    assert bic == pytest.approx(report.bic[k], rel=1e-6)
    assert bic <= min(report.bic.values()) + 1e-6 * abs(bic)


@settings(max_examples=10, deadline=None)
@given(k=st.integers(2, 4), dim=st.integers(2, 3), seed=st.integers(0, 2**16))
def test_bic_picks_the_component_count_of_well_separated_clusters(k, dim, seed):
    """Data drawn from k Gaussians with random shapes, their means ≥ 12 σ apart: BIC over
    1–7 components finds k (a known answer, not the code's own table)."""
    rng = np.random.default_rng(seed)
    means = []
    while len(means) < k:
        m = rng.uniform(-30, 30, dim)
        if all(np.linalg.norm(m - other) > 12.0 for other in means):
            means.append(m)
    samples = []
    for m in means:
        a = rng.normal(size=(dim, dim))
        cov = a @ a.T / dim + 0.2 * np.eye(dim)
        cov /= np.linalg.eigvalsh(cov).max()  # largest σ = 1
        samples.append(rng.multivariate_normal(m, cov, size=int(rng.integers(150, 400))))
    _, report = fit_gmm(np.vstack(samples), range(1, 8), seed=0)
    assert report.n_components == k, report.bic


def test_far_queries_never_nan():
    rng = np.random.default_rng(4)
    gmm, _ = fit_gmm(rng.normal(size=(500, 3)), 3, seed=0)
    g = GMR(gmm, [0], [1, 2])
    far = np.array([[1e6], [-1e8], [1e3]])
    h = g.responsibilities(far)
    assert np.all(np.isfinite(h)) and np.allclose(h.sum(axis=1), 1.0)
    assert np.all(np.isfinite(g.predict(far))) and np.all(
        np.isfinite(g.predict(far, far_field="prior"))
    )
    with pytest.raises(LearningError, match="NaN"):
        g.predict(np.array([[np.nan]]))
    with pytest.raises(LearningError, match=r"\(N, 1\)"):
        g.predict(np.zeros((2, 2)))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**16), st.sampled_from(["extrapolate", "prior"]))
def test_the_compiled_mean_is_the_mean_beside_the_covariance(seed, far_field):
    """predict's mean alone (one compiled call) equals the mean predict returns with the
    covariance (the conditional's terms, then the blend in NumPy), inside the data, in the
    far-field ramp and far beyond it."""
    rng = np.random.default_rng(seed)
    data = rng.normal(size=(400, 4)) @ rng.normal(size=(4, 4))
    gmm, _ = fit_gmm(data, 3, seed=0)
    g = GMR(gmm, [0, 1], [2, 3])
    extent = np.ptp(data[:, :2], axis=0).max()
    queries = np.concatenate(
        [data[:50, :2], data[:50, :2] + rng.normal(scale=extent, size=(50, 2))]
    )
    mean, _ = g.predict(queries, return_cov=True, far_field=far_field)
    np.testing.assert_allclose(
        g.predict(queries, far_field=far_field), mean, rtol=1e-12, atol=1e-12
    )


def test_invalid_gmm_rejected():
    with pytest.raises(LearningError, match="sum to 1"):
        GaussianMixtureModel(np.array([0.5, 0.2]), np.zeros((2, 2)), np.stack([np.eye(2)] * 2))
    with pytest.raises(LearningError, match="positive definite"):
        GaussianMixtureModel(np.array([1.0]), np.zeros((1, 2)), -np.eye(2)[None])
    gmm = GaussianMixtureModel(np.array([1.0]), np.zeros((1, 3)), np.eye(3)[None])
    with pytest.raises(LearningError, match="disjoint"):
        GMR(gmm, [0, 1], [1, 2])


def test_far_field_weight_is_one_on_the_data_and_zero_far_away():
    rng = np.random.default_rng(6)
    data = rng.normal(size=(800, 2))
    gmm, _ = fit_gmm(data, 3, seed=0)
    box = (np.percentile(data[:, :1], 2, axis=0), np.percentile(data[:, :1], 98, axis=0))
    g = GMR(gmm, [0], [1], input_box=box)
    extent = box[1][0] - box[0][0]
    # everywhere in the box and up to near = 0.25 extents beyond it: the plain GMR
    inside = np.linspace(box[0][0] - 0.25 * extent, box[1][0] + 0.25 * extent, 500)[:, None]
    np.testing.assert_array_equal(g.far_field_weight(inside), 1.0)
    np.testing.assert_allclose(g.predict(inside, far_field="prior"), g.predict(inside))
    # beyond far = 1 extent: the prior
    beyond = np.array([[box[1][0] + 1.0 * extent], [box[0][0] - 1.5 * extent], [1e4]])
    np.testing.assert_array_equal(g.far_field_weight(beyond), 0.0)
    np.testing.assert_allclose(
        g.predict(beyond, far_field="prior")[2], gmm.priors @ gmm.means[:, 1:]
    )
    w = g.far_field_weight(np.linspace(box[1][0], box[1][0] + 2 * extent, 3000)[:, None])
    assert np.all(np.diff(w) <= 1e-12) and np.abs(np.diff(w)).max() < 0.01  # monotone, continuous


def test_the_far_field_rule_never_fires_on_a_thin_clean_curve():
    """Noise-free inputs on a thin curve (a clean wrist path): queries a few millimetres off it
    are inside the data, and the regression stays smooth across the curve."""
    y = np.tile(np.linspace(-0.1, 0.1, 200), 5)
    z = 0.01 * np.sin(np.pi * y / 0.1)  # a 1 cm bow over a 20 cm stroke, no noise
    out = 500.0 + 1500.0 * (y + 0.1)  # the quantity to regress, monotone in y
    data = np.column_stack([y, z, out])
    gmm, _ = fit_gmm(data, 6, seed=0)
    box = (np.percentile(data[:, :2], 2, axis=0), np.percentile(data[:, :2], 98, axis=0))
    g = GMR(gmm, [0, 1], [2], input_box=box)
    for dz in (-0.005, -0.002, 0.002, 0.005):  # 2–5 mm off the curve
        q = np.column_stack([y[:200], z[:200] + dz])
        assert np.all(g.far_field_weight(q) == 1.0)
        pred = g.predict(q, far_field="prior")[:, 0]
        assert np.all(np.diff(pred[20:-20]) > 0)  # still monotone along the stroke
        np.testing.assert_allclose(pred[20:-20], out[20:180], rtol=0.05)
