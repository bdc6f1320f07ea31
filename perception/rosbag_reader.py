"""ROS1 and ROS2 bags (read with ``rosbags.highlevel.AnyReader``, no ROS needed).

Topics: a colour ``sensor_msgs/Image`` (``rgb8``, ``bgr8`` or ``mono8``), an aligned depth
``sensor_msgs/Image`` (``16UC1`` in millimetres × ``depth_scale``, or ``32FC1`` in metres), and a
``sensor_msgs/CameraInfo`` (K row-major: fx = K[0], cx = K[2], fy = K[4], cy = K[5]). Colour and
depth are paired by header stamp, nearest within ``tolerance``; unpaired colour frames are
dropped and counted. Frames carry no OpenPose JSON: use an image backend (``mediapipe``).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from perception.camera import Intrinsics
from perception.errors import PerceptionError
from perception.recording import Frame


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
    """A bag read as paired frames, with the intrinsics of its CameraInfo."""

    def __init__(
        self,
        path: str | Path,
        color_topic: str,
        depth_topic: str,
        info_topic: str,
        depth_scale: float = 0.001,
        tolerance: float = 0.025,
    ):
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        self.path = Path(path)
        if not self.path.exists():
            raise PerceptionError(f"{self.path}: bag not found")
        colour, depth, info = [], [], None
        try:
            with AnyReader(
                [self.path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)
            ) as reader:
                topics = {c.topic for c in reader.connections}
                missing = [t for t in (color_topic, depth_topic, info_topic) if t not in topics]
                if missing:
                    raise PerceptionError(
                        f"{self.path}: no topics {missing}; the bag has {sorted(topics)}"
                    )
                for conn, _, raw in reader.messages(connections=reader.connections):
                    msg = reader.deserialize(raw, conn.msgtype)
                    if conn.topic == color_topic:
                        colour.append((_stamp(msg), image_to_array(msg)))
                    elif conn.topic == depth_topic:
                        depth.append((_stamp(msg), image_to_array(msg)))
                    elif conn.topic == info_topic and info is None:
                        info = msg
        except PerceptionError:
            raise
        except Exception as exc:  # rosbags raises its own error types for corrupt bags
            raise PerceptionError(
                f"{self.path}: cannot read the bag ({type(exc).__name__}: {exc})"
            ) from None
        if info is None or not colour or not depth:
            raise PerceptionError(f"{self.path}: needs colour, depth and CameraInfo messages")
        k = np.asarray(info.k, dtype=float)
        self.intrinsics = Intrinsics(
            k[0], k[4], k[2], k[5], int(info.width), int(info.height), depth_scale
        )
        self.camera_pose = None
        colour.sort(key=lambda x: x[0])
        depth.sort(key=lambda x: x[0])
        depth_t = np.array([t for t, _ in depth])
        self._frames = []
        for t, img in colour:
            j = int(np.argmin(np.abs(depth_t - t)))
            if abs(depth_t[j] - t) <= tolerance:
                self._frames.append((t, img, depth[j][1]))
        self.dropped = len(colour) - len(self._frames)

    def __len__(self) -> int:
        return len(self._frames)

    def frames(self, color: bool = True) -> Iterator[Frame]:
        """The bag's paired frames (colour is always decoded: it comes with the messages)."""
        scale = self.intrinsics.depth_scale
        for i, (t, img, raw) in enumerate(self._frames):
            if raw.dtype == np.uint16:
                d = raw.astype(float) * scale
                d[raw == 0] = np.nan
            else:
                d = np.where(np.isfinite(raw) & (raw > 0), raw, np.nan)
            yield Frame(i, t, img, d, None)
