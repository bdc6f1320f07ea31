from __future__ import annotations

from pathlib import Path

import numpy as np
import pydantic
import pytest

from framework.core.registry import STIFFNESS_SOURCES
from framework.core.stiffness_source import SourceContext
from learning.errors import LearningError, ModelFileError
from learning.spd import decode

DT = 1e-3


def source(path: Path, **params):
    cls = STIFFNESS_SOURCES.get("gmr-cds")
    return cls(cls.Params(model=path.name, **params), SourceContext("A", path.parent, DT))


def test_registered_and_params_validated(models):
    assert "gmr-cds" in STIFFNESS_SOURCES.names()
    cls = STIFFNESS_SOURCES.get("gmr-cds")
    with pytest.raises(pydantic.ValidationError, match="neither in 'transfer' nor in 'fixed'"):
        cls.Params(model="m.npz", transfer=["y"], fixed={"x": 0.0})
    with pytest.raises(pydantic.ValidationError, match="Extra inputs"):
        cls.Params(model="m.npz", colour="red")
    with pytest.raises(ModelFileError, match="not found"):
        cls(cls.Params(model="none.npz"), SourceContext("A", Path("/nonexistent"), DT))


def test_cms_scaling_axis_selection_and_identity_map(models):
    path, model, _, data = models["A", "cholesky"]
    src = source(path, update_period=0.0, filter_time_constant=0.0)
    targets = np.array([src.target(np.array([0.0, y, z])) for y, z in data.inputs])
    # the learned K_yy, scaled: its mean over the demonstrations is the CMS target (800 N/m)
    assert targets[:, 1, 1].mean() == pytest.approx(800.0, rel=0.02)
    np.testing.assert_array_equal(targets[:, 0, 0], 0.0)
    np.testing.assert_array_equal(targets[:, 2, 2], 800.0)
    off = targets.copy()
    off[:, [0, 1, 2], [0, 1, 2]] = 0.0
    np.testing.assert_array_equal(off, 0.0)  # partial transfer: diagonal only
    human = decode(model.gmr().predict(data.inputs, far_field="prior"), "cholesky")[:, 1, 1]
    np.testing.assert_allclose(targets[:, 1, 1], np.clip(src.cms_gain * human, 50, 3000), rtol=1e-9)


def test_a_non_finite_tcp_is_an_error_naming_it(models):
    path, *_ = models["A", "cholesky"]
    src = source(path)
    with pytest.raises(LearningError, match=r"TCP position .* not finite"):
        src.target(np.array([0.0, np.nan, 1.0]))


def test_full_transfer_is_spd_and_clipped(models):
    path, *_ = models["B", "spd"]
    src = source(path, transfer=["x", "y", "z"], fixed={}, cms={"k_min": 300.0, "k_max": 900.0})
    for y in np.linspace(0.2, 0.8, 13):
        lam = np.linalg.eigvalsh(src.target(np.array([0.0, y, 1.04])))
        assert lam.min() >= 300.0 - 1e-9 and lam.max() <= 900.0 + 1e-9


def test_robot_range_maps_onto_the_demonstrated_range(models):
    path, model, _, _ = models["A", "cholesky"]
    src = source(path, input_map={"y": {"robot_range": [-0.6, -0.4]}, "z": {"robot_centre": 0.42}})
    np.testing.assert_allclose(src.model_input(np.array([0.0, -0.6, 0.42]))[0], model.input_min[0])
    np.testing.assert_allclose(src.model_input(np.array([0.0, -0.4, 0.42]))[0], model.input_max[0])
    np.testing.assert_allclose(
        src.model_input(np.array([0.0, -0.5, 0.42]))[1],
        0.5 * (model.input_min[1] + model.input_max[1]),
    )


def test_filter_and_rate_limit_on_increases_only(models):
    path, model, _, _ = models["A", "cholesky"]
    lo, hi = model.input_min, model.input_max
    src = source(path, filter_time_constant=0.05, max_increase_rate=2000.0, update_period=0.0)
    p_soft = np.array([0.0, lo[0], 0.5 * (lo[1] + hi[1])])  # arm bent: low K_yy
    p_stiff = np.array([0.0, hi[0], 0.5 * (lo[1] + hi[1])])  # arm extended: high K_yy
    k_soft, k_stiff = src.target(p_soft)[1, 1], src.target(p_stiff)[1, 1]
    assert k_stiff > k_soft + 100.0
    src.reset()
    out = [src.stiffness(p_soft, 0.0)[1, 1]]
    for i in range(1, 400):
        out.append(src.stiffness(p_stiff, i * DT)[1, 1])
    rise = np.diff(out)
    assert rise.max() <= 2000.0 * DT + 1e-9  # increases rate limited
    assert out[-1] == pytest.approx(k_stiff, rel=0.01)  # and converge
    down = [src.stiffness(p_soft, (400 + i) * DT)[1, 1] for i in range(5)]
    assert out[-1] - down[0] > 2000.0 * DT  # decreases pass faster than the rate limit
    assert np.all(np.diff(down) < 0)
