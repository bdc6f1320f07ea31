from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from controllers.sawing_fsm import Phase, SawingFSM, SawingPlan, rigid_attachment_motion

HOVER = np.array([0.0, 0.1, 0.45])


def plan(**kw):
    base = dict(
        hover_position=HOVER,
        rotation=np.eye(3),
        stroke_length=0.2,
        stroke_period=1.0,
        strokes=3,
        desired_force_z=-8.0,
        approach_time=1.0,
        engage_speed=0.02,
        engage_timeout=2.0,
        engage_settle=0.05,
        retract_height=0.05,
        retract_time=0.5,
    )
    base.update(kw)
    return SawingPlan(**base)


def run(fsm, force_of_t, t_end, dt=1e-3, position=None):
    refs = []
    t = 0.0
    fsm.start(0.0, np.array([0.0, 0.0, 0.6]), np.eye(3))
    while t <= t_end:
        p = position(t) if position else HOVER
        refs.append(fsm.step(t, p, force_of_t(t)))
        t += dt
    return refs


def test_transition_sequence_for_scripted_contact():
    fsm = SawingFSM(plan())
    contact = 1.5  # the wood is touched 0.5 s into the engage phase
    refs = run(fsm, lambda t: 8.0 if t >= contact else 0.0, 7.0)
    phases = [(tr.source, tr.target) for tr in fsm.transitions]
    assert phases == [
        (Phase.APPROACH, Phase.ENGAGE),
        (Phase.ENGAGE, Phase.SAW),
        (Phase.SAW, Phase.RETRACT),
        (Phase.RETRACT, Phase.DONE),
    ]
    t_saw = fsm.transitions[1].t
    assert abs(t_saw - (contact + 0.05)) < 2e-3  # after the settle time
    assert abs(fsm.transitions[2].t - (t_saw + 3.0)) < 2e-3
    saw = [r for r in refs if r.phase is Phase.SAW]
    assert {r.stroke for r in saw} == {0, 1, 2}
    assert all(r.force_z == -8.0 for r in saw)
    assert next(r.direction for r in saw if r.stroke == 0) == -1  # A pulls first
    assert refs[-1].phase is Phase.DONE and refs[-1].force_z == 0.0
    engage = [r for r in refs if r.phase is Phase.ENGAGE]
    assert engage[-1].position[2] < HOVER[2]  # descending


def test_engage_timeout_is_a_safe_stop():
    fsm = SawingFSM(plan())
    refs = run(fsm, lambda t: 1.0, 4.0)
    assert fsm.transitions[-1].target is Phase.SAFE_STOP
    assert "engage timeout" in fsm.transitions[-1].reason
    assert refs[-1].force_z == 0.0
    np.testing.assert_array_equal(refs[-1].velocity, 0.0)


def test_fault_holds_the_measured_pose():
    fsm = SawingFSM(plan())
    fsm.start(0.0, HOVER, np.eye(3))
    fsm.step(0.1, HOVER, 0.0)
    fsm.fault(0.2, "tilt 12 deg > 10 deg", np.array([0.0, 0.05, 0.4]))
    ref = fsm.step(0.3, np.array([0.0, 0.0, 0.0]), 0.0)
    assert ref.phase is Phase.SAFE_STOP
    np.testing.assert_array_equal(ref.position, [0.0, 0.05, 0.4])
    fsm.fault(0.4, "again", np.zeros(3))  # no second transition
    assert len(fsm.transitions) == 1


def test_hand_reference_follows_the_rigid_saw():
    fsm = SawingFSM(plan())
    refs = run(fsm, lambda t: 8.0 if t >= 1.2 else 0.0, 2.0)
    ref = refs[-1]
    handle = pin.SE3(np.eye(3), np.array([0.0, -0.5, 0.1]))
    hand = ref.hand(handle.translation, handle.rotation)
    np.testing.assert_allclose(hand.position, ref.position + ref.rotation @ handle.translation)
    np.testing.assert_allclose(hand.linear_velocity, ref.velocity)  # no rotation
    assert hand.wrench[2] == -8.0


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**32 - 1))
@example(148)  # failed with the former absolute 1e-5 tolerance (issue #11)
def test_rigid_attachment_velocity_is_the_derivative_of_its_position(seed):
    rng = np.random.default_rng(seed)
    p, v, w, offset = (rng.normal(size=3) for _ in range(4))
    R, R_o = pin.exp3(rng.normal(size=3)), pin.exp3(rng.normal(size=3))

    def attached(p, R):
        """(position, rotation, velocity) of the point (offset, R_o) on the body at (p, R)."""
        out = np.empty(3), np.empty((3, 3)), np.empty(3)
        rigid_attachment_motion(p, R, v, w, offset, R_o, *out)
        return out

    position, rotation, velocity = attached(p, R)
    np.testing.assert_allclose(position, p + R @ offset)
    np.testing.assert_allclose(rotation, R @ R_o)
    h = 1e-5  # the body moves with twist (v, ω) in W for ±h seconds: a central difference
    ahead, _, _ = attached(p + h * v, pin.exp3(h * w) @ R)
    behind, _, _ = attached(p - h * v, pin.exp3(-h * w) @ R)
    # truncation O(h² |ω|³ |o|), rounding O(ε |p| / h): both far below 1e-7 of the magnitude
    scale = 1.0 + np.linalg.norm(v) + np.linalg.norm(w) ** 3 * np.linalg.norm(offset)
    np.testing.assert_allclose(velocity, (ahead - behind) / (2 * h), rtol=0, atol=1e-7 * scale)


def test_follow_cut_lowers_the_saw_reference_by_the_cut_since_contact():
    """With ``follow_cut`` the saw-phase z reference is the contact height minus the cut made
    since contact (the cut before contact does not count); without it, the contact height."""

    def references(follow_cut: bool):
        fsm = SawingFSM(plan(follow_cut=follow_cut))
        fsm.start(0.0, np.array([0.0, 0.0, 0.6]), np.eye(3))
        out, t = [], 0.0
        while t <= 6.0:
            cut = 0.002 + 1e-3 * max(t - 1.5, 0.0)  # 2 mm before contact, then 1 mm/s
            out.append((t, cut, fsm.step(t, HOVER, 8.0 if t >= 1.5 else 0.0, cut)))
            t += 1e-3
        return out

    fixed, following = references(False), references(True)
    saw = [i for i, (_, _, r) in enumerate(following) if r.phase is Phase.SAW]
    start_cut = following[saw[0]][1]
    for i in saw[1:]:
        _, cut, ref = following[i]
        assert ref.position[2] == pytest.approx(
            fixed[i][2].position[2] - (cut - start_cut), abs=1e-12
        )
        assert ref.position[1] == fixed[i][2].position[1]
    assert following[saw[-1]][1] - start_cut > 1e-3  # the test did see a cut
