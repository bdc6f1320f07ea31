"""The arm model's noise and prior scales measured from the recording itself: the detector's
keypoint noise σ_px from the keypoints' jitter, a refit's acceleration prior σ_a from the
motion of the fit it starts from."""

from __future__ import annotations

import numpy as np

from perception.arm_model.settings import ArmFitSettings

#: [px] the least σ_px, also where too few keypoints are seen in five frames in a row to
#: measure it: a detector's error is not less than its jitter shows where it tracks and smooths
#: its keypoints over frames — their error is then a bias the jitter does not show (MediaPipe
#: on the shaded side view: jitter under 0.5 px; weighed by it, A's wrists 8.6 cm median
#: against 5 cm at 2 px).
KEYPOINT_NOISE_FLOOR = 2.0

#: The fourth difference's weights, x_{t+4} − 4 x_{t+3} + 6 x_{t+2} − 4 x_{t+1} + x_t; Σ w² = 70.
FOURTH_DIFFERENCE = np.array([1.0, -4.0, 6.0, -4.0, 1.0])

#: [m/s²] the least σ_a of a refit (an arm at rest: its prior stays finite).
ACCELERATION_FLOOR = 0.5


def keypoint_noise(keypoints: np.ndarray) -> float:
    """σ_px [px] of the detector's keypoints (T, 3, 3) u, v, c (NaN: not detected): the robust
    spread (1.4826 × the median absolute value) of every seen keypoint's fourth differences
    over five frames in a row, u and v, divided by √70; at least :data:`KEYPOINT_NOISE_FLOOR`.

    White noise of σ gives fourth differences of σ √70 (≈ 17 px for a 2 px detector); an
    arm's motion adds (2 sin(ω dt / 2))⁴ of its amplitude, ≈ 0.07 px for a sawing stroke
    (1 Hz, 38 px seen from 2.4 m) at 30 Hz and 1.1 px at 15 Hz — the median looks past the
    frames a fast move or an identity switch throws. (Third differences, √20, read the
    15 Hz stroke's jerk too: 2.2 px for 2 px on drawn Kinect v1 recordings.) Measured on
    drawn recordings: 2 px noise → 2.0–2.25 px, 5 px → 4.8–5.0 px. The fit weighs each
    keypoint by √c / σ_px. With σ_px fixed at 2 px, keypoints of 5 px noise were followed
    frame by frame (drawn seeds 1–6: joints 1.2–2.8 cm median, p95 up to 4.9 cm, a wrist
    on its other root 11 cm off)."""
    T = len(keypoints)
    if T < len(FOURTH_DIFFERENCE):
        return KEYPOINT_NOISE_FLOOR
    uv = keypoints[..., :2]
    n = T - len(FOURTH_DIFFERENCE) + 1
    fourth = sum(w * uv[i : n + i] for i, w in enumerate(FOURTH_DIFFERENCE))  # (n, 3, 2)
    fourth = fourth[np.isfinite(fourth).all(-1)].ravel()
    if len(fourth) < 20:
        return KEYPOINT_NOISE_FLOOR
    sigma = 1.4826 * float(np.median(np.abs(fourth))) / np.sqrt(np.sum(FOURTH_DIFFERENCE**2))
    return max(sigma, KEYPOINT_NOISE_FLOOR)


def motion_acceleration_sigma(joints: np.ndarray, dt: float, settings: ArmFitSettings) -> float:
    """σ_a [m/s²] of a refit: ``acceleration_factor`` × the RMS of the accelerations of the
    joints (T, 3, 3) [m] it starts from — second differences over dt², every joint, axis
    and frame —, between :data:`ACCELERATION_FLOOR` and ``acceleration_sigma``.

    The acceleration prior then has the scale of the recording's own motion: a slow, smooth
    sawing stroke (first fits 2.5–3.9 m/s² on drawn recordings) is held to it, a fast arm
    action keeps the first fit's loose prior (real Kinect throws and punches: 7–16 m/s²).
    One σ_a for all (15 m/s²) measured either too loose for the sawing (drawn elbows up to
    1.14 cm median at 15 Hz) or too tight for the actions (6 m/s²: the Kinect wrists 3.7 →
    4.9 cm median)."""
    a = (joints[2:] - 2.0 * joints[1:-1] + joints[:-2]).reshape(-1) / dt**2
    a = a[np.isfinite(a)]
    if len(a) == 0:
        return settings.acceleration_sigma
    rms = float(np.sqrt(np.mean(a * a)))
    return min(
        max(settings.acceleration_factor * rms, ACCELERATION_FLOOR), settings.acceleration_sigma
    )
