"""OpenPose JSON (one file per frame; ``people[].pose_keypoints_2d`` a flat x, y, c list).

BODY_25: RShoulder 2, RElbow 3, RWrist 4, LShoulder 5, LElbow 6, LWrist 7 (COCO-18 uses the
same indices for these six). A missing keypoint is ``0, 0, 0``; keypoints below the confidence
threshold count as missing too. Files of OpenPose ≤ 1.0 (``"version": 1.0``) name the list
``pose_keypoints``; both spellings are read.
"""

from __future__ import annotations

import numpy as np

from perception.errors import PerceptionError

BODY25_ARM = {
    "right": {"shoulder": 2, "elbow": 3, "wrist": 4},
    "left": {"shoulder": 5, "elbow": 6, "wrist": 7},
}
ARM_KEYPOINTS = ("shoulder", "elbow", "wrist")


def arm_keypoints(person: dict, side: str, threshold: float = 0.1) -> np.ndarray:
    """(3, 3) rows shoulder, elbow, wrist of (u, v, confidence); NaN u, v where missing."""
    return _arm(_keypoints(person), side, threshold)


def _keypoints(person: dict) -> np.ndarray:
    """A ``people[]`` entry's keypoints (n, 3) u, v, c, checked: numbers only, finite."""
    if not isinstance(person, dict):
        raise PerceptionError(f"a people[] entry must be an object, got {type(person).__name__}")
    flat = person.get("pose_keypoints_2d", person.get("pose_keypoints"))  # ≥ 1.2, ≤ 1.0
    if not isinstance(flat, list) or len(flat) % 3 != 0 or len(flat) < 24:
        raise PerceptionError(
            "pose_keypoints_2d must be a flat x, y, c list of at least 8 keypoints"
        )
    if not set(map(type, flat)) <= {int, float}:  # JSON's numbers (not true/false, strings)
        raise PerceptionError("pose_keypoints_2d must hold numbers only")
    kp = np.asarray(flat, dtype=float).reshape(-1, 3)
    if not np.all(np.isfinite(kp)):
        raise PerceptionError("pose_keypoints_2d holds NaN or infinite values")
    return kp


def _arm(kp: np.ndarray, side: str, threshold: float) -> np.ndarray:
    out = np.full((3, 3), np.nan)
    for row, name in enumerate(ARM_KEYPOINTS):
        u, v, c = kp[BODY25_ARM[side][name]]
        out[row, 2] = c
        if c >= threshold and not (u == 0 and v == 0):
            out[row, :2] = (u, v)
    return out


def person_id(person: dict) -> int | None:
    """The entry's ``person_id`` (OpenPose writes ``[-1]`` for none; a bare integer is read
    too); None where there is none or it is −1."""
    value = person.get("person_id", -1)
    if isinstance(value, list) and len(value) == 1:
        value = value[0]
    if not isinstance(value, int) or isinstance(value, bool):
        raise PerceptionError(f"person_id must be an integer or a one-integer list, got {value!r}")
    return None if value < 0 else value


def people_arms(frame_json: dict, threshold: float = 0.1) -> list[dict[str, np.ndarray]]:
    """Both arms of every detected person: ``[{"right": (3, 3), "left": (3, 3)}, …]``, and
    ``"id"`` where the entry has a ``person_id`` (e.g. ``stiffcast track``'s output)."""
    if not isinstance(frame_json, dict) or not isinstance(frame_json.get("people"), list):
        raise PerceptionError("an OpenPose frame must be an object with a 'people' list")
    people = []
    for p in frame_json["people"]:
        kp = _keypoints(p)
        arms: dict = {side: _arm(kp, side, threshold) for side in BODY25_ARM}
        key = person_id(p)
        if key is not None:
            arms["id"] = key
        people.append(arms)
    return people


def body_json(body: np.ndarray, person_id: int, decimals: int) -> dict:
    """One BODY_25 ``people[]`` entry from (25, 3) keypoints u, v, c; a keypoint with NaN u
    or v (missing) is written 0, 0, 0."""
    present = np.isfinite(body[:, :2]).all(axis=1)
    flat = np.where(present[:, None], body, 0.0).ravel()
    return {"person_id": [int(person_id)], "pose_keypoints_2d": flat.round(decimals).tolist()}


def person_json(arms: dict[str, np.ndarray], decimals: int) -> dict:
    """The inverse of :func:`arm_keypoints`: one BODY_25 ``people[]`` entry (no id, −1) from
    arms ``{side: (3, 3) u, v, c}``; the other keypoints are missing."""
    body = np.full((25, 3), np.nan)
    for side, rows in arms.items():
        body[list(BODY25_ARM[side].values())] = rows
    return body_json(body, -1, decimals)
