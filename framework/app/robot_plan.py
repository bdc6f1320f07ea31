"""What a run on real robots will do, and which limits will act: ``stiffcast run --dry-run``.

Everything here is computed from the config and the arms' models, before anything connects:

* **the arms and their start** — each arm's start pose (the hands on the handles, by inverse
  kinematics within the joint limits: a handle out of reach is an error naming the robot),
  its distance to the joint limits against the safety layer's guard margin, and the gravity
  torque it holds there as a fraction of the torque limits;
* **the task** — strokes, their length and period, the pressing force, the duration;
* **the forces** — what each hand carries before sawing (half the saw's weight) and while
  pressing (plus half the pressing force), against libfranka's collision thresholds
  (``backend.collision``); and along the stroke, the tracking error at which the peak K_yy
  makes a force equal to the y threshold (a reflex would stop the arm there);
* **the stiffness** — each source's K along its planned path (:mod:`framework.app.transfer_check`),
  its diagonal's range, and where the safety layer's projection will act (an eigenvalue below
  0 or above ``safety.max_stiffness``);
* **the limits in force** — torque, torque rate (on τ − g(q)), joint limits and guard,
  stiffness, tilt, tracking error, collision thresholds, late ticks, clock skew.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from framework.core.config.loader import LoadedConfig

ROBOTS = ("A", "B")


@dataclass(frozen=True)
class RobotPlan:
    """The plan's lines, and its warnings (a limit that will act)."""

    lines: list[str]
    warnings: list[str]


def robot_plan(loaded: LoadedConfig) -> RobotPlan:
    """The plan of the module docstring (the config validated for ``backend.kind: franka``);
    raises a ``StiffcastError`` for a handle an arm cannot reach."""
    from framework.app.transfer_check import stiffness_along_plan
    from sim.setup import build_scene

    cfg = loaded.config
    scene = build_scene(cfg)
    lines, warnings = _arm_lines(cfg, scene)
    lines += _task_lines(cfg)
    force_lines, force_warnings = _force_lines(cfg)
    profiles = stiffness_along_plan(loaded, scene=scene)
    stiffness_lines, stiffness_warnings = _stiffness_lines(cfg, profiles)
    lines += force_lines + stiffness_lines + _limit_lines(cfg)
    return RobotPlan(lines, warnings + force_warnings + stiffness_warnings)


def _arm_lines(cfg, scene) -> tuple[list[str], list[str]]:
    lines, warnings = [], []
    robots = cfg.backend.robots
    for name in ROBOTS:
        model, q = scene.models[name], scene.initial_q[name]
        address = getattr(robots, name).ip if robots is not None else "no address (backend.robots)"
        clearance = np.minimum(q - model.q_min, model.q_max - q)
        worst = int(np.argmin(clearance))
        gravity = pin.computeGeneralizedGravity(model.model, model.model.createData(), q)
        load = np.abs(gravity) / model.tau_max
        hand = model.end_effector_position(q)
        lines.append(
            f"robot {name} at {address}: start q = [{', '.join(f'{v:.3f}' for v in q)}] rad, "
            f"hand at ({hand[0]:.3f}, {hand[1]:.3f}, {hand[2]:.3f}) m; nearest joint limit: "
            f"joint {worst + 1}, {clearance[worst]:.3f} rad away; gravity torque up to "
            f"{100 * load.max():.0f} % of a limit"
        )
        if clearance[worst] < cfg.safety.guard_margin:
            warnings.append(
                f"robot {name}: joint {worst + 1} starts {clearance[worst]:.3f} rad from its "
                f"limit, inside the safety layer's guard margin ({cfg.safety.guard_margin} rad)"
            )
    return lines, warnings


def _task_lines(cfg) -> list[str]:
    task = cfg.task
    return [
        f"task: {task.strokes} strokes of {task.stroke_length} m, {task.stroke_period} s each, "
        f"pressing {abs(task.desired_force_z)} N into the kerf; {cfg.duration} s at most"
    ]


def _force_lines(cfg) -> tuple[list[str], list[str]]:
    """Each hand's expected force against libfranka's collision thresholds."""
    weight = 0.5 * cfg.world.saw.mass * abs(cfg.world.gravity[2])
    pressing = weight + 0.5 * abs(cfg.task.desired_force_z)
    threshold = cfg.backend.collision.force
    lines = [
        f"each hand carries {weight:.1f} N of the saw's weight, {pressing:.1f} N while "
        f"pressing; libfranka's collision thresholds: force {threshold[0]:g}/{threshold[1]:g}/"
        f"{threshold[2]:g} N (x/y/z), torque "
        f"{'/'.join(f'{v:g}' for v in cfg.backend.collision.torque)} N·m"
    ]
    warnings = []
    if pressing >= threshold[2]:
        warnings.append(
            f"a hand presses {pressing:.1f} N down, at or above the collision threshold in z "
            f"({threshold[2]:g} N, backend.collision.force): libfranka's reflex will stop it"
        )
    return lines, warnings


def _stiffness_lines(cfg, profiles) -> tuple[list[str], list[str]]:
    """Each source's K along the path, where the projection acts, the error a reflex allows."""
    lines, warnings = [], []
    k_max, threshold_y = cfg.safety.max_stiffness, cfg.backend.collision.force[1]
    for name in ROBOTS:
        K = profiles.stiffness[name]
        diagonal = np.diagonal(K, axis1=1, axis2=2)
        ranges = ", ".join(
            f"K_{axis}{axis} {diagonal[:, i].min():.0f}–{diagonal[:, i].max():.0f}"
            for i, axis in enumerate("xyz")
        )
        eigen = np.linalg.eigvalsh(0.5 * (K + K.transpose(0, 2, 1)))
        projected = float(np.mean((eigen < 0.0).any(axis=1) | (eigen > k_max).any(axis=1)))
        peak = float(diagonal[:, 1].max())
        allowed = threshold_y / peak if peak > 0 else np.inf
        lines.append(
            f"robot {name} ({profiles.plugins[name]}): {ranges} N/m along the path; a tracking "
            f"error of {allowed:.3f} m in y at the peak K_yy makes the y collision threshold"
        )
        if projected:
            warnings.append(
                f"robot {name}: the safety layer will project the stiffness on "
                f"{100 * projected:.0f} % of the path (eigenvalues outside [0, {k_max:g}] N/m)"
            )
        if allowed < cfg.safety.max_tracking_error:
            warnings.append(
                f"robot {name}: at the peak K_yy ({peak:.0f} N/m) a tracking error of "
                f"{allowed:.3f} m reaches libfranka's y collision threshold ({threshold_y:g} N), "
                f"before the episode's own limit ({cfg.safety.max_tracking_error} m)"
            )
    return lines, warnings


def _limit_lines(cfg) -> list[str]:
    from controllers.robot_model import PANDA_TORQUE_LIMITS, PANDA_TORQUE_RATE_LIMIT

    safety, backend = cfg.safety, cfg.backend
    return [
        "limits in force: torque "
        f"{'/'.join(f'{v:g}' for v in PANDA_TORQUE_LIMITS)} N·m; torque rate "
        f"{PANDA_TORQUE_RATE_LIMIT:g} N·m/s on τ − g(q); joint limits with a "
        f"{safety.guard_margin} rad guard; stiffness eigenvalues in [0, {safety.max_stiffness:g}] "
        f"N/m; saw tilt {safety.max_tilt_deg:g}°; tracking error {safety.max_tracking_error} m; "
        f"a tick late beyond {backend.max_period_ticks:g} periods or clocks "
        f"{backend.max_clock_skew * 1e3:g} ms apart stops both arms",
    ]
