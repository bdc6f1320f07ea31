"""The paper's robot set-up in whole episodes: goal offsets against the series-spring answer,
the E1 orderings under soft-hand grasps, and the instability detector on a tipping saw."""

from __future__ import annotations

import numpy as np
import pytest

from framework.core.config import load_config
from tests.sim.short_episodes import CONFIGS, assert_limits_respected, episode

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("grasp", ["rigid", "soft-hand"])
def test_a_goal_offset_loads_the_saw_like_springs_in_series(grasp):
    """A's goal δ along y off the shared plan, the saw held still in the air: every spring of
    the chain — A's K_y, A's grasp, B's grasp, B's K_y — carries the same force
    δ / Σ 1/k (rigid grasps: δ / (2/K_y)). Each controller's reactive force K_y e_y is that
    force, A's pointing one way and B's the other."""
    delta = 0.005
    log, m = episode(
        "paper_e2_constant.yaml",
        f"world.grasp={grasp}",
        "task.goal_offset.random=0",
        f"task.goal_offset.A=[0, {delta}, 0]",
        "duration=2.0",
    )
    assert m["goal_offsets"]["A"] == [0.0, delta, 0.0] and m["goal_offsets"]["B"] == [0.0] * 3
    k_y = 800.0
    compliance = 2.0 / k_y
    if grasp == "soft-hand":
        compliance += (
            2.0 / load_config(CONFIGS / "paper_e2_constant.yaml").config.world.grasp.stiffness[1]
        )
    expected = delta / compliance
    still = (log["t"] > 1.8) & (log["t"] < 2.0)  # the end of the approach quintic: at rest
    force_a = np.mean(log["A_reactive_force"][still, 1])
    force_b = np.mean(log["B_reactive_force"][still, 1])
    assert force_a == pytest.approx(expected, rel=0.05)
    assert force_b == pytest.approx(-expected, rel=0.05)
    assert_limits_respected(m)


@pytest.fixture(scope="module")
def soft_e1():
    """E1 under the soft-hand preset at the lightest and heaviest force (4 short runs)."""
    runs = {}
    for k_z in (0.0, 800.0):
        for force in (-4.0, -10.0):
            diag = f"[0, 800, {k_z}]"
            runs[k_z, force] = episode(
                "paper_e1.yaml",
                "sweep=null",
                f"stiffness.A.params.diagonal={diag}",
                f"stiffness.B.params.diagonal={diag}",
                f"task.desired_force_z={force}",
            )
    return runs


def worst_error(metrics, axis: str) -> float:
    return max(metrics["robots"][r]["max_abs_error_m"][axis] for r in ("A", "B"))


def test_soft_hand_e1_runs_are_stable_and_track(soft_e1):
    for (k_z, force), (log, m) in soft_e1.items():
        assert m["stable"] and m["completed"], (k_z, force, m["fault"])
        assert m["grasp"]["model"] == "soft-hand"
        assert_limits_respected(m)
        assert worst_error(m, "y") < 0.03
        assert worst_error(m, "z") < (0.05 if k_z == 0.0 else 0.015)
        assert np.isfinite(log["A_grasp_force"]).all()


def test_soft_hand_e1_orderings(soft_e1):
    """Paper Fig. 9: K_z = 800 N/m tracks z better than K_z = 0 at every force, and its force
    is steadier (the hand-on-saw F_z's standard deviation over the saw phase). (That the K_z = 0
    error grows with |F_z| is not asserted: under the default grasp it does not, README.)"""
    for force in (-4.0, -10.0):
        stiff, free = soft_e1[800.0, force][1], soft_e1[0.0, force][1]
        assert worst_error(stiff, "z") < 0.5 * worst_error(free, "z")
        for r in ("A", "B"):
            assert (
                stiff["robots"][r]["grasp_force_z_std_n"] < free["robots"][r]["grasp_force_z_std_n"]
            )


def test_a_soft_wrist_grasp_tips_the_saw_under_a_large_force_and_the_run_is_stopped():
    """K_z = 0 in hands of 1 N·m/rad: at −4 N the saw stays up, at −10 N it tips past
    ``safety.max_tilt_deg`` and the instability detector stops the run (paper Fig. 9: "the saw
    rotated significantly" at −10 N and the task was interrupted)."""
    outcome = {}
    for force in (-4.0, -10.0):
        log, m = episode(
            "paper_e1.yaml",
            "sweep=null",
            "stiffness.A.params.diagonal=[0, 800, 0]",
            "stiffness.B.params.diagonal=[0, 800, 0]",
            f"task.desired_force_z={force}",
            "world.grasp.rotational_stiffness=[1, 1, 1]",
        )
        assert_limits_respected(m)
        assert np.isfinite(log["A_tau"]).all()
        outcome[force] = m
    assert outcome[-4.0]["stable"] and outcome[-4.0]["completed"]
    assert outcome[-4.0]["max_tilt_deg"] < 5.0
    tipped = outcome[-10.0]
    assert not tipped["stable"] and not tipped["completed"]
    assert tipped["fault_kind"] == "instability" and "tilt" in tipped["fault"]
    assert tipped["final_phase"] == "safe_stop"
