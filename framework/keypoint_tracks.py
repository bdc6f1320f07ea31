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
from framework.npz_io import (
    DataFileError,
    read_npz,
    real_array,
    string_list,
    string_value,
    write_npz,
)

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
    error = TracksFileError
    subjects = {}
    for name in string_list(data, "subjects", path, error):
        n = None
        try:
            t = real_array(data, f"{name}_t", path, error, ndim=1)
            n = len(t)
            if n == 0:
                raise TracksFileError(f"{path}: subject {name} has no frames")
            points = {k: real_array(data, f"{name}_{k}", path, error, shape=(n, 3))
                      for k in KEYPOINTS}  # fmt: skip
            valid_key = f"{name}_valid"
            if (
                valid_key not in data
                or data[valid_key].dtype.kind not in "biu"
                or data[valid_key].shape != (n,)
            ):
                raise TracksFileError(f"{path}: '{valid_key}' must be {n} booleans")
            subjects[name] = SubjectTrack(t=t, valid=data[valid_key].astype(bool),
                                          side=string_value(data, f"{name}_side", path, error),
                                          **points)  # fmt: skip
        except TracksFileError as exc:
            message = str(exc)
            raise TracksFileError(message if message.startswith(str(path)) else
                                  f"{path}: subject {name}: {message}") from None  # fmt: skip
    source = string_value(data, "source", path, error) if "source" in data else ""
    intr = (tuple(float(v) for v in real_array(data, "intrinsics", path, error, shape=(4,)))
            if "intrinsics" in data else (0.0,) * 4)  # fmt: skip
    return KeypointTracks(subjects, source, intr)
