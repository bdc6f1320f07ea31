"""Inputs bounded before they are read: regular files only, array sizes checked against what
the file holds, nesting depth and expansion of parsed documents limited, messages kept short.

Every reader of a user's file goes through these checks first, so a hostile or broken file —
a named pipe, a ``.npy`` header declaring 10¹² values in a few bytes, JSON nested 10 000 deep,
a YAML alias bomb — is one clear error naming the file, in bounded memory and time.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Any

from framework.core.errors import StiffcastError, short

__all__ = [
    "InputLimitError",
    "check_array_size",
    "check_document",
    "parse_json",
    "parse_yaml",
    "regular_file",
    "short",
]

#: Largest array stiffcast reads from a data file [bytes] (1 GiB: a 60 s 30 Hz tracks file is
#: ≈ 100 KB, a model file a few KB).
MAX_ARRAY_BYTES = 1 << 30
#: Deepest nesting of a JSON or YAML document (stiffcast's own are ≤ 6 deep).
MAX_NESTING = 64
#: Most values (mapping entries and list items, aliases counted each time they are used) of a
#: parsed document.
MAX_VALUES = 200_000


class InputLimitError(StiffcastError):
    """An input is not a regular file, or goes beyond a stated limit."""


def regular_file(path: str | Path, what: str = "input file") -> Path:
    """``path`` if it is a regular file (not a folder, pipe, device or socket), else an error.
    A missing file raises :class:`FileNotFoundError` for the caller to word."""
    path = Path(path)
    mode = os.stat(path).st_mode  # follows symlinks; a loop raises OSError
    if not stat.S_ISREG(mode):
        kind = "a folder" if stat.S_ISDIR(mode) else "not a regular file (a pipe, device or socket)"
        raise InputLimitError(f"{path}: {what} is {kind}")
    return path


def check_array_size(
    shape: tuple[int, ...], itemsize: int, available: int, path: Path, name: str
) -> None:
    """A stored array's header (``shape``, ``itemsize``) against the bytes that hold it and
    :data:`MAX_ARRAY_BYTES`, before any is allocated."""
    count = 1
    for n in shape:
        count *= int(n)
    nbytes = count * int(itemsize)
    if nbytes > MAX_ARRAY_BYTES:
        raise InputLimitError(
            f"{path}: '{name}' declares {nbytes:,} bytes of data, more than the "
            f"{MAX_ARRAY_BYTES:,} stiffcast reads"
        )
    if nbytes > available:
        raise InputLimitError(
            f"{path}: '{name}' declares {nbytes:,} bytes of data but the file "
            f"holds {available:,}: truncated or corrupt"
        )


def check_document(data: Any, path: Path | str) -> Any:
    """``data`` (parsed JSON or YAML) if it nests at most :data:`MAX_NESTING` deep and holds at
    most :data:`MAX_VALUES` values, counted as expanded; else an error naming ``path``."""
    stack = [(data, 0)]
    values = 0
    while stack:
        node, depth = stack.pop()
        if isinstance(node, dict):
            children = list(node.values())
        elif isinstance(node, list | tuple):
            children = list(node)
        else:
            continue
        if depth >= MAX_NESTING:
            raise InputLimitError(f"{path}: nested more than {MAX_NESTING} levels deep")
        values += len(children)
        if values > MAX_VALUES:
            raise InputLimitError(
                f"{path}: holds more than {MAX_VALUES:,} values (as expanded; "
                f"YAML aliases count each time they are used)"
            )
        stack.extend((child, depth + 1) for child in children)
    return data


def parse_json(text: str, path: Path | str) -> Any:
    """``json.loads(text)`` within the limits above; a ``ValueError`` (bad JSON) is left to the
    caller to word, a document past the limits is an :class:`InputLimitError`."""
    import json

    try:
        data = json.loads(text)
    except RecursionError:
        raise InputLimitError(f"{path}: nested more than {MAX_NESTING} levels deep") from None
    return check_document(data, path)


def parse_yaml(text: str, path: Path | str) -> Any:
    """``yaml.safe_load(text)`` within the limits above (``yaml.YAMLError`` is the caller's)."""
    import yaml

    try:
        data = yaml.safe_load(text)
    except RecursionError:
        raise InputLimitError(f"{path}: nested more than {MAX_NESTING} levels deep") from None
    return check_document(data, path)
