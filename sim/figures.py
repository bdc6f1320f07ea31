"""Figures of one episode, and of a sweep, in the style of the paper's plots."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from controllers.sawing_fsm import Phase
from framework.core.config.loader import sweep_label
from sim.episode_log import PHASE_INDEX

STYLE = {"A": {"color": "tab:red", "linestyle": "-"}, "B": {"color": "k", "linestyle": "--"}}


def _shade_saw_phase(ax, log) -> None:
    saw = log["phase"] == PHASE_INDEX[Phase.SAW]
    if saw.any():
        t = log["t"][saw]
        ax.axvspan(t[0], t[-1], color="0.93", zorder=0)


def draw_episode_figures(log: dict[str, np.ndarray], folder: Path, title: str) -> list[Path]:
    """Tracking errors, reactive forces, stiffness and saw state; returns the PNG paths."""
    folder.mkdir(parents=True, exist_ok=True)
    draw = (_draw_tracking_and_forces, _draw_stiffness, _draw_saw_state)
    return [figure(log, folder, title) for figure in draw]


def _draw_tracking_and_forces(log: dict[str, np.ndarray], folder: Path, title: str) -> Path:
    """E_x,y,z and F_x,y,z of both robots over the episode."""
    t = log["t"]
    fig, axes = plt.subplots(3, 2, figsize=(11, 7), sharex=True)
    for i, axis in enumerate("xyz"):
        for r in ("A", "B"):
            axes[i, 0].plot(t, log[f"{r}_error"][:, i], label=f"Robot {r}", **STYLE[r])
            axes[i, 1].plot(t, log[f"{r}_reactive_force"][:, i], label=f"Robot {r}", **STYLE[r])
        axes[i, 0].set_ylabel(f"E_{axis} [m]")
        axes[i, 1].set_ylabel(f"F_{axis} [N]")
        for ax in axes[i]:
            _shade_saw_phase(ax, log)
            ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right")
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    fig.suptitle(
        f"{title}: tracking error E = x_d − x and reactive force F = K e + D ė "
        f"(measured: the applied torque's force at the TCP)"
    )
    fig.tight_layout()
    return _save(fig, folder / "tracking_and_forces.png")


def _draw_stiffness(log: dict[str, np.ndarray], folder: Path, title: str) -> Path:
    """K_xx, K_yy, K_zz commanded (and reported, where a controller reports it)."""
    t = log["t"]
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for i, axis in enumerate("xyz"):
        for r in ("A", "B"):
            axes[i].plot(
                t,
                log[f"{r}_stiffness_commanded"][:, i, i],
                label=f"Robot {r} commanded",
                **STYLE[r],
            )
            reported = log[f"{r}_stiffness_reported"][:, i, i]
            if np.isfinite(reported).any():  # the controller's own account, where it gives one
                axes[i].plot(
                    t,
                    reported,
                    alpha=0.4,
                    lw=3,
                    color=STYLE[r]["color"],
                    label=f"Robot {r} reported applied",
                )
        axes[i].set_ylabel(f"K_{axis}{axis} [N/m]")
        _shade_saw_phase(axes[i], log)
        axes[i].grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"{title}: translational stiffness")
    fig.tight_layout()
    return _save(fig, folder / "stiffness.png")


def _draw_saw_state(log: dict[str, np.ndarray], folder: Path, title: str) -> Path:
    """Saw tilt, normal force, cut depth and the FSM phase."""
    t = log["t"]
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    axes[0].plot(t, log["tilt_deg"], color="tab:purple")
    axes[0].set_ylabel("saw tilt [deg]")
    axes[1].plot(t, log["normal_force"], color="tab:green")
    axes[1].set_ylabel("normal force [N]")
    axes[2].plot(t, 1e3 * log["cut_depth"], color="tab:brown")
    axes[2].set_ylabel("cut depth [mm]")
    axes[3].plot(t, log["phase"], drawstyle="steps-post")
    axes[3].set_yticks(range(len(log["phase_names"])), [str(n) for n in log["phase_names"]])
    axes[3].set_xlabel("t [s]")
    for ax in axes:
        _shade_saw_phase(ax, log)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{title}: saw and task state")
    fig.tight_layout()
    return _save(fig, folder / "saw_state.png")


def draw_sweep_figures(sweep_dir: Path, summary: dict) -> list[Path]:
    """E and measured hand force of robot A along y and z in every run, overlaid (paper Fig. 9 for z).

    Solid lines are stable runs, dotted lines runs that ended in a fault.
    """
    runs = []
    for entry in summary["runs"]:
        with np.load(sweep_dir / entry["folder"] / "log.npz") as data:
            runs.append((sweep_label(entry["parameters"]), entry["metrics"]["stable"], dict(data)))
    paths = []
    for axis, name in enumerate("yz"):
        axis_index = axis + 1
        fig, axes = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
        for label, stable, log in runs:
            saw = log["phase"] == PHASE_INDEX[Phase.SAW]
            if not saw.any():
                continue
            t = log["t"][saw] - log["t"][saw][0]
            style = "-" if stable else ":"
            (line,) = axes[0].plot(
                t,
                log["A_error"][saw, axis_index],
                style,
                label=label + ("" if stable else " (unstable)"),
            )
            axes[1].plot(t, log["A_grasp_force"][saw, axis_index], style, color=line.get_color())
        axes[0].set_ylabel(f"E_{name} robot A [m]")
        axes[1].set_ylabel(f"measured F_{name}, hand A on saw [N]")
        axes[1].set_xlabel("time in the saw phase [s]")
        axes[0].legend(fontsize=8)
        for ax in axes:
            ax.grid(alpha=0.3)
        fig.suptitle(f"{summary['name']}: tracking error and reactive force along {name}")
        fig.tight_layout()
        paths.append(_save(fig, sweep_dir / "figures" / f"sweep_E{name}_F{name}.png"))
    return paths


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def draw_role_comparison(runs: dict[str, dict[str, np.ndarray]], path: Path) -> Path:
    """E_y and F_y of robots A and B, one column per run (e.g. constant vs learned K_y), with
    their commanded K_yy below — the paper's role-allocation figures side by side. F_y is the
    framework's measured reactive force (:mod:`sim.measured`)."""
    fig, axes = plt.subplots(3, len(runs), figsize=(6 * len(runs), 8), sharex="col", squeeze=False)
    for col, (label, log) in enumerate(runs.items()):
        saw = log["phase"] == PHASE_INDEX[Phase.SAW]
        t = log["t"][saw] - log["t"][saw][0] if saw.any() else log["t"]
        sel = saw if saw.any() else slice(None)
        for r in ("A", "B"):
            axes[0, col].plot(t, log[f"{r}_error"][sel, 1], label=f"Robot {r}", **STYLE[r])
            axes[1, col].plot(t, log[f"{r}_reactive_force"][sel, 1], **STYLE[r])
            axes[2, col].plot(t, log[f"{r}_stiffness_commanded"][sel, 1, 1], **STYLE[r])
        axes[0, col].set_title(label)
        axes[0, col].set_ylabel("E_y [m]")
        axes[1, col].set_ylabel("F_y [N]")
        axes[2, col].set_ylabel("K_yy [N/m]")
        axes[2, col].set_xlabel("time in the saw phase [s]")
        for ax in axes[:, col]:
            ax.grid(alpha=0.3)
    axes[0, 0].legend()
    fig.tight_layout()
    return _save(fig, path)
