"""Depth at the keypoints and the lift of the visible surface to the joint centres."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from perception.camera import CameraPose, Intrinsics
from perception.errors import PerceptionError
from perception.extraction.saw_plane import SawPlane
from perception.extraction.segment_lines import distance_to_segment_line, distance_to_upper_arm
from perception.extraction.settings import MAX_SHOULDER_DEPTH, ExtractionSettings
from perception.openpose import ARM_KEYPOINTS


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


@njit(cache=True)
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


def lift_arm(
    arm: np.ndarray, depth: np.ndarray, intr: Intrinsics, settings: ExtractionSettings
) -> tuple[np.ndarray, bool]:
    """(3, 3) u, v, c of shoulder, elbow, wrist → ((3, 3) optical-frame points [m] (NaN rows
    invalid), whether the elbow was found occluded and moved back to its upper arm's line)."""
    points, reading, _, _ = lift_from_depths(arm, *arm_depths(arm, depth, settings), intr, settings)
    return points, bool(np.linalg.norm(points[1]) > reading)


def arm_depths(
    arm: np.ndarray, depth: np.ndarray, settings: ExtractionSettings
) -> tuple[np.ndarray, np.ndarray]:
    """What lifting an arm reads from the depth image: the window depth at each keypoint (3,)
    and the 3×3 depth at each upper-arm sample (``upper_arm_samples``, from the shoulder) then at
    each forearm sample (``forearm_samples``, from the wrist) [m]."""
    z = window_depths(depth, arm[:, 0], arm[:, 1], settings.window)
    out = []
    for (a, b), fractions in (
        ((0, 1), settings.upper_arm_samples),
        ((2, 1), settings.forearm_samples),
    ):
        f = np.asarray(fractions, dtype=float)
        (u0, v0), (u1, v1) = arm[a, :2], arm[b, :2]
        out.append(window_depths(depth, u0 + f * (u1 - u0), v0 + f * (v1 - v0), 1))
    return z, np.concatenate(out)


class LiftedArm(NamedTuple):
    """One frame's arm in 3D: ``points`` (3, 3) shoulder, elbow, wrist in the optical frame [m]
    (NaN rows not found); ``elbow_reading`` the elbow's distance along its ray as read, before an
    occlusion move [m]; ``wrist_on_plane`` whether the wrist was placed on its saw plane;
    ``shoulder_depth`` how far behind its visible surface the upper arm's axis put the shoulder
    joint [m] (NaN: not measured in this frame — the configured or the subject's measured
    offset was used)."""

    points: np.ndarray
    elbow_reading: float
    wrist_on_plane: bool
    shoulder_depth: float


#: [m] Where the upper arm's and the forearm's lines meet an elbow's ray within this of each
#: other, neither is on an occluder: the elbow is their mean, not the deeper one.
LINES_AGREE = 0.02


def lift_from_depths(
    arm: np.ndarray,
    z: np.ndarray,
    samples: np.ndarray,
    intr: Intrinsics,
    settings: ExtractionSettings,
    saw_plane: SawPlane | None = None,
) -> LiftedArm:
    """:func:`lift_arm` from the depths :func:`arm_depths` read (:class:`LiftedArm`). With
    ``saw_plane`` (the subject's wrist plane, :func:`saw_planes`) a wrist whose depth is
    missing, or puts it more than ``occlusion_margin`` in front of that plane, is placed on
    the plane."""
    n_upper = len(settings.upper_arm_samples)
    upper, fore = samples[:n_upper], samples[n_upper:]
    z = z.copy()
    if np.isfinite(z).sum() >= 2:
        med = np.nanmedian(z)
        z[np.abs(z - med) > settings.outlier_depth] = np.nan
    surface = intr.deproject(arm[:, 0], arm[:, 1], z)
    rays = intr.deproject(arm[:, 0], arm[:, 1], np.ones(3))
    rays /= np.linalg.norm(rays, axis=1)[:, None]
    offset = np.array([settings.surface_offset[k] for k in ARM_KEYPOINTS])
    first = surface + offset[:, None] * rays
    on_plane = saw_plane is not None and saw_plane.holds(first[2], rays[2], settings)
    if on_plane:
        first[2] = saw_plane.depth_along(rays[2]) * rays[2]
    if settings.slant_correction and np.isfinite(first).all():
        offset = slanted_surface_offsets(first, rays, offset, settings)
    points = surface + offset[:, None] * rays
    if on_plane:
        points[2] = first[2]
    shoulder_depth = np.nan
    if settings.shoulder_on_axis and np.isfinite(points[:2]).all():
        # the shoulder joint where the upper arm's axis meets its ray, within the bounds of a
        # girdle behind its visible surface; else the configured offset stays
        along = distance_to_upper_arm(arm[:2, :2], points[0], rays[0], upper, intr, settings)
        behind = along - np.linalg.norm(surface[0])
        if 0.0 <= behind <= MAX_SHOULDER_DEPTH:
            points[0] = along * rays[0]
            shoulder_depth = float(behind)
    if not (settings.occlusion_check and np.isfinite(points[:2]).all()):
        return LiftedArm(points, float(np.linalg.norm(points[1])), on_plane, shoulder_depth)
    reading = float(np.linalg.norm(points[1]))
    choice = _elbow_on_segment_lines(arm, points, rays, upper, fore, intr, settings)
    if choice - reading > settings.occlusion_margin:
        points[1] = choice * rays[1]
    return LiftedArm(points, reading, on_plane, shoulder_depth)


def _elbow_on_segment_lines(
    arm: np.ndarray,
    points: np.ndarray,
    rays: np.ndarray,
    upper: np.ndarray,
    fore: np.ndarray,
    intr: Intrinsics,
    settings: ExtractionSettings,
) -> float:
    """Where the elbow lies along its ray [m] by its visible segments' lines (−inf: nowhere
    credible). Each line's crossing of the ray is a candidate; occlusion only brings depth
    forward, so a line drawn on an occluder is in front: the deeper credible one is the elbow,
    or, both within :data:`LINES_AGREE`, their mean (neither is on an occluder)."""
    toward = np.asarray(settings.upper_arm_samples) >= settings.elbow_line_start
    candidates = [
        distance_to_upper_arm(arm[:2, :2], points[0], rays[1], upper, intr, settings, toward)
    ]
    if np.isfinite(points[2]).all():
        candidates.append(
            distance_to_segment_line(
                arm[[2, 1], :2],
                points[2],
                rays[1],
                fore,
                settings.forearm_samples,
                settings.segment_radius["forearm"],
                intr,
                settings,
                anchored=True,
            )
        )
    reading = float(np.linalg.norm(points[1]))
    credible = [c for c in candidates if c - reading <= settings.max_occlusion_shift]
    if len(credible) == 2 and abs(credible[0] - credible[1]) <= LINES_AGREE:
        return 0.5 * (credible[0] + credible[1])  # two lines in agreement: √2 less noise
    return max(credible, default=-np.inf)


def slanted_surface_offsets(
    points: np.ndarray, rays: np.ndarray, base: np.ndarray, settings: ExtractionSettings
) -> np.ndarray:
    r"""Distance along each viewing ray from the visible surface to the joint centre [m].

    A limb segment of radius r that runs from the joint *toward* the camera, at an angle θ to
    the viewing ray, hides the joint behind its own side: the ray meets the cylinder
    :math:`r / \sin θ` before the joint, not r. Each joint's offset is the largest of its end
    offset (``base``) and that of every adjacent segment pointing toward the camera (capped at
    3 r, for segments nearly along the ray).
    """
    radii = {
        (0, 1): settings.segment_radius["upper_arm"],
        (1, 2): settings.segment_radius["forearm"],
    }
    offset = base.copy()
    for (i, j), r in radii.items():
        for k, n in ((i, j), (j, i)):
            d = points[n] - points[k]
            d /= np.linalg.norm(d)
            if d @ rays[k] < 0:  # the segment leaves the joint toward the camera
                sin = np.sqrt(max(1.0 - float(d @ rays[k]) ** 2, 1e-12))
                offset[k] = max(offset[k], min(r / sin, 3 * r))
    return offset
