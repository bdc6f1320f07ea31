"""Short versions (3 strokes, 10 s) of the shipped experiments, and the limits every episode
test asserts."""

from __future__ import annotations

from pathlib import Path

from framework.core.config import load_config
from sim.episode import simulate

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
SHORT = ["task.strokes=3", "duration=10.0"]


def episode(name: str, *overrides: str):
    """(log, metrics) of ``configs/name`` shortened, with ``overrides`` (``key.path=value``)."""
    return simulate(load_config(CONFIGS / name, [*SHORT, *overrides]))


def assert_limits_respected(metrics) -> None:
    """Nothing past the torque, torque-rate or joint limits reached the arms; no QP gave up."""
    assert metrics["torque_limit_violations"] == 0
    assert metrics["torque_rate_violations"] == 0
    assert metrics["joint_limit_violations"] == 0
    assert metrics["qp_infeasible_ticks"] == 0
