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
  the landmark's visibility.
"""

from __future__ import annotations

import abc
from typing import ClassVar

import numpy as np
import pydantic

from framework.registry import POSE_BACKENDS
from perception.errors import PerceptionError
from perception.openpose import people_arms

MEDIAPIPE_ARM = {"left": (11, 13, 15), "right": (12, 14, 16)}


class PoseBackend(abc.ABC):
    """Detects the people of a frame; ``regions`` maps subject → last image position [px]."""

    Params: ClassVar[type[pydantic.BaseModel]]
    #: False when :meth:`detect` never reads ``frame.color`` (the reader then skips decoding it).
    uses_color: ClassVar[bool] = True

    def __init__(self, params: pydantic.BaseModel):
        self.params = params

    @abc.abstractmethod
    def detect(self, frame, regions: dict[str, np.ndarray]) -> list[dict[str, np.ndarray]]: ...

    def close(self) -> None:  # noqa: B027 — optional hook
        """Release models or files."""


def make_backend(name: str, params: dict | None = None) -> PoseBackend:
    """The registered backend ``name`` with ``params`` validated by its own schema.

    Raises:
        ConfigError: (exit code 2) naming each bad key as ``backend.<key>``.
    """
    from framework.config.loader import validated

    cls = POSE_BACKENDS.get(name)
    return cls(
        validated(cls.Params, params or {}, "backend", f"parameters of pose backend {name!r}")
    )


class OpenPoseParams(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    threshold: float = pydantic.Field(0.1, ge=0.0, le=1.0)


@POSE_BACKENDS.register("openpose")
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


def import_mediapipe_pose():
    import os

    os.environ.setdefault("GLOG_minloglevel", "2")  # MediaPipe's C++ info/warning lines
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    try:
        from mediapipe.python.solutions import pose
    except ImportError as exc:
        raise PerceptionError(
            "the mediapipe backend needs mediapipe 0.10.21: `make install-pose`, or "
            "`pip install --no-deps mediapipe==0.10.21` plus `pip install 'stiffcast[pose]'` "
            f"({exc})"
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
        arm = np.array([[lm[i].x * w + offset[0], lm[i].y * h + offset[1], lm[i].visibility]
                        for i in idx])  # fmt: skip
        arm[arm[:, 2] < visibility_threshold, :2] = np.nan
        arms[side] = arm
    return arms


@POSE_BACKENDS.register("mediapipe")
class MediaPipeBackend(PoseBackend):
    Params = MediaPipeParams

    def __init__(self, params: MediaPipeParams):
        super().__init__(params)
        self._pose_module = import_mediapipe_pose()
        self._trackers: dict[str, object] = {}

    def _tracker(self, name: str):
        if name not in self._trackers:
            self._trackers[name] = self._pose_module.Pose(
                static_image_mode=self.params.static_image_mode, model_complexity=1,
                min_detection_confidence=self.params.min_detection_confidence,
            )  # fmt: skip
        return self._trackers[name]

    def detect_image(self, rgb: np.ndarray, name: str = "_image") -> dict[str, np.ndarray] | None:
        """One person in a whole RGB image (``stiffcast detect``)."""
        h, w = rgb.shape[:2]
        return mediapipe_arms(self._tracker(name).process(rgb), (0, 0), (w, h),
                              self.params.visibility_threshold)  # fmt: skip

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
            arms = mediapipe_arms(self._tracker(name).process(crop), (u0, v0), crop.shape[1::-1],
                                  self.params.visibility_threshold)  # fmt: skip
            if arms is not None:
                people.append(arms)
        return people

    def close(self) -> None:
        for t in self._trackers.values():
            t.close()
        self._trackers.clear()
