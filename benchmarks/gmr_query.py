"""GMR query throughput (single and batched; K = 8, 2-D input, 6-D output) and EM fit time for
10 000 points. Prints the figures, then one JSON line."""

from __future__ import annotations

import json
import time

import numpy as np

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

    figures = {
        "batch_queries_per_s": len(queries) / batch_s,
        "single_query_us": single_us,
        "em_fit_s": em_fit_s,
        "em_converged": report.converged,
        "components": 8,
        "em_points": n,
    }
    print(f"EM fit, 10 000 points × 8-D, K = 8: {em_fit_s:.2f} s (converged {report.converged})")
    print(f"batched GMR: {figures['batch_queries_per_s']:.0f} queries/s (100 000 at once)")
    print(f"single GMR query: {single_us:.1f} µs")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
