"""The keys every ``metrics.json`` holds (docs/DESIGN.md), so tools that don't know the code can compare runs."""

from __future__ import annotations

from typing import Any

from framework.core.errors import RunError

TOP_LEVEL_KEYS = (
    "stable",
    "max_tilt_deg",
    "strokes",
    "role_switches",
    "leader_fraction_A",
    "cut_depth_m",
    "real_time_factor",
    "torque_limit_violations",
    "torque_rate_violations",
    "qp_infeasible_ticks",
)
ROBOT_KEYS = ("max_abs_error_m", "rms_error_m", "max_abs_force_n")
AXES = ("x", "y", "z")
ROBOTS = ("A", "B")


def check_metrics(metrics: dict[str, Any]) -> dict[str, Any]:
    """Return ``metrics`` if it has every docs/DESIGN.md key, else raise :class:`RunError` listing the gaps."""
    missing = [k for k in TOP_LEVEL_KEYS if k not in metrics]
    robots = metrics.get("robots", {})
    if "robots" not in metrics:
        missing.append("robots")
    for robot in ROBOTS:
        entry = robots.get(robot)
        if entry is None:
            missing.append(f"robots.{robot}")
            continue
        for key in ROBOT_KEYS:
            per_axis = entry.get(key)
            if per_axis is None:
                missing.append(f"robots.{robot}.{key}")
            else:
                missing += [f"robots.{robot}.{key}.{a}" for a in AXES if a not in per_axis]
    if missing:
        raise RunError(f"metrics lack the required keys: {', '.join(missing)}")
    return metrics
