from __future__ import annotations

import numpy as np
import pytest

from controllers.stability import SawAxisModel, analyse, critical_damping

M = 2.5  # typical Λ_yy of a Panda arm near the sawing pose [kg]


def model(ka, kb, zeta=1.0, **kw):
    return SawAxisModel(
        M, M, ka, kb, critical_damping(ka, M, zeta), critical_damping(kb, M, zeta), **kw
    )


@pytest.mark.parametrize("ka", [100.0, 400.0, 800.0, 1500.0, 3000.0])
@pytest.mark.parametrize("kb", [100.0, 800.0, 3000.0])
def test_poles_in_left_half_plane_over_the_paper_range(ka, kb):
    report = analyse(model(ka, kb))
    assert report.stable
    assert np.all(report.poles.real < 0)
    assert report.spectral_radius < 1.0


def test_single_mass_limit_matches_the_analytic_poles():
    """Stiff grasps, equal arms: the slow mode is (2m + m_s) s² + (2d + c) s + 2k."""
    k, d, ms, c = 800.0, critical_damping(800.0, M), 0.8, 5.0
    report = analyse(model(k, k, grasp_stiffness=1e8, grasp_damping=1e4))
    expected = np.roots([2 * M + ms, 2 * d + c, 2 * k])
    slow = sorted(report.poles, key=abs)[:2]
    np.testing.assert_allclose(sorted(np.abs(slow)), sorted(np.abs(expected)), rtol=1e-3)


def test_zero_stiffness_is_not_asymptotically_stable():
    report = analyse(model(0.0, 0.0))
    assert not report.stable  # free rigid-body mode along y


def test_excessive_gain_destabilises_the_sampled_loop():
    # a very stiff, lightly loaded arm at 1 kHz with one tick of delay
    report = analyse(SawAxisModel(0.05, 0.05, 2e5, 2e5, 10.0, 10.0), dt=1e-3)
    assert np.all(report.poles.real < 0)  # the continuous model alone would say stable
    assert not report.stable
