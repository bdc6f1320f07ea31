"""``stiffcast demo``: the bundled pipeline, end to end, with what exists today.

Each stage runs for real or is reported as not yet available — never faked. Stages are added
here as the pipeline lands (perception → learning → experiments E1/E2 → figures).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"


def _stage_robot_model() -> str:
    from controllers.robot_model import NEUTRAL_Q, PandaModel, locked_panda_urdf

    robot = PandaModel.load()
    p = robot.end_effector_placement(NEUTRAL_Q).translation
    return (
        f"Panda from {locked_panda_urdf()} — 7 joints, τ_max {robot.tau_max.tolist()} N·m, "
        f"TCP at neutral q = {np.round(p, 4).tolist()} m"
    )


def _stage_configs() -> str:
    from framework.config import load_config

    files = sorted(CONFIG_DIR.glob("*.yaml"))
    names = []
    for f in files:
        if f.name.startswith("_"):
            continue  # bases, meant to be extended
        load_config(f)
        names.append(f.name)
    return f"{len(names)} experiment configs valid: {', '.join(names) or '(none)'}"


def run_demo(output: Path, progress: bool = True) -> int:
    """Run every available stage; print what each did and where its output is."""
    from framework.errors import StiffcastError

    stages = [("robot model", _stage_robot_model), ("experiment configs", _stage_configs)]
    pending = [
        "synthetic two-person sawing recording + keypoint extraction (issue #6)",
        "CDS stiffness + GMM/GMR learning (issue #3)",
        "E1/E2 sawing experiments in PyBullet with figures (issues #4, #5)",
    ]
    failed = False
    for title, stage in stages:
        try:
            print(f"[ok]   {title}: {stage()}")
        except StiffcastError as exc:
            failed = True
            print(f"[FAIL] {title}: {exc}")
    for item in pending:
        print(f"[todo] {item}: not available yet")
    print(f"output folder: {output} (no figures yet: the stages that draw them are not built)")
    return 1 if failed else 0
