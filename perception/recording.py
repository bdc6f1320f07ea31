"""The recording folder (docs/DESIGN.md): what the synthetic generator writes and real data is
converted to.

::

    intrinsics.yaml            fx, fy, cx, cy, width, height, depth_scale
    timestamps.csv             frame,color_time,depth_time   (seconds)
    color/000000.png …         8-bit BGR (optional with OpenPose JSON: a depth-only sensor)
    depth/000000.png …         uint16, depth / depth_scale (millimetres for 0.001), 0 = no depth
    openpose/000000_keypoints.json …   optional, OpenPose BODY_25 JSON per colour frame
    camera_pose.yaml           optional, the camera's optical frame in W: rotation (3×3
                               row-major), translation [m]

Colour and depth are paired by timestamp (:func:`pair_by_time`, the one pairing of every
reader): each colour frame takes the nearest depth frame within ``tolerance`` seconds (default:
half the median colour period); colour frames with none are dropped and counted.

Without a ``color/`` folder the recording is depth-only (a depth camera with its keypoints in
``openpose/``): a backend that uses no colour reads it; one that needs colour is told which
file is missing. With the folder, every frame's colour file must be there.

A video file plus a depth folder is the same layout with the colour frames taken, in order, from
the video (``video=``) instead of ``color/``; ``timestamps.csv`` then dates the video's frames.
"""

from __future__ import annotations

import collections
import contextlib
import csv
import dataclasses
import functools
import json
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np
import yaml

from framework.core.input_limits import parse_json, regular_file, short
from framework.core.npz_io import atomic_folder
from framework.core.pose_backend import Frame
from perception.camera import CameraPose, Intrinsics, load_camera_pose, load_intrinsics
from perception.depth_png import read_depth_png
from perception.errors import PerceptionError
from perception.openpose import people_arms

#: Threads that decode a recording's PNGs, and how many frames each keeps decoded ahead.
DECODE_WORKERS = 2
READ_AHEAD = 2
#: Most people one OpenPose frame may list (a crowd scene has a few dozen).
MAX_PEOPLE = 100


class Recording(Protocol):
    """What the extraction reads of a recording, whatever stores it (a folder, a bag).

    ``frames`` decodes lazily, one frame at a time in time order; ``dropped`` counts the colour
    frames :func:`pair_by_time` found no depth for.
    """

    path: Path
    intrinsics: Intrinsics
    camera_pose: CameraPose | None
    dropped: int

    def __len__(self) -> int: ...

    def frames(self, color: bool = True) -> Iterator[Frame]: ...


