"""Reports keep every run and write Markdown a Markdown parser reads as tables."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from markdown_it import MarkdownIt

from framework.app.campaign import campaign_report
from framework.app.report import collect_rows, draw_roles, table
from tests.framework.test_run_store import fake_metrics

REPO = Path(__file__).resolve().parents[2]


def tables(text: str) -> list[list[list[str]]]:
    """Every table of a Markdown text, as rows of cell texts (header first), by markdown-it."""
    found, rows, row, cell = [], None, None, None
    for token in MarkdownIt("commonmark").enable("table").parse(text):
        if token.type == "table_open":
            rows = []
        elif token.type == "table_close":
            found.append(rows)
        elif token.type == "tr_open":
            row = []
        elif token.type == "tr_close":
            rows.append(row)
        elif token.type in ("th_open", "td_open"):
            cell = ""
        elif token.type == "inline" and cell is not None:
            cell = token.content
        elif token.type in ("th_close", "td_close"):
            row.append(cell)
            cell = None
    return found


def run_folder(tmp: Path, name: str, **metrics) -> Path:
    folder = tmp / name
    folder.mkdir()
    data = {
        **fake_metrics(0.01),
        "plugins": {"controller": "jt|custom", "stiffness": {"A": "gmr-cds", "B": "constant"}},
    }
    data.update(metrics)
    (folder / "metrics.json").write_text(json.dumps(data))
    (folder / "config.resolved.yaml").write_text("description: E2b — learned\n")
    np.savez(folder / "log.npz", t=np.arange(3.0))
    return folder


def test_the_markdown_table_is_a_table_whatever_its_cells_hold(tmp_path):
    runs = [
        run_folder(tmp_path, "a", fault="tilt | 12°"),
        run_folder(tmp_path, "b", leaders=["A", "B"]),
    ]
    rows = collect_rows(runs)
    (parsed,) = tables(table(rows, markdown=True))
    header, *body = parsed
    assert len(body) == 2 and all(len(r) == len(header) for r in body)
    assert "A max|Ey| m" in header and "controller" in header and "K source A" in header
    assert body[0][header.index("fault")] == "tilt | 12°"
    assert body[0][header.index("controller")] == "jt|custom"
    assert body[1][header.index("leaders")] == "A B"


def test_campaign_markdown_is_tables():
    entry = {
        "index": 0,
        "variant": "v",
        "drawn": {},
        "folder": None,
        "metrics": None,
        "crash": "ValueError: a | b",
        "nonfinite_log_values": None,
    }
    report = campaign_report({"name": "c", "seed": 0, "episodes": [entry]})
    parsed = tables(report)
    assert parsed and all(len(r) == len(t[0]) for t in parsed for r in t)
    assert parsed[-1][1][2] == "ValueError: a | b"


def test_roles_keep_every_run_of_one_experiment(tmp_path, monkeypatch):
    import sim.figures

    drawn = {}
    monkeypatch.setattr(
        sim.figures, "draw_role_comparison", lambda logs, path: drawn.update(logs) or path
    )
    runs = [run_folder(tmp_path, f"e2_learned_y-2026121{i}") for i in range(3)]
    draw_roles([*runs, runs[0]], tmp_path / "roles.png")
    assert len(drawn) == 4  # three runs of one description, and one of them twice
    assert all(any(run.name in label for label in drawn) for run in runs)
