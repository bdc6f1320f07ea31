"""The paper's raw-keypoint figure: x, y, z of shoulder, elbow and wrist over time."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from framework.core.keypoint_tracks import KeypointTracks

COLOURS = {"shoulder": "tab:blue", "elbow": "tab:red", "wrist": "tab:purple"}


def draw_tracks(tracks: KeypointTracks, folder: Path) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, s in tracks.subjects.items():
        fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), sharex=True)
        for kp, colour in COLOURS.items():
            p = np.where(s.valid[:, None], getattr(s, kp), np.nan)
            for i in range(3):
                axes[i].plot(s.t, p[:, i], color=colour, label=kp)
        for i, axis in enumerate("xyz"):
            axes[i].set_title(f"{axis} [m]")
            axes[i].set_xlabel("t [s]")
            axes[i].grid(alpha=0.3)
        axes[0].legend()
        fig.suptitle(
            f"subject {name} ({s.side} arm): raw keypoints, {int(s.valid.sum())}/{len(s.t)} frames valid"
        )
        fig.tight_layout()
        path = folder / f"tracks_{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths
