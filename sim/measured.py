r"""What the framework measures about an episode, whatever the controller says about itself.

The metrics that judge an episode (roles, forces, stiffness, tracking) come from what the world
measured (joint states, the hands' forces on the saw) and what reached the joints (the torque
after the safety layer) — never from a plugin's diagnostics, which are logged beside them and
compared (:func:`disagreements`).

**Reactive force.** The force the applied torque exerts at the TCP, gravity and the
velocity-dependent terms removed, is the dynamically consistent projection

.. math:: F_τ = Λ J M^{-1} (τ − n(q, \dot q)),  \qquad Λ = (J M^{-1} J^T)^{-1}

(6-D, [N, N·m], in W). For any Cartesian impedance law τ = Jᵀ F + Nᵀ τ_ns + n(q, q̇) with the
dynamically consistent null-space projector N = I − J̄ J (J̄ = M⁻¹ Jᵀ Λ), J M⁻¹ Nᵀ = 0, so
F_τ = F exactly: the null-space torque does not enter. The reactive force of the paper,
F = K e + D ė, is F_τ less the feed-forward force of the reference.

**Stiffness.** What the framework commanded is the stiffness source's K after the safety
layer's projection (``S_stiffness_commanded``); a controller's own account of the K it applied
(after an energy tank, say) is ``S_stiffness_reported``, compared with the commanded one.
(Fitting the stiffness in effect from F ≈ k e + d ė was tried: exact for the built-in law,
but a plain Jᵀ controller with joint damping gave k 5–40 % off, the damping being collinear
with the error along a stroke; it is not reported.)
"""

from __future__ import annotations

import numpy as np

from controllers.arm_dynamics import compute_arm_dynamics
from controllers.robot_model import PandaModel
from controllers.sawing_fsm import Phase
from sim.episode_log import PHASE_INDEX

#: A reported value disagrees with the measured one beyond this fraction of the larger of the
#: two, and beyond the absolute floor below (per stroke means).
DISAGREEMENT_FRACTION = 0.10
FORCE_FLOOR = 0.5  # [N]
STIFFNESS_FLOOR = 20.0  # [N/m]


def tcp_wrench_from_torque(
    model: PandaModel, q: np.ndarray, dq: np.ndarray, tau: np.ndarray
) -> np.ndarray:
    """F_τ = Λ J M⁻¹ (τ − n(q, q̇)) [N, N·m] (T, 6) in W for rows of q, q̇, τ (T, 7); NaN rows
    where an input is not finite or J is singular."""
    wrench = np.full((len(q), 6), np.nan)
    for i in np.flatnonzero(
        np.isfinite(q).all(1) & np.isfinite(dq).all(1) & np.isfinite(tau).all(1)
    ):
        try:
            dyn = compute_arm_dynamics(model, q[i], dq[i])
        except np.linalg.LinAlgError:
            continue
        wrench[i] = np.linalg.solve(dyn.mobility, dyn.J @ (dyn.M_inv @ (tau[i] - dyn.nle)))
    return wrench


def add_measured_forces(log: dict[str, np.ndarray], models: dict[str, PandaModel]) -> None:
    """Write each robot's ``S_reactive_force`` (F_τ less F_ff, [N]) into ``log``."""
    for name, model in models.items():
        wrench = tcp_wrench_from_torque(
            model, log[f"{name}_q"], log[f"{name}_dq"], log[f"{name}_tau"]
        )
        log[f"{name}_reactive_force"] = wrench[:, :3] - log[f"{name}_feedforward"]


def stroke_rows(log: dict[str, np.ndarray]) -> list[np.ndarray]:
    """Per stroke sawn, the boolean mask of its saw-phase rows, in stroke order."""
    saw = log["phase"] == PHASE_INDEX[Phase.SAW]
    return [saw & (log["stroke"] == s) for s in np.unique(log["stroke"][saw]).astype(int)]


def stroke_means(log: dict[str, np.ndarray], key: str, index) -> list[float]:
    """Per stroke, the saw-phase mean of ``|log[key][:, *index]|`` (NaN where nothing finite)."""
    means = []
    for rows in stroke_rows(log):
        values = np.abs(log[key][rows][(slice(None), *index)])
        values = values[np.isfinite(values)]
        means.append(float(np.mean(values)) if len(values) else np.nan)
    return means


def _disagree(reported: float, measured: float, floor: float) -> bool:
    if not (np.isfinite(reported) and np.isfinite(measured)):
        return False
    gap = abs(reported - measured)
    return gap > floor and gap > DISAGREEMENT_FRACTION * max(abs(reported), abs(measured))


def disagreements(log: dict[str, np.ndarray], robot: str) -> list[str]:
    """Where the controller's diagnostics differ from what the framework measured, per stroke:
    its reactive force against F_τ (mean |F_y|), its applied K_yy against the commanded K_yy
    (only where it reports them). Empty: they agree (or it reports nothing)."""
    found = []
    checks = (
        ("reactive_force_reported", "reactive_force", (1,), "mean |F_y|", FORCE_FLOOR, "N"),
        ("stiffness_reported", "stiffness_commanded", (1, 1), "K_yy", STIFFNESS_FLOOR, "N/m"),
    )
    for reported_key, measured_key, index, what, floor, unit in checks:
        reported = stroke_means(log, f"{robot}_{reported_key}", index)
        measured = stroke_means(log, f"{robot}_{measured_key}", index)
        for stroke, (r, m) in enumerate(zip(reported, measured, strict=True)):
            if _disagree(r, m, floor):
                source = "measured" if measured_key == "reactive_force" else "commanded"
                found.append(
                    f"stroke {stroke}: {what} reported {r:.4g} {unit}, {source} {m:.4g} {unit}"
                )
    return found
