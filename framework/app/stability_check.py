"""``stiffcast stability CONFIG``: closed-loop poles of the sawing axis along the stroke.

For each robot the apparent mass Λ_yy comes from the arm's Pinocchio model at the
configuration that puts its hand on the saw; the stiffness pair is the configured stiffness
sources' profile along the planned first stroke, with the planned timing
(:func:`framework.app.transfer_check.stiffness_along_plan`, so filtered sources move as they
will on the robot); the damping follows the controller's
design (2ζ√(K_yy Λ_yy) on this axis); Coulomb friction μN is linearised as a viscous drag
μN / v̄ with v̄ the mean stroke speed; a ``soft-hand`` grasp is the model's grasp spring and
damper along y (else the model's stiff default).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.arm_dynamics import compute_arm_dynamics
from controllers.stability import SawAxisModel, StabilityReport, analyse, critical_damping
from framework.app.transfer_check import stiffness_along_plan
from framework.core.config.loader import LoadedConfig
from framework.core.registry import CONTROLLERS

G = 9.81


@dataclass(frozen=True)
class StabilityRow:
    saw_y: float  # [m] saw centre along the stroke
    stiffness: tuple[float, float]  # K_yy of A and B [N/m]
    report: StabilityReport


def stability_along_stroke(
    loaded: LoadedConfig, samples: int = 11
) -> tuple[list[StabilityRow], dict]:
    """Analyse the sawing axis at ``samples`` saw positions over one stroke."""
    from sim.setup import build_scene

    cfg = loaded.config
    scene = build_scene(cfg)
    controller = CONTROLLERS.get(cfg.controller.plugin)(
        loaded.plugin_params["controller"], scene.models["A"], cfg.world.time_step
    )
    declared = controller.damping_ratio()
    zeta = 1.0 if declared is None else float(declared)
    masses = {}
    for name, model in scene.models.items():
        dyn = compute_arm_dynamics(model, scene.initial_q[name], np.zeros(7))
        masses[name] = float(dyn.Lambda_translational[1, 1])
    profiles = stiffness_along_plan(loaded, scene=scene)
    normal = 2.0 * abs(cfg.task.desired_force_z) + cfg.world.saw.mass * G
    mean_speed = cfg.task.stroke_length / cfg.task.stroke_period
    friction = cfg.world.wood.friction * normal / mean_speed
    grasp = cfg.world.grasp  # a soft hand is the grasp spring along y; rigid: the model's default
    coupling = (
        {"grasp_stiffness": grasp.stiffness[1], "grasp_damping": grasp.damping[1]}
        if grasp.model == "soft-hand"
        else {}
    )
    rows = []
    first = np.flatnonzero(profiles.stroke == 0)
    for i in first[np.linspace(0, len(first) - 1, samples).round().astype(int)]:
        k = [float(profiles.stiffness[name][i, 1, 1]) for name in ("A", "B")]
        model = SawAxisModel(
            mass_a=masses["A"],
            mass_b=masses["B"],
            stiffness_a=k[0],
            stiffness_b=k[1],
            damping_a=critical_damping(k[0], masses["A"], zeta),
            damping_b=critical_damping(k[1], masses["B"], zeta),
            saw_mass=cfg.world.saw.mass,
            friction_viscous=friction,
            **coupling,
        )
        rows.append(
            StabilityRow(
                float(profiles.saw_y[i]), (k[0], k[1]), analyse(model, cfg.world.time_step)
            )
        )
    return rows, {
        "Lambda_yy": masses,
        "friction_viscous": friction,
        "zeta": zeta,
        "zeta_assumed": declared is None,
    }


def format_rows(rows: list[StabilityRow], info: dict) -> str:
    lines = [
        f"apparent mass Λ_yy: A {info['Lambda_yy']['A']:.3f} kg, B {info['Lambda_yy']['B']:.3f} kg; "
        f"ζ = {info['zeta']:g}{' (assumed: the controller declares none)' if info.get('zeta_assumed') else ''}; friction linearised as {info['friction_viscous']:.1f} N·s/m",
        f"{'saw y [m]':>10} {'K_A [N/m]':>10} {'K_B [N/m]':>10} {'min ζ':>7} "
        f"{'slowest pole [1/s]':>19} {'|z|max':>9} {'stable':>7}",
    ]
    for r in rows:
        slowest = float(np.max(r.report.poles.real))
        lines.append(
            f"{r.saw_y:10.3f} {r.stiffness[0]:10.1f} {r.stiffness[1]:10.1f} "
            f"{r.report.min_damping_ratio:7.3f} {slowest:19.3f} {r.report.spectral_radius:9.6f} "
            f"{'yes' if r.report.stable else 'NO':>7}"
        )
    return "\n".join(lines)
