"""Where the bundled experiment configs and demonstration data are, installed or not.

The repository's ``configs/`` and ``data/`` ship inside the wheel as the packages
``framework.bundled.configs`` and ``framework.bundled.data`` (``pyproject.toml``); both an
editable checkout and an installed wheel find them through :mod:`importlib.resources`, so
``stiffcast demo`` runs from any folder. A config's relative paths (``../data/model_A.npz``)
stay valid because the two folders are siblings in both layouts.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from framework.errors import StiffcastError


def _folder(package: str) -> Path:
    try:
        folder = Path(str(resources.files(package)))
    except ModuleNotFoundError:
        raise StiffcastError(f"the bundled package {package} is not installed") from None
    if not folder.is_dir():  # e.g. a zipped install
        raise StiffcastError(f"the bundled package {package} is not a folder on disk: {folder}")
    return folder


def configs_dir() -> Path:
    """The folder of the bundled experiment configs (``configs/`` of the repository)."""
    return _folder("framework.bundled.configs")


def data_dir() -> Path:
    """The folder of the bundled demonstration and models (``data/`` of the repository)."""
    return _folder("framework.bundled.data")
