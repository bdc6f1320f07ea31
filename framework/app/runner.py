"""Run one experiment or a sweep of them into the run store.

The physics lives in ``sim``; the runner only wires: it writes ``config.resolved.yaml``, calls
the backend (which writes ``log.npz`` and ``figures/*.png`` and returns the metrics), checks the
metrics against DESIGN.md's keys and writes ``metrics.json`` — all inside an atomic run folder.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from tqdm import tqdm

from framework.app.run_store import RunStore
from framework.config.loader import LoadedConfig, expand_sweep
from framework.errors import RunError
from framework.metrics import check_metrics

#: ``backend(loaded, run_dir, progress) -> metrics``; writes ``log.npz`` and ``figures/`` in run_dir.
Backend = Callable[[LoadedConfig, Path, bool], dict[str, Any]]


def simulation_backend(loaded: LoadedConfig, run_dir: Path, progress: bool) -> dict[str, Any]:
    """The PyBullet experiment driver of ``sim``."""
    try:
        from sim.episode import run_episode
    except ImportError as exc:
        raise RunError(f"the simulation backend (sim) cannot be imported: {exc}") from exc
    return run_episode(loaded, run_dir, progress=progress)


def simulation_sweep_figures(sweep_dir: Path, summary: dict[str, Any]) -> None:
    """The sweep-level comparison figures of ``sim`` (e.g. E1's E_z, F_z for K_z × F_z)."""
    from sim.figures import draw_sweep_figures

    draw_sweep_figures(sweep_dir, summary)


#: ``sweep_figures(sweep_dir, summary)``: draws into ``sweep_dir/figures``.
SweepFigures = Callable[[Path, dict[str, Any]], None]


@dataclass(frozen=True)
class RunResult:
    path: Path
    metrics: dict[str, Any]


def write_json(path: Path, data: Any) -> None:
    path.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n", encoding="utf-8")


def _run_into(loaded: LoadedConfig, run_dir: Path, backend: Backend, progress: bool) -> dict:
    (run_dir / "figures").mkdir()
    (run_dir / "config.resolved.yaml").write_text(
        yaml.safe_dump(loaded.raw, sort_keys=False), encoding="utf-8"
    )
    metrics = check_metrics(backend(loaded, run_dir, progress))
    if not (run_dir / "log.npz").is_file():
        raise RunError(f"the backend wrote no log.npz for run {loaded.config.name!r}")
    write_json(run_dir / "metrics.json", metrics)
    return metrics


def run_experiment(
    loaded: LoadedConfig,
    backend: Backend = simulation_backend,
    progress: bool = True,
    root: Path | None = None,
) -> RunResult:
    """Run one experiment into ``<root>/<name>-<timestamp>/`` (root = ``outputs.root``)."""
    store = RunStore(root if root is not None else loaded.config.outputs.root)
    with store.new_run(loaded.config.name) as run_dir:
        metrics = _run_into(loaded, run_dir, backend, progress)
    return RunResult(store.last_run, metrics)


def run_sweep(
    loaded: LoadedConfig,
    backend: Backend = simulation_backend,
    progress: bool = True,
    root: Path | None = None,
    sweep_figures: SweepFigures | None = simulation_sweep_figures,
) -> RunResult:
    """Run every point of the ``sweep:`` block; write ``summary.json`` beside the child runs.

    Each point is its own atomic run folder. A point that raises leaves no folder and is listed
    with its ``error``; it and any point ended by a plugin fault are listed in ``failed``
    (point indices), and the sweep goes on. The sweep folder itself is atomic (an interrupt
    leaves nothing). The returned ``metrics`` is the summary (entries under ``"runs"``).
    """
    points = expand_sweep(loaded)
    store = RunStore(root if root is not None else loaded.config.outputs.root)
    name = loaded.config.name
    with store.new_run(name) as sweep_dir:
        entries, failed = [], []
        children = RunStore(sweep_dir)
        for point in tqdm(points, desc=f"sweep {name}", unit="run", disable=not progress):
            child_name = f"{name}-{point.index:02d}"
            entry: dict[str, Any] = {"parameters": point.assignments}
            try:
                with children.new_run(child_name) as run_dir:
                    metrics = _run_into(point.loaded, run_dir, backend, progress=False)
            except Exception as exc:  # one failed point must not lose the others
                entry.update(folder=None, error=f"{type(exc).__name__}: {exc}")
                failed.append(point.index)
            else:
                entry.update(folder=children.last_run.name, metrics=metrics)
                if metrics.get("fault_kind") == "plugin":
                    failed.append(point.index)
            entries.append(entry)
        summary = {"name": name, "config": str(loaded.path), "runs": entries, "failed": failed}
        write_json(sweep_dir / "summary.json", summary)
        if sweep_figures is not None and loaded.config.outputs.figures:
            (sweep_dir / "figures").mkdir()
            sweep_figures(sweep_dir, _finished(summary))
    return RunResult(store.last_run, summary)


def _finished(summary: dict[str, Any]) -> dict[str, Any]:
    """The summary without the points that left no run (for the comparison figures)."""
    return {**summary, "runs": [e for e in summary["runs"] if "metrics" in e]}
