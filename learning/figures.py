"""The paper's learning figures: CDS ellipses on the y–z plane, and K_xx, K_yy, K_zz profiles."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Ellipse

from learning.demonstrations import TrainingSet
from learning.model_file import StiffnessModel
from learning.spd import decode


def _ellipses(ax, centres: np.ndarray, K: np.ndarray, color: str, scale: float) -> None:
    for c, k in zip(centres, K, strict=True):
        block = k[1:, 1:]  # the y–z projection
        w, v = np.linalg.eigh(block)
        angle = np.degrees(np.arctan2(v[1, 1], v[0, 1]))
        ax.add_patch(
            Ellipse(
                c,
                2 * scale * w[1],
                2 * scale * w[0],
                angle=angle,
                fill=False,
                color=color,
                lw=0.8,
                alpha=0.8,
            )
        )
    ax.plot(centres[:, 0], centres[:, 1], ".", color=color, ms=2)


def draw_ellipses(
    models: dict[str, StiffnessModel], data: dict[str, TrainingSet], path: Path, every: int = 10
) -> Path:
    """Demonstrated CDS (green) and GMR reproduction (blue), projected on y–z, per subject, at
    the demonstrated wrist positions (a model on y alone is queried at their y)."""
    fig, axes = plt.subplots(len(models), 2, figsize=(11, 4 * len(models)), squeeze=False)
    for row, (name, model) in enumerate(models.items()):
        ts = data[name]
        centres = ts.wrist_yz[::every]  # drawn on the y–z plane whatever the model's inputs
        K_demo = ts.stiffness[::every]
        K_gmr = decode(model.gmr().predict(ts.inputs[::every]), model.representation)
        scale = 0.02 / np.max(np.linalg.eigvalsh(K_demo[:, 1:, 1:]))
        for col, (K, color, title) in enumerate(
            ((K_demo, "tab:green", "demonstrated CDS"), (K_gmr, "tab:blue", "GMR reproduction"))
        ):
            ax = axes[row, col]
            _ellipses(ax, centres, K, color, scale)
            ax.set_title(f"subject {name}: {title}")
            ax.set_xlabel("wrist y [m]")
            ax.set_ylabel("wrist z [m]")
            ax.set_aspect("equal")
            ax.autoscale_view()
            mid, span = np.mean(centres[:, 1]), np.ptp(centres[:, 0])
            ax.set_ylim(mid - 0.25 * span, mid + 0.25 * span)
            ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def draw_axis_profiles(
    models: dict[str, StiffnessModel], data: dict[str, TrainingSet], path: Path
) -> Path:
    """K_xx, K_yy, K_zz of every subject over the first pull + push of subject A (GMR at the demo inputs)."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharex=True)
    for name, model in models.items():
        ts = data[name]
        sel = ts.stroke_index < 2  # one lead–follow phase: the first two strokes
        x = ts.stroke_index[sel] + ts.phase[sel]
        K = decode(model.gmr().predict(ts.inputs[sel]), model.representation)
        for i, axis in enumerate("xyz"):
            axes[i].plot(x, K[:, i, i], label=f"subject {name}")
            axes[i].plot(
                x, ts.stiffness[sel, i, i], ":", color=axes[i].lines[-1].get_color(), alpha=0.6
            )
            axes[i].set_title(f"K_{axis}{axis}")
            axes[i].set_xlabel("stroke (0: A pulls, 1: B pulls)")
    axes[0].set_ylabel("stiffness [N/m] (dotted: demonstration)")
    axes[0].legend()
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
