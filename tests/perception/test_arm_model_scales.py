"""The arm model's scales measured from the recording: the keypoints' noise from their jitter,
a refit's acceleration prior from the motion."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perception.arm_model import ArmFitSettings, ArmRecording
from perception.arm_model.scales import (
    ACCELERATION_FLOOR,
    KEYPOINT_NOISE_FLOOR,
    keypoint_noise,
    motion_acceleration_sigma,
)


def _keypoints(rng, rate, seconds, sigma, amplitude, frequency):
    """(T, 3, 3) u, v, c: three keypoints moving smoothly — each u, v a sum of two sinusoids of
    ``amplitude`` [px] about 0.5–1 × ``frequency`` [Hz], random phases — with white noise of
    ``sigma`` [px] per axis, confidences 0.3–1, 3 % not detected (NaN)."""
    t = np.arange(int(seconds * rate)) / rate
    clean = np.zeros((len(t), 3, 2))
    for j in range(3):
        for a in range(2):
            for _ in range(2):
                f = frequency * rng.uniform(0.5, 1.0)
                clean[:, j, a] += amplitude * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    uv = 320.0 + clean + sigma * rng.normal(size=clean.shape)
    c = rng.uniform(0.3, 1.0, size=(len(t), 3, 1))
    kp = np.concatenate([uv, c], axis=-1)
    kp[rng.random(size=(len(t), 3)) < 0.03] = np.nan
    return kp


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    rate=st.sampled_from([15.0, 30.0, 60.0]),
    sigma=st.floats(2.5, 8.0),
    amplitude=st.floats(10.0, 40.0),
    frequency=st.floats(0.3, 1.0),
)
def test_the_keypoints_noise_is_measured_from_their_jitter(seed, rate, sigma, amplitude, frequency):
    """White noise of σ on keypoints moving as an arm does (tens of pixels at up to 1 Hz,
    15–60 Hz, confidences 0.3–1, dropouts) is measured within 15 %, also with one frame in
    two hundred thrown 60 px off (a detector's outlier, an identity switch)."""
    rng = np.random.default_rng(seed)
    kp = _keypoints(rng, rate, 20.0, sigma, amplitude, frequency)
    assert keypoint_noise(kp) == pytest.approx(sigma, rel=0.15)
    thrown = rng.random(len(kp)) < 0.005
    kp[thrown, :, :2] += 60.0
    assert keypoint_noise(kp) == pytest.approx(sigma, rel=0.15)


def test_keypoints_jittering_less_than_the_floor_or_too_few_are_given_the_floor():
    """Keypoints smoothed over frames (a tracker's: 0.3 px of jitter) and keypoints seen in
    too few runs of five frames are weighed with :data:`KEYPOINT_NOISE_FLOOR`."""
    rng = np.random.default_rng(3)
    smooth = _keypoints(rng, 30.0, 5.0, 0.3, 20.0, 0.5)
    assert keypoint_noise(smooth) == KEYPOINT_NOISE_FLOOR
    few = np.full((30, 3, 3), np.nan)
    few[:3] = _keypoints(rng, 30.0, 0.1, 6.0, 20.0, 0.5)
    assert keypoint_noise(few) == KEYPOINT_NOISE_FLOOR


def test_the_fit_weighs_the_keypoints_with_their_measured_noise_unless_one_is_given():
    """ArmFit.pixel_sigma: the keypoints' measured noise (settings' None: 3 px drawn, measured
    within 20 % over 60 frames), or the σ_px given."""
    from tests.perception.test_arm_model_fit import INTR, drawn_arm, project, sensor_depth

    rng = np.random.default_rng(5)
    joints, (_, _, r_u, r_f) = drawn_arm(rng, 60, 1 / 30)
    keypoints = project(joints, 3.0, rng)
    depths = [sensor_depth(j, (r_u, r_f), rng, False, 0.0) for j in joints]
    assert keypoint_noise(keypoints) == pytest.approx(3.0, rel=0.2)
    for given_sigma, expected in ((None, keypoint_noise(keypoints)), (3.5, 3.5)):
        recording = ArmRecording(INTR, ArmFitSettings(pixel_sigma=given_sigma))
        for kp, depth in zip(keypoints, depths, strict=True):
            recording.add(kp, depth)
        assert recording.fit(1 / 30).pixel_sigma == pytest.approx(expected)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), "2", True])
def test_a_given_keypoint_noise_must_be_a_positive_number_of_pixels(bad):
    with pytest.raises(ValueError, match="pixel_sigma"):
        ArmFitSettings(pixel_sigma=bad)


@settings(max_examples=40, deadline=None)
@given(
    amplitude=st.floats(0.02, 0.3),
    frequency=st.floats(0.3, 3.0),
    rate=st.sampled_from([15.0, 30.0, 60.0]),
)
def test_a_refits_acceleration_prior_is_the_motions_own_scale(amplitude, frequency, rate):
    """A joint moving A sin(ωt) along one axis has accelerations of RMS A ω² / √2: the refit's
    σ_a is the factor times the RMS over all 9 components (one moving), floored, and never
    above the first fit's; frames without a joint are left out."""
    dt, w = 1.0 / rate, 2.0 * np.pi * frequency
    t = np.arange(int(20.0 * rate)) * dt  # 20 s: whole periods or not, the RMS settles
    joints = np.zeros((len(t), 3, 3))
    joints[:, 2, 1] = amplitude * np.sin(w * t)
    joints[7] = np.nan  # a frame without its joints
    settings = replace(ArmFitSettings(), acceleration_sigma=1e3)
    discrete = 4.0 * np.sin(w * dt / 2.0) ** 2 / dt**2  # the second difference's gain
    expected = settings.acceleration_factor * amplitude * discrete / np.sqrt(2.0 * 9.0)
    sigma = motion_acceleration_sigma(joints, dt, settings)
    assert sigma == pytest.approx(max(expected, ACCELERATION_FLOOR), rel=0.03)
    capped = motion_acceleration_sigma(joints, dt, replace(settings, acceleration_sigma=0.7))
    assert capped == pytest.approx(min(0.7, max(expected, ACCELERATION_FLOOR)), rel=0.03)
