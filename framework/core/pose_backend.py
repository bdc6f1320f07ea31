"""The pose-backend plugin contract: the people of one frame, as 2D arm keypoints.

A backend returns, for one :class:`Frame`, every person's two arms as
``{"right": (3, 3), "left": (3, 3)}``: rows shoulder, elbow, wrist of (u [px], v [px],
confidence), NaN u, v where missing. A person may also carry ``"id"``: an int ≥ 0, the
backend's own identity of that person from frame to frame (OpenPose JSON's ``person_id``, a
tracker's id); without it the extractor keeps the subjects apart by continuity alone.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pydantic


@dataclass
class Frame:
    """One paired colour + depth frame.

    Attributes:
        index: Colour frame number.
        t: Colour timestamp [s].
        color: (H, W, 3) uint8 BGR; ``None`` when the reader was told the backend does not
            use colour (``PoseBackend.uses_color``).
        depth: (H, W) float [m], NaN where the sensor gave no depth.
        openpose: Parsed OpenPose JSON of this frame, if the recording has it.
    """

    index: int
    t: float
    color: np.ndarray | None
    depth: np.ndarray
    openpose: dict | None = None


class PoseBackend(abc.ABC):
    """Detects the people of a frame; ``regions`` maps subject → last image position [px]."""

    Params: ClassVar[type[pydantic.BaseModel]]
    #: False when :meth:`detect` never reads ``frame.color`` (the reader then skips decoding it).
    uses_color: ClassVar[bool] = True

    def __init__(self, params: pydantic.BaseModel):
        self.params = params

    @abc.abstractmethod
    def detect(
        self, frame: Frame, regions: dict[str, np.ndarray]
    ) -> list[dict[str, np.ndarray]]: ...

    def detect_all(self, frame: Frame) -> list[dict[str, np.ndarray]]:
        """Every person in the whole frame, with no prior on where they are."""
        return self.detect(frame, {})

    def close(self) -> None:  # noqa: B027 — optional hook
        """Release models or files."""
