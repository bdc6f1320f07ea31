from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from perception.camera import CameraPose, Intrinsics
from perception.errors import PerceptionError

INTR = Intrinsics(fx=600.0, fy=610.0, cx=320.5, cy=239.5, width=640, height=480)


def test_deprojection_is_the_pinhole_model():
    p = INTR.deproject(np.array([320.5, 620.5]), np.array([239.5, 39.5]), np.array([2.0, 1.5]))
    np.testing.assert_allclose(p[0], [0.0, 0.0, 2.0])
    np.testing.assert_allclose(p[1], [300 * 1.5 / 600, -200 * 1.5 / 610, 1.5])


@given(st.floats(0, 639), st.floats(0, 479), st.floats(0.2, 8.0))
def test_project_inverts_deproject(u, v, z):
    uv = INTR.project(INTR.deproject(u, v, z))
    np.testing.assert_allclose(uv, [u, v], atol=1e-9)


@given(
    st.lists(st.integers(0, 65535), min_size=1, max_size=64),
    st.floats(1e-5, 0.01, allow_subnormal=False),
)
def test_a_depth_image_in_metres_is_its_units_times_the_scale_and_nan_where_zero(raw, scale):
    intr = Intrinsics(600.0, 600.0, 320.0, 240.0, 640, 480, depth_scale=scale)
    raw = np.array(raw, dtype=np.uint16).reshape(1, -1)
    z = intr.depth_metres(raw)
    assert z.dtype == np.float64 and z.shape == raw.shape
    np.testing.assert_array_equal(np.isnan(z), raw == 0)
    np.testing.assert_array_equal(z[raw > 0], raw[raw > 0].astype(float) * scale)


def test_looking_at_and_frame_changes():
    pose = CameraPose.looking_at(np.array([2.0, 0.0, 1.5]), np.array([0.0, 0.0, 1.5]))
    np.testing.assert_allclose(
        pose.rotation[:, 2], [-1, 0, 0], atol=1e-12
    )  # optical z toward target
    np.testing.assert_allclose(pose.rotation[:, 1], [0, 0, -1], atol=1e-12)  # image down = −z_W
    np.testing.assert_allclose(pose.rotation[:, 0], [0, 1, 0], atol=1e-12)  # image right = +y_W
    p = np.array([[0.3, -0.2, 1.1]])
    np.testing.assert_allclose(pose.to_world(pose.to_camera(p)), p, atol=1e-12)
    with pytest.raises(PerceptionError, match="rotation"):
        CameraPose(np.diag([1.0, 1.0, -1.0]), np.zeros(3))
    with pytest.raises(PerceptionError, match="intrinsics"):
        Intrinsics(0.0, 1.0, 0.0, 0.0, 640, 480)
