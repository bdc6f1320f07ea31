from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from learning.cds import SUBJECT_PARAMETERS, CDSParameters, cds_stiffness, subject_parameters
from learning.errors import LearningError

EXACT = CDSParameters(alpha1=0.272, alpha2=1.314, acc=400.0, epsilon=1e-12)


def test_right_angle_elbow_by_hand():
    """Shoulder at 0, elbow 0.3 m along x, wrist 0.25 m further along y (elbow at 90°)."""
    s, e, w = np.zeros(3), np.array([0.3, 0.0, 0.0]), np.array([0.3, 0.25, 0.0])
    r = cds_stiffness(s, e, w, EXACT)
    d1 = np.hypot(0.3, 0.25)
    d2 = 0.3 * 0.25 / d1  # |r × l| / |l|
    assert r.d1[0] == pytest.approx(d1) and r.d2[0] == pytest.approx(d2)
    l_hat = np.array([0.3, 0.25, 0.0]) / d1
    V = r.eigenvectors[0]
    np.testing.assert_allclose(V[:, 0], l_hat, atol=1e-12)
    np.testing.assert_allclose(V[:, 2], [0.0, 0.0, 1.0], atol=1e-12)  # n = r × l along +z
    np.testing.assert_allclose(V[:, 1], np.cross([0, 0, 1.0], l_hat), atol=1e-12)  # (n × l)/|n × l|
    raw = np.array([1.0, 0.272 / d1, 1.314 * d2])
    expected = 400.0 * raw / np.prod(raw) ** (1 / 3)
    np.testing.assert_allclose(r.eigenvalues[0], expected, rtol=1e-9)
    np.testing.assert_allclose(r.K[0], V @ np.diag(expected) @ V.T, rtol=1e-9, atol=1e-9)
    # eigen-ordering: the major axis along shoulder→wrist, the minor normal to the arm plane
    assert expected[0] > expected[1] > expected[2]


def arm(rng):
    s = rng.normal(size=3)
    r = rng.normal(size=3)
    r *= rng.uniform(0.2, 0.4) / np.linalg.norm(r)
    f = rng.normal(size=3)
    f *= rng.uniform(0.2, 0.35) / np.linalg.norm(f)
    return s, s + r, s + r + f


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(sorted(SUBJECT_PARAMETERS)))
def test_spd_and_volume_for_random_arms(seed, name):
    params = subject_parameters(name)
    s, e, w = arm(np.random.default_rng(seed))
    r = cds_stiffness(s, e, w, params)
    K = r.K[0]
    np.testing.assert_allclose(K, K.T, atol=1e-9)
    lam = np.linalg.eigvalsh(K)
    assert lam[0] > 0
    assert np.linalg.det(K) ** (1 / 3) == pytest.approx(params.acc, rel=1e-9)  # det D_s = 1
    V = r.eigenvectors[0]
    np.testing.assert_allclose(V.T @ V, np.eye(3), atol=1e-9)


def test_straight_arm_is_finite_spd_and_continuous():
    """The elbow sweeps through the shoulder–wrist line: K stays finite, SPD and continuous."""
    y = np.linspace(-0.05, 0.05, 2001)
    s = np.zeros((len(y), 3))
    w = np.tile([0.6, 0.0, 0.0], (len(y), 1))
    e = np.stack([np.full_like(y, 0.3), y, np.zeros_like(y)], axis=-1)
    r = cds_stiffness(s, e, w)
    assert np.all(np.isfinite(r.K)) and r.valid.all()
    assert np.all(np.linalg.eigvalsh(r.K)[:, 0] > 0)
    np.testing.assert_allclose(np.linalg.det(r.K) ** (1 / 3), 400.0, rtol=1e-9)
    jumps = np.abs(np.diff(r.K, axis=0)).max()
    assert jumps < 5.0  # N/m per 50 µm of elbow motion: no jump through the straight arm
    mid = r.K[len(y) // 2]  # elbow exactly on the line: round about l
    np.testing.assert_allclose(mid[1, 1], mid[2, 2], rtol=1e-9)


def test_degenerate_frames_are_invalid_not_nan():
    s = np.zeros((4, 3))
    e = np.array([[0.3, 0, 0], [0.0, 0, 0], [0.3, 0, 0], [np.nan, 0, 0]])
    w = np.array([[0.3, 0.2, 0], [0.3, 0.2, 0], [0.0, 0.0, 0.0], [0.3, 0.2, 0]])
    r = cds_stiffness(s, e, w)
    np.testing.assert_array_equal(r.valid, [True, False, False, False])
    assert np.all(np.isfinite(r.K))
    np.testing.assert_allclose(r.K[1:], np.broadcast_to(400.0 * np.eye(3), (3, 3, 3)))


def test_bad_parameters_and_shapes():
    with pytest.raises(LearningError, match="alpha1"):
        CDSParameters(alpha1=-0.1)
    with pytest.raises(LearningError, match="unknown CDS parameter set"):
        subject_parameters("nobody")
    with pytest.raises(LearningError, match="same"):
        cds_stiffness(np.zeros((3, 3)), np.zeros((2, 3)), np.zeros((3, 3)))
