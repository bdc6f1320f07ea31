"""From keypoint tracks to a GMM training set: CDS series, strokes, resampling, smoothing.

* **CDS series**: :func:`learning.cds.cds_stiffness` on every frame of one subject.
* **Strokes**: the wrist velocity along y (central differences of the smoothed wrist y) changes
  sign at each end of a stroke; a stroke is the span between two sign changes, kept when it
  lasts at least ``min_stroke_duration`` and travels at least ``min_stroke_travel``. Its
  direction is the sign of its travel (−1: toward −y, +1: toward +y).
* **Resampling**: every stroke is resampled to ``samples_per_stroke`` points equally spaced in
  its own normalised time (removes the speed differences between strokes, as the paper does);
  K is interpolated entry-wise, which keeps it SPD (a convex combination of SPD matrices).
* **Smoothing**: a Savitzky–Golay filter (window ``smoothing_window`` frames, cubic) on the
  keypoints before the CDS, against the jitter of video keypoints.

The training set has input = the wrist coordinates named by ``inputs`` in W [m] — (y, z) as in
the paper, or y alone (:data:`INPUT_SETS`) — and output = the stiffness vector of the chosen
representation (:mod:`learning.spd`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.signal import savgol_filter

from framework.core.keypoint_tracks import KeypointTracks
from learning.cds import CDSParameters, CDSResult, cds_stiffness
from learning.errors import LearningError
from learning.spd import Representation, encode

MIN_FRAMES = 20
#: The input sets a model can be learned on: wrist coordinates in W, by name.
INPUT_SETS = {"y,z": ("y", "z"), "y": ("y",)}
AXIS_INDEX = {"x": 0, "y": 1, "z": 2}
MIN_VALID_FRACTION = 0.5


@dataclass(frozen=True)
class Stroke:
    start: int  # first frame index
    end: int  # last frame index (inclusive)
    direction: int  # −1 toward −y, +1 toward +y


@dataclass(frozen=True)
class SubjectCDS:
    """CDS of one subject over the (smoothed) frames that were valid."""

    t: np.ndarray  # (T,) [s]
    wrist: np.ndarray  # (T, 3) [m]
    cds: CDSResult


@dataclass(frozen=True)
class TrainingSet:
    """GMM data of one subject: inputs (N, I) wrist coordinates ``input_names``; outputs
    (N, 6); K (N, 3, 3)."""

    inputs: np.ndarray
    outputs: np.ndarray
    stiffness: np.ndarray
    strokes: list[Stroke]
    stroke_index: np.ndarray  # (N,) which stroke each sample comes from
    phase: np.ndarray  # (N,) normalised time within its stroke, in [0, 1]
    wrist_yz: np.ndarray  # (N, 2) the wrist's y, z [m] (figures), whatever the inputs
    representation: str
    input_names: tuple[str, ...] = ("y", "z")

    @property
    def data(self) -> np.ndarray:
        return np.hstack([self.inputs, self.outputs])


def subject_cds(
    tracks: KeypointTracks, subject: str, params: CDSParameters, smoothing_window: int = 7
) -> SubjectCDS:
    """Smoothed keypoints → CDS of every valid frame of ``subject``.

    Raises:
        LearningError: fewer than 20 frames, or fewer than half of them valid.
    """
    track = tracks.subject(subject)
    n = len(track.t)
    if n < MIN_FRAMES:
        raise LearningError(f"subject {subject}: only {n} frames, at least {MIN_FRAMES} needed")
    fraction = float(np.mean(track.valid))
    if fraction < MIN_VALID_FRACTION:
        raise LearningError(
            f"subject {subject}: only {100 * fraction:.0f} % of frames valid, at least "
            f"{100 * MIN_VALID_FRACTION:.0f} % needed"
        )
    keep = track.valid
    points = [getattr(track, k)[keep] for k in ("shoulder", "elbow", "wrist")]
    window = min(smoothing_window, len(points[0]) - (1 - len(points[0]) % 2))
    if window >= 5:
        points = [savgol_filter(p, window, 3, axis=0) for p in points]
    result = cds_stiffness(*points, params)
    return SubjectCDS(track.t[keep], points[2], result)


def segment_strokes(
    t: np.ndarray, y: np.ndarray, min_stroke_duration: float = 0.3, min_stroke_travel: float = 0.03
) -> list[Stroke]:
    """Strokes between sign changes of ẏ (see the module docstring)."""
    vy = np.gradient(y, t)
    sign = np.sign(vy)
    for i in range(1, len(sign)):  # zero velocity continues the previous motion
        if sign[i] == 0:
            sign[i] = sign[i - 1]
    changes = np.flatnonzero(np.diff(sign) != 0) + 1
    bounds = [0, *changes.tolist(), len(y) - 1]
    strokes = []
    for a, b in itertools.pairwise(bounds):
        travel = y[b] - y[a]
        if t[b] - t[a] >= min_stroke_duration and abs(travel) >= min_stroke_travel:
            strokes.append(Stroke(a, b, int(np.sign(travel))))
    return strokes


def _resample_stroke(
    t: np.ndarray,
    wrist: np.ndarray,
    K: np.ndarray,
    stroke: Stroke,
    s: np.ndarray,
    inputs: tuple[str, ...],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One stroke at the normalised times ``s`` ∈ [0, 1]: the wrist's ``inputs`` (S, I) [m],
    its (y, z) (S, 2) [m] and the stiffness (S, 3, 3) [N/m], linearly interpolated, K
    symmetrised."""
    frames = slice(stroke.start, stroke.end + 1)
    tt = t[frames]
    u = (tt - tt[0]) / (tt[-1] - tt[0])
    chosen = np.stack([np.interp(s, u, wrist[frames, AXIS_INDEX[n]]) for n in inputs], axis=-1)
    plane = np.stack([np.interp(s, u, wrist[frames, axis]) for axis in (1, 2)], axis=-1)
    Kk = K[frames].reshape(len(u), 9)
    Ks = np.stack([np.interp(s, u, Kk[:, j]) for j in range(9)], axis=-1).reshape(-1, 3, 3)
    return chosen, plane, 0.5 * (Ks + np.swapaxes(Ks, 1, 2))


