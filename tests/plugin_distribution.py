"""Third-party plugins installed for a test the way pip installs them: a distribution folder
with entry points, and the modules they name."""

from __future__ import annotations

from pathlib import Path


def write_distribution(
    folder: Path,
    name: str,
    entry_points: dict[str, dict[str, str]],
    modules: dict[str, str] | None = None,
) -> Path:
    """``folder/<name>-1.0.dist-info`` (the wheel spec's folder name, ``-`` as ``_``) with its
    METADATA and ``entry_points.txt`` (group → {plugin name: "module:Class"}), and each module
    of ``modules`` (name → source) beside it; put ``folder`` on ``sys.path`` to install it."""
    dist = folder / f"{name.replace('-', '_')}-1.0.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 1.0\n")
    lines = []
    for group, plugins in entry_points.items():
        lines.append(f"[{group}]")
        lines += [f"{plugin} = {value}" for plugin, value in plugins.items()]
    (dist / "entry_points.txt").write_text("\n".join(lines) + "\n")
    for module, text in (modules or {}).items():
        (folder / f"{module}.py").write_text(text)
    return dist
