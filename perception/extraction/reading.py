"""Step 1 of the extraction, frame by frame: who is who, and each subject's frames — its
detected keypoints, the depth sampled at them smoothed over time — added to its arm model."""

from __future__ import annotations

import numpy as np

from perception.arm_model import ArmRecording
from perception.camera import Intrinsics
from perception.extraction.identity import IdentityTracker
from perception.extraction.limb_widths import OFFSET_SITES, limb_silhouettes
from perception.extraction.report import SubjectQuality
from perception.extraction.settings import ExtractionSettings, SubjectSeed
from perception.extraction.smoothing import RATE_FRAMES, keypoint_half_window, smoothed_keypoints


class FrameReader:
    """Step 1, frame by frame: the people detected, who is who (:class:`IdentityTracker`), and
    each subject's frame added to its :class:`ArmRecording` — the detections, and the depth
    sampled at the keypoints smoothed over time, half a smoothing window later, once the
    frames after it are in (a delay line of depth images) — and its limbs' widths."""

    def __init__(
        self, intr: Intrinsics, seeds: dict[str, SubjectSeed], settings: ExtractionSettings
    ):
        self.intr, self.seeds, self.settings = intr, seeds, settings
        self.tracker = IdentityTracker(seeds, settings.max_jump)
        self.times: list[float] = []
        self.quality = {n: SubjectQuality() for n in seeds}
        self.arms: dict[str, list] = {n: [] for n in seeds}  # per frame: 2D arm (3, 3), NaN: none
        self.widths: dict[str, list] = {n: [] for n in seeds}  # per frame: measured limb radii
        #: per frame: the keypoints' offsets from the limbs' axes [px] and the depths [m] at
        #: :data:`~perception.extraction.limb_widths.OFFSET_SITES` (NaN: not measured)
        self.offsets: dict[str, list] = {n: [] for n in seeds}
        self.offset_depths: dict[str, list] = {n: [] for n in seeds}
        self.models = {n: ArmRecording((intr.fx, intr.fy, intr.cx, intr.cy)) for n in seeds}
        self._unread: dict[int, np.ndarray] = {}  # depth images not read yet
        self._half: int | None = None  # half the keypoint-smoothing window, once the rate is known

    def add(self, frame, detect) -> None:
        self.times.append(frame.t)
        expected = dict(self.tracker.last)
        assigned = self.tracker.assign(detect(frame, expected))
        for name, arm in assigned.items():
            quality = self.quality[name]
            quality.frames += 1
            quality.detected += arm is not None
            if arm is None or not np.isfinite(arm[:, :2]).any():
                quality.missing[self._why_missing(arm, expected[name])] += 1
            self.arms[name].append(np.full((3, 3), np.nan) if arm is None else arm)
        self._unread[len(self.times) - 1] = frame.depth
        if self._half is None and len(self.times) >= RATE_FRAMES:
            self._half = keypoint_half_window(self.times, self.settings)
        while (
            self._half is not None
            and self._unread
            and min(self._unread) + self._half < len(self.times)
        ):
            self._read(min(self._unread))

    def _why_missing(self, arm: np.ndarray | None, expected: np.ndarray) -> str:
        """Why a subject has no keypoint in a frame (:data:`~perception.extraction.report.MISSING`):
        found but its arm's keypoints all below the backend's confidence threshold; not found
        where it was expected ([px], the identity tracker's prediction) outside the image;
        else not found."""
        if arm is not None:
            return "low confidence"
        u, v = expected
        if not (0.0 <= u < self.intr.width and 0.0 <= v < self.intr.height):
            return "out of the image"
        return "not found"

    def finish(self) -> None:
        """Read the frames still in the delay line."""
        if self._half is None:
            self._half = keypoint_half_window(self.times, self.settings)
        while self._unread:
            self._read(min(self._unread))

    def _read(self, k: int) -> None:
        """Add frame k to each subject's arm model, its depth sampled at the (smoothed)
        keypoints; measure its limbs' widths there and how far the keypoints are from their
        silhouettes' axes."""
        depth, half, settings = self._unread.pop(k), self._half, self.settings
        for name in self.seeds:
            arms = self.arms[name]
            if not np.isfinite(arms[k][:, :2]).any():
                self.models[name].add(arms[k], depth)
                self.offsets[name].append(np.full(len(OFFSET_SITES), np.nan))
                self.offset_depths[name].append(np.full(len(OFFSET_SITES), np.nan))
                continue
            arm = arms[k]
            if half:
                lo, hi = max(k - half, 0), min(k + half + 1, len(arms))
                window = np.full((2 * half + 1, 3, 3), np.nan)
                window[lo - k + half : hi - k + half] = arms[lo:hi]
                arm = smoothed_keypoints(window)
            # the model's 2D terms take the detections, its depth samples the smoothed keypoints
            self.models[name].add(arms[k], depth, sample_at=arm)
            radii, offsets, offset_depths = limb_silhouettes(arm, depth, self.intr)
            self.offsets[name].append(offsets)
            self.offset_depths[name].append(offset_depths)
            if settings.body_model == "measured":
                self.widths[name].append(radii)
