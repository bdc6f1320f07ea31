"""Tables of run metrics, from ``metrics.json`` files or a sweep's ``summary.json``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from framework.core.config.loader import sweep_label
from framework.core.errors import RunError, StiffcastError
from framework.core.input_limits import parse_json, regular_file, short
from framework.core.metrics_keys import check_metrics

COLUMNS = (
    ("run", None),
    ("controller", ("plugins", "controller")),
    ("K source A", ("plugins", "stiffness", "A")),
    ("K source B", ("plugins", "stiffness", "B")),
    ("stable", ("stable",)),
    ("completed", ("completed",)),
    ("tilt°", ("max_tilt_deg",)),
    ("strokes", ("strokes",)),
    ("switches", ("role_switches",)),
    ("lead A", ("leader_fraction_A",)),
    ("puller leads", ("puller_led_fraction",)),
    ("A max|Ey| m", ("robots", "A", "max_abs_error_m", "y")),
    ("B max|Ey| m", ("robots", "B", "max_abs_error_m", "y")),
    ("A max|Ez| m", ("robots", "A", "max_abs_error_m", "z")),
    ("B max|Ez| m", ("robots", "B", "max_abs_error_m", "z")),
    ("cut m", ("cut_depth_m",)),
    ("RTF", ("real_time_factor",)),
    ("τ viol", ("torque_limit_violations",)),
    ("leaders", ("leaders",)),
    ("fault", ("fault",)),
)


def _read_json(path: Path) -> Any:
    try:
        return parse_json(regular_file(path).read_text(encoding="utf-8"), path)
    except (OSError, ValueError) as exc:  # ValueError: bad JSON or not UTF-8
        raise StiffcastError(f"cannot read {path}: {short(str(exc))}") from None


def _run_metrics(path: Path) -> dict[str, Any]:
    """The metrics of a run folder, checked to be a stiffcast run's (DESIGN keys)."""
    metrics = _read_json(path)
    try:
        return check_metrics(metrics if isinstance(metrics, dict) else {})
    except RunError as exc:
        raise StiffcastError(
            f"{path}: not the metrics of a stiffcast run ({short(str(exc))})"
        ) from None


def collect_rows(paths: list[Path]) -> list[tuple[str, dict[str, Any]]]:
    """``(label, metrics)`` for each run folder, and for each run of each sweep folder."""
    rows = []
    for path in paths:
        if (path / "metrics.json").is_file():
            rows.append((path.name, _run_metrics(path / "metrics.json")))
        elif (path / "summary.json").is_file():
            summary = _read_json(path / "summary.json")
            runs = summary.get("runs") if isinstance(summary, dict) else None
            if not isinstance(runs, list) or not all(
                isinstance(e, dict) and isinstance(e.get("parameters"), dict) for e in runs
            ):
                raise StiffcastError(
                    f"{path / 'summary.json'}: not a sweep summary (expected "
                    f"'runs': a list of entries with 'parameters')"
                )
            for entry in runs:
                metrics = entry.get("metrics") or {"fault": entry.get("error", "no metrics")}
                rows.append((f"{path.name}/{sweep_label(entry['parameters'])}", metrics))
        else:
            what = (
                "does not exist"
                if not path.exists()
                else "holds neither metrics.json nor summary.json"
            )
            raise StiffcastError(f"{path} {what}")
    return rows


def _cell(metrics: dict[str, Any], keys: tuple[str, ...]) -> str:
    value: Any = metrics
    for key in keys:
        if not isinstance(value, dict) or key not in value:
            return "-"
        value = value[key]
    if isinstance(value, bool):
        return "yes" if value else "NO"
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        return " ".join(value)
    return str(value)


def markdown_cell(text: str) -> str:
    """``text`` as one GitHub-markdown table cell: ``|`` escaped, line breaks as spaces."""
    return " ".join(text.replace("\\", "\\\\").replace("|", "\\|").split())


def markdown_table(header: list[str], body: list[list[str]]) -> str:
    """A GitHub-markdown table whose cells may hold any text (:func:`markdown_cell`)."""
    lines = ["| " + " | ".join(markdown_cell(c) for c in header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(markdown_cell(c) for c in row) + " |" for row in body]
    return "\n".join(lines)


def table(rows: list[tuple[str, dict[str, Any]]], markdown: bool = False) -> str:
    """The metrics table, aligned plain text or GitHub markdown."""
    header = [c for c, _ in COLUMNS]
    body = [[label] + [_cell(m, keys) for _, keys in COLUMNS[1:]] for label, m in rows]
    if markdown:
        return markdown_table(header, body)
    widths = [max(len(r[i]) for r in [header, *body]) for i in range(len(header))]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join(fmt.format(*r) for r in [header, *body])


def draw_roles(runs: list[Path], path: Path) -> Path:
    """The paper's role-allocation figure (E_y, F_y, K_yy of robots A and B) of each run folder,
    one column per run, titled by the run's config ``description`` (or its folder name)."""
    import yaml

    from framework.core.npz_io import read_npz
    from sim.figures import draw_role_comparison

    logs = {}
    for run in runs:
        if not (run / "log.npz").is_file():
            raise StiffcastError(f"{run}: not a run folder (no log.npz); --roles takes run folders")
        config = run / "config.resolved.yaml"
        description = None
        if config.is_file():
            description = (yaml.safe_load(config.read_text(encoding="utf-8")) or {}).get(
                "description"
            )
        # every run keeps its column: the folder name is in each label (runs of one config
        # share a description)
        label = f"{description}\n{run.name}" if description else run.name
        while label in logs:  # the same folder twice
            label += " "
        logs[label] = read_npz(run / "log.npz")
    return draw_role_comparison(logs, path)
