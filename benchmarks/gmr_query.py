"""GMR query throughput (single and batched; K = 8, 2-D input, 6-D output) and EM fit time for
10 000 points. Each is also given against a calibration of the same run
(``calibration.gaussian_density_s``: the 8 Gaussians' log-densities of the same points in plain
numpy): the batch as the fraction of that floor's rate it reaches, the EM fit in passes of the
floor over its 10 000 points; a single query (one compiled call, as the controller makes at
100 Hz) in units of Pinocchio's ``computeAllTerms``, the controller tick's unit. Prints the
figures, then one JSON line."""

from __future__ import annotations

import json
import time

import numpy as np
from calibration import compute_all_terms_us, gaussian_density_s

from learning.gmr import GMR, fit_gmm


def main() -> None:
    rng = np.random.default_rng(0)
    n = 10_000
    x = rng.uniform(-1, 1, size=(n, 2))
    y = np.column_stack([np.sin(3 * x[:, 0]) * x[:, 1] ** k for k in range(6)])
    data = np.hstack([x, y + 0.01 * rng.normal(size=y.shape)])
    start = time.perf_counter()
    gmm, report = fit_gmm(data, 8, seed=0)
    em_fit_s = time.perf_counter() - start
    gmr = GMR(gmm, [0, 1], list(range(2, 8)))

    queries = rng.uniform(-1, 1, size=(100_000, 2))
    gmr.predict(queries[:10])
    start = time.perf_counter()
    gmr.predict(queries)
    batch_s = time.perf_counter() - start
    singles = queries[:2000]
    start = time.perf_counter()
    for q in singles:
        gmr.predict(q[None])
    single_us = (time.perf_counter() - start) / len(singles) * 1e6

    density_batch = gaussian_density_s(len(queries), repeats=10)
    all_terms_us = compute_all_terms_us()
    density_fit = gaussian_density_s(n, dim=8, repeats=30)
    figures = {
        "batch_queries_per_s": len(queries) / batch_s,
        "batch_per_density_rate": density_batch / batch_s,
        "single_query_per_compute_all_terms": single_us / all_terms_us,
        "compute_all_terms_us": all_terms_us,
        "em_fit_density_passes": em_fit_s / density_fit,
        "density_100k_s": density_batch,
        "single_query_us": single_us,
        "em_fit_s": em_fit_s,
        "em_converged": report.converged,
        "components": 8,
        "em_points": n,
    }
    print(
        f"calibration: numpy log-densities of 100 000 points × 8 Gaussians {density_batch * 1e3:.1f}"
        f" ms, of 10 000 × 8-D {density_fit * 1e3:.1f} ms; computeAllTerms {all_terms_us:.2f} µs"
    )
    print(
        f"EM fit, 10 000 points × 8-D, K = 8: {em_fit_s:.2f} s (converged {report.converged}; "
        f"{figures['em_fit_density_passes']:.0f} density passes)"
    )
    print(
        f"batched GMR: {figures['batch_queries_per_s']:.0f} queries/s (100 000 at once; "
        f"{figures['batch_per_density_rate']:.2f} of the densities' rate)"
    )
    print(
        f"single GMR query: {single_us:.1f} µs "
        f"({figures['single_query_per_compute_all_terms']:.1f}× computeAllTerms)"
    )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
