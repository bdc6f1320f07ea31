"""Sweep throughput: points per minute serially, in a 2-process pool, and on a local Ray.

A 16-point sweep of short E2a episodes (4 s simulated, desired F_z × seed) through
``framework.app.runner.run_sweep``, everything included (worker start-up, scene building,
physics, figures off, run folders): each pool worker pays ≈ 1.6 s once to import stiffcast
and load the compiled kernels, so the speedup grows with the sweep. The Ray figure is the per-point overhead of its executor
against the pool's wall time on the same sweep. Prints the figures, then one JSON line.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

from framework.app.executor import PoolExecutor, SerialExecutor, make_executor
from framework.app.runner import run_sweep
from framework.core.config import load_config

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
POINTS = 16


def sweep_file(folder: Path) -> Path:
    path = folder / "throughput.yaml"
    path.write_text(
        f"extends: {CONFIGS / 'e2_constant_y.yaml'}\nname: throughput\nduration: 4.0\n"
        "outputs: {figures: false}\n"
        "sweep:\n  - {task.desired_force_z: [-4.0, -6.0, -8.0, -10.0]}\n  - {seed: [0, 1, 2, 3]}\n"
    )
    return path


def timed(loaded, executor, root: Path) -> float:
    start = time.perf_counter()
    run_sweep(loaded, progress=False, root=root, executor=executor, sweep_figures=None)
    return time.perf_counter() - start


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        loaded = load_config(sweep_file(tmp))
        serial = timed(loaded, SerialExecutor(), tmp / "serial")
        pool = timed(loaded, PoolExecutor(2), tmp / "pool")
        figures = {
            "points": POINTS,
            "serial_points_per_min": 60 * POINTS / serial,
            "pool2_points_per_min": 60 * POINTS / pool,
            "speedup_2_workers": serial / pool,
        }
        try:
            ray_s = timed(loaded, make_executor("ray", 2), tmp / "ray")
            figures["ray2_points_per_min"] = 60 * POINTS / ray_s
            figures["ray_overhead_per_point_s"] = (ray_s - pool) * 2 / POINTS
        except Exception as exc:
            figures["ray_error"] = f"{type(exc).__name__}: {exc}"
    print(f"serial      : {figures['serial_points_per_min']:.1f} points/min")
    print(
        f"pool, 2     : {figures['pool2_points_per_min']:.1f} points/min "
        f"(speedup {figures['speedup_2_workers']:.2f}× on 2 cores)"
    )
    if "ray2_points_per_min" in figures:
        print(
            f"Ray, 2      : {figures['ray2_points_per_min']:.1f} points/min "
            f"(overhead {figures['ray_overhead_per_point_s']:+.2f} s per point vs the pool)"
        )
    else:
        print(f"Ray         : {figures['ray_error']}")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
