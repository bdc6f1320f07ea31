"""The ``stiffcast`` command line.

Every command returns an exit code: 0 success, 1 a stiffcast error (the message says what),
2 an invalid config or invalid arguments. Errors are printed without a traceback; set
``STIFFCAST_DEBUG=1`` to see one.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from framework.errors import StiffcastError

Command = Callable[[argparse.Namespace], int]


def _cmd_validate(args: argparse.Namespace) -> int:
    from framework.config import expand_sweep, load_config

    loaded = load_config(args.file, args.set)
    n = len(expand_sweep(loaded)) if loaded.config.sweep else 0
    sweep = f", sweep of {n} runs" if n else ""
    print(
        f"{args.file}: valid (schema v{loaded.config.schema_version}, "
        f"experiment {loaded.config.name!r}{sweep})"
    )
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from framework.config import load_config
    from framework.report import table
    from framework.runner import run_experiment

    loaded = load_config(args.file, args.set)
    result = run_experiment(loaded, progress=not args.quiet, root=args.root)
    print(table([(result.path.name, result.metrics)]))
    print(f"run written to {result.path}")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from framework.config import load_config
    from framework.report import collect_rows, table
    from framework.runner import run_sweep

    loaded = load_config(args.file, args.set)
    result = run_sweep(loaded, progress=not args.quiet, root=args.root)
    print(table(collect_rows([result.path])))
    print(f"sweep written to {result.path} (summary.json)")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from framework.report import collect_rows, table

    rows = collect_rows([Path(p) for p in args.runs])
    print(table(rows))
    if args.markdown:
        Path(args.markdown).write_text(table(rows, markdown=True) + "\n", encoding="utf-8")
        print(f"markdown table written to {args.markdown}")
    return 0


def _cmd_list(args: argparse.Namespace) -> int:
    from framework.registry import REGISTRIES

    for group, registry in REGISTRIES.items():
        print(f"{group} (entry-point group {registry.group}):")
        for info in registry.infos():
            print(f"  {info.name:<16} {info.origin}")
    return 0


def _cmd_stability(args: argparse.Namespace) -> int:
    from framework.config import load_config
    from framework.stability_check import format_rows, stability_along_stroke

    rows, info = stability_along_stroke(load_config(args.file, args.set), samples=args.samples)
    print(format_rows(rows, info))
    return 0 if all(r.report.stable for r in rows) else 1


def _cmd_cds(args: argparse.Namespace) -> int:
    from framework.keypoint_tracks import load_tracks
    from framework.npz_io import write_npz
    from learning.cds import subject_parameters
    from learning.demonstrations import subject_cds

    tracks = load_tracks(args.tracks)
    params = subject_parameters(args.parameters)
    arrays = {"subjects": np.array(list(tracks.subjects)), "alpha1": np.array(params.alpha1),
              "alpha2": np.array(params.alpha2), "acc": np.array(params.acc)}  # fmt: skip
    for name in tracks.subjects:
        series = subject_cds(tracks, name, params, smoothing_window=1)
        arrays[f"{name}_t"], arrays[f"{name}_K"] = series.t, series.cds.K
        arrays[f"{name}_valid"] = series.cds.valid
        print(f"subject {name}: {len(series.t)} frames, {int(series.cds.valid.sum())} valid, "
              f"mean K diag {np.round(np.diagonal(series.cds.K[series.cds.valid].mean(0)), 1).tolist()} N/m")  # fmt: skip
    write_npz(args.output, arrays)
    print(f"CDS written to {args.output}")
    return 0


def _cmd_learn(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from learning.cds import subject_parameters
    from learning.learn import learn_subject

    components = args.components if args.components else range(2, 11)
    counts = [components] if isinstance(components, int) else list(components)
    with tqdm(
        total=len(counts), desc=f"EM subject {args.subject}", unit="K", disable=args.quiet
    ) as bar:
        model, report, _ = learn_subject(
            args.tracks, args.subject, args.output, subject_parameters(args.parameters),
            args.representation, components, seed=args.seed, progress=lambda _msg: bar.update(1),
        )  # fmt: skip
    bic = ", ".join(f"K={k}: {v:.0f}" for k, v in report.fit.bic.items())
    print(f"subject {args.subject}: {report.strokes} strokes, {report.samples} samples, "
          f"representation {model.representation}")  # fmt: skip
    print(f"components K = {report.fit.n_components} (BIC {bic})")
    print(
        f"log-likelihood {report.fit.log_likelihood:.3f} per sample, converged {report.fit.converged}"
    )
    print(f"reproduction RMSE on the demonstrations: {report.reproduction_rmse:.2f} N/m "
          f"(K_yy: {report.reproduction_rmse_yy:.2f} N/m)")  # fmt: skip
    print(f"model written to {args.output}")
    return 0


def _cmd_predict(args: argparse.Namespace) -> int:
    from framework.npz_io import read_npy, write_npy
    from learning.model_file import load_model
    from learning.spd import decode

    model = load_model(args.model)
    queries = read_npy(args.queries)
    K = decode(model.gmr().predict(queries, far_field=args.far_field), model.representation)
    write_npy(args.output, K)
    print(f"{len(K)} stiffness matrices (N×3×3, N/m) written to {args.output}")
    return 0


def _cmd_plot_stiffness(args: argparse.Namespace) -> int:
    from framework.keypoint_tracks import load_tracks
    from learning.cds import CDSParameters
    from learning.demonstrations import training_set
    from learning.figures import draw_axis_profiles, draw_ellipses
    from learning.model_file import load_model

    models = {}
    for path in args.models:
        m = load_model(path)
        models[m.subject] = m
    tracks = load_tracks(args.tracks)
    data = {}
    for name, m in models.items():
        params = CDSParameters(alpha1=m.alpha1, alpha2=m.alpha2, acc=m.acc)
        data[name], _ = training_set(tracks, name, params, m.representation)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    paths = [draw_ellipses(models, data, out / "cds_ellipses_yz.png"),
             draw_axis_profiles(models, data, out / "cds_axis_profiles.png")]  # fmt: skip
    print("figures: " + ", ".join(str(p) for p in paths))
    return 0


def _cmd_synth_demo(args: argparse.Namespace) -> int:
    import dataclasses

    from perception.synthetic_recording import RenderSpec, write_synthetic_recording

    base = RenderSpec()
    spec = dataclasses.replace(
        base, seed=args.seed, hole_fraction=args.holes, keypoint_noise_px=args.noise_px,
        motion=dataclasses.replace(base.motion, duration=args.duration, seed=args.seed),
    )  # fmt: skip
    tracks = write_synthetic_recording(args.output, spec, progress=not args.quiet)
    print(f"synthetic recording of subjects {', '.join(tracks.subjects)} "
          f"({len(tracks.subjects['A'].t)} frames) written to {args.output}, "
          f"ground truth in {Path(args.output) / 'ground_truth.npz'}")  # fmt: skip
    return 0


def _cmd_extract(args: argparse.Namespace) -> int:
    from framework.keypoint_tracks import save_tracks
    from perception.pipeline import extract_recording

    tracks, report = extract_recording(
        args.recording, args.backend, progress=not args.quiet, subjects=args.subjects,
        camera_pose=args.camera_pose, topics=tuple(args.topics) if args.topics else None,
        video=args.video,
    )  # fmt: skip
    save_tracks(tracks, args.output)
    print(report.summary())
    print(f"keypoint tracks written to {args.output}")
    return 0


def _cmd_detect(args: argparse.Namespace) -> int:
    import json

    import cv2

    from perception.errors import PerceptionError
    from perception.openpose import BODY25_ARM
    from perception.pose_backends import MediaPipeBackend

    backend = MediaPipeBackend(MediaPipeBackend.Params(static_image_mode=True))
    try:
        for path in args.images:
            image = cv2.imread(path, cv2.IMREAD_COLOR)
            if image is None:
                raise PerceptionError(f"{path}: not a readable image")
            arms = backend.detect_image(cv2.cvtColor(image, cv2.COLOR_BGR2RGB), name=path)
            people = []
            if arms is not None:
                flat = np.zeros(75)
                for side, rows in arms.items():
                    for row, idx in zip(rows, BODY25_ARM[side].values(), strict=True):
                        flat[3 * idx : 3 * idx + 3] = row
                people.append({"person_id": [-1], "pose_keypoints_2d": flat.round(2).tolist()})
            print(json.dumps({"image": path, "version": 1.3, "people": people}))
    finally:
        backend.close()
    return 0


def _cmd_plot_tracks(args: argparse.Namespace) -> int:
    from framework.keypoint_tracks import load_tracks
    from perception.figures import draw_tracks

    paths = draw_tracks(load_tracks(args.tracks), Path(args.output))
    print("figures: " + ", ".join(str(p) for p in paths))
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from framework.demo import run_demo

    return run_demo(Path(args.output), progress=not args.quiet)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stiffcast",
        description="Learn variable stiffness from videos of people; prove it on two Pandas.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def experiment_parser(name: str, help_: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_, description=help_)
        p.add_argument("file", help="experiment YAML file")
        p.add_argument(
            "--set",
            action="append",
            default=[],
            metavar="KEY.PATH=VALUE",
            help="override one config value (YAML syntax); repeatable",
        )
        return p

    p = experiment_parser("validate", "check an experiment file without running it")
    p.set_defaults(func=_cmd_validate)
    for name, func, help_ in (
        ("run", _cmd_run, "run one experiment"),
        ("sweep", _cmd_sweep, "run every point of a config's sweep block"),
    ):
        p = experiment_parser(name, help_)
        p.add_argument(
            "--root",
            type=Path,
            default=None,
            help="run store folder (default: the config's outputs.root)",
        )
        p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
        p.set_defaults(func=func)

    p = experiment_parser("stability", "closed-loop poles of the sawing axis along one stroke")
    p.add_argument("--samples", type=int, default=11, help="positions along the stroke")
    p.set_defaults(func=_cmd_stability)

    p = sub.add_parser("cds", help="CDS stiffness of every subject of a keypoint-tracks file")
    p.add_argument("tracks", help="keypoint tracks (.npz)")
    p.add_argument(
        "-o", "--output", required=True, help="output .npz (S_t, S_K, S_valid, parameters)"
    )
    p.add_argument("--parameters", default="paper-default", help="named CDS parameter set")
    p.set_defaults(func=_cmd_cds)

    p = sub.add_parser("learn", help="fit the GMM/GMR stiffness model of one subject")
    p.add_argument("tracks", help="keypoint tracks (.npz)")
    p.add_argument("--subject", required=True)
    p.add_argument("-o", "--output", required=True, help="model file (.npz)")
    p.add_argument("--representation", choices=["cholesky", "spd"], default="cholesky")
    p.add_argument("--components", type=int, default=None, help="fix K (default: BIC over 2..10)")
    p.add_argument("--parameters", default="paper-default", help="named CDS parameter set")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_learn)

    p = sub.add_parser("predict", help="GMR reproduction of the human CDS at wrist (y, z) queries")
    p.add_argument("model", help="model file (.npz)")
    p.add_argument("queries", help="N×2 wrist (y, z) [m] (.npy)")
    p.add_argument("-o", "--output", required=True, help="N×3×3 stiffness [N/m] (.npy)")
    p.add_argument("--far-field", choices=["extrapolate", "prior"], default="extrapolate")
    p.set_defaults(func=_cmd_predict)

    p = sub.add_parser("plot-stiffness", help="CDS ellipses and K_xx/K_yy/K_zz profiles")
    p.add_argument("models", nargs="+", help="model files (one per subject)")
    p.add_argument("--tracks", required=True, help="the keypoint tracks they were learned from")
    p.add_argument("-o", "--output", default="figures", help="output folder")
    p.set_defaults(func=_cmd_plot_stiffness)

    p = sub.add_parser(
        "synth-demo", help="synthetic two-person sawing RGB-D recording with ground truth"
    )
    p.add_argument("-o", "--output", required=True, help="new recording folder")
    p.add_argument("--duration", type=float, default=20.0, help="[s]")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--holes", type=float, default=0.2, help="fraction of depth pixels without depth"
    )
    p.add_argument("--noise-px", type=float, default=2.0, help="OpenPose keypoint noise [px]")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_synth_demo)

    p = sub.add_parser("extract", help="recording folder → 3D arm keypoint tracks")
    p.add_argument("recording", help="recording folder")
    p.add_argument("-o", "--output", required=True, help="keypoint tracks (.npz)")
    p.add_argument("--backend", default="openpose", help="2D pose backend (openpose, mediapipe, …)")
    p.add_argument("--subjects", help="subjects.yaml (default: the recording's own)")
    p.add_argument("--camera-pose", help="camera_pose.yaml (default: the recording's own)")
    p.add_argument(
        "--video", help="colour frames from this video instead of color/ (depth folder + video)"
    )
    p.add_argument("--topics", nargs=3, metavar=("COLOR", "DEPTH", "INFO"),
                   help="bag topics: colour Image, aligned depth Image, CameraInfo")  # fmt: skip
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_extract)

    p = sub.add_parser(
        "detect", help="2D arm keypoints of images (MediaPipe) as OpenPose-style JSON"
    )
    p.add_argument("images", nargs="+")
    p.add_argument("--backend", choices=["mediapipe"], default="mediapipe")
    p.set_defaults(func=_cmd_detect)

    p = sub.add_parser("plot-tracks", help="raw x/y/z of shoulder, elbow, wrist per subject")
    p.add_argument("tracks", help="keypoint tracks (.npz)")
    p.add_argument("-o", "--output", default="figures", help="output folder")
    p.set_defaults(func=_cmd_plot_tracks)

    p = sub.add_parser("report", help="print a metrics table of runs or sweeps")
    p.add_argument("runs", nargs="+", help="run or sweep folders")
    p.add_argument("--markdown", metavar="FILE", help="also write the table as markdown")
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser("list", help="list registered things")
    p.add_argument("what", choices=["plugins"])
    p.set_defaults(func=_cmd_list)

    p = sub.add_parser("demo", help="the end-to-end demonstration that `make demo` runs")
    p.add_argument("-o", "--output", default="runs/demo", help="output folder (default runs/demo)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except StiffcastError as exc:
        if os.environ.get("STIFFCAST_DEBUG"):
            raise
        print(f"stiffcast: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("stiffcast: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
