from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.robot_model import (
    EE_FRAME,
    NEUTRAL_Q,
    PANDA_TORQUE_LIMITS,
    PandaModel,
    locked_panda_urdf,
    panda_urdf_path,
)


@pytest.fixture(scope="module")
def panda() -> PandaModel:
    return PandaModel.load()


def _rpy(r, p, y):
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _axis_angle(axis, angle):
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def urdf_forward_kinematics(q: np.ndarray, frame: str) -> np.ndarray:
    """4×4 pose of ``frame`` from the URDF XML alone (numpy only, independent of Pinocchio)."""
    root = ET.parse(panda_urdf_path()).getroot()
    joints = {j.find("child").get("link"): j for j in root.findall("joint")}
    chain = []
    link = frame
    while link in joints:
        chain.append(joints[link])
        link = joints[link].find("parent").get("link")
    pose = np.eye(4)
    qi = iter(q)
    for joint in reversed(chain):
        origin = joint.find("origin")
        t = np.eye(4)
        if origin is not None:
            t[:3, :3] = _rpy(*map(float, origin.get("rpy", "0 0 0").split()))
            t[:3, 3] = list(map(float, origin.get("xyz", "0 0 0").split()))
        if joint.get("type") == "revolute":
            axis = np.array(list(map(float, joint.find("axis").get("xyz").split())))
            m = np.eye(4)
            m[:3, :3] = _axis_angle(axis / np.linalg.norm(axis), next(qi))
            t = t @ m
        pose = pose @ t
    return pose


def test_torque_limits_match_datasheet(panda):
    np.testing.assert_array_equal(panda.tau_max, [87, 87, 87, 87, 12, 12, 12])
    np.testing.assert_array_equal(PANDA_TORQUE_LIMITS, panda.tau_max)
    assert panda.model.nq == 7 and panda.model.nv == 7
    assert np.all(panda.q_min < panda.q_max)
    np.testing.assert_allclose(panda.dq_max, [2.175] * 4 + [2.61] * 3)


def test_neutral_fk_matches_independent_computation(panda):
    expected = urdf_forward_kinematics(NEUTRAL_Q, EE_FRAME)
    got = panda.end_effector_placement(NEUTRAL_Q)
    np.testing.assert_allclose(got.translation, expected[:3, 3], atol=1e-12)
    np.testing.assert_allclose(got.rotation, expected[:3, :3], atol=1e-12)
    # the franka "ready" pose puts the TCP about 0.31 m ahead and 0.49 m up, pointing down
    np.testing.assert_allclose(got.translation, [0.3069, 0.0, 0.4869], atol=1e-3)
    np.testing.assert_allclose(got.rotation[:, 2], [0, 0, -1], atol=1e-9)


def test_end_effector_position_is_the_placements_and_its_own_array(panda):
    """The episode's every-tick position equals the placement's translation, and a later
    forward kinematics at another q does not change the array it returned."""
    here = panda.end_effector_position(NEUTRAL_Q)
    kept = here.copy()
    np.testing.assert_array_equal(here, panda.end_effector_placement(NEUTRAL_Q).translation)
    elsewhere = panda.end_effector_position(NEUTRAL_Q + 0.3)
    np.testing.assert_array_equal(here, kept)
    assert np.linalg.norm(elsewhere - kept) > 0.01


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-1.5, 1.5), min_size=7, max_size=7))
def test_fk_matches_independent_computation_anywhere(q):
    panda = PandaModel.load()
    q = np.array(q)
    np.testing.assert_allclose(
        panda.end_effector_placement(q).homogeneous,
        urdf_forward_kinematics(q, EE_FRAME),
        atol=1e-12,
    )


def test_base_placement_moves_the_model():
    base = pin.SE3(pin.rpy.rpyToMatrix(0, 0, np.pi), np.array([0.0, 0.9, 0.1]))
    moved = PandaModel.load(base_placement=base)
    here = PandaModel.load()
    np.testing.assert_allclose(
        moved.end_effector_placement(NEUTRAL_Q).homogeneous,
        (base * here.end_effector_placement(NEUTRAL_Q)).homogeneous,
        atol=1e-12,
    )


def test_locked_urdf_has_fixed_fingers_and_absolute_meshes():
    text = locked_panda_urdf().read_text()
    assert "package://" not in text
    assert 'name="panda_finger_joint1" type="fixed"' in text
    assert 'type="prismatic"' not in text