def paired_images(
    messages: Iterable[tuple[str, Callable[[int], np.ndarray]]],
    pairs: list[tuple[int, int]],
    keys: tuple[str, str],
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """(colour, depth) images in the order of ``pairs`` — (colour index, depth index), as
    :func:`pair_by_time` gives them — from a file's interleaved ``messages``: (stream, decode)
    in file order, ``keys`` the (colour, depth) streams' names, ``decode(n)`` stream message
    ``n``'s image. A message is decoded only when some pair needs it and kept until its pairs
    are out (a depth image several colour frames share, until the last), so a long file never
    fills memory. The caller checks that every pair came out."""
    color_key, depth_key = keys
    wanted = {color_key: {i for i, _ in pairs}, depth_key: {j for _, j in pairs}}
    users = collections.Counter(j for _, j in pairs)
    images: dict[tuple[str, int], np.ndarray] = {}
    count = dict.fromkeys(keys, 0)
    due = 0
    for key, decode in messages:
        n = count[key]
        count[key] += 1
        if n in wanted[key]:
            images[key, n] = decode(n)
        while due < len(pairs):
            i, j = pairs[due]
            if (color_key, i) not in images or (depth_key, j) not in images:
                break
            depth = images[depth_key, j]
            users[j] -= 1
            if users[j] == 0:
                del images[depth_key, j]
            yield images.pop((color_key, i)), depth
            due += 1


def pair_by_time(
    color_t: np.ndarray, depth_t: np.ndarray, tolerance: float | None = None
) -> list[tuple[int, int]]:
    """(colour index i, depth index j) for each colour frame whose nearest depth frame in time
    is within ``tolerance`` [s]: :math:`j = \\arg\\min_j |t^d_j - t^c_i|`,
    :math:`|t^d_j - t^c_i| \\le` tolerance (default half the median colour period; 1 s for a
    single frame). Colour frames without one are left out: the caller counts them."""
    color_t, depth_t = np.asarray(color_t, float), np.asarray(depth_t, float)
    if len(depth_t) == 0:
        return []
    if tolerance is None:
        tolerance = 0.5 * float(np.median(np.diff(color_t))) if len(color_t) > 1 else 1.0
    order = np.argsort(depth_t, kind="stable")
    sorted_t = depth_t[order]
    right = np.clip(np.searchsorted(sorted_t, color_t), 1, len(sorted_t) - 1)
    left = right - 1
    if len(sorted_t) == 1:
        nearest = np.zeros(len(color_t), dtype=int)
    else:  # the nearer neighbour; the earlier one on a tie
        nearer_right = np.abs(sorted_t[right] - color_t) < np.abs(sorted_t[left] - color_t)
        nearest = np.where(nearer_right, right, left)
    gap = np.abs(sorted_t[nearest] - color_t)
    return [
        (i, int(order[k]))
        for i, (k, g) in enumerate(zip(nearest, gap, strict=True))
        if g <= tolerance
    ]


def read_png(path: Path, flags: int) -> np.ndarray:
    if not path.is_file():
        raise PerceptionError(f"{path}: missing frame")
    image = cv2.imread(str(path), flags)
    if image is None:
        raise PerceptionError(f"{path}: not a readable PNG")
    return image


def read_openpose_json(path: Path) -> dict:
    try:
        data = parse_json(regular_file(path, "OpenPose file").read_text(encoding="utf-8"), path)
    except FileNotFoundError:
        raise PerceptionError(f"{path}: missing OpenPose file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PerceptionError(f"{path}: not valid JSON ({short(str(exc))})") from None
    if not isinstance(data, dict) or not isinstance(data.get("people"), list):
        raise PerceptionError(f"{path}: not OpenPose output (no 'people' list)")
    if len(data["people"]) > MAX_PEOPLE:
        raise PerceptionError(
            f"{path}: {len(data['people'])} people in one frame, more than the "
            f"{MAX_PEOPLE} stiffcast reads"
        )
    try:
        people_arms(data)  # every entry well-formed, checked where the file is known
    except PerceptionError as exc:
        raise PerceptionError(f"{path}: {exc}") from None
    return data


class RecordingFolder:
    """Reader of the recording folder format (module docstring)."""

    def __init__(
        self, path: str | Path, tolerance: float | None = None, video: str | Path | None = None
    ):
        self.path = Path(path)
        self.video = Path(video) if video is not None else None
        if self.video is not None and not self.video.is_file():
            raise PerceptionError(f"{self.video}: video file not found")
        if self.path.is_file():
            raise PerceptionError(
                f"{self.path}: a file, not a recording folder; 3D keypoints need depth "
                "(a folder with depth/, intrinsics.yaml, timestamps.csv, or a bag); for 2D "
                f"keypoints with ids from a video alone: stiffcast track {self.path} -o keypoints/"
            )
        if not self.path.is_dir():
            raise PerceptionError(f"{self.path}: recording folder not found")
        if not (self.path / "depth").is_dir():
            raise PerceptionError(
                f"{self.path}: no depth/ folder; 3D keypoints need depth; for 2D keypoints with "
                f"ids from the colour frames alone: stiffcast track {self.path / 'color'} "
                "-o keypoints/"
            )
        self.intrinsics: Intrinsics = load_intrinsics(self.path / "intrinsics.yaml")
        pose = self.path / "camera_pose.yaml"
        self.camera_pose: CameraPose | None = load_camera_pose(pose) if pose.is_file() else None
        self.has_openpose = (self.path / "openpose").is_dir()
        self.has_color = (self.path / "color").is_dir()
        color_t, depth_t = self._timestamps()
        self.pairs: list[tuple[int, float, int]] = [
            (i, float(color_t[i]), j) for i, j in pair_by_time(color_t, depth_t, tolerance)
        ]
        self.dropped = len(color_t) - len(self.pairs)

    def _timestamps(self) -> tuple[np.ndarray, np.ndarray]:
        path = self.path / "timestamps.csv"
        try:
            with open(regular_file(path, "timestamps file"), newline="", encoding="utf-8") as f:
                rows = list(csv.DictReader(f))
        except FileNotFoundError:
            raise PerceptionError(f"{path}: file not found") from None
        except (OSError, UnicodeDecodeError, csv.Error) as exc:
            raise PerceptionError(f"{path}: not a readable CSV file ({short(str(exc))})") from None
        if not rows or not {"frame", "color_time", "depth_time"} <= set(rows[0]):
            raise PerceptionError(f"{path}: needs the columns frame,color_time,depth_time")
        try:
            color = np.array([float(r["color_time"]) for r in rows])
            depth = np.array([float(r["depth_time"]) for r in rows])
        except (TypeError, ValueError) as exc:
            raise PerceptionError(f"{path}: bad timestamp ({exc})") from None
        if not (np.isfinite(color).all() and np.isfinite(depth).all()):
            raise PerceptionError(f"{path}: timestamps must be finite numbers (found NaN or inf)")
        if np.any(np.diff(color) <= 0):
            raise PerceptionError(f"{path}: colour timestamps must increase")
        return color, depth

    def __len__(self) -> int:
        return len(self.pairs)

    def frames(self, color: bool = True, workers: int = DECODE_WORKERS) -> Iterator[Frame]:
        """Paired frames in time order; a missing or corrupt file raises, naming it.

        ``color=False`` skips decoding the colour images (``Frame.color`` is ``None``): a
        backend that reads OpenPose JSON does not need them. PNGs are decoded by ``workers``
        threads a few frames ahead (OpenCV releases the GIL while it decodes).
        """
        video = _VideoFrames(self.video) if self.video is not None else None
        with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
            load = functools.partial(self._load, color=color and video is None)
            pending = collections.deque(
                pool.submit(load, pair) for pair in self.pairs[: READ_AHEAD * workers]
            )
            upcoming = iter(self.pairs[READ_AHEAD * workers :])
            while pending:
                frame = pending.popleft().result()
                nxt = next(upcoming, None)
                if nxt is not None:
                    pending.append(pool.submit(load, nxt))
                if color and video is not None:
                    frame = dataclasses.replace(frame, color=video.frame(frame.index))
                    self._check_size(frame.index, frame.color)
                yield frame

    def _check_size(self, index: int, image: np.ndarray) -> None:
        expected = (self.intrinsics.height, self.intrinsics.width)
        if image.shape[:2] != expected:
            raise PerceptionError(f"frame {index}: image size differs from intrinsics {expected}")

    def _load(self, pair: tuple[int, float, int], color: bool) -> Frame:
        """Frame ``pair`` = (colour index, time, depth index) from its files (a worker thread)."""
        i, t, j = pair
        image = None
        color_path = self.path / "color" / f"{i:06d}.png"
        if color:
            image = read_png(color_path, cv2.IMREAD_COLOR)
        elif self.video is None and self.has_color and not color_path.is_file():  # still required
            raise PerceptionError(f"{color_path}: missing frame")
        path = self.path / "depth" / f"{j:06d}.png"
        raw = read_depth_png(path)
        self._check_size(i, raw)
        if image is not None:
            self._check_size(i, image)
        depth = self.intrinsics.depth_metres(raw, str(path))  # float64 [m], NaN: none
        op = None
        if self.has_openpose:
            op = read_openpose_json(self.path / "openpose" / f"{i:06d}_keypoints.json")
        return Frame(i, t, image, depth, op)


class _VideoFrames:
    """Sequential access to a video's frames by index (frames are skipped, never re-read)."""

    def __init__(self, path: Path):
        self.path = path
        self._cap = cv2.VideoCapture(str(path))
        if not self._cap.isOpened():
            raise PerceptionError(f"{path}: not a readable video")
        self._next = 0

    def frame(self, index: int) -> np.ndarray:
        while self._next <= index:
            ok, image = self._cap.read()
            if not ok:
                raise PerceptionError(f"{self.path}: video ends before frame {index}")
            self._next += 1
        return image


class RecordingWriter:
    """Writes a recording folder atomically: into a temporary folder, renamed on success."""

    def __init__(self, path: str | Path, intrinsics: Intrinsics, camera_pose: CameraPose | None):
        self.path = Path(path)
        self.intrinsics = intrinsics
        self.camera_pose = camera_pose
        self._rows: list[tuple[int, float, float]] = []

    @contextlib.contextmanager
    def open(self) -> Iterator[RecordingWriter]:
        if self.path.exists() and any(self.path.iterdir()):
            raise PerceptionError(f"{self.path}: exists and is not empty")
        with atomic_folder(self.path) as self._tmp:
            for sub in ("color", "depth", "openpose"):
                (self._tmp / sub).mkdir()
            yield self
            self._finish()

    def add(
        self,
        color: np.ndarray,
        depth_m: np.ndarray,
        color_time: float,
        depth_time: float,
        openpose: dict | None = None,
    ) -> None:
        i = len(self._rows)
        cv2.imwrite(str(self._tmp / "color" / f"{i:06d}.png"), color)
        raw = np.where(np.isfinite(depth_m), np.round(depth_m / self.intrinsics.depth_scale), 0)
        cv2.imwrite(
            str(self._tmp / "depth" / f"{i:06d}.png"), np.clip(raw, 0, 65535).astype(np.uint16)
        )
        if openpose is not None:
            (self._tmp / "openpose" / f"{i:06d}_keypoints.json").write_text(json.dumps(openpose))
        self._rows.append((i, color_time, depth_time))

    @property
    def staging(self) -> Path:
        """The temporary folder being written (for extra files such as ground truth)."""
        return self._tmp

    def add_file(self, name: str, text: str) -> None:
        (self._tmp / name).write_text(text, encoding="utf-8")

    def _finish(self) -> None:
        (self._tmp / "intrinsics.yaml").write_text(yaml.safe_dump(self.intrinsics.as_dict()))
        with open(self._tmp / "timestamps.csv", "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(["frame", "color_time", "depth_time"])
            w.writerows([(i, f"{c:.6f}", f"{d:.6f}") for i, c, d in self._rows])
        if self.camera_pose is not None:
            pose = {
                "rotation": np.asarray(self.camera_pose.rotation).tolist(),
                "translation": np.asarray(self.camera_pose.translation).tolist(),
            }
            (self._tmp / "camera_pose.yaml").write_text(yaml.safe_dump(pose))
        if not any((self._tmp / "openpose").iterdir()):
            (self._tmp / "openpose").rmdir()
