"""From an experiment config to the initial scene: saw pose, arm configurations, task plan."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from controllers.inverse_kinematics import InverseKinematicsError, solve_pose
from controllers.robot_model import PandaModel, base_placement
from controllers.sawing_fsm import SawingPlan, planned_strokes, sample_strokes
from framework.core.config.schema import ExperimentConfig
from sim.world import ROBOT_NAMES, SawGeometry


@dataclass(frozen=True)
class Scene:
    """Everything fixed at t = 0.

    Attributes:
        models: Pinocchio model of each robot, base placed in W.
        handles: TCP placement in the saw frame of each robot.
        saw_start: Saw centre at t = 0 [m].
        initial_q: Joint angles that put each hand on its handle [rad].
        plan: The sawing task for the FSM.
        planned_time: Times [s] of the planned saw phase at the control rate, from its start.
        planned_stroke: Stroke index (N,) at those times.
        planned_paths: Each robot's planned TCP positions (N, 3) [m] in W over the saw phase:
            the strokes started at the contact height, the saw level, shifted by the robot's
            goal offset (what the stiffness sources are told,
            :attr:`framework.core.stiffness_source.SourceContext.planned_path`).
        goal_offsets: Each robot's planner goal error [m] (3,) in W (``task.goal_offset``).
    """

    models: dict[str, PandaModel]
    handles: dict[str, pin.SE3]
    saw_start: np.ndarray
    initial_q: dict[str, np.ndarray]
    plan: SawingPlan
    planned_time: np.ndarray
    planned_stroke: np.ndarray
    planned_paths: dict[str, np.ndarray]
    goal_offsets: dict[str, np.ndarray]


def build_scene(config: ExperimentConfig) -> Scene:
    world, task = config.world, config.task
    saw, wood = world.saw, world.wood
    geometry = SawGeometry.from_config(saw)
    kerf_bottom = wood.position[2] - wood.initial_kerf_depth
    hover = np.array(
        [
            wood.position[0],
            wood.position[1] + 0.5 * task.stroke_length,  # stroke 0 (A pulls) runs toward −y
            kerf_bottom + 0.5 * saw.blade_height + task.hover_clearance,
        ]
    )
    saw_start = hover + np.array([0.0, 0.0, task.approach_height])
    models, handles, initial_q = {}, {}, {}
    for name in ROBOT_NAMES:
        rc = getattr(config.robots, name)
        model = PandaModel.load(base_placement(rc.base_position, rc.base_yaw_deg))
        handle = geometry.handle_in_saw(name, rc.base_yaw_deg)
        hand = pin.SE3(np.eye(3), saw_start) * handle
        try:
            initial_q[name] = solve_pose(
                model, hand.translation, hand.rotation, np.array(rc.initial_q)
            )
        except InverseKinematicsError as exc:
            raise InverseKinematicsError(
                f"robots.{name}: its hand cannot reach its saw handle from "
                f"base_position {list(rc.base_position)}: {exc}"
            ) from exc
        models[name], handles[name] = model, handle
    plan = SawingPlan(
        hover_position=hover,
        rotation=np.eye(3),
        stroke_length=task.stroke_length,
        stroke_period=task.stroke_period,
        strokes=task.strokes,
        desired_force_z=task.desired_force_z,
        approach_time=task.approach_time,
        engage_speed=task.engage_speed,
        engage_timeout=task.engage_timeout,
        retract_height=task.retract_height,
        retract_time=task.retract_time,
        follow_cut=task.follow_cut,
    )
    contact = hover - np.array([0.0, 0.0, task.hover_clearance])  # the blade on the kerf floor
    t, saw_path, stroke = sample_strokes(planned_strokes(plan, contact, 0.0), world.time_step)
    offsets = task.goal_offset.offsets(config.seed)
    paths = {name: saw_path + handles[name].translation + offsets[name] for name in ROBOT_NAMES}
    return Scene(models, handles, saw_start, initial_q, plan, t, stroke, paths, offsets)
