"""Exception hierarchy of stiffcast: one root, each error carrying what is needed to debug it."""

from __future__ import annotations

from pathlib import Path


class StiffcastError(Exception):
    """Root of every error stiffcast raises on purpose. The CLI maps it to a non-zero exit."""

    exit_code: int = 1


class ConfigError(StiffcastError):
    """An experiment file is unreadable or invalid.

    Attributes:
        path: The YAML file at fault (or ``None`` for overrides given on the command line).
        problems: ``(key_path, message)`` pairs, e.g. ``("stiffness.A.params.diagonal", "...")``.
    """

    exit_code = 2

    def __init__(self, path: Path | str | None, problems: list[tuple[str, str]],
                 what: str = "experiment config"):  # fmt: skip
        self.path = Path(path) if path is not None else None
        self.problems = problems
        where = str(self.path) if self.path is not None else "<command line>"
        lines = [f"invalid {what} {where}:"]
        lines += [f"  {key or '<root>'}: {msg}" for key, msg in problems]
        super().__init__("\n".join(lines))


class PluginError(StiffcastError):
    """A plugin is unknown, duplicated, or failed to load."""


class UnknownPluginError(PluginError):
    """No plugin of this kind has the requested name."""

    def __init__(self, kind: str, name: str, available: list[str]):
        self.kind, self.name, self.available = kind, name, available
        super().__init__(f"unknown {kind} {name!r}; available: {', '.join(available) or '(none)'}")


class RobotModelError(StiffcastError):
    """The robot description could not be found or loaded."""


class RunError(StiffcastError):
    """An experiment run failed; its partial output was discarded."""
