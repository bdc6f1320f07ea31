"""Depth read around pixels: the median of the valid readings in a small window."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def window_depths(depth: np.ndarray, us: np.ndarray, vs: np.ndarray, window: int) -> np.ndarray:
    """Median of the valid depths [m] in the (2w+1)² window at each pixel (us[i], vs[i]) [px]
    (compiled): (N,), NaN where the window has none.

    A pixel outside the image or NaN gives NaN; a window is clipped at the image border; only
    finite, positive depths count.
    """
    h, w = depth.shape
    out = np.full(us.shape[0], np.nan)
    values = np.empty((2 * window + 1) ** 2)
    for n in range(us.shape[0]):
        if not (np.isfinite(us[n]) and np.isfinite(vs[n])):
            continue
        iu, iv = int(np.rint(us[n])), int(np.rint(vs[n]))
        if not (0 <= iu < w and 0 <= iv < h):
            continue
        count = 0
        for r in range(max(iv - window, 0), min(iv + window + 1, h)):
            for c in range(max(iu - window, 0), min(iu + window + 1, w)):
                z = depth[r, c]
                if np.isfinite(z) and z > 0.0:
                    values[count] = z
                    count += 1
        if count:
            out[n] = np.median(values[:count])
    return out
