"""ROS1 and ROS2 bags (read with ``rosbags.highlevel.AnyReader``, no ROS needed).

Topics: a colour ``sensor_msgs/Image`` (``rgb8``, ``bgr8`` or ``mono8``), an aligned depth
``sensor_msgs/Image`` (``16UC1`` in millimetres × ``depth_scale``, or ``32FC1`` in metres), and a
``sensor_msgs/CameraInfo`` (K row-major: fx = K[0], cx = K[2], fy = K[4], cy = K[5]). Colour and
depth are paired by header stamp (:func:`perception.recording.pair_by_time`); unpaired colour
frames are dropped and counted. Frames carry no OpenPose JSON: use an image backend
(``mediapipe``).

The constructor reads only the stamps; :meth:`RosbagRecording.frames` reads the bag again and
decodes each image when its frame is due, keeping only the images of frames not yet given out
(a few, where the bag's order and the stamps' differ), so a long bag never fills memory.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from perception.camera import Intrinsics
from perception.errors import PerceptionError
from perception.recording import Frame, pair_by_time, paired_images


def image_to_array(msg) -> np.ndarray:
    """sensor_msgs/Image → numpy (BGR uint8 for colour, float metres or uint16 for depth)."""
    h, w, enc = int(msg.height), int(msg.width), str(msg.encoding)
    data = np.asarray(msg.data, dtype=np.uint8)
    if enc in ("rgb8", "bgr8"):
        img = data.reshape(h, int(msg.step))[:, : 3 * w].reshape(h, w, 3)
        return cv2.cvtColor(img, cv2.COLOR_RGB2BGR) if enc == "rgb8" else img.copy()
    if enc == "mono8":
        return cv2.cvtColor(data.reshape(h, int(msg.step))[:, :w], cv2.COLOR_GRAY2BGR)
    if enc in ("16UC1", "mono16"):
        dtype = np.dtype(">u2" if msg.is_bigendian else "<u2")
        return data.view(dtype).reshape(h, int(msg.step) // 2)[:, :w].astype(np.uint16)
    if enc == "32FC1":
        dtype = np.dtype(">f4" if msg.is_bigendian else "<f4")
        return data.view(dtype).reshape(h, int(msg.step) // 4)[:, :w].astype(float)
    raise PerceptionError(f"unsupported image encoding {enc!r}")


def _stamp(msg) -> float:
    return float(msg.header.stamp.sec) + 1e-9 * float(msg.header.stamp.nanosec)


class RosbagRecording:
    """A bag read as paired frames (the :class:`~perception.recording.Recording` protocol),
    with the intrinsics of its CameraInfo."""

    def __init__(
        self,
        path: str | Path,
        color_topic: str,
        depth_topic: str,
        info_topic: str,
        depth_scale: float = 0.001,
        tolerance: float | None = None,
    ):
        self.path = Path(path)
        if not self.path.exists():
            raise PerceptionError(f"{self.path}: bag not found")
        self._topics = (color_topic, depth_topic)
        stamps: dict[str, list[float]] = {color_topic: [], depth_topic: []}
        info = None
        with self._reading(info_topic) as (reader, connections):
            for conn, _, raw in reader.messages(connections=connections):
                msg = reader.deserialize(raw, conn.msgtype)
                if conn.topic == info_topic:
                    info = msg if info is None else info
                else:
                    stamps[conn.topic].append(_stamp(msg))
        colour_t, depth_t = np.array(stamps[color_topic]), np.array(stamps[depth_topic])
        if info is None or not len(colour_t) or not len(depth_t):
            raise PerceptionError(f"{self.path}: needs colour, depth and CameraInfo messages")
        k = np.asarray(info.k, dtype=float)
        self.intrinsics = Intrinsics(
            k[0], k[4], k[2], k[5], int(info.width), int(info.height), depth_scale
        )
        self.camera_pose = None
        # messages are numbered per topic in bag order; frames go out in colour-stamp order
        by_time = np.argsort(colour_t, kind="stable")
        pairs = pair_by_time(colour_t[by_time], depth_t, tolerance)
        self._pairs = [(int(by_time[i]), j, float(colour_t[by_time[i]])) for i, j in pairs]
        self.dropped = len(colour_t) - len(self._pairs)

    @contextlib.contextmanager
    def _reading(self, *more_topics: str):
        """The bag open, with the connections of the colour and depth topics (and ``more``);
        a missing topic or a corrupt bag is one error naming the bag."""
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        try:
            with AnyReader(
                [self.path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)
            ) as reader:
                wanted = (*self._topics, *more_topics)
                topics = {c.topic for c in reader.connections}
                missing = [t for t in wanted if t not in topics]
                if missing:
                    raise PerceptionError(
                        f"{self.path}: no topics {missing}; the bag has {sorted(topics)}"
                    )
                yield reader, [c for c in reader.connections if c.topic in wanted]
        except PerceptionError:
            raise
        except Exception as exc:  # rosbags raises its own error types for corrupt bags
            raise PerceptionError(
                f"{self.path}: cannot read the bag ({type(exc).__name__}: {exc})"
            ) from None

    def __len__(self) -> int:
        return len(self._pairs)

    def frames(self, color: bool = True) -> Iterator[Frame]:
        """The bag's paired frames in time order (colour is always decoded: it comes with the
        messages)."""
        pairs = [(i, j) for i, j, _ in self._pairs]
        due = 0
        with self._reading() as (reader, connections):
            messages = (
                (
                    conn.topic,
                    lambda _, c=conn, r=raw: image_to_array(reader.deserialize(r, c.msgtype)),
                )
                for conn, _, raw in reader.messages(connections=connections)
            )
            for colour, depth in paired_images(messages, pairs, self._topics):
                yield Frame(due, self._pairs[due][2], colour, self._depth(depth))
                due += 1
        if due < len(self._pairs):
            raise PerceptionError(f"{self.path}: the bag changed while it was read")

    def _depth(self, raw: np.ndarray) -> np.ndarray:
        """A depth image in metres, NaN where the sensor gave none."""
        if raw.dtype == np.uint16:
            return self.intrinsics.depth_metres(raw)
        return np.where(np.isfinite(raw) & (raw > 0), raw, np.nan)
