"""Segment lines: where an occluded joint lies on the line of its visible limb."""

from __future__ import annotations

import numpy as np
from numba import njit

from perception.camera import Intrinsics
from perception.extraction.settings import ExtractionSettings


def in_front_of_a_depth_step(z: np.ndarray, usable: np.ndarray, step: float) -> np.ndarray:
    """The samples (along the upper arm, in order) on the near side of the largest depth step
    between neighbouring usable samples, when that step exceeds ``step`` [m]: an occluder (the
    torso in front of a drawn-back elbow, the other arm) — occlusion only brings depth forward,
    so the deeper side is the arm, whichever end of the segment it is at."""
    index = np.flatnonzero(usable)
    out = np.zeros(len(z), bool)
    if len(index) < 2:
        return out
    jumps = np.diff(z[index])
    k = int(np.argmax(np.abs(jumps)))
    if abs(jumps[k]) <= step:
        return out
    before, after = index[: k + 1], index[k + 1 :]
    out[before if np.median(z[before]) < np.median(z[after]) else after] = True
    return out


def distance_to_upper_arm(
    shoulder_elbow_px: np.ndarray,
    shoulder: np.ndarray,
    ray: np.ndarray,
    sample_depths: np.ndarray,
    intr: Intrinsics,
    settings: ExtractionSettings,
    use: np.ndarray | None = None,
) -> float:
    r"""Distance [m] along a joint's viewing ray ``ray`` (the elbow's or the shoulder's) to the
    line of the visible upper arm (−inf if too little of it is visible); ``shoulder`` is the
    first estimate of the shoulder, whose depth tells samples on the arm from others; ``use``
    which of the samples to draw it through (all by default).

    Both ends of the upper arm lie on its axis: the shoulder joint centre is where the axis
    line meets the shoulder's ray (its visible surface is the deltoid, of unknown thickness).

    An elbow drawn back behind the torso takes the torso's depth: too close to the camera,
    never too far (occlusion is one-sided). The part of the upper arm next to the shoulder
    usually stays in view: at each fraction in ``upper_arm_samples`` of the 2D segment
    shoulder → elbow, the visible surface (``sample_depths``, 3×3 medians) moved by the slanted radius
    r/sin θ along its ray is a point on the arm's axis. The line through those axis points
    alone — not through the shoulder estimate, whose own depth error would tilt it — meets
    (comes closest to) the elbow ray at the returned distance λ. It is the one-sided consensus
    of :func:`_one_sided_line`: an occluder, or a deltoid thicker than the arm, only brings
    samples forward, so a line drawn through them leaves the arm's own samples behind it, which
    costs more than leaving the occluded ones in front. Samples further than
    ``outlier_depth`` from the shoulder's depth are not on the arm and are skipped; fewer than
    three samples, or samples (those agreeing with the line) spanning less than
    ``min_upper_arm_span`` of the segment, give no line. The caller
    moves the elbow to λ when that is more than ``occlusion_margin`` behind its depth estimate
    and less than ``max_occlusion_shift`` (the margin keeps the sample noise from moving
    unoccluded elbows; the bound keeps a bad line from moving them far).
    """
    fractions = np.asarray(settings.upper_arm_samples)
    if use is not None:
        sample_depths, fractions = sample_depths[use], fractions[use]
    return distance_to_segment_line(
        shoulder_elbow_px,
        shoulder,
        ray,
        sample_depths,
        fractions,
        settings.segment_radius["upper_arm"],
        intr,
        settings,
    )


def distance_to_segment_line(
    segment_px: np.ndarray,
    reference: np.ndarray,
    ray: np.ndarray,
    sample_depths: np.ndarray,
    fractions,
    radius: float,
    intr: Intrinsics,
    settings: ExtractionSettings,
    anchored: bool = False,
) -> float:
    """:func:`distance_to_upper_arm` for any segment: ``segment_px`` its 2D ends (the samples at
    ``fractions`` from the first), ``reference`` the 3D first end (its depth gates the samples),
    ``radius`` the segment's (the forearm's line gives the elbow from the wrist's side).
    ``anchored``: ``reference`` is itself a point of the line (a wrist placed well — on its saw
    plane — is; a shoulder, whose depth is least certain, is not), so a segment visible only
    near it (its other half behind the torso) still gives a line."""
    (u0, v0), (u1, v1) = segment_px
    fractions = np.asarray(fractions, dtype=float)
    us, vs = u0 + fractions * (u1 - u0), v0 + fractions * (v1 - v0)
    z = sample_depths
    on_arm = np.abs(z - reference[2]) <= settings.outlier_depth  # not NaN, not another body
    on_arm &= ~in_front_of_a_depth_step(z, on_arm, settings.occluder_step)
    f = fractions[on_arm]
    if anchored:
        f = np.concatenate([[0.0], f])
    if on_arm.sum() < 3 or np.ptp(f) < settings.min_upper_arm_span:
        return -np.inf  # too little of the segment in view to draw its line
    surface = intr.deproject(us[on_arm], vs[on_arm], z[on_arm])  # (n, 3)
    return _axis_line_distance(
        np.ascontiguousarray(surface),
        f,
        np.asarray(reference, float),
        anchored,
        np.asarray(ray, float),
        radius,
        settings.line_trim,
        settings.min_upper_arm_span,
    )


