"""People from pixels: shaded synthetic recordings, every person of an image, subjects seeded
without ``subjects.yaml``, and the MediaPipe backend end to end against the ground truth."""

from __future__ import annotations

import dataclasses
import json

import cv2
import numpy as np
import pytest

from perception.camera import CameraPose
from perception.pipeline import extract_recording
from perception.synthetic_recording import (
    RenderSpec,
    render_people_image,
    write_synthetic_recording,
)
from tests.framework.test_cli import stiffcast


def three_people(seed: int):
    """Three people side by side along y, drawn positions and sawing-arm poses; their arms and
    facings."""
    rng = np.random.default_rng(seed)
    arms, facings = [], []
    for y in (-0.9, 0.0, 0.9):
        facing = float(rng.choice([-1.0, 1.0]))
        s = np.array([rng.uniform(0.1, 0.25), y + rng.uniform(-0.08, 0.08), rng.uniform(1.3, 1.42)])
        e = s + np.array([0.05, 0.1 * facing, -0.28])
        w = e + np.array([0.05, rng.uniform(0.1, 0.25) * facing, rng.uniform(-0.05, 0.05)])
        arms.append((s, e, w))
        facings.append(facing)
    return arms, facings


@pytest.mark.parametrize("seed", [0, 2, 4])
def test_detect_reports_every_person_of_an_image_of_three(tmp_path, seed):
    arms, facings = three_people(seed)
    spec = RenderSpec()
    path = tmp_path / "three.png"
    cv2.imwrite(str(path), render_people_image(arms, facings, spec, seed=seed))
    out = stiffcast("detect", str(path))
    assert out.returncode == 0, out.stderr
    people = json.loads(out.stdout.strip().splitlines()[-1])["people"]
    assert len(people) == 3
    pose = CameraPose.looking_at(np.array(spec.camera_eye), np.array(spec.camera_target))
    truth = [spec.intrinsics.project(pose.to_camera(s)) for s, _, _ in arms]
    found = []
    for person in people:
        kp = np.array(person["pose_keypoints_2d"]).reshape(-1, 3)[[2, 5], :2]  # both shoulders
        kp = kp[kp[:, 0] > 0]
        found.append(kp.mean(axis=0))
    for shoulder in truth:  # each person is found once, near its shoulder (60 px: the far one)
        distance = [np.linalg.norm(f - shoulder) for f in found]
        assert min(distance) < 60.0
    assert len({int(np.argmin([np.linalg.norm(f - s) for f in found])) for s in truth}) == 3


@pytest.fixture(scope="module")
def shaded(tmp_path_factory):
    """A 3 s shaded recording (default camera) without subjects.yaml, and its ground truth."""
    base = RenderSpec()
    spec = dataclasses.replace(
        base, shaded=True, motion=dataclasses.replace(base.motion, duration=3.0)
    )
    folder = tmp_path_factory.mktemp("shaded") / "recording"
    truth = write_synthetic_recording(folder, spec, progress=False)
    (folder / "subjects.yaml").unlink()
    return folder, truth


def errors(tracks, truth, name, kp):
    s, g = tracks.subjects[name], truth.subjects[name]
    return np.linalg.norm(getattr(s, kp)[s.valid] - getattr(g, kp)[s.valid], axis=1)


def test_subjects_are_seeded_from_the_first_frame_by_the_task_frame(shaded):
    """No subjects.yaml: A is the sawyer at −y, B's sawing arm is its left one (it faces A with
    the camera on its left), and the extraction is as accurate as with the file."""
    folder, truth = shaded
    tracks, report = extract_recording(folder, progress=False)
    assert "A is the sawyer at −y" in report.seeding
    assert tracks.subjects["A"].side == "right" and tracks.subjects["B"].side == "left"
    for name in ("A", "B"):
        assert tracks.subjects[name].valid.mean() > 0.9
        for kp in ("shoulder", "elbow", "wrist"):
            assert np.median(errors(tracks, truth, name, kp)) < 0.02, (name, kp)


def test_mediapipe_backend_end_to_end_on_a_shaded_recording(shaded):
    """MediaPipe seeds both subjects itself and finds them in every frame, and on this side
    view meets issue #23's bounds: valid ≥ 0.9, every joint within 3 cm median. BlazePose
    smooths its landmarks over frames: they jitter under 0.5 px but sit 5–20 px off the
    joints for seconds at a time (its side-view shoulders ahead of the joint); the
    extraction measures that from the keypoints' offsets off the limbs' depth silhouettes
    (6.5–8.3 px here) and weighs the keypoints by it. Measured on this host (session 28):
    valid 1.00 / 1.00, shoulders 1.2 / 1.3 cm median (A / B), elbows 1.2 / 1.5, wrists
    0.8 / 2.6 (weighed by the jitter's 2 px floor: 3.3 / 3.1, 3.6 / 3.3, 1.9 / 4.0 cm).
    (With one round torso capsule BlazePose took the side view for a three-quarter one:
    valid 0.68 / 0.57, shoulders 13.7 / 14.9 cm.)"""
    folder, truth = shaded
    tracks, report = extract_recording(folder, backend="mediapipe", progress=False)
    assert "A is the sawyer at −y" in report.seeding
    for name in ("A", "B"):
        quality = report.subjects[name]
        assert quality.detected >= 0.95 * quality.frames
        assert quality.silhouette_keypoint_noise > 4.0  # px: the detector's persistent error
        assert quality.keypoint_noise == quality.silhouette_keypoint_noise
        assert tracks.subjects[name].valid.mean() >= 0.9
        for keypoint in ("shoulder", "elbow", "wrist"):
            assert np.median(errors(tracks, truth, name, keypoint)) <= 0.03, (name, keypoint)
