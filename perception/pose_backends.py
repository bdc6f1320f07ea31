"""2D pose backends (plugins of the entry-point group ``stiffcast.pose_backends``).

A backend returns, for one frame, every person's two arms as ``{"right": (3, 3), "left": (3, 3)}``
rows shoulder, elbow, wrist of (u [px], v [px], confidence), NaN u, v where missing.

* ``openpose``: the recording's OpenPose JSON (BODY_25), confidence threshold ``threshold``.
* ``mediapipe``: BlazePose through the legacy ``mediapipe.solutions.pose`` of mediapipe 0.10.21,
  whose full landmark model ships in the wheel (``model_complexity=1``; the other complexities
  download their model at run time and fail offline). BlazePose finds one person per image, so
  the backend is a :class:`~perception.tracking.tracker.PersonFinder`: the whole image is
  searched person by person, each found painted over (:meth:`MediaPipeFinder.find_all`), and
  each person tracked is followed in a window of their own with their own tracking ``Pose``
  (:meth:`MediaPipeFinder.find_in`). Through :class:`~perception.tracking.tracker.PeopleTracker`
  the people keep their identities from frame to frame (``stiffcast track``; ``extract
  --backend mediapipe``). Confidence is the landmark's visibility. A BlazePose pass runs on
  one core and releases the GIL, so the people followed are looked for side by side
  (:meth:`MediaPipeFinder.find_each`) and a search's windows two at a time, on a pool of
  :data:`WORKERS` threads: each ``Pose`` still sees its own images in order, the results are
  those of one pass after the other.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pydantic

from framework.core.pose_backend import PoseBackend
from framework.core.registry import POSE_BACKENDS
from perception.errors import PerceptionError
from perception.openpose import people_arms
from perception.tracking.body import arms_of, body_from_blazepose, bounding_box, paint_person
from perception.tracking.tracker import PeopleTracker, TrackerSettings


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
    min_detection_confidence: float = pydantic.Field(0.5, ge=0.0, le=1.0)
    # landmarks MediaPipe rates below this visibility are missing (0.5: "likely visible")
    visibility_threshold: float = pydantic.Field(0.5, ge=0.0, le=1.0)
    static_image_mode: bool = False  # True: every window searched afresh (no tracking Pose)
    max_people: int = pydantic.Field(8, ge=1, le=32)  # a whole-image search finds at most these
    # [frames] the whole image searched this often (the tracker's setting, for extract)
    redetect_every: int = pydantic.Field(
        TrackerSettings.model_fields["redetect_every"].default, ge=1
    )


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


def blazepose_landmarks(
    pose_result, offset: tuple[float, float], size: tuple[int, int]
) -> np.ndarray | None:
    """One BlazePose result in a window at ``offset`` [px] of ``size`` (w, h) → (33, 3)
    landmarks (u, v [px] in the whole image, visibility), or None when nobody was found."""
    if pose_result.pose_landmarks is None:
        return None
    w, h = size
    return np.array(
        [
            [lm.x * w + offset[0], lm.y * h + offset[1], lm.visibility]
            for lm in pose_result.pose_landmarks.landmark
        ]
    )


#: [px] smallest window a tracked person is looked for in (BlazePose wants some context).
MIN_WINDOW = 128
#: A followed person's window is this many times their box's longer side: BlazePose's detector
#: misses people who fill more than about half of its image (checked on real street video).
WINDOW_SCALE = 2.0


def _square_window(box: np.ndarray, width: int, height: int) -> tuple[int, int, int, int]:
    """The square about ``box`` (u0, v0, u1, v1), :data:`WINDOW_SCALE` times its longer side
    (at least :data:`MIN_WINDOW`), moved inside the image and cut to it."""
    side = max(WINDOW_SCALE * max(box[2] - box[0], box[3] - box[1]), MIN_WINDOW)
    cu, cv = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
    u0 = int(np.clip(cu - side / 2, 0, max(width - side, 0)))
    v0 = int(np.clip(cv - side / 2, 0, max(height - side, 0)))
    return u0, v0, int(min(width, u0 + side)), int(min(height, v0 + side))


def _inside(box: np.ndarray, window: tuple[int, int, int, int]) -> bool:
    """Whether ``box`` (u0, v0, u1, v1) lies within ``window``."""
    return bool(np.all(box[:2] >= window[:2]) and np.all(box[2:] <= window[2:]))


#: Threads the finder runs BlazePose passes on (the machine's two cores).
WORKERS = 2


class MediaPipeFinder:
    """BlazePose as the tracker's :class:`~perception.tracking.tracker.PersonFinder`."""

    def __init__(self, params: MediaPipeParams):
        self.params = params
        self._pose_module = import_mediapipe_pose()
        self._followed: dict[int, tuple[object, tuple[int, int, int, int]]] = {}
        self._searchers: list = []  # the static-image Poses of find_all, made once
        self._pool: ThreadPoolExecutor | None = None

    def _map(self, fn, *iterables) -> list:
        """``fn`` over ``iterables`` on the pool, results in order."""
        if self._pool is None:
            self._pool = ThreadPoolExecutor(WORKERS, thread_name_prefix="blazepose")
        return list(self._pool.map(fn, *iterables))

    def _pose(self, static: bool):
        return self._pose_module.Pose(
            static_image_mode=static,
            model_complexity=1,
            min_detection_confidence=self.params.min_detection_confidence,
        )

    def _body(self, landmarks: np.ndarray | None) -> np.ndarray | None:
        if landmarks is None:
            return None
        return body_from_blazepose(landmarks, self.params.visibility_threshold)

    def find_all(self, image: np.ndarray, hidden: list[np.ndarray]) -> list[np.ndarray]:
        """Every person in a whole RGB image. BlazePose finds the most prominent person of an
        image: it looks in the whole image, then in overlapping windows (as tall as the image,
        0.8 of that wide, about a quarter of the image's width apart); each person found has
        its landmarks' bounding box (padded by a quarter) painted with the image's median
        colour, and the search starts again, until it finds no one or ``max_people``. The
        people ``hidden`` (already followed) are painted over first, boxes and all."""
        image = np.ascontiguousarray(image.copy())
        h, w = image.shape[:2]
        fill = np.median(image[::4, ::4].reshape(-1, image.shape[2]), axis=0).astype(image.dtype)

        def paint(box: np.ndarray) -> bool:
            pad = 0.25 * (box[2:] - box[:2])
            a0, b0 = np.clip(np.floor(box[:2] - pad), 0, [w, h]).astype(int)
            a1, b1 = np.clip(np.ceil(box[2:] + pad), 0, [w, h]).astype(int)
            image[b0:b1, a0:a1] = fill
            return a1 > a0 and b1 > b0

        for body in hidden:  # their boxes: BlazePose finds a person through a thinner paint
            box = bounding_box(body)
            if box is not None:
                paint(box)
        width = min(w, int(0.8 * h))
        starts = np.linspace(0, w - width, max(2, round(4 * (w - width) / w) + 2))
        windows = [(0, w)] + [(int(u), int(u) + width) for u in np.unique(starts.astype(int))]
        if not self._searchers:
            self._searchers = [self._pose(static=True) for _ in range(WORKERS)]
        people = []
        while len(people) < self.params.max_people:
            found = self._first_found(image, windows)
            if found is None:
                break
            people.append(self._body(found))
            if not paint(np.concatenate([found[:, :2].min(axis=0), found[:, :2].max(axis=0)])):
                break
        return people

    def _first_found(self, image: np.ndarray, windows: list) -> np.ndarray | None:
        """The landmarks of the first window (u0, u1) in which BlazePose finds someone, or None:
        the windows looked at :data:`WORKERS` at a time (a static-image pass has no state, so
        this is the sequential search's answer)."""
        h = image.shape[0]

        def look(searcher, window) -> np.ndarray | None:
            u0, u1 = window
            crop = np.ascontiguousarray(image[:, u0:u1])
            return blazepose_landmarks(searcher.process(crop), (u0, 0), (crop.shape[1], h))

        for first in range(0, len(windows), WORKERS):
            batch = windows[first : first + WORKERS]
            for found in self._map(look, self._searchers[: len(batch)], batch):
                if found is not None:
                    return found
        return None

    def find_each(
        self, image: np.ndarray, requests: list[tuple[int, np.ndarray, list[np.ndarray]]]
    ) -> list[np.ndarray | None]:
        """:meth:`find_in` for each (key, box, hidden) of ``requests`` (distinct keys), side by
        side on the pool."""
        for key, _, _ in requests:  # made here, not in the threads
            if self._followed.get(key, (None, None))[0] is None:
                self._followed[key] = (self._pose(static=self.params.static_image_mode), None)
        return self._map(lambda request: self.find_in(image, *request), requests)

    def find_in(
        self, image: np.ndarray, key: int, box: np.ndarray, hidden: list[np.ndarray]
    ) -> np.ndarray | None:
        """The person in ``box``, by ``key``'s own tracking ``Pose`` (BlazePose follows from its
        last landmarks). BlazePose sees a square window :data:`WINDOW_SCALE` times the box,
        everything outside the box and the silhouettes of the people ``hidden`` painted with
        the image's median colour — so it finds this person, not a more prominent neighbour.
        The window stays where it was while the box fits in it, so the ``Pose``'s own tracking
        stays in the same pixels."""
        h, w = image.shape[:2]
        pose, window = self._followed.get(key, (None, None))
        if pose is None:
            pose = self._pose(static=self.params.static_image_mode)
        if window is None or not _inside(box, window):
            window = _square_window(box, w, h)
        self._followed[key] = (pose, window)
        u0, v0, u1, v1 = window
        a0, b0 = np.clip(np.floor(box[:2]), [u0, v0], [u1, v1]).astype(int)
        a1, b1 = np.clip(np.ceil(box[2:]), [u0, v0], [u1, v1]).astype(int)
        if a1 - a0 < 8 or b1 - b0 < 8:
            return None
        fill = np.median(image[::8, ::8].reshape(-1, image.shape[2]), axis=0)
        crop = np.empty((v1 - v0, u1 - u0, image.shape[2]), image.dtype)
        crop[:] = fill.astype(image.dtype)
        crop[b0 - v0 : b1 - v0, a0 - u0 : a1 - u0] = image[b0:b1, a0:a1]
        for other in hidden:
            paint_person(crop, other, tuple(int(c) for c in fill), offset=(u0, v0))
        return self._body(blazepose_landmarks(pose.process(crop), (u0, v0), (u1 - u0, v1 - v0)))

    def forget(self, key: int) -> None:
        pose, _ = self._followed.pop(key, (None, None))
        if pose is not None:
            pose.close()

    def people_in_image(self, rgb: np.ndarray) -> list[dict[str, np.ndarray]]:
        """Both arms of every person of a whole RGB image (:meth:`find_all`)."""
        return [arms_of(body) for body in self.find_all(rgb, [])]

    def close(self) -> None:
        for key in list(self._followed):
            self.forget(key)
        for searcher in self._searchers:
            searcher.close()
        self._searchers = []
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None


class MediaPipeBackend(PoseBackend):
    """The people of each frame followed by a :class:`PeopleTracker` over
    :class:`MediaPipeFinder`: the same person keeps their place from frame to frame."""

    Params = MediaPipeParams

    def __init__(self, params: MediaPipeParams):
        super().__init__(params)
        self.finder = MediaPipeFinder(params)
        self.tracker = PeopleTracker(
            self.finder, TrackerSettings(redetect_every=params.redetect_every)
        )

    def people_in_image(self, rgb: np.ndarray) -> list[dict[str, np.ndarray]]:
        return self.finder.people_in_image(rgb)

    def detect_all(self, frame) -> list[dict[str, np.ndarray]]:
        import cv2

        return self.people_in_image(cv2.cvtColor(frame.color, cv2.COLOR_BGR2RGB))

    def detect(self, frame, regions):
        import cv2

        people = self.tracker.step(frame.t, cv2.cvtColor(frame.color, cv2.COLOR_BGR2RGB))
        return [{**arms_of(body), "id": int(key)} for key, body in people.items()]

    def close(self) -> None:
        self.finder.close()
