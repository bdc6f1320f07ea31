"""The episode's compiled per-tick steps against plain NumPy: the framework's own check of an
arm (:func:`sim.episode.check_arm`), a robot's log row (:func:`sim.episode_log.write_robot_row`)
and the saw's tilt and rotation from its quaternion (:mod:`sim.world`)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.robot_model import PANDA_TORQUE_RATE_LIMIT
from sim.episode import JOINT_TOLERANCE, LIMIT_TOLERANCE, check_arm
from sim.episode_log import EpisodeLog, write_robot_row
from sim.world import rotation_matrix, tilt_deg

TAU_MAX = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
Q_MIN = np.array([-2.9, -1.76, -2.9, -3.07, -2.9, -0.02, -2.9])
Q_MAX = -Q_MIN + np.array([0.0, 0.0, 0.0, -3.0, 0.0, 3.77, 0.0])
RATE_STEP = PANDA_TORQUE_RATE_LIMIT * 1e-3


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), spread=st.sampled_from([0.5, 1.0, 1.02]))
def test_the_check_of_an_arm_is_the_numpy_reference(seed, spread):
    """Counts, the stored last tick, the tracking error and the held saw as NumPy gives them,
    on torques, rates and joints drawn about their limits (``spread`` 1.02: just past them)."""
    rng = np.random.default_rng(seed)
    limits = np.array([TAU_MAX, Q_MIN, Q_MAX])
    last = np.array([rng.uniform(-1, 1, 7) * TAU_MAX * 0.9, rng.normal(size=7) * 10])
    gravity = last[1] + rng.normal(scale=0.05, size=7)
    reference = last[0] + (gravity - last[1])
    tau = reference + rng.uniform(-spread, spread, 7) * RATE_STEP
    tau = np.where(rng.random(7) < 0.2, rng.uniform(-spread, spread, 7) * TAU_MAX, tau)
    q = rng.uniform(Q_MIN, Q_MAX) + np.where(rng.random(7) < 0.2, (spread - 1) * 5, 0.0)
    hand, x, x_measured, offset = rng.normal(size=(4, 3))
    held = rng.normal(size=3)
    expected_held = held + (x_measured - offset)
    counts = np.zeros(3, dtype=np.int64)
    stored = last.copy()
    error = check_arm(
        counts, tau, stored, gravity, q, limits, RATE_STEP, hand, x, x_measured, offset, held
    )
    over_limit = np.any(np.abs(tau) > TAU_MAX + LIMIT_TOLERANCE)
    over_rate = np.any(np.abs(tau - reference) > RATE_STEP + LIMIT_TOLERANCE)
    outside = np.any((q < Q_MIN - JOINT_TOLERANCE) | (q > Q_MAX + JOINT_TOLERANCE))
    np.testing.assert_array_equal(counts, [over_limit, over_rate, outside])
    np.testing.assert_array_equal(stored, [tau, gravity])
    np.testing.assert_allclose(error, np.linalg.norm(hand - x), rtol=1e-12)
    np.testing.assert_allclose(held, expected_held, rtol=1e-12)


def test_a_robots_log_row_is_read_back_by_key():
    """Every per-robot key of a row written in one call reads back through the log's views:
    the error x_d − x, the feed-forward force, the grasp's wrench and slip; what the
    controller did not report stays NaN, and the rows around it untouched."""
    rng = np.random.default_rng(4)
    log = EpisodeLog(5, ("A", "B"))
    q, dq, tau = rng.normal(size=(3, 7))
    x, desired, tcp, handle, reactive = rng.normal(size=(5, 3))
    wrench_ff, grasp = rng.normal(size=(2, 6))
    commanded = rng.normal(size=(3, 3))
    nan33 = np.full((3, 3), np.nan)
    log.rows = 3
    write_robot_row(
        log.table("B"),
        2,
        q,
        dq,
        x,
        desired,
        wrench_ff,
        tau,
        grasp,
        tcp,
        handle,
        commanded,
        nan33,
        reactive,
        0.25,
        np.nan,
        True,
        False,
    )
    row = {k: v[2] for k, v in log.robot("B").items()}
    for key, value in (
        ("q", q),
        ("dq", dq),
        ("tau", tau),
        ("position", x),
        ("desired", desired),
        ("feedforward", wrench_ff[:3]),
        ("grasp_force", grasp[:3]),
        ("grasp_moment", grasp[3:]),
        ("stiffness_commanded", commanded),
        ("reactive_force_reported", reactive),
    ):
        np.testing.assert_array_equal(row[key], value, err_msg=key)
    np.testing.assert_array_equal(row["error"], desired - x)
    np.testing.assert_allclose(row["grasp_slip"], np.linalg.norm(tcp - handle), rtol=1e-12)
    assert row["tank_level"] == 0.25 and row["dropped"] == 1.0 and row["safety_stop"] == 0.0
    assert np.isnan(row["qp_solved"]) and np.isnan(row["stiffness_reported"]).all()
    assert np.isnan(log.table("B")[[0, 1, 3, 4]]).all() and np.isnan(log.table("A")).all()
    arrays = log.arrays()
    assert (
        arrays["B_stiffness_commanded"].shape == (3, 3, 3) and arrays["B_q"].flags["C_CONTIGUOUS"]
    )
    np.testing.assert_array_equal(arrays["B_q"][2], q)


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_the_saws_tilt_and_rotation_come_from_one_quaternion(seed):
    """The world reads the saw's pose once a tick: its tilt (the angle between its z axis and
    W's) and, on logged ticks, its rotation, both from PyBullet's quaternion (x, y, z, w) —
    against Pinocchio's rotation of the same quaternion."""
    rng = np.random.default_rng(seed)
    quaternion = rng.normal(size=4)
    quaternion /= np.linalg.norm(quaternion)
    x, y, z, w = quaternion
    expected = pin.Quaternion(w, x, y, z).toRotationMatrix()
    np.testing.assert_allclose(rotation_matrix(tuple(quaternion)), expected, atol=1e-12)
    angle = np.degrees(np.arccos(np.clip(expected[2, 2], -1.0, 1.0)))
    # acos near 0: a rounding of 1e-16 in R₂₂ is ≈ 1e-6 deg of angle
    assert abs(tilt_deg(tuple(quaternion)) - angle) <= 1e-5 * (1.0 + angle)
