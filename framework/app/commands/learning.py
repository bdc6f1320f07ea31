"""Learning commands: cds, learn, predict, plot-stiffness."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from framework.app.arguments import (
    non_negative_int,
    output_dir_argument,
    output_file_argument,
    positive_int,
)
from framework.core.errors import StiffcastError


def _cmd_cds(args: argparse.Namespace) -> int:
    from framework.core.keypoint_tracks import load_tracks
    from framework.core.npz_io import write_npz
    from learning.cds import subject_parameters
    from learning.demonstrations import subject_cds

    tracks = load_tracks(args.tracks)
    params = subject_parameters(args.parameters)
    arrays = {
        "subjects": np.array(list(tracks.subjects)),
        "alpha1": np.array(params.alpha1),
        "alpha2": np.array(params.alpha2),
        "acc": np.array(params.acc),
    }
    for name in tracks.subjects:
        series = subject_cds(tracks, name, params, smoothing_window=1)
        if not series.cds.valid.any():
            raise StiffcastError(
                f"{args.tracks}: subject {name} has no frame with a valid CDS "
                f"(degenerate arms: segments shorter than 5 cm?)"
            )
        arrays[f"{name}_t"], arrays[f"{name}_K"] = series.t, series.cds.K
        arrays[f"{name}_valid"] = series.cds.valid
        print(
            f"subject {name}: {len(series.t)} frames, {int(series.cds.valid.sum())} valid, "
            f"mean K diag {np.round(np.diagonal(series.cds.K[series.cds.valid].mean(0)), 1).tolist()} N/m"
        )
    write_npz(args.output, arrays)
    print(f"CDS written to {args.output}")
    return 0


def _cmd_learn(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from learning.cds import subject_parameters
    from learning.demonstrations import INPUT_SETS
    from learning.learn import DEGENERATE_INPUT_FRACTION, learn_subject

    components = args.components if args.components is not None else range(2, 11)
    counts = [components] if isinstance(components, int) else list(components)
    with tqdm(
        total=len(counts), desc=f"EM subject {args.subject}", unit="K", disable=args.quiet
    ) as bar:
        model, report, _ = learn_subject(
            args.tracks,
            args.subject,
            args.output,
            subject_parameters(args.parameters),
            args.representation,
            components,
            seed=args.seed,
            progress=lambda _msg: bar.update(1),
            inputs=None if args.inputs == "auto" else INPUT_SETS[args.inputs],
        )
    if report.inputs_note:
        print(report.inputs_note)
    bic = ", ".join(f"K={k}: {v:.0f}" for k, v in report.fit.bic.items())
    print(
        f"subject {args.subject}: {report.strokes} strokes, {report.samples} samples, "
        f"representation {model.representation}"
    )
    print(f"components K = {report.fit.n_components} (BIC {bic})")
    print(
        f"log-likelihood {report.fit.log_likelihood:.3f} per sample, converged {report.fit.converged}"
    )
    print(
        f"reproduction RMSE on the demonstrations: {report.reproduction_rmse:.2f} N/m "
        f"(K_yy: {report.reproduction_rmse_yy:.2f} N/m)"
    )
    spreads = ", ".join(
        f"{s.name} {100 * s.span:.1f} cm [{s.low:.3f}, {s.high:.3f}] m" for s in report.spreads
    )
    print(f"inputs (2nd–98th percentile): {spreads}")
    widest = max(report.spreads, key=lambda s: s.span)
    for s in report.degenerate_inputs():
        print(
            f"warning: input {s.name} spans only {100 * s.span:.1f} cm, less than "
            f"{100 * DEGENERATE_INPUT_FRACTION:.0f} % of {widest.name} ({100 * widest.span:.1f} cm): "
            f"the model barely depends on it; consider --inputs y",
            file=sys.stderr,
        )
    print(f"model written to {args.output}")
    return 0


def _cmd_predict(args: argparse.Namespace) -> int:
    from framework.core.npz_io import read_npy, write_npy
    from learning.model_file import load_model
    from learning.spd import decode

    model = load_model(args.model)
    queries = _queries(read_npy(args.queries), args.queries, len(model.inputs))
    K = decode(model.gmr().predict(queries, far_field=args.far_field), model.representation)
    if not np.all(np.isfinite(K)):
        raise StiffcastError(
            f"{args.queries}: the model gives non-finite stiffness at "
            f"{int(np.sum(~np.isfinite(K).all(axis=(1, 2))))} queries (too far "
            f"from the data for --far-field extrapolate?)"
        )
    write_npy(args.output, K)
    print(f"{len(K)} stiffness matrices (N×3×3, N/m) written to {args.output}")
    return 0


#: Queries beyond this [m] from the origin are not wrist positions of a person.
MAX_QUERY = 1e3


def _queries(array: np.ndarray, path, n_inputs: int) -> np.ndarray:
    """The (N, I) real, finite query array of ``predict``, or an error naming the file."""
    if not isinstance(array, np.ndarray):
        raise StiffcastError(f"{path}: expected one .npy array of queries, got an .npz archive")
    if array.dtype.kind not in "iuf":
        raise StiffcastError(f"{path}: queries must be real numbers, got dtype {array.dtype}")
    if array.ndim != 2 or array.shape[1] != n_inputs or len(array) == 0:
        raise StiffcastError(
            f"{path}: queries must be N×{n_inputs} (the model's inputs), got shape {array.shape}"
        )
    if not np.all(np.isfinite(array)):
        raise StiffcastError(f"{path}: queries hold NaN or infinite values")
    if np.abs(array).max() > MAX_QUERY:
        raise StiffcastError(f"{path}: queries beyond ±{MAX_QUERY:g} m are not wrist positions")
    return array.astype(float)


def _cmd_plot_stiffness(args: argparse.Namespace) -> int:
    from framework.core.keypoint_tracks import load_tracks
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
    paths = [
        draw_ellipses(models, data, out / "cds_ellipses_yz.png"),
        draw_axis_profiles(models, data, out / "cds_axis_profiles.png"),
    ]
    print("figures: " + ", ".join(str(p) for p in paths))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("cds", help="CDS stiffness of every subject of a keypoint-tracks file")
    p.add_argument("tracks", help="keypoint tracks (.npz)")
    p.add_argument(
        "-o",
        "--output",
        type=output_file_argument,
        required=True,
        help="output .npz (S_t, S_K, S_valid, parameters)",
    )
    p.add_argument("--parameters", default="paper-default", help="named CDS parameter set")
    p.set_defaults(func=_cmd_cds)

    p = sub.add_parser("learn", help="fit the GMM/GMR stiffness model of one subject")
    p.add_argument("tracks", help="keypoint tracks (.npz)")
    p.add_argument("--subject", required=True)
    p.add_argument(
        "-o", "--output", type=output_file_argument, required=True, help="model file (.npz)"
    )
    p.add_argument("--representation", choices=["cholesky", "spd"], default="cholesky")
    p.add_argument(
        "--components",
        type=positive_int,
        default=None,
        help="fix K ≥ 1 (default: the lowest BIC over 2..10)",
    )
    p.add_argument(
        "--inputs",
        choices=["auto", "y,z", "y"],
        default="auto",
        help="wrist coordinates the model takes as input (default auto: y,z as the "
        "paper, y alone where the demonstration's z hardly varies; says which)",
    )
    p.add_argument("--parameters", default="paper-default", help="named CDS parameter set")
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_learn)

    p = sub.add_parser("predict", help="GMR reproduction of the human CDS at wrist (y, z) queries")
    p.add_argument("model", help="model file (.npz)")
    p.add_argument("queries", help="N×2 wrist (y, z) [m] (.npy)")
    p.add_argument(
        "-o",
        "--output",
        type=output_file_argument,
        required=True,
        help="N×3×3 stiffness [N/m] (.npy)",
    )
    p.add_argument("--far-field", choices=["extrapolate", "prior"], default="extrapolate")
    p.set_defaults(func=_cmd_predict)

    p = sub.add_parser("plot-stiffness", help="CDS ellipses and K_xx/K_yy/K_zz profiles")
    p.add_argument("models", nargs="+", help="model files (one per subject)")
    p.add_argument("--tracks", required=True, help="the keypoint tracks they were learned from")
    p.add_argument(
        "-o", "--output", type=output_dir_argument, default="figures", help="output folder"
    )
    p.set_defaults(func=_cmd_plot_stiffness)
