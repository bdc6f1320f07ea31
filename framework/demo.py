"""``stiffcast demo``: the bundled pipeline, end to end, with what exists today.

Each stage runs for real or is reported as not yet available — never faked. Stages are added
here as the pipeline lands (perception → learning → experiments E1/E2 → figures).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from framework.errors import StiffcastError

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"
#: The demo runs short versions of the experiments: 3 strokes instead of 6.
SHORT = ("task.strokes=3", "duration=10.0")


def _stage_robot_model() -> str:
    from controllers.robot_model import NEUTRAL_Q, PandaModel, locked_panda_urdf

    robot = PandaModel.load()
    p = robot.end_effector_placement(NEUTRAL_Q).translation
    return (f"Panda from {locked_panda_urdf()} — 7 joints, τ_max {robot.tau_max.tolist()} N·m, "
            f"TCP at neutral q = {np.round(p, 4).tolist()} m")  # fmt: skip


def _stage_configs() -> str:
    from framework.config import load_config

    names = []
    for f in sorted(CONFIG_DIR.glob("*.yaml")):
        if not f.name.startswith("_"):  # bases are meant to be extended
            load_config(f)
            names.append(f.name)
    return f"{len(names)} experiment configs valid: {', '.join(names)}"


def run_demo(output: Path, progress: bool = True) -> int:
    """Run every available stage; print what each did and where its output is."""
    from framework.config import load_config
    from framework.report import collect_rows, table
    from framework.runner import run_experiment, run_sweep

    results: list[Path] = []

    def e1() -> str:
        result = run_sweep(load_config(CONFIG_DIR / "e1_stiffness_z.yaml", SHORT), progress=progress,
                           root=output)  # fmt: skip
        results.append(result.path)
        return f"6 runs (K_z × F_z) in {result.path}"

    def e2_constant() -> str:
        result = run_experiment(load_config(CONFIG_DIR / "e2_constant_y.yaml", SHORT),
                                progress=progress, root=output)  # fmt: skip
        results.append(result.path)
        return f"{result.path}"

    stages = [
        ("robot model", _stage_robot_model),
        ("experiment configs", _stage_configs),
        ("E1 stiffness in z (short sweep)", e1),
        ("E2a constant K_y (short)", e2_constant),
    ]
    pending = [
        "synthetic two-person sawing recording + keypoint extraction (issue #6)",
        "CDS stiffness + GMM/GMR learning (issue #3)",
        "E2b learned K_y on both robots (needs #3)",
    ]
    failed = False
    for title, stage in stages:
        try:
            print(f"[ok]   {title}: {stage()}", flush=True)
        except StiffcastError as exc:
            failed = True
            print(f"[FAIL] {title}: {exc}", flush=True)
    for item in pending:
        print(f"[todo] {item}: not available yet")
    if results:
        text = table(collect_rows(results), markdown=True)
        summary = output / "demo_summary.md"
        summary.write_text(text + "\n", encoding="utf-8")
        print()
        print(table(collect_rows(results)))
        print(
            f"\nfigures: {', '.join(str(p / 'figures') for p in results)} (and figures/ of each run)"
        )
        print(f"summary table: {summary}")
    return 1 if failed else 0
