"""The arm model's noise and prior scales measured from the recording itself: the detector's
keypoint noise σ_px from the keypoints' jitter, a refit's acceleration prior σ_a from the
motion of the fit it starts from."""

from __future__ import annotations

from statistics import NormalDist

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


#: Fewest keypoint offsets from the limbs' silhouettes to measure σ_px from them.
MIN_OFFSETS = 20

#: Keypoint offsets beyond this many σ_px are another silhouette's (:func:`silhouette_keypoint_noise`).
CLIP_SIGMAS = 3.0


def _clipped_second_moment(z: float) -> float:
    """E[o² | |o| ≤ z σ] / σ² for o ~ N(0, σ²): 1 − 2 z φ(z) / (2 Φ(z) − 1)."""
    unit = NormalDist()
    return 1.0 - 2.0 * z * unit.pdf(z) / (2.0 * unit.cdf(z) - 1.0)


def persistent_part(offsets: np.ndarray, window: int) -> np.ndarray:
    """Each column of ``offsets`` (T, k) [px] (NaN: not measured) as its running median over
    ``window`` frames (odd), where at least a third of them (and 3) are measured; NaN
    elsewhere. What a detector gets wrong for longer than the window stays; the noise from
    frame to frame — the edges' whole pixels, the jitter its own smoothing left — goes."""
    o = np.asarray(offsets, dtype=float)
    half = window // 2
    padded = np.pad(o, ((half, half), (0, 0)), constant_values=np.nan)
    windows = np.lib.stride_tricks.sliding_window_view(padded, window, axis=0)  # (T, k, W)
    enough = np.isfinite(windows).sum(axis=-1) >= max(3, window // 3)
    out = np.full(o.shape, np.nan)
    out[enough] = np.nanmedian(windows[enough], axis=-1)
    return out


def silhouette_keypoint_noise(offsets: np.ndarray, window: int) -> float | None:
    """σ_px [px] of the detector's persistent keypoint error across the limbs, as the depth
    images show it: from the offsets o [px] (T, k) of the keypoints' segments from the limbs'
    axes at k sites over the recording (:func:`perception.extraction.limb_widths.
    segment_sites`, NaN: not measured), their :func:`persistent_part` over ``window``
    frames, then the RMS of those within :data:`CLIP_SIGMAS` σ of 0 (σ from the RMS of the
    previous set, all at first, until the set holds; a silhouette merged with another
    limb's is off by its width), over its share of σ² for o ~ N(0, σ²)
    (:func:`_clipped_second_moment`: 0.973). A detector that smooths its keypoints over
    frames shows no jitter where it is off (MediaPipe's side-view shoulders, ≈ 10 px ahead
    of the joint): the depth silhouette says where the limb is. (A median of o² moved in
    steps — the edges are whole pixels —; a trimmed mean's Gaussian correction took a pure
    bias for 1.27 × itself.) None with fewer than :data:`MIN_OFFSETS` measured."""
    o = persistent_part(offsets, window).ravel()
    o = np.abs(o[np.isfinite(o)])
    if len(o) < MIN_OFFSETS:
        return None
    share = _clipped_second_moment(CLIP_SIGMAS)
    kept = np.ones(len(o), dtype=bool)
    for _ in range(len(o)):  # each pass keeps fewer or more; it ends when the set holds
        sigma = float(np.sqrt(np.mean(o[kept] ** 2) / share))
        within = o <= CLIP_SIGMAS * sigma
        if (within == kept).all() or not within.any():
            break
        kept = within
    return sigma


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
