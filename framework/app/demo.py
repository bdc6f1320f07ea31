"""``stiffcast demo``: the bundled pipeline, end to end, with what exists today.

Each stage runs for real — never faked — and a failing stage is reported as such: perception
(a synthetic RGB-D recording → 3D keypoints, against its ground truth) → learning (the bundled
demonstration → CDS → GMM/GMR models of subjects A and B) → the experiments E1, E2a, E2b
(short versions) → figures and a summary table.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from framework.bundled import configs_dir, data_dir
from framework.core.errors import StiffcastError
from framework.core.npz_io import write_atomic

#: The demo runs short versions of the experiments: 3 strokes instead of 6.
SHORT = ("task.strokes=3", "duration=10.0")


def _stage_robot_model(demo: DemoRun) -> str:
    from controllers.robot_model import NEUTRAL_Q, PandaModel, locked_panda_urdf

    robot = PandaModel.load()
    p = robot.end_effector_position(NEUTRAL_Q)
    return (
        f"Panda from {locked_panda_urdf()} — 7 joints, τ_max {robot.tau_max.tolist()} N·m, "
        f"TCP at neutral q = {np.round(p, 4).tolist()} m"
    )


def _stage_configs(demo: DemoRun) -> str:
    from framework.core.config import load_config

    names = []
    for f in sorted(configs_dir().glob("*.yaml")):
        if not f.name.startswith("_"):  # bases are meant to be extended
            load_config(f)
            names.append(f.name)
    return f"{len(names)} experiment configs valid: {', '.join(names)}"


@dataclass
class DemoRun:
    """What the demo's stages hand on to each other (in the order :data:`STAGES` runs them)."""

    output: Path
    progress: bool = True
    models: dict[str, Path] = field(default_factory=dict)  # subject → learned model file
    runs: list[Path] = field(default_factory=list)  # every experiment run folder, for the table
    constant_run: Path | None = None  # E2a's run folder, compared with E2b's


def _stage_perception(demo: DemoRun) -> str:
    """A 4 s synthetic RGB-D recording → 3D keypoints, against its ground truth."""
    import dataclasses
    import shutil

    from perception.figures import draw_tracks
    from perception.pipeline import extract_recording
    from perception.synthetic_recording import RenderSpec, write_synthetic_recording

    base = RenderSpec()
    spec = dataclasses.replace(base, motion=dataclasses.replace(base.motion, duration=4.0))
    folder = demo.output / "recording"
    if folder.exists():
        shutil.rmtree(folder)
    truth = write_synthetic_recording(folder, spec, progress=False)
    tracks, report = extract_recording(folder, progress=False)
    draw_tracks(tracks, demo.output / "recording-figures")
    errors = []
    for name, s in tracks.subjects.items():
        g = truth.subjects[name]
        for kp in ("shoulder", "elbow", "wrist"):
            e = np.linalg.norm(getattr(s, kp)[s.valid] - getattr(g, kp)[s.valid], axis=1)
            errors.append(f"{name} {kp} {100 * np.median(e):.1f}")
    valid = min(s.valid / max(s.frames, 1) for s in report.subjects.values())
    return (
        f"4 s RGB-D recording (20 % depth holes, 2 px keypoint noise) → OpenPose JSON → 3D: "
        f"{100 * valid:.0f} % frames valid; median error [cm] {', '.join(errors)} → {folder}"
    )


def _stage_learning(demo: DemoRun) -> str:
    """The bundled demonstration → CDS → GMM/GMR models of A and B, with their figures."""
    from framework.core.keypoint_tracks import load_tracks
    from learning.figures import draw_axis_profiles, draw_ellipses
    from learning.learn import learn_subject

    folder = demo.output / "learned"
    demonstration = data_dir() / "demo_tracks.npz"
    models, trained, lines = {}, {}, []
    for subject in ("A", "B"):
        path = folder / f"model_{subject}.npz"
        model, report, data = learn_subject(demonstration, subject, path)
        demo.models[subject], models[subject], trained[subject] = path, model, data
        rmse = report.reproduction_rmse_yy
        lines.append(f"{subject}: K={report.fit.n_components}, RMSE K_yy {rmse:.2f} N/m")
    (folder / "figures").mkdir(exist_ok=True)
    draw_ellipses(models, trained, folder / "figures" / "cds_ellipses_yz.png")
    draw_axis_profiles(models, trained, folder / "figures" / "cds_axis_profiles.png")
    source = load_tracks(demonstration).source
    return f"from demo_tracks.npz ({source}): {'; '.join(lines)} → {folder}"


