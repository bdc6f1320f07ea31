"""``stiffcast stability CONFIG``: closed-loop poles of the sawing axis along the stroke.

For each robot the apparent mass Λ_yy comes from the arm's Pinocchio model at the
configuration that puts its hand on the saw; the stiffness pair comes from the configured
stiffness sources at the hand positions along one stroke; the damping follows the controller's
design (2ζ√(K_yy Λ_yy) on this axis); Coulomb friction μN is linearised as a viscous drag
μN / v̄ with v̄ the mean stroke speed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.arm_dynamics import compute_arm_dynamics
from controllers.stability import SawAxisModel, StabilityReport, analyse, critical_damping
from framework.config.loader import LoadedConfig
from framework.registry import STIFFNESS_SOURCES
from framework.stiffness.base import SourceContext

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
    zeta = float(loaded.plugin_params["controller"].model_dump().get("damping_ratio", 1.0))
    masses = {}
    for name, model in scene.models.items():
        dyn = compute_arm_dynamics(model, scene.initial_q[name], np.zeros(7))
        masses[name] = float(dyn.Lambda_translational[1, 1])
    sources = {}
    for name in ("A", "B"):
        spec = getattr(cfg.stiffness, name)
        cls = STIFFNESS_SOURCES.get(spec.plugin)
        sources[name] = cls(loaded.plugin_params[f"stiffness.{name}"],
                            SourceContext(name, loaded.config_dir, cfg.world.time_step))  # fmt: skip
        sources[name].reset()
    normal = 2.0 * abs(cfg.task.desired_force_z) + cfg.world.saw.mass * G
    mean_speed = cfg.task.stroke_length / cfg.task.stroke_period
    friction = cfg.world.wood.friction * normal / mean_speed
    rows = []
    hover = scene.plan.hover_position
    for s in np.linspace(0.0, 1.0, samples):
        saw = hover - np.array([0.0, s * cfg.task.stroke_length, 0.0])
        k = []
        for name in ("A", "B"):
            hand = saw + scene.handles[name].translation
            k.append(float(sources[name].stiffness(hand, 0.0)[1, 1]))
        model = SawAxisModel(
            mass_a=masses["A"], mass_b=masses["B"], stiffness_a=k[0], stiffness_b=k[1],
            damping_a=critical_damping(k[0], masses["A"], zeta),
            damping_b=critical_damping(k[1], masses["B"], zeta),
            saw_mass=cfg.world.saw.mass, friction_viscous=friction,
        )  # fmt: skip
        rows.append(StabilityRow(float(saw[1]), (k[0], k[1]), analyse(model, cfg.world.time_step)))
    return rows, {"Lambda_yy": masses, "friction_viscous": friction, "zeta": zeta}


def format_rows(rows: list[StabilityRow], info: dict) -> str:
    lines = [
        f"apparent mass Λ_yy: A {info['Lambda_yy']['A']:.3f} kg, B {info['Lambda_yy']['B']:.3f} kg; "
        f"ζ = {info['zeta']:g}; friction linearised as {info['friction_viscous']:.1f} N·s/m",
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
