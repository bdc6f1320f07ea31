"""Run one experiment or a sweep of them into the run store.

The physics lives in ``sim``; the runner only wires: it writes ``config.resolved.yaml``, calls
the backend (which writes ``log.npz`` and ``figures/*.png`` and returns the metrics), checks the
metrics against docs/DESIGN.md's keys and writes ``metrics.json`` — all inside an atomic run folder.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from tqdm import tqdm

from framework.app.executor import Executor, SerialExecutor
from framework.app.run_store import RunStore
from framework.core.config.loader import LoadedConfig, expand_sweep
from framework.core.errors import RunError, StiffcastError
from framework.core.metrics_keys import check_metrics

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


@dataclass(frozen=True)
class PointJob:
    """One run of a sweep or campaign, as an executor ships it to a worker."""

    index: int
    name: str  # the run folder's name prefix, e.g. ``e1_stiffness_z-03``
    loaded: LoadedConfig
    folder: Path  # where its run folder goes
    backend: Backend


def run_point(job: PointJob) -> dict[str, Any]:
    """Run ``job`` into its own atomic folder: ``{"folder", "metrics"}``, or ``{"folder": None,
    "error"}`` when it raised (the error, not the exception: it crosses process boundaries)."""
    store = RunStore(job.folder)
    try:
        with store.new_run(job.name) as run_dir:
            metrics = _run_into(job.loaded, run_dir, job.backend, progress=False)
    except Exception as exc:  # one failed point must not lose the others
        return {"folder": None, "error": f"{type(exc).__name__}: {exc}"}
    return {"folder": store.last_run.name, "metrics": metrics}


def run_jobs(
    jobs: list[PointJob], executor: Executor | None, progress: bool, description: str
) -> dict[int, dict[str, Any]]:
    """Every job on ``executor`` (default: serial), with one progress bar over all of them;
    simulated jobs are warmed up first (:func:`warm_up_simulation`)."""
    executor = executor or SerialExecutor()
    warm_up_simulation(jobs)
    results = {}
    with tqdm(total=len(jobs), desc=description, unit="run", disable=not progress) as bar:
        for job, result in executor.run(run_point, jobs):
            results[job.index] = result
            bar.update(1)
    return results


def warm_up_simulation(jobs: list[PointJob]) -> None:
    """Compile (or load from the cache) the kernels of each distinct plugin combination of the
    simulated jobs here, once, before workers start: on a fresh install they would otherwise
    each compile them behind a progress bar."""
    seen = set()
    for job in jobs:
        cfg = job.loaded.config
        plugins = (cfg.controller.plugin, cfg.stiffness.A.plugin, cfg.stiffness.B.plugin)
        if job.backend is simulation_backend and plugins not in seen:
            seen.add(plugins)
            from sim.episode import warm_up

            warm_up(job.loaded)


SWEEP_CONFIG = "sweep.yaml"


def run_sweep(
    loaded: LoadedConfig,
    backend: Backend = simulation_backend,
    progress: bool = True,
    root: Path | None = None,
    sweep_figures: SweepFigures | None = simulation_sweep_figures,
    executor: Executor | None = None,
    resume: Path | None = None,
) -> RunResult:
    """Run every point of the ``sweep:`` block; write ``summary.json`` beside the child runs.

    The sweep folder holds ``sweep.yaml`` (the config it runs), one atomic run folder per point
    and, once every point has run, ``summary.json``. A point that raises leaves no folder and is
    listed with its ``error`` and in ``failed`` (point indices: the crashed points; a point whose
    episode ended in a fault ran, and its metrics say so), and the sweep goes on. ``resume`` continues an interrupted sweep folder:
    only the points without a finished run folder run again. The returned ``metrics`` is the
    summary (entries under ``"runs"``, in point order).
    """
    points = expand_sweep(loaded)
    name = loaded.config.name
    sweep_dir = _sweep_folder(loaded, root, resume)
    done = _finished_points(sweep_dir, name) if resume is not None else {}
    jobs = [
        PointJob(p.index, f"{name}-{p.index:02d}", p.loaded, sweep_dir, backend)
        for p in points
        if p.index not in done
    ]
    results = {**done, **run_jobs(jobs, executor, progress, f"sweep {name}")}
    entries, failed = [], []
    for point in points:
        result = results[point.index]
        entries.append({"parameters": point.assignments, **result})
        if "error" in result:
            failed.append(point.index)
    summary = {"name": name, "config": str(loaded.path), "runs": entries, "failed": failed}
    write_json_atomic(sweep_dir / "summary.json", summary)
    if sweep_figures is not None and loaded.config.outputs.figures:
        (sweep_dir / "figures").mkdir(exist_ok=True)
        sweep_figures(sweep_dir, _finished(summary))
    return RunResult(sweep_dir, summary)


def _sweep_folder(loaded: LoadedConfig, root: Path | None, resume: Path | None) -> Path:
    """A new visible sweep folder with ``sweep.yaml``, or the checked ``resume`` folder."""
    text = yaml.safe_dump(loaded.raw, sort_keys=False)
    if resume is not None:
        recorded = resume / SWEEP_CONFIG
        if not recorded.is_file():
            raise StiffcastError(f"{resume}: not a sweep folder (no {SWEEP_CONFIG})")
        if yaml.safe_load(recorded.read_text(encoding="utf-8")) != yaml.safe_load(text):
            raise StiffcastError(f"{resume} was made from another config than {loaded.path}")
        for stale in resume.glob(".tmp-*"):  # runs killed mid-way
            shutil.rmtree(stale, ignore_errors=True)
        return resume
    store = RunStore(root if root is not None else loaded.config.outputs.root)
    folder = store.new_folder(loaded.config.name)
    (folder / SWEEP_CONFIG).write_text(text, encoding="utf-8")
    return folder


def _finished_points(sweep_dir: Path, name: str) -> dict[int, dict[str, Any]]:
    """Points of ``sweep_dir`` that have a finished run folder (``<name>-NN-…/metrics.json``,
    readable JSON: a truncated or corrupt one is not finished, and its point runs again)."""
    done = {}
    for metrics in sorted(sweep_dir.glob(f"{name}-[0-9]*/metrics.json")):
        index = int(metrics.parent.name[len(name) + 1 :].split("-")[0])
        try:
            recorded = json.loads(metrics.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if isinstance(recorded, dict):
            done[index] = {"folder": metrics.parent.name, "metrics": recorded}
    return done


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON to a temporary file beside ``path``, then rename it over ``path``."""
    tmp = path.with_name(f".{path.name}.tmp")
    write_json(tmp, data)
    os.replace(tmp, path)


def _finished(summary: dict[str, Any]) -> dict[str, Any]:
    """The summary without the points that left no run (for the comparison figures)."""
    return {**summary, "runs": [e for e in summary["runs"] if "metrics" in e]}