def training_set(
    tracks: KeypointTracks,
    subject: str,
    params: CDSParameters,
    representation: Representation = "cholesky",
    samples_per_stroke: int = 50,
    smoothing_window: int = 7,
    inputs: tuple[str, ...] = ("y", "z"),
) -> tuple[TrainingSet, SubjectCDS]:
    """The resampled (wrist ``inputs`` → stiffness vector) data of one subject.

    Raises:
        LearningError: too few frames or valid frames, or fewer than two strokes found.
    """
    if tuple(inputs) not in INPUT_SETS.values():
        raise LearningError(f"inputs {inputs} is not one of {list(INPUT_SETS)}")
    series = subject_cds(tracks, subject, params, smoothing_window)
    valid = series.cds.valid
    if valid.sum() < MIN_FRAMES:
        raise LearningError(
            f"subject {subject}: only {int(valid.sum())} frames with a valid CDS, at least "
            f"{MIN_FRAMES} needed (degenerate arms: segments shorter than 5 cm?)"
        )
    t, wrist, K = series.t[valid], series.wrist[valid], series.cds.K[valid]
    strokes = segment_strokes(t, wrist[:, 1])
    if len(strokes) < 2:
        raise LearningError(
            f"subject {subject}: found {len(strokes)} stroke(s) in the wrist motion along y; "
            "at least 2 needed (is y the sawing direction of the task frame?)"
        )
    s = np.linspace(0.0, 1.0, samples_per_stroke)
    resampled = [_resample_stroke(t, wrist, K, st, s, inputs) for st in strokes]
    wrist_samples, planes, mats = (list(parts) for parts in zip(*resampled, strict=True))
    index = [np.full(samples_per_stroke, k) for k in range(len(strokes))]
    phases = [s] * len(strokes)
    stiffness = np.concatenate(mats)
    return (
        TrainingSet(
            inputs=np.concatenate(wrist_samples),
            outputs=encode(stiffness, representation),
            stiffness=stiffness,
            strokes=strokes,
            stroke_index=np.concatenate(index),
            phase=np.concatenate(phases),
            representation=representation,
            input_names=tuple(inputs),
            wrist_yz=np.concatenate(planes),
        ),
        series,
    )
