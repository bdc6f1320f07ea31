"""Whole sawing episodes: attachment, limits, the E1/E2 orderings, fault handling.

Short versions of the experiments (3 strokes). Every episode asserts stability (or its
detection), tracking error and zero torque-limit / torque-rate violations.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.sim.short_episodes import assert_limits_respected, episode

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def constant_episode():
    return episode("e2_constant_y.yaml")


def test_full_episode_is_stable_attached_and_cuts(constant_episode):
    log, m = constant_episode
    assert_limits_respected(m)
    assert m["stable"] and m["fault"] is None and m["completed"]
    assert m["final_phase"] == "done" and m["strokes"] == 3
    assert all(
        m["safety"][k] == 0
        for k in (
            "saturated_ticks",
            "rate_limited_ticks",
            "nonfinite_ticks",
            "guard_ticks",
            "stiffness_projected_ticks",
        )
    )
    assert [t["to"] for t in m["transitions"]] == ["engage", "saw", "retract", "done"]
    assert m["max_tilt_deg"] < 1.0
    for r in ("A", "B"):
        assert m["robots"][r]["max_grasp_slip_m"] < 1e-3  # the saw stays in both hands
        assert m["robots"][r]["max_abs_error_m"]["y"] < 0.03
        assert m["robots"][r]["max_abs_error_m"]["z"] < 0.02
    assert m["cut_depth_m"] > 1e-3  # the kerf deepens while sawing
    assert np.all(np.diff(log["cut_depth"]) >= 0.0)


def test_measured_grasp_forces_carry_the_saw(constant_episode):
    """Before contact the two hands hold the saw's weight: ΣF_z = m g (and nothing along x, y)."""
    log, _ = constant_episode
    approach = (log["phase"] == 0) & (log["t"] > 1.0)  # settled, moving slowly
    total = log["A_grasp_force"][approach] + log["B_grasp_force"][approach]
    np.testing.assert_allclose(np.median(total[:, 2]), 0.8 * 9.81, rtol=0.03)
    assert np.max(np.abs(np.median(total[:, :2], axis=0))) < 0.2


@pytest.fixture(scope="module")
def e1_runs():
    runs = {}
    for kz in (0.0, 800.0):
        for fz in (-4.0, -10.0):
            k = f"[0.0, 800.0, {kz}]"
            runs[kz, fz] = episode(
                "e1_stiffness_z.yaml",
                "sweep=null",
                f"stiffness.A.params.diagonal={k}",
                f"stiffness.B.params.diagonal={k}",
                f"task.desired_force_z={fz}",
            )[1]
    return runs


def max_ez(m):
    return max(m["robots"][r]["max_abs_error_m"]["z"] for r in ("A", "B"))


def test_e1_stiff_z_is_stable_within_2cm_at_every_force(e1_runs):
    for fz in (-4.0, -10.0):
        m = e1_runs[800.0, fz]
        assert_limits_respected(m)
        assert m["stable"]
        assert max_ez(m) <= 0.02


def test_e1_zero_z_stiffness_tracks_z_worse_and_tilts_more(e1_runs):
    for fz in (-4.0, -10.0):
        soft, stiff = e1_runs[0.0, fz], e1_runs[800.0, fz]
        assert_limits_respected(soft)
        assert max_ez(soft) > 1.5 * max_ez(stiff)
        assert soft["max_tilt_deg"] > 2.0 * stiff["max_tilt_deg"]


def test_e2_equal_constant_stiffness_gives_no_clean_alternation(constant_episode):
    _, m = constant_episode
    assert m["puller_led_fraction"] < 0.8
    a, b = m["robots"]["A"], m["robots"]["B"]
    # equal stiffness, rigid saw: the two robots see the same error along y
    assert a["max_abs_error_m"]["y"] == pytest.approx(b["max_abs_error_m"]["y"], rel=0.05)


def test_instability_is_detected_and_the_run_completes():
    """No z stiffness and a nearly free wrist: the friction moment tips the saw past 10°."""
    log, m = episode(
        "e1_stiffness_z.yaml",
        "sweep=null",
        "stiffness.A.params.diagonal=[0, 800, 0]",
        "stiffness.B.params.diagonal=[0, 800, 0]",
        "task.desired_force_z=-10",
        "controller.params.rotational_stiffness=0.5",
    )
    assert not m["stable"] and not m["completed"]
    assert "tilt" in m["fault"]
    assert m["final_phase"] == "safe_stop"
    assert m["max_tilt_deg"] > 10.0
    assert_limits_respected(m)
    assert np.isfinite(log["A_tau"]).all()


def test_disturbances_are_injected_and_survived(constant_episode):
    clean, _ = constant_episode
    log, m = episode(
        "e2_constant_y.yaml",
        "disturbances.impulses=[{time: 5.0, duration: 0.05, force: [0.0, 30.0, 0.0]}]",
        "disturbances.joint_position_noise=1e-5",
        "disturbances.dropped_tick_probability=0.01",
        "disturbances.payload_mass_error=0.2",
    )
    assert m["stable"]
    assert_limits_respected(m)
    t = log["t"]
    deviation = np.abs(log["A_error"][:, 1] - clean["A_error"][: len(t), 1])
    before, during = deviation[(t > 4.0) & (t < 5.0)], deviation[(t > 5.0) & (t < 5.5)]
    assert during.max() > 3.0 * before.max()  # the 30 N push shows, above noise and drops
    assert during.max() > 1e-3
    for name in ("A", "B"):  # ≈ 1 % of the logged ticks were dropped, and say so
        assert 0.002 < log[f"{name}_dropped"].mean() < 0.03
        assert not clean[f"{name}_dropped"].any()


def test_e2_learned_stiffness_alternates_the_leader_and_keeps_ez_within_1cm():
    log, m = episode("e2_learned_y.yaml")
    assert_limits_respected(m)
    assert m["stable"] and m["strokes"] == 3
    assert m["puller_led_fraction"] >= 0.8  # the robot that pulls leads, stroke after stroke
    assert m["role_switches"] >= 2
    assert max_ez(m) <= 0.01
    # the learned profiles really vary, in opposite phase: A stiff when B is soft
    saw = log["phase"] == 2
    ka, kb = log["A_stiffness_commanded"][saw, 1, 1], log["B_stiffness_commanded"][saw, 1, 1]
    assert np.ptp(ka) > 200.0 and np.ptp(kb) > 200.0
    assert np.corrcoef(ka, kb)[0, 1] < -0.5
    np.testing.assert_array_equal(log["A_stiffness_commanded"][saw, 2, 2], 800.0)  # z fixed


def test_an_empty_energy_tank_is_a_fault():
    """A tank with almost nothing to spend, under learned (varying) stiffness, runs dry and stops."""
    _, m = episode(
        "e2_learned_y.yaml",
        "controller.params.energy_tank={enabled: true, initial: "
        "0.0011, floor: 0.001, ceiling: 0.002, dissipation_fraction: 0.0}",
    )
    assert m["stable"]  # the saw did not tip: the controller stopped, safely
    assert not m["completed"]
    assert "energy tank empty" in m["fault"]
    assert m["final_phase"] == "safe_stop"
    assert_limits_respected(m)
