"""The arm model's noise and prior scales measured from the recording itself: the detector's
keypoint noise σ_px from the keypoints' jitter, a refit's acceleration prior σ_a from the
motion of the fit it starts from."""

from __future__ import annotations

import numpy as np

from perception.arm_model.settings import ArmFitSettings

#: [px] the least σ_px, also where too few keypoints are seen in four frames in a row to
#: measure it: a detector's error is not less than its jitter shows where it tracks and smooths
#: its keypoints over frames — their error is then a bias the jitter does not show (MediaPipe
#: on the shaded side view: jitter under 0.5 px; weighed by it, A's wrists 8.6 cm median
#: against 5 cm at 2 px).
KEYPOINT_NOISE_FLOOR = 2.0

#: The third difference's weights, x_{t+3} − 3 x_{t+2} + 3 x_{t+1} − x_t; Σ w² = 20.
THIRD_DIFFERENCE = np.array([-1.0, 3.0, -3.0, 1.0])

#: [m/s²] the least σ_a of a refit (an arm at rest: its prior stays finite).
ACCELERATION_FLOOR = 0.5


def keypoint_noise(keypoints: np.ndarray) -> float:
    """σ_px [px] of the detector's keypoints (T, 3, 3) u, v, c (NaN: not detected): the robust
    spread (1.4826 × the median absolute value) of every seen keypoint's third differences
    over four frames in a row, u and v, divided by √20; at least :data:`KEYPOINT_NOISE_FLOOR`.

    White noise of σ gives third differences of σ √20; an arm's motion adds its jerk × dt³,
    ≈ 0.6 px for a sawing stroke at 30 Hz seen from 2.4 m, 4–5 px at 15 Hz, against
    σ √20 ≈ 9 px for a 2 px detector — the median looks past the frames a fast move or an
    identity switch throws. Measured on drawn recordings: 2 px noise → 2.0–2.1 px (15 and
    30 Hz), 5 px → 4.7 px. The fit weighs each keypoint by √c / σ_px. With σ_px fixed at
    2 px, keypoints of 5 px noise were followed frame by frame (drawn seeds 1–6: joints
    1.2–2.8 cm median, p95 up to 4.9 cm, a wrist on its other root 11 cm off)."""
    T = len(keypoints)
    if T < 4:
        return KEYPOINT_NOISE_FLOOR
    uv = keypoints[..., :2]
    third = sum(w * uv[i : T - 3 + i] for i, w in enumerate(THIRD_DIFFERENCE))  # (T − 3, 3, 2)
    third = third[np.isfinite(third).all(-1)].ravel()
    if len(third) < 20:
        return KEYPOINT_NOISE_FLOOR
    sigma = 1.4826 * float(np.median(np.abs(third))) / np.sqrt(np.sum(THIRD_DIFFERENCE**2))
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
