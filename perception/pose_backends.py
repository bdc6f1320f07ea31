"""2D pose backends (plugins of the entry-point group ``stiffcast.pose_backends``).

A backend returns, for one frame, every person's two arms as ``{"right": (3, 3), "left": (3, 3)}``
rows shoulder, elbow, wrist of (u [px], v [px], confidence), NaN u, v where missing.

* ``openpose``: the recording's OpenPose JSON (BODY_25), confidence threshold ``threshold``.
* ``mediapipe``: BlazePose through the legacy ``mediapipe.solutions.pose`` of mediapipe 0.10.21,
  whose full landmark model ships in the wheel (``model_complexity=1``; the other complexities
  download their model at run time and fail offline). BlazePose finds one person per image, so
  each person is looked for in a region of its own — a window around where the tracker last saw
  that person (seeded by ``subjects.yaml``), with its own tracking ``Pose`` instance.
  Landmarks 11/13/15 are the left shoulder/elbow/wrist, 12/14/16 the right ones; confidence is
  the landmark's visibility. :meth:`PoseBackend.detect_all` (every person of a whole image, for
  ``stiffcast detect`` and for seeding the subjects) runs BlazePose again with each person found
  so far painted over (:meth:`MediaPipeBackend.people_in_image`).
"""

from __future__ import annotations

import numpy as np
import pydantic

from framework.core.pose_backend import PoseBackend
from framework.core.registry import POSE_BACKENDS
from perception.errors import PerceptionError
from perception.openpose import people_arms

MEDIAPIPE_ARM = {"left": (11, 13, 15), "right": (12, 14, 16)}


def make_backend(name: str, params: dict | None = None) -> PoseBackend:
    """The registered backend ``name`` with ``params`` validated by its own schema.

    Raises:
        ConfigError: (exit code 2) naming each bad key as ``backend.<key>``.
    """
    from framework.core.config.loader import validated

    cls = POSE_BACKENDS.get(name)
    return cls(
        validated(cls.Params, params or {}, "backend", f"parameters of pose backend {name!r}")
    )


