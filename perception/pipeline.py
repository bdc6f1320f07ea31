"""``stiffcast extract``: a recording folder → a keypoint-tracks file, with a quality report."""

from __future__ import annotations

from pathlib import Path

from framework.keypoint_tracks import KeypointTracks
from framework.registry import POSE_BACKENDS
from perception.camera import read_yaml_mapping
from perception.errors import PerceptionError
from perception.extraction import ExtractionReport, ExtractionSettings, SubjectSeed, extract_tracks
from perception.recording import RecordingFolder


def load_subjects(path: Path) -> dict[str, SubjectSeed]:
    """``subjects.yaml``: ``{A: {side: right, seed_pixel: [u, v]}, B: …}``."""
    data = read_yaml_mapping(path)
    seeds = {}
    for name, entry in data.items():
        try:
            side, pixel = entry["side"], entry["seed_pixel"]
            if side not in ("right", "left") or len(pixel) != 2:
                raise ValueError
            seeds[str(name)] = SubjectSeed(side, (float(pixel[0]), float(pixel[1])))
        except (KeyError, TypeError, ValueError):
            raise PerceptionError(
                f"{path}: subject {name} needs side (right|left) and seed_pixel [u, v]"
            ) from None
    if not seeds:
        raise PerceptionError(f"{path}: no subjects")
    return seeds


def extract_recording(path: str | Path, backend: str = "openpose", progress: bool = True,
                      settings: ExtractionSettings = ExtractionSettings(),  # noqa: B008
                      ) -> tuple[KeypointTracks, ExtractionReport]:  # fmt: skip
    recording = RecordingFolder(path)
    seeds = load_subjects(recording.path / "subjects.yaml")
    cls = POSE_BACKENDS.get(backend)
    detector = cls(cls.Params())
    try:
        tracks, report = extract_tracks(
            recording.frames(), len(recording), recording.intrinsics, recording.camera_pose, seeds,
            detector.detect, settings, progress, source=f"{recording.path} ({backend})",
        )  # fmt: skip
    finally:
        detector.close()
    report.dropped_frames = recording.dropped
    return tracks, report
