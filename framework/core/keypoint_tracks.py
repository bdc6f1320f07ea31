"""The keypoint-tracks file (docs/DESIGN.md contract between ``perception`` and ``learning``).

One ``.npz`` (``allow_pickle=False``) holding every subject: ``subjects`` (e.g. ["A", "B"]), and
for each subject S: ``S_t (T,)`` [s], ``S_shoulder``, ``S_elbow``, ``S_wrist`` (T, 3) in W [m],
``S_valid (T,)`` bool, ``S_side`` ("right"/"left"), optionally ``S_filled (T,)`` bool (valid
frames that were filled across a gap rather than measured; absent: none) and ``S_body`` (a JSON
object: what the extraction estimated of the subject's body, e.g. ``limb_radius_m`` and
``segment_length_m`` as [value, robust std]); plus ``source`` (free text) and ``intrinsics``
(fx, fy, cx, cy) [px].
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from framework.core.errors import StiffcastError
from framework.core.input_limits import parse_json, short
from framework.core.npz_io import (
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
    filled: np.ndarray | None = None  # (T,) bool: valid frames filled across a gap (None: none)
    body: dict = field(default_factory=dict)  # the extraction's body estimates (JSON-able)

    def __post_init__(self) -> None:
        n = len(self.t)
        for name in KEYPOINTS:
            if getattr(self, name).shape != (n, 3):
                raise TracksFileError(f"{name} must be ({n}, 3), got {getattr(self, name).shape}")
        if self.valid.shape != (n,):
            raise TracksFileError(f"valid must be ({n},), got {self.valid.shape}")
        if self.filled is not None and (
            self.filled.shape != (n,) or np.any(self.filled & ~self.valid)
        ):
            raise TracksFileError(f"filled must be ({n},) booleans marking valid frames only")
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
        if s.filled is not None:
            arrays[f"{name}_filled"] = s.filled.astype(bool)
        if s.body:
            arrays[f"{name}_body"] = np.array(json.dumps(s.body, allow_nan=True))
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
            valid_key = f"{name}_valid"
            if (
                valid_key not in data
                or data[valid_key].dtype.kind not in "biu"
                or data[valid_key].shape != (n,)
            ):
                raise TracksFileError(f"{path}: '{valid_key}' must be {n} booleans")
            valid = data[valid_key].astype(bool)
            points = {
                k: real_array(data, f"{name}_{k}", path, error, shape=(n, 3), finite_rows=valid)
                for k in KEYPOINTS
            }
            filled = _optional_mask(data, f"{name}_filled", n, path)
            body = _optional_json(data, f"{name}_body", path)
            side = string_value(data, f"{name}_side", path, error)
            subjects[name] = SubjectTrack(
                t=t, valid=valid, side=side, filled=filled, body=body, **points
            )
        except TracksFileError as exc:
            message = str(exc)
            raise TracksFileError(
                message if message.startswith(str(path)) else f"{path}: subject {name}: {message}"
            ) from None
    source = string_value(data, "source", path, error) if "source" in data else ""
    intr = (
        tuple(float(v) for v in real_array(data, "intrinsics", path, error, shape=(4,)))
        if "intrinsics" in data
        else (0.0,) * 4
    )
    return KeypointTracks(subjects, source, intr)


def _optional_mask(data: dict, key: str, n: int, path: Path) -> np.ndarray | None:
    if key not in data:
        return None
    if data[key].dtype.kind not in "biu" or data[key].shape != (n,):
        raise TracksFileError(f"{path}: '{key}' must be {n} booleans")
    return data[key].astype(bool)


def _optional_json(data: dict, key: str, path: Path) -> dict:
    if key not in data:
        return {}
    text = string_value(data, key, path, TracksFileError)
    try:
        value = parse_json(text, f"{path}: '{key}'")
    except ValueError as exc:
        raise TracksFileError(f"{path}: '{key}' is not JSON: {short(str(exc))}") from None
    if not isinstance(value, dict):
        raise TracksFileError(f"{path}: '{key}' must be a JSON object")
    return value
