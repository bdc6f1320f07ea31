"""The host's speed, measured in the run that reports a figure: the benchmarks divide by it.

Hosts here differ up to 2× from day to day, so a figure in µs or frames/s alone cannot say
whether the code got faster; its ratio to a calibration measured in the same process can.

* :func:`compute_all_terms_us` — Pinocchio's ``computeAllTerms`` on the Panda (M, n, J and
  more: the library's own cost of one dynamics pass), median [µs]; the controller tick's unit.
* :func:`png_decode_fps` — decoding a recording's depth PNGs (OpenCV, one thread) [frames/s];
  the extraction's unit.
* :func:`gaussian_density_s` — the log-densities of N points under K full-covariance
  Gaussians in plain numpy (a Cholesky solve per component) [s]; GMR's unit: a query is
  those densities plus the conditional means.
* Bare PyBullet stepping of the same world, the episode's unit, is measured by
  ``sim_rtf.py`` itself (it needs the world).

Run as a script it prints the three calibrations and one JSON line.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import cv2
import numpy as np
import pinocchio as pin

from controllers.robot_model import PandaModel


def compute_all_terms_us(calls: int = 3000, seed: int = 0) -> float:
    """Median wall time [µs] of ``pin.computeAllTerms`` at random (q, q̇) of the Panda."""
    robot = PandaModel.load()
    data = robot.model.createData()
    rng = np.random.default_rng(seed)
    qs = rng.uniform(robot.q_min, robot.q_max, (calls, 7))
    dqs = rng.normal(0.0, 0.5, (calls, 7))
    times = np.empty(calls)
    for i in range(calls):
        start = time.perf_counter()
        pin.computeAllTerms(robot.model, data, qs[i], dqs[i])
        times[i] = time.perf_counter() - start
    return float(np.median(times[calls // 10 :]) * 1e6)  # the first calls warm the caches


def gaussian_density_s(
    points: int, components: int = 8, dim: int = 2, repeats: int = 5, seed: int = 0
) -> float:
    """Best-of-``repeats`` wall time [s] of log N(x; μ_k, Σ_k) for ``points`` random x under
    ``components`` random SPD Gaussians of dimension ``dim``, in plain numpy."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(points, dim))
    mu = rng.normal(size=(components, dim))
    a = rng.normal(size=(components, dim, dim))
    chol = np.linalg.cholesky(a @ a.transpose(0, 2, 1) + dim * np.eye(dim))
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        for k in range(components):
            z = np.linalg.solve(chol[k], (x - mu[k]).T)
            _ = -0.5 * np.einsum("ij,ij->j", z, z) - np.log(np.diag(chol[k])).sum()
        best = min(best, time.perf_counter() - start)
    return best


def png_decode_fps(folder: Path, limit: int | None = None, decode=None) -> float:
    """Depth PNGs of ``folder`` decoded per second, one thread, by ``decode(path)`` (default:
    OpenCV's ``cv2.IMREAD_UNCHANGED``, the calibration)."""
    paths = sorted(folder.glob("*.png"))[:limit]
    if not paths:
        raise FileNotFoundError(f"{folder}: no PNG files")
    if decode is None:
        decode = lambda path: cv2.imread(str(path), cv2.IMREAD_UNCHANGED)  # noqa: E731
    start = time.perf_counter()
    for path in paths:
        decode(path)
    return len(paths) / (time.perf_counter() - start)


def main() -> None:
    import dataclasses
    import tempfile

    from perception.synthetic_recording import RenderSpec, write_synthetic_recording

    figures = {
        "compute_all_terms_us": compute_all_terms_us(),
        "gaussian_density_100k_s": gaussian_density_s(100_000),
    }
    with tempfile.TemporaryDirectory() as tmp:
        base = RenderSpec()
        spec = dataclasses.replace(base, motion=dataclasses.replace(base.motion, duration=3.0))
        write_synthetic_recording(Path(tmp) / "rec", spec, progress=False)
        figures["png_decode_fps"] = png_decode_fps(Path(tmp) / "rec" / "depth")
    print(f"pinocchio computeAllTerms (Panda): median {figures['compute_all_terms_us']:.2f} µs")
    print(f"depth PNG decoding at 640×480: {figures['png_decode_fps']:.0f} frames/s")
    print(
        "numpy log-densities, 100 000 points × 8 Gaussians (2-D): "
        f"{figures['gaussian_density_100k_s'] * 1e3:.1f} ms"
    )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
