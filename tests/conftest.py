"""Shared fixtures."""

from __future__ import annotations

import os
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

# Deterministic property tests in CI (the same examples on every run); random locally.
settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("dev", print_blob=True)
settings.load_profile("ci" if os.environ.get("CI") else "dev")

REPO = Path(__file__).resolve().parent.parent

BASE_CONFIG = textwrap.dedent(
    """\
    schema_version: 1
    name: unit
    duration: 1.0
    robots:
      A: {base_position: [0.0, -0.9, 0.0]}
      B: {base_position: [0.0, 0.9, 0.0], base_yaw_deg: 180.0}
    controller: {plugin: test-zero-torque}
    stiffness:
      A: {plugin: constant, params: {diagonal: [0.0, 800.0, 800.0]}}
      B: {plugin: constant, params: {diagonal: [0.0, 800.0, 800.0]}}
    """
)


@pytest.fixture
def zero_torque_controller(monkeypatch):
    """Register a trivial controller plugin named ``test-zero-torque`` for this test only."""
    import pydantic

    from controllers.base import Controller
    from framework.registry import CONTROLLERS

    class ZeroTorqueParams(pydantic.BaseModel):
        model_config = pydantic.ConfigDict(extra="forbid")
        gain: float = pydantic.Field(default=1.0, ge=0.0)

    class ZeroTorque(Controller):
        Params = ZeroTorqueParams

        def compute(self, state, reference, stiffness):
            return np.zeros(7)

    CONTROLLERS.names()  # load built-ins and entry points first
    monkeypatch.setitem(CONTROLLERS._classes, "test-zero-torque", ZeroTorque)
    monkeypatch.setitem(CONTROLLERS._origins, "test-zero-torque", "built-in tests")
    return ZeroTorque


@pytest.fixture
def config_file(tmp_path: Path, zero_torque_controller) -> Path:
    """A minimal valid experiment file in a temporary folder."""
    path = tmp_path / "unit.yaml"
    path.write_text(BASE_CONFIG)
    return path
