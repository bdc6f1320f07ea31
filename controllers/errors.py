"""Errors of the controllers package (all :class:`framework.core.errors.StiffcastError`)."""

from __future__ import annotations

from framework.core.errors import StiffcastError


class ControllerError(StiffcastError):
    """A controller, planner or energy tank was given values it cannot work with."""
