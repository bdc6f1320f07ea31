"""Optional dependencies: imported only by the feature that needs them, named when missing."""

from __future__ import annotations

import importlib
from types import ModuleType

from framework.core.errors import StiffcastError


def import_extra(module: str, extra: str, needed_by: str, package: str | None = None) -> ModuleType:
    """``module``, or a one-line error saying that ``needed_by`` needs ``package`` (default
    the module's name) and which extra of stiffcast installs it."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise StiffcastError(
            f"{needed_by} needs {package or module}, which is not installed: "
            f"pip install 'stiffcast[{extra}]'"
        ) from exc
