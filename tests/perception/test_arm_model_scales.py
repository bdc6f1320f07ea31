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


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    sigma=st.floats(0.8, 15.0),
    bias=st.floats(0.0, 1.0),
    white=st.floats(0.0, 3.0),
    frames=st.integers(60, 900),
)
def test_the_keypoints_persistent_error_is_measured_from_their_offsets_off_the_silhouettes(
    seed, sigma, bias, white, frames
):
    """Offsets at 9 sites over 60–900 frames (30 Hz), each a detector's persistent error of
    σ px RMS — a constant bias of up to all of it, the rest a slow swing (periods 3–10 s) —
    plus 0–3 px of noise from frame to frame (whole-pixel edges: steps of ½ px), a tenth
    not measured (NaN): σ within 15 % (¼ px where σ is under 2, the edges' steps), the
    frame-to-frame noise mostly gone (at most 0.4 of it left, the running median's
    residue over 15 frames); also with 5 % of them a merged silhouette's, tens of pixels
    and over 4 σ off; fewer than MIN_OFFSETS measured: None."""
    from perception.arm_model.scales import MIN_OFFSETS, silhouette_keypoint_noise

    rng = np.random.default_rng(seed)
    t = np.arange(frames)[:, None] / 30.0
    period = rng.uniform(3.0, 10.0, 9)
    swing = np.sqrt(2) * np.sin(2 * np.pi * t / period + rng.uniform(0, 2 * np.pi, 9))
    persistent = sigma * (bias * rng.choice([-1.0, 1.0], 9) + np.sqrt(1 - bias**2) * swing)
    o = np.round(2 * (persistent + white * rng.normal(size=persistent.shape))) / 2
    o[rng.random(o.shape) < 0.1] = np.nan
    rms = np.sqrt(np.mean(persistent**2))  # the swing's phases: near σ, not exactly it
    low, high = 0.85 * rms - 0.25, 1.15 * np.hypot(rms, 0.4 * white) + 0.25
    assert low <= silhouette_keypoint_noise(o, 15) <= high
    merged = rng.random(o.shape) < 0.05
    far = np.maximum(rng.uniform(20, 60, merged.sum()), rng.uniform(4, 8, merged.sum()) * sigma)
    o[merged] = far * rng.choice([-1, 1], merged.sum())
    assert low <= silhouette_keypoint_noise(o, 15) <= high
    assert o[:2].size < MIN_OFFSETS and silhouette_keypoint_noise(o[:2], 15) is None
    assert silhouette_keypoint_noise(np.full_like(o, np.nan), 15) is None


def test_the_persistent_part_is_a_running_median_where_enough_is_measured():
    """A constant stays itself, one frame thrown far off is gone, and where fewer than a third
    of a window's frames (or 3) are measured there is nothing (NaN)."""
    from perception.arm_model.scales import persistent_part

    o = np.full((40, 2), 3.0)
    o[20, 0] = 50.0
    o[:, 1] = np.nan
    o[::7, 1] = 1.0  # one frame in seven: under a third of 9
    out = persistent_part(o, 9)
    assert np.allclose(out[:, 0], 3.0)
    assert np.isnan(out[:, 1]).all()
    o[::2, 1] = 1.0  # every other frame: enough
    assert np.allclose(persistent_part(o, 9)[4:-4, 1], 1.0)
