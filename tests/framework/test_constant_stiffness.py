from __future__ import annotations

from pathlib import Path

import numpy as np
import pydantic
import pytest
from hypothesis import given
from hypothesis import strategies as st

from framework.core.registry import STIFFNESS_SOURCES
from framework.core.stiffness_source import SourceContext, check_stiffness_matrix

CTX = SourceContext("A", Path("."), 1e-3)


def make(**params):
    cls = STIFFNESS_SOURCES.get("constant")
    return cls(cls.Params(**params), CTX)


def test_diagonal_gives_diagonal_matrix():
    k = make(diagonal=[0.0, 800.0, 800.0]).stiffness(np.zeros(3), 0.0)
    np.testing.assert_array_equal(k, np.diag([0.0, 800.0, 800.0]))


def test_full_matrix_is_kept():
    m = [[500.0, 100.0, 0.0], [100.0, 800.0, 50.0], [0.0, 50.0, 300.0]]
    np.testing.assert_array_equal(make(matrix=m).stiffness(np.ones(3), 2.0), np.array(m))


def test_returned_matrix_cannot_be_mutated():
    k = make(diagonal=[1.0, 2.0, 3.0]).stiffness(np.zeros(3), 0.0)
    with pytest.raises(ValueError):
        k[0, 0] = 5.0


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"diagonal": [-1.0, 800.0, 800.0]}, "greater than or equal to 0"),
        ({"matrix": [[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]}, "symmetric"),
        ({"matrix": [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]}, "semidefinite"),
        ({}, "exactly one"),
        ({"diagonal": [1.0, 1.0, 1.0], "matrix": np.eye(3).tolist()}, "exactly one"),
        ({"diagonal": [1.0, 1.0, 1.0], "scale": 2.0}, "Extra inputs"),
    ],
)
def test_invalid_params_are_rejected(params, message):
    with pytest.raises(pydantic.ValidationError, match=message):
        STIFFNESS_SOURCES.get("constant").Params(**params)


@given(st.lists(st.floats(-1e4, 1e4), min_size=9, max_size=9))
def test_check_accepts_exactly_psd_symmetric(values):
    a = np.array(values).reshape(3, 3)
    k = a @ a.T  # PSD by construction
    np.testing.assert_array_equal(check_stiffness_matrix(k), k)
    lam = np.linalg.eigvalsh(k)
    shifted = k - (lam[0] + 1.0 + 1e-6 * abs(lam[-1])) * np.eye(3)  # λ_min < 0
    with pytest.raises(ValueError, match="semidefinite"):
        check_stiffness_matrix(shifted)


def test_the_optional_contracts_have_declared_defaults(config_file):
    """What the transfer and stability checks ask of a plugin is in the base classes: a source
    that is not learned says it cannot tell (None), a controller without a damping design gets
    ζ = 1, and the check says it assumed it."""
    from framework.app.stability_check import format_rows, stability_along_stroke
    from framework.core.config import load_config

    cls = STIFFNESS_SOURCES.get("constant")
    source = cls(
        cls.Params(diagonal=[0.0, 800.0, 800.0]), SourceContext("A", config_file.parent, 1e-3)
    )
    assert source.inside_data(np.zeros(3)) is None and source.describe_input_map() is None
    rows, info = stability_along_stroke(load_config(config_file), samples=3)
    assert info["zeta"] == 1.0 and info["zeta_assumed"]
    assert "assumed" in format_rows(rows, info)
