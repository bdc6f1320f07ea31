"""The metrics of an episode, from its log: what the world measured and the framework commanded.

Roles, forces, stiffness, tracking, tilt and cut come from :mod:`sim.measured` and the logged
measurements; a controller's diagnostics appear only in ``diagnostics`` (where they disagree
with the measured values) and in ``leaders_reported``.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from controllers.sawing_fsm import Phase
from sim.episode_log import PHASE_INDEX
from sim.measured import disagreements, stroke_means

AXES = ("x", "y", "z")
#: A robot leads a stroke when its mean |F_y| exceeds the other's by this fraction; closer
#: than that, the stroke has no leader ("-"): the robots share the effort.
DOMINANCE_MARGIN = 0.10


def _mean(values: np.ndarray) -> float:
    return float(np.mean(values)) if len(values) else np.nan


def _per_axis(values: np.ndarray) -> dict[str, float]:
    return {a: float(v) for a, v in zip(AXES, values, strict=True)}


def stroke_leaders(log: dict[str, np.ndarray], key: str = "reactive_force") -> list[str]:
    """Per stroke, "A" or "B" when that robot's mean |F_y| (``S_<key>``: the measured
    reactive force by default) dominates by :data:`DOMINANCE_MARGIN`, else "-"."""
    return leaders_of(stroke_means(log, f"A_{key}", (1,)), stroke_means(log, f"B_{key}", (1,)))


def leaders_of(force_a: list[float], force_b: list[float]) -> list[str]:
    """Per stroke, the leader of :func:`stroke_leaders` from both robots' mean |F_y| [N]."""
    leaders = []
    for fa, fb in zip(force_a, force_b, strict=True):
        if fa > (1.0 + DOMINANCE_MARGIN) * fb:
            leaders.append("A")
        elif fb > (1.0 + DOMINANCE_MARGIN) * fa:
            leaders.append("B")
        else:
            leaders.append("-")
    return leaders


def role_switches(leaders: list[str]) -> int:
    """Number of consecutive stroke pairs led by different robots (strokes without a leader
    neither count nor break the chain)."""
    led = [ld for ld in leaders if ld != "-"]
    return sum(a != b for a, b in itertools.pairwise(led))


def alternation_fraction(leaders: list[str]) -> float:
    """Fraction of strokes led by the robot that pulls (A on even strokes, B on odd ones)."""
    if not leaders:
        return 0.0
    expected = ["A" if i % 2 == 0 else "B" for i in range(len(leaders))]
    return float(np.mean([a == b for a, b in zip(leaders, expected, strict=True)]))


def compute_metrics(
    log: dict[str, np.ndarray],
    *,
    stable: bool,
    strokes_done: int,
    real_time_factor: float,
    torque_limit_violations: int,
    torque_rate_violations: int,
    qp_infeasible_ticks: int,
    extra: dict[str, Any],
) -> dict[str, Any]:
    """Metrics over the saw phase (tracking, forces, stiffness, roles), the whole episode
    (tilt, cut). ``log`` holds the framework's measured ``S_reactive_force``
    (:func:`sim.measured.add_measured_forces`)."""
    saw = log["phase"] == PHASE_INDEX[Phase.SAW]
    robots = {r: _robot_metrics(log, r, saw) for r in ("A", "B")}
    leaders = leaders_of(*(robots[r]["stroke_mean_abs_force_y_n"] for r in ("A", "B")))
    switches = role_switches(leaders)
    reported = {r: disagreements(log, r) for r in ("A", "B")}
    metrics = {
        # stable judges a task that was done: no saw phase, no evidence (and the fault says why)
        "stable": bool(stable) and bool(saw.any()),
        "max_tilt_deg": float(np.nanmax(log["tilt_deg"])) if len(log["tilt_deg"]) else 0.0,
        "max_tilt_saw_phase_deg": float(np.nanmax(log["tilt_deg"][saw])) if saw.any() else np.nan,
        "strokes": int(strokes_done),
        "role_switches": int(switches),
        "leader_fraction_A": float(np.mean([ld == "A" for ld in leaders])) if leaders else 0.0,
        "cut_depth_m": float(log["cut_depth"][-1]) if len(log["cut_depth"]) else 0.0,
        "real_time_factor": float(real_time_factor),
        "torque_limit_violations": int(torque_limit_violations),
        "torque_rate_violations": int(torque_rate_violations),
        "qp_infeasible_ticks": int(qp_infeasible_ticks),
        "leaders": leaders,
        "leaders_hand_force": stroke_leaders(log, "grasp_force"),
        "leaders_reported": stroke_leaders(log, "reactive_force_reported")
        if np.isfinite(log["A_reactive_force_reported"]).any()
        else None,
        "diagnostics_agree": not any(reported.values()),
        "diagnostics_disagreements": reported,
        "puller_led_fraction": alternation_fraction(leaders),
        "robots": robots,
    }
    metrics.update(extra)
    return _finite(metrics)


def _robot_metrics(log: dict[str, np.ndarray], r: str, saw: np.ndarray) -> dict[str, Any]:
    """Robot ``r``'s tracking, force and stiffness over the saw phase (``saw``: the log rows)."""
    err = log[f"{r}_error"][saw]
    force = log[f"{r}_reactive_force"][saw]
    if len(err) == 0:
        err = force = np.full((1, 3), np.nan)
    return {
        "max_abs_error_m": _per_axis(np.max(np.abs(err), axis=0)),
        "rms_error_m": _per_axis(np.sqrt(np.mean(err**2, axis=0))),
        "max_abs_force_n": _per_axis(np.max(np.abs(force), axis=0)),
        "mean_abs_force_n": _per_axis(np.mean(np.abs(force), axis=0)),
        "max_grasp_slip_m": float(np.nanmax(log[f"{r}_grasp_slip"])),
        "max_abs_grasp_force_n": _per_axis(
            np.max(np.abs(log[f"{r}_grasp_force"][saw]), axis=0) if saw.any() else [np.nan] * 3
        ),
        # force tracking (paper Fig. 9, bottom): the hand's force on the saw along z
        "grasp_force_z_mean_n": _mean(log[f"{r}_grasp_force"][saw, 2]),
        "grasp_force_z_std_n": float(np.std(log[f"{r}_grasp_force"][saw, 2]))
        if saw.any()
        else np.nan,
        "stiffness_commanded_mean_n_per_m": _per_axis(
            np.mean(np.diagonal(log[f"{r}_stiffness_commanded"][saw], axis1=1, axis2=2), 0)
            if saw.any()
            else [np.nan] * 3
        ),
        "stroke_mean_abs_force_y_n": stroke_means(log, f"{r}_reactive_force", (1,)),
    }


def _finite(value: Any) -> Any:
    """NaN/inf → None so that metrics.json stays valid JSON."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value
