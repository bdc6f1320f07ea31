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


@pytest.mark.parametrize("value", [True, "0.5", None, [1.0], float("nan"), float("inf")])
def test_a_keypoint_that_is_not_a_finite_number_is_an_error(value):
    """JSON's true/false would pass as 1/0 through NumPy; strings, nulls, lists, NaN too."""
    flat = _flat({2: (10, 20, 0.9)}, 25)
    flat[7] = value
    with pytest.raises(PerceptionError, match="pose_keypoints_2d"):
        people_arms({"people": [{"pose_keypoints_2d": flat}]})


@pytest.mark.parametrize(
    ("person_id", "expected"), [([7], 7), (7, 7), ([-1], None), (-1, None), (None, None)]
)
def test_a_person_id_is_carried_as_the_persons_id(person_id, expected):
    """OpenPose writes ``"person_id": [-1]`` (no id); ``stiffcast track`` writes the track's
    id: it becomes the person's ``"id"``, absent where there is none."""
    person = {"pose_keypoints_2d": _flat({2: (10, 20, 0.9)}, 25)}
    if person_id is not None:
        person["person_id"] = person_id
    (arms,) = people_arms({"people": [person]})
    assert arms.get("id") == expected


@pytest.mark.parametrize("person_id", ["7", [1, 2], 1.5, True, {"id": 1}])
def test_a_malformed_person_id_is_an_error_naming_it(person_id):
    person = {"pose_keypoints_2d": _flat({2: (10, 20, 0.9)}, 25), "person_id": person_id}
    with pytest.raises(PerceptionError, match="person_id"):
        people_arms({"people": [person]})
