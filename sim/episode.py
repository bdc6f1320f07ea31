"""The experiment driver behind ``stiffcast run``: one sawing episode in PyBullet.

Each tick (1 kHz): read both arms' joint states → FSM (shared saw reference) → each robot's
stiffness source at its TCP position → each robot's controller → apply τ → step physics →
advance the cut → check faults. Logged at ``logging.rate_hz``; limits are counted every tick.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit
from tqdm import tqdm

from controllers.base import RobotState
from controllers.robot_model import PANDA_TORQUE_RATE_LIMIT
from controllers.sawing_fsm import Phase, SawingFSM
from framework.config.loader import LoadedConfig
from framework.registry import CONTROLLERS, STIFFNESS_SOURCES
from framework.stiffness.base import SourceContext
from sim.episode_log import PHASE_INDEX, EpisodeLog
from sim.metrics import compute_metrics
from sim.setup import build_scene
from sim.world import ROBOT_NAMES, SawingWorld

#: Torque and rate checks allow for float rounding only.
LIMIT_TOLERANCE = 1e-9


@njit(cache=True)
def limit_flags(tau, tau_previous, tau_max, rate_step) -> tuple[bool, bool]:
    """(|τ| > τ_max on some joint, |τ − τ_prev| > τ̇_max Δt on some joint), to LIMIT_TOLERANCE."""
    over_limit = over_rate = False
    for i in range(tau.shape[0]):
        over_limit |= abs(tau[i]) > tau_max[i] + LIMIT_TOLERANCE
        over_rate |= abs(tau[i] - tau_previous[i]) > rate_step + LIMIT_TOLERANCE
    return over_limit, over_rate


def _tilt_deg(rotation: np.ndarray) -> float:
    return math.degrees(math.acos(min(max(float(rotation[2, 2]), -1.0), 1.0)))


def simulate(loaded: LoadedConfig, progress: bool = False) -> tuple[dict[str, np.ndarray], dict]:
    """Run one episode; return (log arrays, metrics)."""
    cfg = loaded.config
    scene = build_scene(cfg)
    world = SawingWorld(cfg, scene.saw_start, scene.initial_q)
    try:
        return _run(loaded, scene, world, progress)
    finally:
        world.close()


def _run(loaded: LoadedConfig, scene, world: SawingWorld, progress: bool):
    cfg = loaded.config
    dt = cfg.world.time_step
    rng = np.random.default_rng(cfg.seed)
    dist = cfg.disturbances
    controllers, sources = {}, {}
    for name in ROBOT_NAMES:
        ctrl_cls = CONTROLLERS.get(cfg.controller.plugin)
        controllers[name] = ctrl_cls(loaded.plugin_params["controller"], scene.models[name], dt)
        spec = getattr(cfg.stiffness, name)
        src_cls = STIFFNESS_SOURCES.get(spec.plugin)
        sources[name] = src_cls(
            loaded.plugin_params[f"stiffness.{name}"], SourceContext(name, loaded.config_dir, dt)
        )
        sources[name].reset()
        q, dq = world.joint_state(name)
        controllers[name].reset(RobotState(q, dq, 0.0))

    fsm = SawingFSM(scene.plan)
    saw_p, saw_r = world.saw_pose()
    fsm.start(0.0, saw_p, saw_r)

    n_ticks = round(cfg.duration / dt)
    log_every = max(1, round(1.0 / (cfg.logging.rate_hz * dt)))
    log = EpisodeLog(n_ticks // log_every + 1, ROBOT_NAMES)
    tau_prev = {n: controllers[n].tau_previous.copy() for n in ROBOT_NAMES}
    tau_max = scene.models["A"].tau_max
    rate_step = PANDA_TORQUE_RATE_LIMIT * dt
    limit_violations = rate_violations = infeasible_ticks = 0
    fault: str | None = None
    safety = cfg.safety
    impulses = [(i.time, i.time + i.duration, np.array(i.force)) for i in dist.impulses]
    strokes_done = 0
    handles = {n: (h.translation, h.rotation) for n, h in scene.handles.items()}
    infeasible_run = dict.fromkeys(ROBOT_NAMES, 0)
    controller_fault: str | None = None

    start_wall = time.perf_counter()
    for k in tqdm(range(n_ticks), desc=cfg.name, unit="tick", unit_scale=True, mininterval=0.5,
                  disable=not progress, leave=False):  # fmt: skip
        t = k * dt
        saw_p, saw_r = world.saw_pose()
        normal, friction = world.floor_contact()
        tilt = _tilt_deg(saw_r)
        ref = fsm.step(t, saw_p, normal)
        if ref.phase is Phase.SAW:
            strokes_done = max(strokes_done, ref.stroke)
        logging_now = k % log_every == 0
        row = log.row() if logging_now else None
        worst_error = 0.0
        for name in ROBOT_NAMES:
            q, dq = world.joint_state(name)
            if dist.joint_position_noise:
                q = q + rng.normal(scale=dist.joint_position_noise, size=7)
            if dist.joint_velocity_noise:
                dq = dq + rng.normal(scale=dist.joint_velocity_noise, size=7)
            ctrl = controllers[name]
            hand_ref = ref.hand(*handles[name])
            x = scene.models[name].end_effector_placement(q).translation
            stiffness = sources[name].stiffness(x, t)
            dropped = bool(dist.dropped_tick_probability) and (
                rng.random() < dist.dropped_tick_probability
            )
            if dropped:
                tau = tau_prev[name]  # the command did not arrive: the arm keeps the last one
            else:
                tau = ctrl.compute(RobotState(q, dq, t), hand_ref, stiffness)
            over_limit, over_rate = limit_flags(tau, tau_prev[name], tau_max, rate_step)
            limit_violations += over_limit
            rate_violations += over_rate
            # on a dropped tick the arm keeps the last command: the last computed tick's wrench,
            # torque and applied stiffness are what acts, and are what is logged
            diag = ctrl.last
            if not dropped:  # a dropped tick ran no QP: it neither counts nor ends a run
                if diag.infeasible:
                    infeasible_ticks += 1
                    infeasible_run[name] += 1
                    if infeasible_run[name] >= safety.max_qp_infeasible_ticks:
                        controller_fault = (
                            f"robot {name}: QP infeasible for {infeasible_run[name]} ticks"
                        )
                else:
                    infeasible_run[name] = 0
            tank = getattr(ctrl, "tank", None)
            if safety.stop_on_empty_tank and tank is not None and tank.level <= tank.floor:
                controller_fault = f"robot {name}: energy tank empty ({tank.level:.3g} J)"
            world.apply_torques(name, tau)
            tau_prev[name] = tau
            err = hand_ref.position - x  # measured now, also on a dropped tick
            worst_error = max(worst_error, math.sqrt(err @ err))
            if row is not None:
                row[f"{name}_position"] = x
                row[f"{name}_desired"] = hand_ref.position
                row[f"{name}_error"] = err
                row[f"{name}_dropped"] = dropped
                row[f"{name}_reactive_force"] = diag.law.wrench[:3] - hand_ref.wrench[:3]
                wrench = world.grasp_wrench(name)
                row[f"{name}_grasp_force"] = wrench[:3]
                row[f"{name}_grasp_moment"] = wrench[3:]
                handle = saw_r @ scene.handles[name].translation + saw_p
                row[f"{name}_grasp_slip"] = np.linalg.norm(world.tcp_position(name) - handle)
                row[f"{name}_stiffness_commanded"] = diag.stiffness_commanded
                row[f"{name}_stiffness_applied"] = diag.stiffness_applied
                row[f"{name}_tau"] = tau
                row[f"{name}_tank_level"] = diag.tank_level
                row[f"{name}_qp_solved"] = diag.qp is not None and diag.qp.status == "solved"
        for t0, t1, force in impulses:
            if t0 <= t < t1:
                world.push_saw(force)
        world.step()
        saw_v, _ = world.saw_velocity()
        world.advance_cut(normal, saw_v[1])
        if row is not None:
            row["t"] = t
            row["phase"] = PHASE_INDEX[ref.phase]
            row["stroke"] = ref.stroke
            row["direction"] = ref.direction
            row["saw_position"] = saw_p
            row["tilt_deg"] = tilt
            row["normal_force"] = normal
            row["friction_force"] = friction
            row["cut_depth"] = world.cut_depth
        if fault is None:
            if not np.isfinite(saw_p).all():
                fault = "simulation diverged (non-finite saw pose)"
            elif tilt > safety.max_tilt_deg:
                fault = f"saw tilt {tilt:.1f} deg > {safety.max_tilt_deg} deg"
            elif worst_error > safety.max_tracking_error:
                fault = f"tracking error {worst_error:.3f} m > {safety.max_tracking_error} m"
            elif controller_fault is not None:
                fault = controller_fault
            if fault is not None:
                fsm.fault(t, fault, saw_p)
    wall = time.perf_counter() - start_wall

    arrays = log.arrays()
    completed = (
        strokes_done + 1
        if any(tr.target is Phase.RETRACT for tr in fsm.transitions)
        else strokes_done
    )
    metrics = compute_metrics(
        arrays,
        stable=fault is None,
        strokes_done=completed,
        real_time_factor=cfg.duration / wall,
        torque_limit_violations=limit_violations,
        torque_rate_violations=rate_violations,
        qp_infeasible_ticks=infeasible_ticks,
        extra={
            "fault": fault,
            "final_phase": fsm.phase.value,
            "transitions": [
                {
                    "t": round(tr.t, 4),
                    "from": tr.source.value,
                    "to": tr.target.value,
                    "reason": tr.reason,
                }
                for tr in fsm.transitions
            ],
            "wall_time_s": wall,
        },
    )
    return arrays, metrics


def run_episode(loaded: LoadedConfig, run_dir: Path, progress: bool = True) -> dict[str, Any]:
    """The runner's backend: simulate, write ``log.npz`` and the figures, return the metrics."""
    from sim.figures import draw_episode_figures

    arrays, metrics = simulate(loaded, progress=progress)
    np.savez_compressed(run_dir / "log.npz", **arrays)
    if loaded.config.outputs.figures:
        draw_episode_figures(arrays, run_dir / "figures", title=loaded.config.name)
    return metrics
