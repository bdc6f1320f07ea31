"""The subject's bone lengths measured over the recording, and the robust statistic they are
given by."""

from __future__ import annotations

import numpy as np


def median_and_spread(values: np.ndarray) -> tuple[float, float]:
    """(median, robust standard deviation = 1.4826 × the median absolute deviation) of
    ``values``; (NaN, NaN) when there are none."""
    if len(values) == 0:
        return np.nan, np.nan
    median = float(np.median(values))
    return median, float(1.4826 * np.median(np.abs(values - median)))


def segment_lengths(points: np.ndarray, valid: np.ndarray) -> dict[str, tuple[float, float]]:
    """Upper-arm and forearm lengths [m] over the valid frames: (median, robust std)
    (:func:`median_and_spread`)."""
    return {
        name: median_and_spread(np.linalg.norm(points[valid, j] - points[valid, i], axis=1))
        for name, (i, j) in (("upper_arm", (0, 1)), ("forearm", (1, 2)))
    }
