"""``stiffcast demo``: the bundled pipeline, end to end, with what exists today.

Each stage runs for real — never faked — and a failing stage is reported as such: perception
(a synthetic RGB-D recording → 3D keypoints, against its ground truth) → learning (the bundled
demonstration → CDS → GMM/GMR models of subjects A and B) → the experiments E1, E2a, E2b
(short versions) → figures and a summary table.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from framework.bundled import configs_dir, data_dir
from framework.errors import StiffcastError
from framework.npz_io import write_atomic

#: The demo runs short versions of the experiments: 3 strokes instead of 6.
SHORT = ("task.strokes=3", "duration=10.0")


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

    names = []
    for f in sorted(configs_dir().glob("*.yaml")):
        if not f.name.startswith("_"):  # bases are meant to be extended
            load_config(f)
            names.append(f.name)
    return f"{len(names)} experiment configs valid: {', '.join(names)}"


def run_demo(output: Path, progress: bool = True) -> int:
    """Run every available stage; print what each did and where its output is."""
    from framework.app.report import collect_rows, table
    from framework.app.runner import run_experiment, run_sweep
    from framework.config import load_config

    results: list[Path] = []
    models: dict[str, Path] = {}
    e2a_path: list[Path] = []

    def perceive() -> str:
        import dataclasses

        from perception.figures import draw_tracks
        from perception.pipeline import extract_recording
        from perception.synthetic_recording import RenderSpec, write_synthetic_recording

        base = RenderSpec()
        spec = dataclasses.replace(base, motion=dataclasses.replace(base.motion, duration=4.0))
        folder = output / "recording"
        if folder.exists():
            import shutil

            shutil.rmtree(folder)
        truth = write_synthetic_recording(folder, spec, progress=False)
        tracks, report = extract_recording(folder, progress=False)
        draw_tracks(tracks, output / "recording-figures")
        errs = []
        for name, s in tracks.subjects.items():
            g = truth.subjects[name]
            for kp in ("shoulder", "elbow", "wrist"):
                e = np.linalg.norm(getattr(s, kp)[s.valid] - getattr(g, kp)[s.valid], axis=1)
                errs.append(f"{name} {kp} {100 * np.median(e):.1f}")
        valid = min(q.valid / max(q.frames, 1) for q in report.subjects.values())
        return (
            f"4 s RGB-D recording (20 % depth holes, 2 px keypoint noise) → OpenPose JSON → 3D: "
            f"{100 * valid:.0f} % frames valid; median error [cm] {', '.join(errs)} → {folder}"
        )

    def learn() -> str:
        from framework.keypoint_tracks import load_tracks
        from learning.figures import draw_axis_profiles, draw_ellipses
        from learning.learn import learn_subject

        folder = output / "learned"
        out, trained, lines = {}, {}, []
        for subject in ("A", "B"):
            path = folder / f"model_{subject}.npz"
            model, report, data = learn_subject(data_dir() / "demo_tracks.npz", subject, path)
            models[subject], out[subject], trained[subject] = path, model, data
            lines.append(
                f"{subject}: K={report.fit.n_components}, RMSE K_yy {report.reproduction_rmse_yy:.2f} N/m"
            )
        (folder / "figures").mkdir(exist_ok=True)
        draw_ellipses(out, trained, folder / "figures" / "cds_ellipses_yz.png")
        draw_axis_profiles(out, trained, folder / "figures" / "cds_axis_profiles.png")
        source = load_tracks(data_dir() / "demo_tracks.npz").source
        return f"from demo_tracks.npz ({source}): {'; '.join(lines)} → {folder}"

    def e2_learned() -> str:
        if not models:
            raise StiffcastError("no learned models (the learning stage failed)")
        overrides = [*SHORT] + [
            f"stiffness.{s}.params.model={p.resolve()}" for s, p in models.items()
        ]
        result = run_experiment(
            load_config(configs_dir() / "e2_learned_y.yaml", overrides),
            progress=progress,
            root=output,
        )
        results.append(result.path)
        m = result.metrics
        if e2a_path:
            from framework.npz_io import read_npz
            from sim.figures import draw_role_comparison

            draw_role_comparison(
                {
                    "E2a: equal constant K_y": read_npz(e2a_path[0] / "log.npz"),
                    "E2b: learned CDS K_y": read_npz(result.path / "log.npz"),
                },
                output / "e2_roles_constant_vs_learned.png",
            )
        return f"leaders per stroke {m['leaders']} → {result.path}"

    def e1() -> str:
        result = run_sweep(
            load_config(configs_dir() / "e1_stiffness_z.yaml", SHORT),
            progress=progress,
            root=output,
        )
        results.append(result.path)
        return f"6 runs (K_z × F_z) in {result.path}"

    def e2_constant() -> str:
        result = run_experiment(
            load_config(configs_dir() / "e2_constant_y.yaml", SHORT), progress=progress, root=output
        )
        results.append(result.path)
        e2a_path.append(result.path)
        return f"{result.path}"

    stages = [
        ("robot model", _stage_robot_model),
        ("experiment configs", _stage_configs),
        ("perception: synthetic recording → 3D keypoints", perceive),
        ("CDS + GMM/GMR learning of subjects A and B", learn),
        ("E1 stiffness in z (short sweep)", e1),
        ("E2a constant K_y (short)", e2_constant),
        ("E2b learned K_y (short)", e2_learned),
    ]
    failed = False
    for title, stage in stages:
        try:
            print(f"[ok]   {title}: {stage()}", flush=True)
        except StiffcastError as exc:
            failed = True
            print(f"[FAIL] {title}: {exc}", flush=True)
    if results:
        text = table(collect_rows(results), markdown=True)
        summary = output / "demo_summary.md"
        write_atomic(summary, lambda f: f.write((text + "\n").encode("utf-8")))
        print()
        print(table(collect_rows(results)))
        figures = [
            output / "recording-figures",
            output / "learned" / "figures",
            *(p / "figures" for p in results),
        ]
        if (output / "e2_roles_constant_vs_learned.png").is_file():
            figures.append(output / "e2_roles_constant_vs_learned.png")
        print(f"\nfigures: {', '.join(str(f) for f in figures)} (and figures/ of each sweep run)")
        print(f"summary table: {summary}")
    return 1 if failed else 0
