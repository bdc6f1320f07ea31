"""Shared fixtures."""

from __future__ import annotations

import os
import textwrap
from pathlib import Path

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


ZERO_TORQUE_MODULE = """\
import numpy as np
import pydantic

from framework.core.controller import Controller


class ZeroTorqueParams(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid")
    gain: float = pydantic.Field(default=1.0, ge=0.0)


class ZeroTorque(Controller):
    Params = ZeroTorqueParams

    def compute(self, state, reference, stiffness):
        return np.zeros(7)
"""


@pytest.fixture
def zero_torque_controller(tmp_path_factory, monkeypatch):
    """A trivial controller plugin ``test-zero-torque``, installed for this test only the way
    every plugin is: a module and a distribution declaring it as an entry point."""
    import sys

    from framework.core.registry import CONTROLLERS
    from tests.plugin_distribution import write_distribution

    folder = tmp_path_factory.mktemp("plugin")
    write_distribution(
        folder,
        "stiffcast-zero-torque",
        {"stiffcast.controllers": {"test-zero-torque": "stiffcast_zero_torque:ZeroTorque"}},
        {"stiffcast_zero_torque": ZERO_TORQUE_MODULE},
    )
    monkeypatch.syspath_prepend(str(folder))
    CONTROLLERS.refresh()
    yield CONTROLLERS.get("test-zero-torque")
    CONTROLLERS.refresh()
    sys.modules.pop("stiffcast_zero_torque", None)


@pytest.fixture
def config_file(tmp_path: Path, zero_torque_controller) -> Path:
    """A minimal valid experiment file in a temporary folder."""
    path = tmp_path / "unit.yaml"
    path.write_text(BASE_CONFIG)
    return path
