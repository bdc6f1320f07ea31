"""``stiffcast extract``: a recording folder → a keypoint-tracks file, with a quality report."""

from __future__ import annotations

from pathlib import Path

from framework.core.keypoint_tracks import KeypointTracks
from framework.core.registry import POSE_BACKENDS
from perception.anthropometry import HEIGHT_RANGE
from perception.camera import load_camera_pose, read_yaml_mapping
from perception.errors import PerceptionError
from perception.extraction import (
    BODY_KEYS,
    ExtractionReport,
    ExtractionSettings,
    SubjectSeed,
    extract_tracks,
)
from perception.pose_backends import PoseBackend, make_backend
from perception.recording import Recording, RecordingFolder

#: The keys of one subject in subjects.yaml.
SUBJECT_KEYS = {"side", "seed_pixel", "body", "height"}


def load_subjects(path: Path) -> dict[str, SubjectSeed]:
    """``subjects.yaml``: ``{A: {side: right, seed_pixel: [u, v], body: {forearm: 0.035},
    height: 1.78}, B: …}`` (``body`` optional: limb radii [m] that replace the measured ones;
    ``height`` optional: the body height [m], priors on the segment lengths)."""
    data = read_yaml_mapping(path)
    seeds = {}
    for name, entry in data.items():
        unknown = sorted(set(entry) - SUBJECT_KEYS) if isinstance(entry, dict) else []
        if unknown:
            raise PerceptionError(
                f"{path}: subject {name}: unknown key(s) {', '.join(map(str, unknown))} "
                f"(known: {', '.join(sorted(SUBJECT_KEYS))})"
            )
        try:
            side, pixel = entry["side"], entry["seed_pixel"]
            if side not in ("right", "left") or len(pixel) != 2:
                raise ValueError
            seed_pixel = (float(pixel[0]), float(pixel[1]))
        except (KeyError, TypeError, ValueError):
            raise PerceptionError(
                f"{path}: subject {name} needs side (right|left) and seed_pixel [u, v]"
            ) from None
        seeds[str(name)] = SubjectSeed(
            side,
            seed_pixel,
            _body(path, name, entry.get("body")),
            _height(path, name, entry.get("height")),
        )
    if not seeds:
        raise PerceptionError(f"{path}: no subjects")
    return seeds


def _height(path: Path, name, height) -> float | None:
    """A subject's body ``height`` [m], checked: a number within :data:`HEIGHT_RANGE`."""
    if height is None:
        return None
    low, high = HEIGHT_RANGE
    if isinstance(height, bool) or not isinstance(height, int | float) or not low <= height <= high:
        raise PerceptionError(
            f"{path}: subject {name}: height must be a body height in "
            f"[{low}, {high}] m, got {height!r}"
        )
    return float(height)


def _body(path: Path, name, body) -> dict[str, float] | None:
    """A subject's ``body`` radii, checked: known keys, numbers in (0, 0.2] m."""
    if body is None:
        return None
    if not isinstance(body, dict):
        raise PerceptionError(f"{path}: subject {name}: body must be a mapping of limb radii [m]")
    out = {}
    for key, value in body.items():
        if key not in BODY_KEYS:
            raise PerceptionError(
                f"{path}: subject {name}: body.{key} is not one of {', '.join(BODY_KEYS)}"
            )
        if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 < value <= 0.2:
            raise PerceptionError(
                f"{path}: subject {name}: body.{key} must be a radius in (0, 0.2] m, got {value!r}"
            )
        out[key] = float(value)
    return out


def is_azure_kinect(path: Path) -> bool:
    """An Azure Kinect recording: a Matroska file (``.mkv``), as k4arecorder writes them."""
    return path.suffix.lower() == ".mkv"


def is_bag(path: Path) -> bool:
    """A ROS1 ``.bag`` file, or a ROS2 bag folder (``metadata.yaml``)."""
    return path.suffix == ".bag" or (path.is_dir() and (path / "metadata.yaml").is_file())


def extract_recording(
    path: str | Path,
    backend: str = "openpose",
    progress: bool = True,
    settings: ExtractionSettings | None = None,
    subjects: str | Path | None = None,
    camera_pose: str | Path | None = None,
    topics: tuple[str, str, str] | None = None,
    video: str | Path | None = None,
    backend_params: dict | None = None,
) -> tuple[KeypointTracks, ExtractionReport]:
    """A recording folder, a bag or an Azure Kinect ``.mkv`` → tracks. ``subjects``/
    ``camera_pose`` override (bags: give them) the folder's ``subjects.yaml``/
    ``camera_pose.yaml``; ``topics`` = colour, depth, info; ``backend_params`` the pose
    backend's own parameters (validated by its schema)."""
    path = Path(path)
    recording = open_recording(path, POSE_BACKENDS.get(backend).uses_color, topics, subjects, video)
    if camera_pose is not None:
        recording.camera_pose = load_camera_pose(Path(camera_pose))
    detector = make_backend(backend, backend_params)
    seeding = None
    subjects_file = Path(subjects) if subjects is not None else recording.path / "subjects.yaml"
    try:
        if subjects is None and not subjects_file.is_file():
            seeds, seeding = _seed_from_first_frame(recording, detector)
        else:
            seeds = load_subjects(subjects_file)
        tracks, report = extract_tracks(
            recording.frames(color=detector.uses_color),
            len(recording),
            recording.intrinsics,
            recording.camera_pose,
            seeds,
            detector.detect,
            settings,
            progress,
            source=f"{recording.path.name} ({backend})",
        )
    finally:
        detector.close()
    report.dropped_frames = recording.dropped
    report.seeding = seeding
    return tracks, report


def open_recording(
    path: Path,
    uses_color: bool = True,
    topics: tuple[str, str, str] | None = None,
    subjects: str | Path | None = None,
    video: str | Path | None = None,
) -> Recording:
    """The reader of ``path``: an Azure Kinect ``.mkv`` (its colour needed: no OpenPose JSON
    comes with it), a bag (its topics and subjects needed) or a recording folder."""
    if is_azure_kinect(path):
        from perception.azure_kinect import AzureKinectRecording

        if not uses_color:
            raise PerceptionError(
                f"{path}: an Azure Kinect recording has no OpenPose JSON: use --backend mediapipe"
            )
        return AzureKinectRecording(path)
    if is_bag(path):
        from perception.rosbag_reader import RosbagRecording

        if topics is None or subjects is None:
            raise PerceptionError(
                f"{path}: a bag needs --topics COLOR DEPTH INFO and --subjects FILE"
            )
        return RosbagRecording(path, *topics)
    return RecordingFolder(path, video=video)


def _seed_from_first_frame(
    recording: Recording, detector: PoseBackend
) -> tuple[dict[str, SubjectSeed], str]:
    """No ``subjects.yaml``: A and B, and their sawing arms, from the first frame
    (:func:`perception.seeding.seed_subjects`)."""
    from perception.seeding import seed_subjects

    first = next(iter(recording.frames(color=detector.uses_color)), None)
    if first is None:
        raise PerceptionError(f"{recording.path}: the recording has no frames")
    return seed_subjects(
        detector.detect_all(first), first.depth, recording.intrinsics, recording.camera_pose
    )
