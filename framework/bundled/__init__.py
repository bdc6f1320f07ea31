"""Where the bundled experiment configs and demonstration data are, installed or not.

The repository's ``configs/`` and ``data/`` ship inside the wheel as the packages
``framework.bundled.configs`` and ``framework.bundled.data`` (``pyproject.toml``); both an
editable checkout and an installed wheel find them through :mod:`importlib.resources`, so
``stiffcast demo`` runs from any folder. A config's relative paths (``../data/model_A.npz``)
stay valid because the two folders are siblings in both layouts.

An experiment argument that is not a file is looked up among the bundled configs by name
(``stiffcast run e2_learned_y``); ``stiffcast configs`` lists them and copies them, with the data
they refer to, into a folder of the user's.
"""

from __future__ import annotations

import shutil
from importlib import resources
from pathlib import Path

from framework.core.errors import StiffcastError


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


def bundled_configs() -> dict[str, Path]:
    """The bundled experiments by name (``e2_learned_y`` → its file); bases (``_*.yaml``) too."""
    return {p.stem: p for p in sorted(configs_dir().glob("*.yaml"))}


def experiment_path(text: str) -> Path:
    """``text`` as an experiment file: the path itself when it exists, else the bundled config
    of that name (with or without ``.yaml``), else the path (whose loading then says "file not
    found")."""
    path = Path(text)
    if path.exists() or path.parent != Path("."):
        return path
    return bundled_configs().get(path.name.removesuffix(".yaml"), path)


def copy_bundled(folder: Path) -> list[Path]:
    """Copy the bundled configs to ``folder/configs`` and the data they use to ``folder/data``
    (the configs' relative paths stay valid); returns the files written. Existing files are
    left alone (a user's edits are not overwritten)."""
    written = []
    for source, target in ((configs_dir(), folder / "configs"), (data_dir(), folder / "data")):
        target.mkdir(parents=True, exist_ok=True)
        for f in sorted(source.iterdir()):
            if f.suffix in (".yaml", ".npz", ".md") and not (target / f.name).exists():
                shutil.copyfile(f, target / f.name)
                written.append(target / f.name)
    return written
