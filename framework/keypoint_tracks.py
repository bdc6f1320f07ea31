"""The keypoint-tracks file (DESIGN.md contract between ``perception`` and ``learning``).

One ``.npz`` (``allow_pickle=False``) holding every subject: ``subjects`` (e.g. ["A", "B"]), and
for each subject S: ``S_t (T,)`` [s], ``S_shoulder``, ``S_elbow``, ``S_wrist`` (T, 3) in W [m],
``S_valid (T,)`` bool, ``S_side`` ("right"/"left"); plus ``source`` (free text) and
``intrinsics`` (fx, fy, cx, cy) [px].
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from framework.errors import StiffcastError
from framework.npz_io import DataFileError, read_npz, write_npz

KEYPOINTS = ("shoulder", "elbow", "wrist")


class TracksFileError(StiffcastError):
    """A keypoint-tracks file is unreadable or breaks the contract."""


@dataclass(frozen=True)
class SubjectTrack:
    """One person's arm over time (W frame, metres, seconds)."""

    t: np.ndarray
    shoulder: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    valid: np.ndarray
    side: str = "right"

    def __post_init__(self) -> None:
        n = len(self.t)
        for name in KEYPOINTS:
            if getattr(self, name).shape != (n, 3):
                raise TracksFileError(f"{name} must be ({n}, 3), got {getattr(self, name).shape}")
        if self.valid.shape != (n,):
            raise TracksFileError(f"valid must be ({n},), got {self.valid.shape}")
        if n > 1 and np.any(np.diff(self.t) <= 0):
            raise TracksFileError("timestamps must increase strictly")
        if self.side not in ("right", "left"):
            raise TracksFileError(f"side must be 'right' or 'left', got {self.side!r}")
        points = np.stack([self.shoulder, self.elbow, self.wrist])[:, self.valid]
        if not np.all(np.isfinite(points)):
            raise TracksFileError("valid frames must have finite keypoints")


@dataclass(frozen=True)
class KeypointTracks:
    subjects: dict[str, SubjectTrack]
    source: str = ""
    intrinsics: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def subject(self, name: str) -> SubjectTrack:
        try:
            return self.subjects[name]
        except KeyError:
            raise TracksFileError(
                f"no subject {name!r} in the tracks; subjects: {', '.join(self.subjects)}"
            ) from None


def save_tracks(tracks: KeypointTracks, path: str | Path) -> Path:
    """Write atomically (temp file + rename)."""
    arrays: dict[str, np.ndarray] = {
        "subjects": np.array(list(tracks.subjects)),
        "source": np.array(tracks.source),
        "intrinsics": np.asarray(tracks.intrinsics, dtype=float),
    }
    for name, s in tracks.subjects.items():
        arrays[f"{name}_t"] = s.t
        for kp in KEYPOINTS:
            arrays[f"{name}_{kp}"] = getattr(s, kp)
        arrays[f"{name}_valid"] = s.valid.astype(bool)
        arrays[f"{name}_side"] = np.array(s.side)
    return write_npz(path, arrays)


def load_tracks(path: str | Path) -> KeypointTracks:
    """Read and validate a tracks file; errors name the file and the key."""
    path = Path(path)
    try:
        data = read_npz(path)
    except DataFileError as exc:
        raise TracksFileError(str(exc)) from None
    if "subjects" not in data:
        raise TracksFileError(f"{path}: not a keypoint-tracks file (no 'subjects')")
    subjects = {}
    for name in (str(s) for s in data["subjects"]):
        keys = [f"{name}_{k}" for k in ("t", *KEYPOINTS, "valid", "side")]
        missing = [k for k in keys if k not in data]
        if missing:
            raise TracksFileError(f"{path}: missing {', '.join(missing)}")
        try:
            subjects[name] = SubjectTrack(
                t=data[f"{name}_t"].astype(float),
                shoulder=data[f"{name}_shoulder"].astype(float),
                elbow=data[f"{name}_elbow"].astype(float),
                wrist=data[f"{name}_wrist"].astype(float),
                valid=data[f"{name}_valid"].astype(bool),
                side=str(data[f"{name}_side"]),
            )
        except TracksFileError as exc:
            raise TracksFileError(f"{path}: subject {name}: {exc}") from None
    source = str(data["source"]) if "source" in data else ""
    intr = tuple(float(v) for v in data["intrinsics"]) if "intrinsics" in data else (0.0,) * 4
    return KeypointTracks(subjects, source, intr)
