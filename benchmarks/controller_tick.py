"""Controller tick (Pinocchio dynamics + impedance law [+ QP]) for one 7-DoF Panda.

Measures, in one run, the per-tick wall time of the plain ``impedance`` controller and of
``qp-impedance`` in closed loop with a simulated arm (Pinocchio ABA) tracking a 0.5 Hz,
±10 cm sinusoid along y, started from rest (so the torque-rate limit binds at the start and
the QP really solves on those ticks). Every tick counts; the ticks where the QP is solved are also
reported on their own. Each figure is also given as a ratio to Pinocchio's
``computeAllTerms`` on the same arm at the same state, timed right after every tick of the
same loop (its median over the run): the host's speed, which drifts up to 2× within minutes
here, cancels from the ratio, which holds across hosts; the µs do not. ``computeAllTerms``
timed alone in a loop (``calibration.py``) is printed beside it. Prints the figures, then
one JSON line.
"""

from __future__ import annotations

import json
import time

import numpy as np
import pinocchio as pin
from calibration import compute_all_terms_us

from controllers.robot_model import NEUTRAL_Q, PandaModel
from framework.core.controller import CartesianReference, RobotState
from framework.core.registry import CONTROLLERS

TICKS = 5000
DT = 1e-3


def measure(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-tick wall times [µs] of every tick, of ``computeAllTerms`` at the same state right
    after it, and which ticks the QP was really solved on."""
    robot = PandaModel.load()
    cls = CONTROLLERS.get(name)
    ctrl = cls(cls.Params(), robot, DT)
    q, dq = NEUTRAL_Q.copy(), np.zeros(7)
    ctrl.reset(RobotState(q, dq))
    x0 = robot.end_effector_placement(q)
    k = np.diag([0.0, 800.0, 800.0])
    times = np.empty(TICKS)
    unit = np.empty(TICKS)
    unit_data = robot.model.createData()
    solved = np.zeros(TICKS, dtype=bool)
    sim_data = robot.model.createData()
    for i in range(TICKS):
        t = i * DT
        ref = CartesianReference(
            x0.translation + np.array([0.0, 0.1 * np.sin(2 * np.pi * 0.5 * t), 0.0]),
            x0.rotation,
            np.array([0.0, 0.1 * np.pi * np.cos(2 * np.pi * 0.5 * t), 0.0]),
        )
        state = RobotState(q.copy(), dq.copy(), t)
        start = time.perf_counter()
        tau = ctrl.compute(state, ref, k)
        times[i] = time.perf_counter() - start
        start = time.perf_counter()
        pin.computeAllTerms(robot.model, unit_data, state.q, state.dq)
        unit[i] = time.perf_counter() - start
        # the arm itself: forward dynamics (ABA), semi-implicit Euler at 1 kHz
        dq = dq + DT * pin.aba(robot.model, sim_data, q, dq, tau)
        q = q + DT * dq
        diagnostics = ctrl.diagnostics()  # what an episode reads after each tick
        solved[i] = bool(diagnostics is not None and diagnostics.qp_solved)
    return times * 1e6, unit * 1e6, solved


def main() -> None:
    measure("qp-impedance")  # warm-up: loads (or compiles) the kernels
    law, _, _ = measure("impedance")
    qp, units, solved = measure("qp-impedance")
    unit = float(np.median(units))
    unconstrained = qp[~solved]
    figures = {
        "compute_all_terms_us": unit,
        "compute_all_terms_alone_us": compute_all_terms_us(),
        "median_per_compute_all_terms": float(np.median(qp) / unit),
        "p99_per_compute_all_terms": float(np.percentile(qp, 99) / unit),
        "median_us": float(np.median(qp)),
        "p99_us": float(np.percentile(qp, 99)),
        "unconstrained_median_us": float(np.median(unconstrained)),
        "solved_median_us": float(np.median(qp[solved])) if solved.any() else None,
        "solved_p99_us": float(np.percentile(qp[solved], 99)) if solved.any() else None,
        "law_median_us": float(np.median(law)),
        "law_p99_us": float(np.percentile(law, 99)),
        "ratio_qp_to_law": float(np.median(qp) / np.median(law)),
        "qp_solved_ticks": int(solved.sum()),
        "ticks": TICKS,
    }
    print(
        f"impedance law   : median {figures['law_median_us']:.1f} µs, "
        f"p99 {figures['law_p99_us']:.1f} µs"
    )
    print(
        f"qp-impedance    : median {figures['median_us']:.1f} µs, p99 {figures['p99_us']:.1f} µs "
        f"over all {TICKS} ticks"
    )
    if solved.any():
        print(
            f"  QP solves     : {solved.sum()} ticks, median {figures['solved_median_us']:.1f} µs, "
            f"p99 {figures['solved_p99_us']:.1f} µs"
        )
    print(f"  no solve      : median {figures['unconstrained_median_us']:.1f} µs")
    print(f"ratio QP / law  : {figures['ratio_qp_to_law']:.2f}")
    print(
        f"in units of computeAllTerms ({unit:.2f} µs beside each tick, "
        f"{figures['compute_all_terms_alone_us']:.2f} µs alone): qp-impedance median "
        f"{figures['median_per_compute_all_terms']:.1f}×, p99 "
        f"{figures['p99_per_compute_all_terms']:.1f}×"
    )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
