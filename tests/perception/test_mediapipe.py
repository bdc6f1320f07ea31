"""The MediaPipe backend on a real photograph that a package ships (scikit-image's astronaut)."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
from skimage import data

from perception.pose_backends import MediaPipeBackend
from tests.framework.test_cli import stiffcast

#: Hand annotation of the astronaut photograph (512×512), joint centres as seen through the
#: suit, person's right = image left. Her left arm is hidden behind the helmet: not annotated.
ANNOTATED = {
    ("right", "shoulder"): (100, 245),
    ("left", "shoulder"): (310, 255),
    ("right", "elbow"): (60, 410),
    ("right", "wrist"): (145, 478),
}
#: 40 px = 8 % of the image: our annotation of joint centres under a bulky suit is uncertain by
#: ±20 px, and pose models place landmarks within ~5 % of the torso size on such photos.
TOLERANCE_PX = 40.0


@pytest.fixture(scope="module")
def arms():
    """Every landmark, whatever its visibility (the right wrist at the image edge is rated 0.3:
    missing at the default threshold 0.5, see below)."""
    backend = MediaPipeBackend(
        MediaPipeBackend.Params(static_image_mode=True, visibility_threshold=0.0)
    )
    try:
        return backend.people_in_image(data.astronaut())[0]
    finally:
        backend.close()


def test_finds_shoulders_elbow_and_wrist_of_a_real_person(arms):
    assert arms is not None
    index = {"shoulder": 0, "elbow": 1, "wrist": 2}
    for (side, joint), expected in ANNOTATED.items():
        u, v, _visibility = arms[side][index[joint]]
        assert np.hypot(u - expected[0], v - expected[1]) < TOLERANCE_PX, (side, joint, u, v)
    assert arms["right"][0, 2] > 0.9 and arms["left"][0, 2] > 0.9  # shoulders clearly visible


def test_detect_cli_prints_openpose_style_json(tmp_path):
    path = tmp_path / "astronaut.png"
    cv2.imwrite(str(path), cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2BGR))
    out = stiffcast("detect", str(path))
    assert out.returncode == 0, out.stderr
    frame = json.loads(out.stdout.strip().splitlines()[-1])
    kp = np.array(frame["people"][0]["pose_keypoints_2d"]).reshape(-1, 3)
    assert (
        np.hypot(*(kp[2, :2] - ANNOTATED["right", "shoulder"])) < TOLERANCE_PX
    )  # BODY_25 RShoulder
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"nope")
    out = stiffcast("detect", str(bad))
    assert out.returncode == 2 and "not a readable image" in out.stderr


def test_mediapipe_is_the_wheel_with_bundled_models():
    import mediapipe

    assert mediapipe.__version__ == "0.10.21"
    out = subprocess.run(
        [sys.executable, "-m", "pip", "show", "opencv-contrib-python"],
        capture_output=True,
        text=True,
    )
    assert out.returncode != 0  # no second cv2 beside opencv-python-headless


def test_landmarks_below_the_visibility_threshold_are_missing():
    """The astronaut's right wrist, at the image's lower edge, is rated 0.3 visible: missing
    (NaN) at the default threshold 0.5; her clearly visible shoulders are kept."""
    backend = MediaPipeBackend(MediaPipeBackend.Params(static_image_mode=True))
    try:
        strict = backend.people_in_image(data.astronaut())[0]
    finally:
        backend.close()
    assert np.isfinite(strict["right"][0, :2]).all() and np.isfinite(strict["left"][0, :2]).all()
    assert np.isnan(strict["right"][2, :2]).all() and strict["right"][2, 2] < 0.5


def test_people_looked_for_side_by_side_are_found_as_one_after_the_other(monkeypatch):
    """The finder's passes on its thread pool (followed people side by side, a search's
    windows two at a time) give what one pass after the other gives: same landmarks, same
    order, frame after frame (each Pose keeps its own tracking state)."""
    from perception import pose_backends
    from perception.pose_backends import MediaPipeFinder, MediaPipeParams

    photo = data.astronaut()
    rng = np.random.default_rng(3)
    frames = [
        np.roll(photo, (int(rng.integers(-9, 9)), int(rng.integers(-9, 9))), (0, 1))
        for _ in range(4)
    ]
    frames = [np.ascontiguousarray(np.concatenate([f, f[:, ::-1]], axis=1)) for f in frames]
    boxes = [np.array([20.0, 150.0, 480.0, 512.0]), np.array([544.0, 150.0, 1004.0, 512.0])]

    def run(workers: int) -> list:
        monkeypatch.setattr(pose_backends, "WORKERS", workers)
        finder = MediaPipeFinder(MediaPipeParams())
        try:
            out = []
            for image in frames:
                requests = [(key, box, []) for key, box in enumerate(boxes)]
                if workers == 1:
                    out.append([finder.find_in(image, *r) for r in requests])
                else:
                    out.append(finder.find_each(image, requests))
                out.append(finder.find_all(image, []))
            return out
        finally:
            finder.close()

    together, apart = run(2), run(1)
    assert any(f is not None for step in together for f in step)
    for a, b in zip(together, apart, strict=True):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            assert (x is None) == (y is None)
            if x is not None:
                np.testing.assert_array_equal(x, y)
