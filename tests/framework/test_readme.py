"""The README reads as written: its tables are tables, the files it cites exist."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from markdown_it import MarkdownIt

from framework.core.config import load_config
from tests.sim.test_plugins_in_episodes import forget_readme_plugins, install_readme_plugins

REPO = Path(__file__).resolve().parents[2]
README = (REPO / "README.md").read_text(encoding="utf-8")


def test_the_readme_command_tables_hold_every_command_row():
    """Every README line that is a command row is inside a table (a blank line drops the rows
    after it out of the table)."""
    text = README
    spans = [
        t.map
        for t in MarkdownIt("commonmark").enable("table").parse(text)
        if t.type == "table_open"
    ]
    rows = [i for i, ln in enumerate(text.splitlines()) if ln.startswith("| `stiffcast ")]
    outside = [i + 1 for i in rows if not any(a <= i < b for a, b in spans)]
    assert rows and not outside, f"README lines {outside} are not in a table"


def test_every_project_file_the_readme_and_the_docs_cite_exists():
    pattern = (
        r"`((?:framework|controllers|learning|perception|sim|tests|benchmarks|"
        r"configs|data|docs)/[\w./-]+\.(?:py|md|yaml|npz|png))`"
    )
    cited = set(re.findall(pattern, README)) | set(re.findall(r"\]\((docs/[\w./-]+)\)", README))
    for page in (REPO / "docs").rglob("*.md"):
        cited |= set(re.findall(pattern, page.read_text(encoding="utf-8")))
    missing = sorted(c for c in cited if not (REPO / c).exists())
    assert "docs/DESIGN.md" in README and not missing, missing


def readme_yaml(marker: str) -> str:
    text = README
    start = text.index(f"```yaml\n{marker}\n") + len("```yaml\n")
    return text[start : text.index("```", start)]


def test_the_readme_plugin_config_composes_with_a_bundled_one(tmp_path, monkeypatch):
    """The README's config, in a copy of the bundled configs, with the README's plugins: valid,
    and the built-in controller's params from _base.yaml did not follow the switch."""
    from framework.bundled import copy_bundled

    install_readme_plugins(tmp_path, monkeypatch, controller="jt-impedance")
    try:
        copy_bundled(tmp_path / "project")
        path = tmp_path / "project" / "configs" / "my_e2.yaml"
        path.write_text(readme_yaml("# configs/my_e2.yaml"))
        loaded = load_config(path)
    finally:
        forget_readme_plugins()
    assert loaded.raw["controller"] == {"plugin": "jt-impedance", "params": {"mass": 2.5}}
    assert loaded.raw["stiffness"]["B"] == {"plugin": "ramp", "params": {"k0": 300}}
    assert loaded.config.stiffness.A.plugin == "gmr-cds"


@pytest.mark.slow
def test_the_quickstart_runs_as_written_from_a_recording_to_two_robots(tmp_path):
    """The README's quickstart block, line by line in a fresh folder: a recording → tracks →
    models → the learned E2b episode → its role figure; the run is stable, complete, tracks
    within a few cm, and its roles alternate."""
    import itertools
    import json
    import os
    import subprocess
    import sys

    start = README.index("## Quickstart")
    block = README[README.index("```bash\n", start) + len("```bash\n") :]
    block = block[: block.index("```")]
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    for line in block.strip().splitlines():
        out = subprocess.run(
            ["bash", "-c", line], cwd=tmp_path, env=env, capture_output=True, text=True
        )
        assert out.returncode == 0, f"{line}\n{out.stdout[-2000:]}\n{out.stderr[-2000:]}"
    (run,) = (tmp_path / "runs").glob("e2_learned_y-*")
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["stable"] and metrics["completed"] and metrics["strokes"] == 6
    assert max(metrics["robots"][r]["max_abs_error_m"]["y"] for r in "AB") < 0.05
    leaders = metrics["leaders"]
    assert "-" not in leaders and all(a != b for a, b in itertools.pairwise(leaders))
    assert (tmp_path / "roles.png").stat().st_size > 10_000
