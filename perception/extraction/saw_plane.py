"""The saw line between the two subjects: the plane each wrist moves in, parallel to the
saw's kerf, and the task frame it gives without a camera pose."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception.camera import CameraPose
from perception.errors import PerceptionError

#: Fewest frames with both wrists for a saw plane.
MIN_MODEL_FRAMES = 10


@dataclass(frozen=True)
class SawPlane:
    """The plane n·p = c (optical frame, n unit, pointing away from the camera) a subject's
    wrist moves in: the saw runs in its kerf, a vertical plane through the saw line, and the
    hand holds its handle, so each wrist stays at a constant distance from that plane."""

    normal: np.ndarray
    offset: float  # [m]


def saw_planes(wrists: dict[str, np.ndarray], up: np.ndarray) -> dict[str, SawPlane]:
    """Each subject's wrist plane (:class:`SawPlane`) from its wrists over the recording
    (``wrists``: (T, 3) optical-frame points, NaN where not measured, of subjects A and B;
    the arm model's fitted wrists, occlusion in the model): the normal is horizontal (``up``:
    the vertical in the optical frame) and across the saw line (the median wrist A → wrist
    B), the offset the median of n·w over the frames. Empty without both subjects or a saw
    line."""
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
            planes[name] = SawPlane(normal, float(np.median(offsets)))
    return planes


def task_frame_from_saw_line(wrist_a: np.ndarray, wrist_b: np.ndarray) -> CameraPose:
    """Optical frame → estimated task frame from the mean wrists (optical frame, (3,) each)."""
    y = wrist_b - wrist_a
    if np.linalg.norm(y) < 0.2:
        raise PerceptionError("the two subjects' wrists are too close to define the saw line")
    y = y / np.linalg.norm(y)
    up = np.array([0.0, -1.0, 0.0])  # image up, in the optical frame
    z = up - (up @ y) * y
    z /= np.linalg.norm(z)
    x = np.cross(y, z)
    R = np.column_stack([x, y, z])  # task axes in the optical frame
    origin = 0.5 * (wrist_a + wrist_b)
    return CameraPose(R.T, -R.T @ origin)
