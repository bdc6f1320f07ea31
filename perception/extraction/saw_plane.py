"""The wrist's plane parallel to the saw's kerf, and the density modes it is found by."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception.extraction.settings import ExtractionSettings

#: Rays more oblique than this to the saw plane's normal do not meet it well enough to place a
#: wrist (cos 60°: a 1 cm error of the plane is 2 cm along the ray).
MIN_PLANE_COSINE = 0.5


#: Fewest frames with a measurement for a recording-level estimate (a subject's saw plane, bone
#: lengths, shoulder depth).
MIN_MODEL_FRAMES = 10


@dataclass(frozen=True)
class SawPlane:
    """The plane n·p = c (optical frame, n unit, pointing away from the camera) a subject's
    wrist moves in: the saw runs in its kerf, a vertical plane through the saw line, and the
    hand holds its handle, so each wrist stays at a constant distance from that plane."""

    normal: np.ndarray
    offset: float  # [m]

    def depth_along(self, ray: np.ndarray) -> float:
        """λ [m] where the unit ray λ·r meets the plane: c / (n·r) (NaN when too oblique)."""
        cosine = float(self.normal @ ray)
        return self.offset / cosine if cosine >= MIN_PLANE_COSINE else np.nan

    def holds(self, wrist: np.ndarray, ray: np.ndarray, settings: ExtractionSettings) -> bool:
        """Whether the wrist belongs on the plane rather than at its depth reading: the reading
        is missing, or more than ``occlusion_margin`` in front of the plane (occlusion only
        brings depth forward) and less than ``max_occlusion_shift``."""
        on_plane = self.depth_along(ray)
        if not np.isfinite(on_plane):
            return False
        if not np.isfinite(wrist).all():
            return True
        shift = on_plane - float(np.linalg.norm(wrist))
        return settings.occlusion_margin < shift <= settings.max_occlusion_shift


#: How far from their median the values :func:`deepest_mode` weighs may be [m].
MODE_REACH = 0.5


def deepest_mode(values: np.ndarray, bandwidth: float) -> float:
    """The largest of the modes of ``values``' Gaussian kernel density (``bandwidth``) whose
    density is at least half the highest one, refined as the median of the values within one
    bandwidth of it: the deepest well-supported cluster — values brought forward by occluders
    scatter in front of it, noise spreads evenly about it. Values further than
    :data:`MODE_REACH` from the median are not considered (a bounded grid)."""
    values = values[np.abs(values - np.median(values)) <= MODE_REACH]
    grid = np.arange(values.min() - bandwidth, values.max() + bandwidth, bandwidth / 4)
    density = np.exp(-0.5 * ((grid[:, None] - values[None]) / bandwidth) ** 2).sum(axis=1)
    peak = (density >= np.roll(density, 1)) & (density >= np.roll(density, -1))
    peak &= density >= 0.5 * density.max()
    mode = grid[np.flatnonzero(peak)[-1]]
    return float(np.median(values[np.abs(values - mode) <= bandwidth]))


#: Kernel bandwidth [m] of the per-frame shoulder depths' density (:func:`shallowest_mode`).
SHOULDER_DEPTH_BANDWIDTH = 0.005


def shallowest_mode(values: np.ndarray, bandwidth: float) -> float:
    """:func:`deepest_mode` from the other side: the smallest well-supported mode. A shoulder's
    depth behind its surface is where the upper arm's line meets its ray; in a frame where the
    arm's far half passes behind the torso, whose surface continues the arm's line in front of
    it, that line tilts forward at the elbow and meets the shoulder's ray too deep — never too
    shallow — so the frames that see the arm whole cluster at the smallest depths."""
    return -deepest_mode(-np.asarray(values, dtype=float), bandwidth)


def saw_planes(
    wrists: dict[str, np.ndarray],
    up: np.ndarray,
    bandwidth: float = 0.01,
    brought_forward: bool = True,
) -> dict[str, SawPlane]:
    """Each subject's wrist plane (:class:`SawPlane`) from its wrists over the recording
    (``wrists``: (T, 3) optical-frame points, NaN where not measured, of subjects A and B):
    the normal is horizontal (``up``: the vertical in the optical frame) and across the saw
    line (the median wrist A → wrist B), the offset of n·w over the frames: with
    ``brought_forward`` (wrists read per frame, which an occluder only brings forward) its
    deepest mode (:func:`deepest_mode`, ``bandwidth`` [m]), else (the arm model's fitted
    wrists, occlusion in the model) its median. Empty without both subjects or a saw line."""
    if not {"A", "B"} <= set(wrists):
        return {}
    both = np.isfinite(wrists["A"]).all(axis=1) & np.isfinite(wrists["B"]).all(axis=1)
    if both.sum() < MIN_MODEL_FRAMES:
        return {}
    normal = np.cross(np.median(wrists["B"][both] - wrists["A"][both], axis=0), up)
    if not np.isfinite(normal).all() or np.linalg.norm(normal) < 0.2:
        return {}
    normal /= np.linalg.norm(normal)
    if normal @ np.median(wrists["A"][both] + wrists["B"][both], axis=0) < 0:
        normal = -normal
    planes = {}
    for name, w in wrists.items():
        offsets = w[np.isfinite(w).all(axis=1)] @ normal
        if len(offsets) >= MIN_MODEL_FRAMES:
            offset = deepest_mode(offsets, bandwidth) if brought_forward else np.median(offsets)
            planes[name] = SawPlane(normal, float(offset))
    return planes