@njit(cache=True)
def _principal_direction(points: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(centroid, unit direction) of the least-squares line through ``points[keep]``."""
    centre = np.zeros(3)
    count = 0
    for k in range(points.shape[0]):
        if keep[k]:
            centre += points[k]
            count += 1
    centre /= count
    scatter = np.zeros((3, 3))
    for k in range(points.shape[0]):
        if keep[k]:
            d = points[k] - centre
            scatter += np.outer(d, d)
    _, vectors = np.linalg.eigh(scatter)
    return centre, vectors[:, 2].copy()


@njit(cache=True)
def _along_ray_to_line(ray: np.ndarray, point: np.ndarray, direction: np.ndarray) -> float:
    """λ of the point λ·ray (unit) closest to the line point + μ·direction (unit); NaN parallel."""
    b = ray @ direction
    denom = 1.0 - b * b
    if denom < 1e-9:
        return np.nan
    return (ray @ point - b * (direction @ point)) / denom


@njit(cache=True)
def _axis_line_distance(
    surface: np.ndarray,
    f: np.ndarray,
    reference: np.ndarray,
    anchored: bool,
    ray: np.ndarray,
    radius: float,
    trim: float,
    min_span: float,
) -> float:
    """The core of :func:`distance_to_segment_line` (compiled): the visible surface samples
    ``surface`` (n, 3) moved by the slanted radius onto the segment's axis (twice: the line's own
    slant to the rays, r / sin θ capped at 3 r), with ``reference`` as the first axis point when
    ``anchored`` (``f`` then starts with its 0); the segment's line through them
    (:func:`_one_sided_line`), and where it meets ``ray`` [m]; −inf when the points that agree
    with the line span less than ``min_span`` of the segment."""
    n = surface.shape[0]
    rays = np.empty((n, 3))
    for k in range(n):
        rays[k] = surface[k] / np.sqrt(surface[k] @ surface[k])
    first = 1 if anchored else 0
    axis = np.empty((n + first, 3))
    if anchored:
        axis[0] = reference
    for k in range(n):
        axis[first + k] = surface[k] + radius * rays[k]
    every = np.ones(n + first, np.bool_)
    for _ in range(2):
        _, direction = _principal_direction(axis, every)
        for k in range(n):
            cosine = rays[k] @ direction
            sin = np.sqrt(max(1.0 - cosine * cosine, 1e-12))
            axis[first + k] = surface[k] + min(radius / sin, 3.0 * radius) * rays[k]
    centre, direction, keep = _one_sided_line(axis, f, trim, anchored)
    lo, hi = np.inf, -np.inf
    for k in range(n + first):
        if keep[k]:
            lo, hi = min(lo, f[k]), max(hi, f[k])
    if keep.sum() < 2 or hi - lo < min_span:
        return -np.inf
    value = _along_ray_to_line(ray, centre, direction)
    return value if np.isfinite(value) else -np.inf


#: Cost (in units of σ = ``line_trim`` / 2) of an axis point in front of a candidate line —
#: capped low: occluders and thicker tissue bring depth forward by any amount — and behind it:
#: capped higher, as nothing visible lies behind the limb's surface but a stray pixel.
FRONT_CAP, BEHIND_CAP = 2.0, 4.0


#: Least distance (fraction of the segment) between the two samples a candidate line is drawn
#: through — nearer ones tilt it with their noise (less 1e-9: 0.35 − 0.2 is 0.15 in floating point).
MIN_PAIR_SPAN = 0.15 - 1e-9


@njit(cache=True)
def _one_sided_line(
    axis: np.ndarray, f: np.ndarray, trim: float, anchored: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""A segment's line through its axis points (n, 3) at fractions ``f`` of the segment:
    (centre, unit direction, which points agree with it).

    Each point's residual e along its own ray (+: behind the line) is scored with the
    one-sided cost ρ(e) = min((e/σ)², c²), σ = ``trim``/2, c = :data:`FRONT_CAP` in front and
    :data:`BEHIND_CAP` behind: an occluder (a torso the arm passes behind, the other arm) or a
    deltoid over the arm's first samples only brings points forward, by any amount, so a line
    drawn on them leaves the arm's own points *behind* it, which costs more. Of the lines
    through every pair of points ≥ 15 % of the segment apart (through the anchor, row 0, and
    each point when ``anchored``), the least total cost wins; the least-squares line through the
    points within ``trim`` of it (the anchor always among them) is returned."""
    n = axis.shape[0]
    distance = np.empty(n)
    unit = np.empty((n, 3))
    for k in range(n):
        distance[k] = np.sqrt(axis[k] @ axis[k])
        unit[k] = axis[k] / distance[k]
    sigma = 0.5 * trim
    best, best_i, best_j = np.inf, -1, -1
    for i in range(n):
        if anchored and i > 0:
            break
        for j in range(i + 1, n):
            if f[j] - f[i] < MIN_PAIR_SPAN:
                continue
            d = axis[j] - axis[i]
            d /= np.sqrt(d @ d)
            cost = 0.0
            for k in range(n):
                e = (distance[k] - _along_ray_to_line(unit[k], axis[i], d)) / sigma
                cap = BEHIND_CAP if e > 0 else FRONT_CAP
                cost += min(e * e, cap * cap) if np.isfinite(e) else cap * cap
            if cost < best:
                best, best_i, best_j = cost, i, j
    keep = np.zeros(n, np.bool_)
    if best_i < 0:
        return axis[0].copy(), np.zeros(3), keep
    d = axis[best_j] - axis[best_i]
    d /= np.sqrt(d @ d)
    for k in range(n):
        keep[k] = abs(distance[k] - _along_ray_to_line(unit[k], axis[best_i], d)) <= trim
    if anchored:
        keep[0] = True
    keep[best_i] = keep[best_j] = True
    centre, direction = _principal_direction(axis, keep)
    return centre, direction, keep