class OpenPoseParams(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    threshold: float = pydantic.Field(0.1, ge=0.0, le=1.0)


class OpenPoseJsonBackend(PoseBackend):
    Params = OpenPoseParams
    uses_color = False

    def detect(self, frame, regions):
        if frame.openpose is None:
            raise PerceptionError(f"frame {frame.index}: the recording has no openpose/ JSON")
        try:
            return people_arms(frame.openpose, self.params.threshold)
        except PerceptionError as exc:
            raise PerceptionError(f"frame {frame.index}: {exc}") from None


class MediaPipeParams(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    region_size: tuple[int, int] = (320, 400)  # [px] width, height of each person's window
    min_detection_confidence: float = pydantic.Field(0.5, ge=0.0, le=1.0)
    # landmarks BlazePose rates less visible than this are missing (NaN), as OpenPose's
    # threshold; 0 keeps all, 0.5 keeps those BlazePose thinks likely visible (see README)
    # landmarks MediaPipe rates below this visibility are missing (0.5: "likely visible")
    visibility_threshold: float = pydantic.Field(0.5, ge=0.0, le=1.0)
    static_image_mode: bool = False
    max_people: int = pydantic.Field(8, ge=1, le=32)  # detect_all: at most this many people


def import_mediapipe_pose():
    import os

    os.environ.setdefault("GLOG_minloglevel", "2")  # MediaPipe's C++ info/warning lines
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    try:
        from mediapipe.python.solutions import pose
    except ImportError as exc:
        raise PerceptionError(
            "the mediapipe backend needs mediapipe 0.10.21: `pip install 'stiffcast[pose]'` "
            "then `pip install --no-deps mediapipe==0.10.21` (`make demo` and `make test` "
            f"install both) ({exc})"
        ) from None
    return pose


def mediapipe_arms(
    pose_result, offset: tuple[int, int], size: tuple[int, int], visibility_threshold: float
) -> dict[str, np.ndarray] | None:
    """Landmarks of one BlazePose result → both arms (u, v, visibility) in full-image pixels, or
    None; u, v are NaN where the visibility is below ``visibility_threshold``."""
    if pose_result.pose_landmarks is None:
        return None
    lm = pose_result.pose_landmarks.landmark
    w, h = size
    arms = {}
    for side, idx in MEDIAPIPE_ARM.items():
        arm = np.array(
            [[lm[i].x * w + offset[0], lm[i].y * h + offset[1], lm[i].visibility] for i in idx]
        )
        arm[arm[:, 2] < visibility_threshold, :2] = np.nan
        arms[side] = arm
    return arms


class MediaPipeBackend(PoseBackend):
    Params = MediaPipeParams

    def __init__(self, params: MediaPipeParams):
        super().__init__(params)
        self._pose_module = import_mediapipe_pose()
        self._trackers: dict[str, object] = {}

    def _tracker(self, name: str):
        if name not in self._trackers:
            self._trackers[name] = self._pose_module.Pose(
                static_image_mode=self.params.static_image_mode,
                model_complexity=1,
                min_detection_confidence=self.params.min_detection_confidence,
            )
        return self._trackers[name]

    def people_in_image(self, rgb: np.ndarray) -> list[dict[str, np.ndarray]]:
        """Every person in a whole RGB image. BlazePose finds the most prominent person of an
        image: it looks in the whole image, then in overlapping windows (as tall as the image,
        0.8 of that wide, about a quarter of the image's width apart); each person found has
        its landmarks' bounding box (padded by a quarter) painted with the image's median
        colour, and the search starts again, until it finds no one or ``max_people``."""
        image = np.ascontiguousarray(rgb.copy())
        h, w = image.shape[:2]
        fill = np.median(image.reshape(-1, image.shape[2]), axis=0).astype(image.dtype)
        width = min(w, int(0.8 * h))
        starts = np.linspace(0, w - width, max(2, round(4 * (w - width) / w) + 2))
        windows = [(0, w)] + [(int(u), int(u) + width) for u in np.unique(starts.astype(int))]
        people = []
        with self._pose_module.Pose(
            static_image_mode=True,
            model_complexity=1,
            min_detection_confidence=self.params.min_detection_confidence,
        ) as pose:
            while len(people) < self.params.max_people:
                found = None
                for u0, u1 in windows:
                    crop = np.ascontiguousarray(image[:, u0:u1])
                    result = pose.process(crop)
                    if result.pose_landmarks is not None:
                        found = (result, u0, crop.shape[1])
                        break
                if found is None:
                    break
                result, u0, crop_w = found
                people.append(
                    mediapipe_arms(result, (u0, 0), (crop_w, h), self.params.visibility_threshold)
                )
                points = np.array(
                    [[lm.x * crop_w + u0, lm.y * h] for lm in result.pose_landmarks.landmark]
                )
                lo, hi = points.min(axis=0), points.max(axis=0)
                pad = 0.25 * (hi - lo)
                a0, b0 = np.clip(np.floor(lo - pad), 0, [w, h]).astype(int)
                a1, b1 = np.clip(np.ceil(hi + pad), 0, [w, h]).astype(int)
                if a1 <= a0 or b1 <= b0:
                    break
                image[b0:b1, a0:a1] = fill
        return people

    def detect_all(self, frame) -> list[dict[str, np.ndarray]]:
        import cv2

        return self.people_in_image(cv2.cvtColor(frame.color, cv2.COLOR_BGR2RGB))

    def detect(self, frame, regions):
        import cv2

        rgb = cv2.cvtColor(frame.color, cv2.COLOR_BGR2RGB)
        h, w = rgb.shape[:2]
        rw, rh = self.params.region_size
        people = []
        for name, centre in regions.items():
            u0 = int(np.clip(centre[0] - rw / 2, 0, max(w - rw, 0)))
            v0 = int(np.clip(centre[1] - rh / 3, 0, max(h - rh, 0)))
            crop = np.ascontiguousarray(rgb[v0 : v0 + rh, u0 : u0 + rw])
            arms = mediapipe_arms(
                self._tracker(name).process(crop),
                (u0, v0),
                crop.shape[1::-1],
                self.params.visibility_threshold,
            )
            if arms is not None:
                people.append(arms)
        return people

    def close(self) -> None:
        for t in self._trackers.values():
            t.close()
        self._trackers.clear()
