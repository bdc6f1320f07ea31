"""Named fields packed one after the other along the last axis of one float array: a
compiled kernel takes the array (one argument to dispatch), Python reads the fields through
views (the controller tick's state and output, a robot's log row)."""

from __future__ import annotations

import numpy as np

Layout = dict[str, tuple[int, tuple[int, ...]]]


def packed_layout(fields) -> tuple[Layout, int]:
    """name → (offset, shape) of the (name, shape) ``fields`` laid out in order; the total
    size."""
    layout, offset = {}, 0
    for name, shape in fields:
        layout[name] = (offset, shape)
        offset += int(np.prod(shape))
    return layout, offset


def field_view(buffer: np.ndarray, offset: int, shape: tuple[int, ...]) -> np.ndarray:
    """The field at ``offset`` of ``shape`` in ``buffer``'s last axis, a view: shape
    ``(*buffer.shape[:-1], *shape)`` (a 2-D buffer: one field per row)."""
    size = int(np.prod(shape))
    return buffer[..., offset : offset + size].reshape(*buffer.shape[:-1], *shape)
