"""Bone lengths: elbows kept at them, gaps filled with them, their measurement."""

from __future__ import annotations

import itertools

import numpy as np

from perception.anthropometry import fuse
from perception.extraction.saw_plane import MIN_MODEL_FRAMES
from perception.extraction.settings import ExtractionSettings


def _lengths(
    upper: np.ndarray, fore: np.ndarray, priors: dict[str, tuple[float, float]] | None
) -> tuple[float, float]:
    """The upper-arm and forearm lengths [m] of per-frame lengths: medians, fused with the
    height's priors (:func:`perception.anthropometry.fuse`, the robust spread as the
    measurement's) when given."""
    out = []
    for name, lengths in (("upper_arm", upper), ("forearm", fore)):
        measured = median_and_spread(lengths)
        out.append(fuse(measured, priors[name])[0] if priors else measured[0])
    return out[0], out[1]


def nearest_minimum(cost: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """Per row of ``cost`` (n, k), the index of its interior local minimum with the smallest
    ``distance`` (n, k) — 0 where it has none. A ray nearly in the plane of the circle the
    elbow can be on (both bones kept) meets it twice: the minimal correction chooses."""
    local = np.zeros(cost.shape, bool)
    local[:, 1:-1] = (cost[:, 1:-1] <= cost[:, :-2]) & (cost[:, 1:-1] < cost[:, 2:])
    return np.where(local.any(axis=1), np.argmin(np.where(local, distance, np.inf), axis=1), 0)


#: Frames of the running median of the shoulder and wrist the bones are hung from.
BONE_REFERENCE_FRAMES = 5


#: Rounds of bone-length estimation and elbow placement (:func:`elbows_from_bone_lengths`).
BONE_ITERATIONS = 3


def elbows_from_bone_lengths(
    points: np.ndarray,
    readings: np.ndarray,
    settings: ExtractionSettings,
    priors: dict[str, tuple[float, float]] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    r"""Elbows placed by the bone lengths (camera frame, ``points`` (T, 3, 3), NaN rows not
    measured; ``readings`` (T,) each elbow's distance along its ray as read, before an occlusion
    move [m]): with the subject's upper-arm and forearm lengths L_u, L_f (medians over the
    frames with all three joints, from the shoulder and wrist median-filtered over
    :data:`BONE_REFERENCE_FRAMES` frames, fused with ``priors`` — (mean, std) per segment from the
    subject's height — when given; re-estimated :data:`BONE_ITERATIONS` times from the elbows
    as placed: occluded elbows bias the first medians), each elbow goes along its ray to

    .. math:: λ^* = \arg\min_λ (|λ r − s| − L_u)^2 + (|λ r − w| − L_f)^2

    — of the local minima, the nearest to where it is (:func:`nearest_minimum`) — over λ from
    1 cm in front of its reading to ``max_occlusion_shift`` behind it (occlusion
    only brings depth forward: never in front of the reading, but back from a line that put it
    too deep), when λ* is more than ``bone_margin`` / √(Σ cos²) from where it is and the segments are
    not both across the ray (Σ cos² of their angles to it at λ* ≥ ``min_bone_conditioning``: the
    cost is flat along a ray perpendicular to them), and both lengths hold at λ* within
    ``bone_tolerance``. Returns (which elbows moved, points)."""
    points = points.copy()
    complete = np.isfinite(points).all(axis=(1, 2)) & np.isfinite(readings)
    moved = np.zeros(len(points), bool)
    if complete.sum() < MIN_MODEL_FRAMES:
        return moved, points
    from scipy.ndimage import median_filter

    # the bones hang from the shoulder and wrist as they move — slowly — over a few frames: one
    # frame's keypoint noise (2 px ≈ 0.8 cm at 2.4 m) would move an elbow by 1/cos of it
    s, w = (
        median_filter(points[complete, k], size=(BONE_REFERENCE_FRAMES, 1), mode="nearest")
        for k in (0, 2)
    )
    elbow, decides = _place_by_bones(
        s, w, points[complete, 1], readings[complete], settings, priors
    )
    index = np.flatnonzero(complete)[decides]
    points[index, 1] = elbow[decides]
    moved[index] = True
    return moved, points


def _place_by_bones(
    s: np.ndarray,
    w: np.ndarray,
    e: np.ndarray,
    reading: np.ndarray,
    settings: ExtractionSettings,
    priors: dict[str, tuple[float, float]] | None,
) -> tuple[np.ndarray, np.ndarray]:
    """The search of :func:`elbows_from_bone_lengths` over the frames with all three joints
    (shoulders ``s``, wrists ``w``, elbows ``e`` (n, 3) [m], the elbows' ``reading`` (n,)):
    (each elbow where the bones put it (n, 3), whether that decides it (n,))."""
    current = np.linalg.norm(e, axis=1)
    ray = e / current[:, None]
    grid = reading[:, None] + np.arange(-0.01, settings.max_occlusion_shift + 1e-9, 0.001)
    candidate = grid[..., None] * ray[:, None]  # (n, k, 3)
    to_shoulder = np.linalg.norm(candidate - s[:, None], axis=2)
    to_wrist = np.linalg.norm(candidate - w[:, None], axis=2)
    placed, decides = e, np.zeros(len(e), bool)
    rows = np.arange(len(grid))
    for _ in range(BONE_ITERATIONS):  # the lengths of the arm as last placed
        upper, fore = _lengths(
            np.linalg.norm(placed - s, axis=1), np.linalg.norm(w - placed, axis=1), priors
        )
        best = nearest_minimum(
            (to_shoulder - upper) ** 2 + (to_wrist - fore) ** 2, np.abs(grid - current[:, None])
        )
        depth = grid[rows, best]
        elbow = depth[:, None] * ray  # the segments' slant to the ray, where the bones put it
        cosines = [
            np.abs(np.einsum("ij,ij->i", ray, d)) / np.linalg.norm(d, axis=1)
            for d in (elbow - s, elbow - w)
        ]
        conditioning = cosines[0] ** 2 + cosines[1] ** 2
        decides = conditioning >= settings.min_bone_conditioning
        decides &= np.abs(depth - current) > settings.bone_margin / np.sqrt(conditioning)
        decides &= best > 0
        residual = np.maximum(
            np.abs(to_shoulder[rows, best] - upper), np.abs(to_wrist[rows, best] - fore)
        )
        decides &= residual <= settings.bone_tolerance
        placed = np.where(decides[:, None], elbow, e)
    return elbow, decides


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


def fill_gaps_with_bones(
    points: np.ndarray,
    valid: np.ndarray,
    min_gap: int,
    max_gap: int,
    lengths: tuple[float, float],
    max_correction: float,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Fill runs of ``min_gap``–``max_gap`` invalid frames between valid ones with the arm
    model: the shoulder interpolated linearly; the elbow at the upper-arm length L_u from it and
    the wrist at the forearm length L_f from the elbow, each along its linearly interpolated
    direction (a chain that keeps its bones). A gap is refused — left invalid — when a filled
    joint ends more than ``max_correction`` [m] from the straight interpolation, or when the
    gap's end frames disagree with the lengths by more than it. Returns (points, valid, filled)."""
    points, valid = points.copy(), valid.copy()
    upper, fore = lengths
    if not (np.isfinite(upper) and np.isfinite(fore)):
        return points, valid, 0
    filled = 0
    for a, b in itertools.pairwise(np.flatnonzero(valid)):
        gap = b - a - 1
        if not min_gap <= gap <= max_gap:
            continue
        ends = points[[a, b]]
        bones = np.linalg.norm(np.diff(ends, axis=1), axis=2)  # (2, 2) of the end frames
        if np.any(np.abs(bones - [upper, fore]) > max_correction):
            continue
        w = ((np.arange(a + 1, b) - a) / (b - a))[:, None, None]
        line = ends[0][None] * (1 - w) + ends[1][None] * w  # (gap, 3, 3)
        chain = line.copy()
        for joint, length in ((1, upper), (2, fore)):
            direction = line[:, joint] - line[:, joint - 1]
            direction /= np.linalg.norm(direction, axis=1, keepdims=True)
            chain[:, joint] = chain[:, joint - 1] + length * direction
        if np.max(np.linalg.norm(chain - line, axis=2)) > max_correction:
            continue
        points[a + 1 : b] = chain
        valid[a + 1 : b] = True
        filled += gap
    return points, valid, filled
