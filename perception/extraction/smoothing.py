"""Smoothing over time: each subject's keypoints by a quadratic Savitzky–Golay filter, its
window from the frame rate; runs of frames."""

from __future__ import annotations

import numpy as np
from numba import njit

from perception.extraction.settings import ExtractionSettings

#: Longest smoothing window [frames] considered (a 2 Hz cutoff needs 31 at 60 Hz).
MAX_SMOOTHING_WINDOW = 61


def smoothing_window(cutoff: float, frame_rate: float) -> int:
    """The longest odd window (frames, ≥ 5) of a quadratic Savitzky–Golay filter whose 3 dB
    cutoff — measured on its frequency response — is still at least ``cutoff`` [Hz] at
    ``frame_rate`` [Hz]; 0 (no smoothing) when even 5 frames would cut lower or ``cutoff`` is 0.
    At 20 Hz, 2 Hz is 9 frames (its cutoff 2.4 Hz); at 30 Hz, 15."""
    from scipy.signal import freqz, savgol_coeffs

    best = 0
    if cutoff <= 0.0 or not np.isfinite(frame_rate):
        return best
    for window in range(5, MAX_SMOOTHING_WINDOW + 1, 2):
        w, h = freqz(savgol_coeffs(window, 2), worN=2048)
        below = np.flatnonzero(np.abs(h) < 2**-0.5)
        if not len(below) or w[below[0]] / (2 * np.pi) * frame_rate < cutoff:
            break
        best = window
    return best


#: A keypoint this far [px] from its track's local fit is not the track's (a detector's outlier,
#: a momentary mix-up): left out of the fit (a wrist at 1 m/s moves ≈ 12 px per frame at 2.5 m
#: and 20 Hz, which the quadratic follows).
MAX_KEYPOINT_RESIDUAL_PX = 8.0


#: Fewest keypoints of a window to fit its quadratic through.
MIN_KEYPOINT_FIT = 5


@njit(cache=True, nogil=True)
def smoothed_keypoints(window: np.ndarray) -> np.ndarray:
    """The centre frame of ``window`` (2h + 1, 3, 3) — one subject's arms u, v, c over
    consecutive frames, NaN rows where a keypoint was not detected — with each keypoint's u, v
    replaced by its quadratic least-squares fit over the window evaluated at the centre (the
    Savitzky–Golay filter, here tolerant of gaps), refitted once without the samples more than
    :data:`MAX_KEYPOINT_RESIDUAL_PX` off the first fit. A keypoint missing at the centre stays
    missing; one with fewer than :data:`MIN_KEYPOINT_FIT` samples, or none on one side of the
    centre, keeps its detection (compiled: it runs for every subject in every frame)."""
    n = window.shape[0]
    half = n // 2
    out = window[half].copy()
    for j in range(window.shape[1]):
        if not (np.isfinite(out[j, 0]) and np.isfinite(out[j, 1])):
            continue
        keep = np.empty(n, np.bool_)
        for w in range(n):
            keep[w] = np.isfinite(window[w, j, 0]) and np.isfinite(window[w, j, 1])
        for _ in range(2):
            normal, right = np.zeros((3, 3)), np.zeros((3, 2))
            count, before, after = 0, False, False
            for w in range(n):
                if keep[w]:
                    m = float(w - half)
                    count += 1
                    before |= m < 0
                    after |= m > 0
                    basis = np.array([1.0, m, m * m])
                    normal += np.outer(basis, basis)
                    right[:, 0] += basis * window[w, j, 0]
                    right[:, 1] += basis * window[w, j, 1]
            if count < MIN_KEYPOINT_FIT or not (before and after):
                break
            coef = np.linalg.solve(normal, right)
            out[j, 0], out[j, 1] = coef[0, 0], coef[0, 1]
            changed = False
            for w in range(n):
                if keep[w]:
                    m = float(w - half)
                    du = window[w, j, 0] - (coef[0, 0] + coef[1, 0] * m + coef[2, 0] * m * m)
                    dv = window[w, j, 1] - (coef[0, 1] + coef[1, 1] * m + coef[2, 1] * m * m)
                    if np.sqrt(du * du + dv * dv) > MAX_KEYPOINT_RESIDUAL_PX:
                        keep[w] = False
                        changed = True
            if not changed:
                break
    return out


def longest_run(mask: np.ndarray) -> int:
    best = run = 0
    for m in mask:
        run = run + 1 if m else 0
        best = max(best, run)
    return best


#: Frames whose timestamps tell the frame rate (the keypoint smoothing's window) before any is
#: read.
RATE_FRAMES = 5


def frame_rate(times: list[float] | np.ndarray) -> float:
    """Frames per second [Hz] from timestamps [s]: 1 / median interval (NaN if unknown)."""
    intervals = np.diff(np.asarray(times, dtype=float))
    if not len(intervals) or not np.median(intervals) > 0:
        return np.nan
    return float(1.0 / np.median(intervals))


def keypoint_half_window(times: list[float], settings: ExtractionSettings) -> int:
    """Half the keypoint-smoothing window [frames] (0: none) at the rate ``times`` show."""
    if not settings.keypoint_smoothing:
        return 0
    return smoothing_window(settings.smoothing_cutoff, frame_rate(times)) // 2
