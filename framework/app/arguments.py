"""Command-line argument types and output-location checks, shared by every command.

Numbers get their range at parse time (argparse exits with 2 and names the argument). Output
locations are checked before any work starts, so that an hour of work is never lost to a bad
``-o``: a file destination must not be a folder, a folder destination must not be a file, and
the nearest existing ancestor must be a writable folder (not a regular file).
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from framework.core.errors import StiffcastError


class ArgumentError(StiffcastError):
    """A command-line argument is unusable (exit code 2, like argparse's own errors)."""

    exit_code = 2


def _number(text: str, kind=float) -> float:
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text}")
    return value


def positive_int(text: str) -> int:
    value = _number(text, int)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def non_negative_int(text: str) -> int:
    value = _number(text, int)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be at least 0, got {value}")
    return value


def positive_float(text: str) -> float:
    value = _number(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {value}")
    return value


def non_negative_float(text: str) -> float:
    value = _number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be at least 0, got {value}")
    return value


def fraction(text: str) -> float:
    value = _number(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 1], got {value}")
    return value


def _writable_ancestor(path: Path, what: str) -> None:
    """The folder that will hold ``path`` (its nearest existing ancestor) is a writable folder."""
    ancestor = path.parent
    while not ancestor.exists():
        if ancestor.is_symlink():  # dangling, or a loop
            raise ArgumentError(f"{what} {path}: {ancestor} is a broken or looping symlink")
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ArgumentError(f"{what} {path}: {ancestor} is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ArgumentError(f"{what} {path}: {ancestor} is not writable")


def check_output_file(path: str | Path, what: str = "output file") -> Path:
    """``path`` can be written as a file (see the module docstring); returns it."""
    path = Path(path)
    if path.is_dir():
        raise ArgumentError(f"{what} {path} is a folder")
    _writable_ancestor(path, what)
    return path


def check_output_dir(path: str | Path, what: str = "output folder") -> Path:
    """``path`` is, or can be created as, a writable folder; returns it."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ArgumentError(f"{what} {path} is a file, not a folder")
    if path.is_symlink() and not path.exists():
        raise ArgumentError(f"{what} {path} is a broken or looping symlink")
    _writable_ancestor(path / "x", what)
    return path


def output_file_argument(text: str) -> Path:
    """argparse ``type=`` for a file to write: checked at parse time (exit 2)."""
    try:
        return check_output_file(text)
    except ArgumentError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def output_dir_argument(text: str) -> Path:
    """argparse ``type=`` for a folder to write into: checked at parse time (exit 2)."""
    try:
        return check_output_dir(text)
    except ArgumentError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
