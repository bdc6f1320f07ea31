"""Exception hierarchy of stiffcast: one root, each error carrying what is needed to debug it."""

from __future__ import annotations

from pathlib import Path

#: What every ``stiffcast`` command's exit code means (README, "Exit codes").
EXIT_CODES = {
    0: "success",
    1: "the work ran and its outcome is a failure: an episode ended in a fault (run, sweep, "
    "campaign, demo), an unstable pole (stability), too few valid frames (extract)",
    2: "invalid input: an argument, config, input file or output place was refused before any "
    "work; nothing was written",
    3: "a crash: an internal error (a bug), an exception inside a run, or the environment "
    "failing mid-run (a full disk); nothing half-written was left",
    130: "interrupted (Ctrl-C)",
}


class StiffcastError(Exception):
    """Root of every error stiffcast raises on purpose: by default invalid input (exit 2)."""

    exit_code: int = 2


class OutcomeError(StiffcastError):
    """The work ran and its result failed what was asked of it (exit 1); the message says how."""

    exit_code = 1


#: Longest message part printed about a value [characters] (a value's repr can be megabytes).
MAX_MESSAGE = 300


def short(text: str, limit: int = MAX_MESSAGE) -> str:
    """``text`` cut to ``limit`` characters, saying how much was left out."""
    if len(text) <= limit:
        return text
    return f"{text[:limit]}… ({len(text) - limit:,} more characters)"


class ConfigError(StiffcastError):
    """An experiment file is unreadable or invalid.

    Attributes:
        path: The YAML file at fault (or ``None`` for overrides given on the command line).
        problems: ``(key_path, message)`` pairs, e.g. ``("stiffness.A.params.diagonal", "...")``.
    """

    exit_code = 2

    def __init__(
        self,
        path: Path | str | None,
        problems: list[tuple[str, str]],
        what: str = "experiment config",
    ):
        self.path = Path(path) if path is not None else None
        self.problems = problems
        where = str(self.path) if self.path is not None else "<command line>"
        lines = [f"invalid {what} {where}:"]
        lines += [f"  {short(key) or '<root>'}: {short(msg)}" for key, msg in problems[:20]]
        if len(problems) > 20:
            lines.append(f"  … and {len(problems) - 20} more")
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
    """A run could not be completed (the backend or the environment failed: exit 3); its
    partial output was discarded."""

    exit_code = 3
