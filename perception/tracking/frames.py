"""Colour frames of a video file or of a folder of images, in order, as RGB.

A video file (anything FFmpeg reads: .avi, .mp4, .mkv, …) is decoded through OpenCV and dated
by its own frame rate; a folder's images (``.png``, ``.jpg``, ``.jpeg``, ``.bmp``, sorted by
name) are dated by ``fps``. Frames are decoded :data:`READ_AHEAD` ahead on a thread of their
own (OpenCV releases the GIL while it decodes: a 1280×720 PNG takes ≈ 11 ms). A file that
cannot be decoded stops the reading with an error naming it, after the frames before it.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from perception.errors import PerceptionError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")
#: Frames decoded ahead of the one being used.
READ_AHEAD = 3


@dataclass(frozen=True)
class VideoFrame:
    index: int
    t: float  # [s] from the first frame
    rgb: np.ndarray  # (H, W, 3) uint8


class ColourFrames:
    """The frames of ``source`` (a video file or a folder of images); ``fps`` dates a folder's
    images and overrides a video's own rate when given."""

    def __init__(self, source: str | Path, fps: float | None = None):
        self.source = Path(source)
        self.images: list[Path] | None = None
        if self.source.is_dir():
            self.images = sorted(
                p for p in self.source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES
            )
            if not self.images:
                raise PerceptionError(
                    f"{self.source}: no images ({', '.join(IMAGE_SUFFIXES)}) in the folder"
                )
            self.fps = fps or 30.0
            self.count = len(self.images)
            return
        if not self.source.is_file():
            raise PerceptionError(f"{self.source}: no such video file or image folder")
        capture = cv2.VideoCapture(str(self.source))
        ok = capture.isOpened() and capture.read()[0]
        own_fps = capture.get(cv2.CAP_PROP_FPS) if ok else 0.0
        count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) if ok else 0
        capture.release()
        if not ok:
            raise PerceptionError(f"{self.source}: not a readable video")
        self.fps = fps or (own_fps if np.isfinite(own_fps) and own_fps > 0 else 30.0)
        self.count = max(count, 0)

    def __len__(self) -> int:
        """Frames the source says it holds (a video's header may be off by a few)."""
        return self.count

    def __iter__(self) -> Iterator[VideoFrame]:
        if self.images is not None:
            paths = iter(enumerate(self.images))

            def next_image() -> VideoFrame | None:
                i, path = next(paths, (None, None))
                if path is None:
                    return None
                bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
                if bgr is None:
                    raise PerceptionError(f"{path}: not a readable image")
                return VideoFrame(i, i / self.fps, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))

            yield from _read_ahead(next_image)
            return
        capture = cv2.VideoCapture(str(self.source))
        count = 0

        def next_frame() -> VideoFrame | None:
            nonlocal count
            ok, bgr = capture.read()
            if not ok:
                return None
            count += 1
            return VideoFrame(
                count - 1, (count - 1) / self.fps, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            )

        try:
            yield from _read_ahead(next_frame)
        finally:
            capture.release()
        if count == 0:
            raise PerceptionError(f"{self.source}: no frame could be decoded")


def _read_ahead(read: Callable[[], VideoFrame | None]) -> Iterator[VideoFrame]:
    """The frames ``read()`` returns until None, each read :data:`READ_AHEAD` frames ahead on
    one background thread (so in order); a read's error is raised where its frame would be."""
    with ThreadPoolExecutor(1, thread_name_prefix="frames") as pool:
        pending = deque(pool.submit(read) for _ in range(READ_AHEAD))
        while (frame := pending.popleft().result()) is not None:
            pending.append(pool.submit(read))
            yield frame