def _stage_e1(demo: DemoRun) -> str:
    from framework.app.runner import run_sweep
    from framework.core.config import load_config

    config = load_config(configs_dir() / "e1_stiffness_z.yaml", SHORT)
    result = run_sweep(config, progress=demo.progress, root=demo.output)
    demo.runs.append(result.path)
    return f"6 runs (K_z × F_z) in {result.path}"


def _stage_e2_constant(demo: DemoRun) -> str:
    from framework.app.runner import run_experiment
    from framework.core.config import load_config

    config = load_config(configs_dir() / "e2_constant_y.yaml", SHORT)
    result = run_experiment(config, progress=demo.progress, root=demo.output)
    demo.runs.append(result.path)
    demo.constant_run = result.path
    return f"{result.path}"


def _stage_e2_learned(demo: DemoRun) -> str:
    """E2b with the models the learning stage wrote; its roles drawn beside E2a's."""
    from framework.app.runner import run_experiment
    from framework.core.config import load_config
    from framework.core.npz_io import read_npz
    from sim.figures import draw_role_comparison

    if not demo.models:
        raise StiffcastError("no learned models (the learning stage failed)")
    models = [f"stiffness.{s}.params.model={p.resolve()}" for s, p in demo.models.items()]
    config = load_config(configs_dir() / "e2_learned_y.yaml", [*SHORT, *models])
    result = run_experiment(config, progress=demo.progress, root=demo.output)
    demo.runs.append(result.path)
    if demo.constant_run is not None:
        logs = {
            "E2a: equal constant K_y": read_npz(demo.constant_run / "log.npz"),
            "E2b: learned CDS K_y": read_npz(result.path / "log.npz"),
        }
        draw_role_comparison(logs, demo.output / ROLE_COMPARISON)
    return f"leaders per stroke {result.metrics['leaders']} → {result.path}"


ROLE_COMPARISON = "e2_roles_constant_vs_learned.png"

#: The demo's stages, in order: (title, stage). A stage returns one line saying what it did.
STAGES: tuple[tuple[str, Callable[[DemoRun], str]], ...] = (
    ("robot model", _stage_robot_model),
    ("experiment configs", _stage_configs),
    ("perception: synthetic recording → 3D keypoints", _stage_perception),
    ("CDS + GMM/GMR learning of subjects A and B", _stage_learning),
    ("E1 stiffness in z (short sweep)", _stage_e1),
    ("E2a constant K_y (short)", _stage_e2_constant),
    ("E2b learned K_y (short)", _stage_e2_learned),
)


def run_demo(output: Path, progress: bool = True) -> int:
    """Run every stage of :data:`STAGES`; print what each did, the summary table and where
    the figures are. Returns 1 when a stage failed (the others still run), else 0."""
    demo = DemoRun(output, progress)
    failed = False
    for title, stage in STAGES:
        try:
            print(f"[ok]   {title}: {stage(demo)}", flush=True)
        except StiffcastError as exc:
            failed = True
            print(f"[FAIL] {title}: {exc}", flush=True)
    if demo.runs:
        _write_summary(demo)
    return 1 if failed else 0


def _write_summary(demo: DemoRun) -> None:
    """The runs' table (printed, and as Markdown in demo_summary.md) and the figure folders."""
    from framework.app.report import collect_rows, table

    output = demo.output
    summary = output / "demo_summary.md"
    text = table(collect_rows(demo.runs), markdown=True)
    write_atomic(summary, lambda f: f.write((text + "\n").encode("utf-8")))
    print()
    print(table(collect_rows(demo.runs)))
    figures = [
        output / "recording-figures",
        output / "learned" / "figures",
        *(p / "figures" for p in demo.runs),
    ]
    if (output / ROLE_COMPARISON).is_file():
        figures.append(output / ROLE_COMPARISON)
    print(f"\nfigures: {', '.join(str(f) for f in figures)} (and figures/ of each sweep run)")
    print(f"summary table: {summary}")
