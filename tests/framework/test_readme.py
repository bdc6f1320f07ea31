"""The README reads as written: its tables are tables, the files it cites exist."""

from __future__ import annotations

import re
from pathlib import Path

from markdown_it import MarkdownIt

REPO = Path(__file__).resolve().parents[2]
README = (REPO / "README.md").read_text(encoding="utf-8")


def test_the_readme_command_tables_hold_every_command_row():
    """Every README line that is a command row is inside a table (a blank line drops the rows
    after it out of the table)."""
    text = README
    spans = [t.map for t in MarkdownIt("commonmark").enable("table").parse(text)
             if t.type == "table_open"]  # fmt: skip
    rows = [i for i, ln in enumerate(text.splitlines()) if ln.startswith("| `stiffcast ")]
    outside = [i + 1 for i in rows if not any(a <= i < b for a, b in spans)]
    assert rows and not outside, f"README lines {outside} are not in a table"


def test_every_project_file_the_readme_cites_exists():
    cited = set(re.findall(r"`((?:framework|controllers|learning|perception|sim|tests|benchmarks|"
                           r"configs|data|docs)/[\w./-]+\.(?:py|md|yaml|npz|png))`", README))
    cited |= set(re.findall(r"\]\((docs/[\w./-]+)\)", README))
    missing = sorted(c for c in cited if not (REPO / c).exists())
    assert "docs/DESIGN.md" in README and not missing, missing
