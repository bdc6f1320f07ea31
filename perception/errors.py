"""Errors of the perception pipeline."""

from __future__ import annotations

from framework.core.errors import StiffcastError


class PerceptionError(StiffcastError):
    """A recording, image or keypoint file cannot be used; the message names it and says why."""
