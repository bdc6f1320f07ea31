from __future__ import annotations

import numpy as np
import pytest

from perception.errors import PerceptionError
from perception.openpose import people_arms


def _flat(points: dict[int, tuple[float, float, float]], n: int) -> list[float]:
    flat = [0.0] * (3 * n)
    for i, xyc in points.items():
        flat[3 * i : 3 * i + 3] = xyc
    return flat


@pytest.mark.parametrize(("key", "count"), [("pose_keypoints_2d", 25), ("pose_keypoints", 18)])
def test_body25_and_legacy_coco18_files_give_the_same_arms(key, count):
    """OpenPose ≥ 1.2 writes ``pose_keypoints_2d`` (BODY_25); ≤ 1.0 wrote ``pose_keypoints``
    (COCO-18, same indices 2–7 for the arms). A missing keypoint (0, 0, 0) and one below the
    threshold are NaN."""
    person = {
        key: _flat(
            {
                2: (10, 20, 0.9),
                3: (12, 40, 0.8),
                4: (0, 0, 0),
                5: (50, 20, 0.9),
                6: (52, 40, 0.05),
                7: (55, 60, 0.7),
            },
            count,
        )
    }
    (arms,) = people_arms({"version": 1.0, "people": [person]})
    np.testing.assert_allclose(arms["right"][:2, :2], [[10, 20], [12, 40]])
    assert np.isnan(arms["right"][2, :2]).all() and np.isnan(arms["left"][1, :2]).all()
    np.testing.assert_allclose(arms["left"][[0, 2], :2], [[50, 20], [55, 60]])


@pytest.mark.parametrize(
    "frame", [{}, {"people": None}, [], {"people": [{"pose_keypoints_2d": [1, 2]}]}]
)
def test_malformed_frames_raise_a_perception_error(frame):
    with pytest.raises(PerceptionError):
        people_arms(frame)
