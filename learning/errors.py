"""Errors of the learning pipeline."""

from __future__ import annotations

from framework.core.errors import StiffcastError


class LearningError(StiffcastError):
    """Demonstrations or a model file cannot be used; the message says why."""


class ModelFileError(LearningError):
    """A GMR model file is unreadable, tampered with, or of the wrong shape."""
