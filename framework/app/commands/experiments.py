"""Experiment commands: validate, run, sweep, stability, report, list, demo."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from framework.app.arguments import (
    check_output_dir,
    output_dir_argument,
    output_file_argument,
    positive_float,
    positive_int,
)


def _checked(args: argparse.Namespace):
    """The command's config, loaded and through :func:`~framework.app.preflight.preflight`
    (its warnings printed); (loaded, preflight)."""
    from framework.app.preflight import preflight
    from framework.core.config import load_config

    loaded = load_config(args.file, args.set)
    if getattr(args, "root", None) is None:  # --root was checked by argparse
        check_output_dir(loaded.config.outputs.root, "outputs.root")
    checks = preflight(loaded)
    for line in checks.warnings:
        print(f"warning: {line}", file=sys.stderr)
    return loaded, checks


def _simulated(loaded, command: str) -> None:
    """Sweeps and campaigns run many episodes at once: in simulation only."""
    from framework.core.errors import StiffcastError

    if loaded.config.backend.kind == "franka":
        raise StiffcastError(
            f"backend.kind franka: real robots run one episode at a time (stiffcast run), "
            f"not a {command}"
        )


def _cmd_campaign(args: argparse.Namespace) -> int:
    from framework.app.campaign import run_campaign
    from framework.app.executor import make_executor

    loaded, _ = _checked(args)
    _simulated(loaded, "campaign")
    executor = make_executor(args.executor, args.workers, args.address)
    result = run_campaign(loaded, progress=not args.quiet, root=args.root, executor=executor)
    print(result.report)
    print(f"campaign written to {result.path} (summary.json, campaign.md)")
    if result.crashes:
        print(
            f"stiffcast: error: {result.crashes} of {result.episodes} episodes crashed "
            f"(see campaign.md)",
            file=sys.stderr,
        )
        return 3
    if result.faults:
        print(
            f"stiffcast: {result.faults} of {result.episodes} episodes ended in a fault "
            f"(see campaign.md)",
            file=sys.stderr,
        )
        return 1
    return 0


def _cmd_validate(args: argparse.Namespace) -> int:
    loaded, checks = _checked(args)
    sweep = f", sweep of {checks.sweep_points} runs" if checks.sweep_points else ""
    if checks.campaign_episodes:
        sweep += f", campaign of {checks.campaign_episodes} episodes"
    print(
        f"{args.file}: valid (schema v{loaded.config.schema_version}, "
        f"experiment {loaded.config.name!r}{sweep})"
    )
    return 0


def _cmd_transfer_check(args: argparse.Namespace) -> int:
    from framework.app.transfer_check import draw, stiffness_along_plan, summary_lines, warnings
    from framework.core.config import load_config

    loaded = load_config(args.file, args.set)
    profiles = stiffness_along_plan(loaded)
    for line in summary_lines(profiles):
        print(line)
    for line in warnings(profiles):
        print(f"warning: {line}", file=sys.stderr)
    figure = draw(profiles, Path(args.output) / "transfer_check.png", loaded.config.name)
    print(f"figure: {figure}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from framework.app.report import table
    from framework.app.runner import run_experiment
    from framework.core.errors import StiffcastError

    if args.backend is not None:
        args.set = [*args.set, f"backend.kind={args.backend}"]
    if _on_robots(args):  # one episode: the blocks of many simulated ones do not apply
        args.set = [*args.set, "sweep=null", "campaign=null"]
    loaded, _ = _checked(args)
    if loaded.config.backend.kind == "franka":
        refused = _prepare_robots(args, loaded)
        if refused is not None:
            return refused
    elif args.dry_run:
        raise StiffcastError("--dry-run prepares a run on real robots: add --backend franka")
    result = run_experiment(loaded, progress=not args.quiet, root=args.root)
    print(table([(result.path.name, result.metrics)]))
    print(f"run written to {result.path}")
    if args.video:
        from sim.replay_video import render_replay

        video = result.path / "figures" / "replay.mp4"
        render_replay(result.path, video, progress=not args.quiet)
        print(f"video: {video}")
    if result.metrics.get("fault") is not None:
        kind = result.metrics.get("fault_kind")
        print(
            f"stiffcast: error: the episode ended in a fault ({kind}): {result.metrics['fault']}",
            file=sys.stderr,
        )
        return 1
    return 0


def _on_robots(args: argparse.Namespace) -> bool:
    """The run's config asks for real robots (read without the blocks run ignores)."""
    from framework.core.config import load_config

    probe = load_config(args.file, [*args.set, "sweep=null", "campaign=null"])
    return probe.config.backend.kind == "franka"


def _prepare_robots(args: argparse.Namespace, loaded) -> int | None:
    """Before two real arms move: the plan and the limits in force, the stability check, the
    kernels compiled in simulation (a first tick must not wait for the compiler), then the
    user's confirmation. An exit code when the run must not start (or a dry run is done)."""
    from framework.app.robot_plan import robot_plan
    from framework.app.stability_check import format_rows, stability_along_stroke
    from framework.core.config import load_config
    from framework.core.errors import StiffcastError
    from sim.episode import warm_up

    plan = robot_plan(loaded)
    print("\n".join(plan.lines))
    for line in plan.warnings:
        print(f"warning: {line}", file=sys.stderr)
    rows, info = stability_along_stroke(loaded)
    print(format_rows(rows, info))
    stable = all(row.report.stable for row in rows)
    warm_up(load_config(args.file, [*args.set, "backend.kind=pybullet"]))
    if args.dry_run:
        verdict = "stable" if stable else "NOT stable: a run would be refused"
        print(f"dry run: nothing was connected; the sawing axis is {verdict}")
        return 0 if stable else 1
    if not stable:
        print(
            "stiffcast: error: the stability check fails: the robots are not started",
            file=sys.stderr,
        )
        return 1
    robots = loaded.config.backend.robots
    if robots is None:
        raise StiffcastError("backend.robots: name each arm's address (backend.robots.A.ip, …)")
    if args.yes:
        return None
    if not sys.stdin.isatty():
        raise StiffcastError(
            "refusing to move real robots without a confirmation: run it in a terminal, "
            "or pass --yes"
        )
    answer = input(f"move robot A ({robots.A.ip}) and robot B ({robots.B.ip}) now? [yes/no] ")
    if answer.strip().lower() != "yes":
        print("not started", file=sys.stderr)
        return 1
    return None


def _cmd_sweep(args: argparse.Namespace) -> int:
    from framework.app.executor import make_executor
    from framework.app.report import collect_rows, table
    from framework.app.runner import run_sweep

    loaded, _ = _checked(args)
    _simulated(loaded, "sweep")
    executor = make_executor(args.executor, args.workers, args.address)
    resume = Path(args.resume) if args.resume is not None else None
    result = run_sweep(
        loaded, progress=not args.quiet, root=args.root, executor=executor, resume=resume
    )
    print(table(collect_rows([result.path])))
    print(f"sweep written to {result.path} (summary.json)")
    failed, runs = result.metrics["failed"], result.metrics["runs"]
    if failed:
        print(
            f"stiffcast: error: {len(failed)} of {len(runs)} sweep points crashed "
            f"(points {failed}; see summary.json)",
            file=sys.stderr,
        )
        return 3
    faulted = [i for i, e in enumerate(runs) if (e.get("metrics") or {}).get("fault") is not None]
    if faulted:
        print(
            f"stiffcast: {len(faulted)} of {len(runs)} sweep points ended in a fault "
            f"(points {faulted}; see summary.json)",
            file=sys.stderr,
        )
        return 1
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    from sim.replay_video import ReplayCamera, ReplaySettings, render_replay

    def given(**values):  # the options given; the rest keep sim.replay_video's defaults
        return {key: value for key, value in values.items() if value is not None}

    width, height = args.size
    camera = ReplayCamera(
        width=width,
        height=height,
        **given(
            distance=args.camera_distance, yaw_deg=args.camera_yaw, pitch_deg=args.camera_pitch
        ),
    )
    settings = ReplaySettings(**given(fps=args.fps, speed=args.speed))
    frames = render_replay(Path(args.run), Path(args.output), camera, settings, not args.quiet)
    print(f"{frames} frames written to {args.output}")
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    from framework.app.timeline import write_timeline
    from framework.core.errors import StiffcastError

    if args.output is None and not args.spawn:
        raise StiffcastError("view: give -o out.rrd, --spawn, or both")
    tracks = Path(args.tracks) if args.tracks is not None else None
    output = Path(args.output) if args.output is not None else None
    pose = Path(args.camera_pose) if args.camera_pose is not None else None
    steps = write_timeline(Path(args.source), output, tracks, args.spawn, args.stride, pose)
    print(f"{steps} time steps logged" + (f" to {output}" if output is not None else ""))
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from framework.app.report import collect_rows, table

    rows = collect_rows([Path(p) for p in args.runs])
    print(table(rows))
    if args.markdown:
        from framework.core.npz_io import write_atomic

        text = table(rows, markdown=True) + "\n"
        write_atomic(args.markdown, lambda f: f.write(text.encode("utf-8")))
        print(f"markdown table written to {args.markdown}")
    if args.roles:
        from framework.app.report import draw_roles

        print(
            f"role figure written to {draw_roles([Path(p) for p in args.runs], Path(args.roles))}"
        )
    return 0


def _cmd_list(args: argparse.Namespace) -> int:
    from framework.core.registry import REGISTRIES

    for group, registry in REGISTRIES.items():
        print(f"{group} (entry-point group {registry.group}):")
        for info in registry.infos():
            print(f"  {info.name:<16} {info.origin}")
    return 0


def _cmd_stability(args: argparse.Namespace) -> int:
    from framework.app.stability_check import format_rows, stability_along_stroke
    from framework.core.config import load_config

    rows, info = stability_along_stroke(load_config(args.file, args.set), samples=args.samples)
    print(format_rows(rows, info))
    return 0 if all(r.report.stable for r in rows) else 1


def _experiment(text: str):
    from framework.bundled import experiment_path

    return experiment_path(text)


def _cmd_configs(args: argparse.Namespace) -> int:
    import yaml

    from framework.bundled import bundled_configs, copy_bundled

    if args.copy is not None:
        written = copy_bundled(Path(args.copy))
        print(
            f"{len(written)} files copied into {args.copy} (configs/ and data/; existing "
            f"files kept)"
        )
        return 0
    for name, path in bundled_configs().items():
        if name.startswith("_"):
            continue
        data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
        print(f"{name:<26} {data.get('description', '')}")
    print("run one by name: stiffcast run NAME; copy them to edit: stiffcast configs --copy DIR")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from framework.app.demo import run_demo

    return run_demo(Path(args.output), progress=not args.quiet)


def register(sub: argparse._SubParsersAction) -> None:
    _register_runners(sub)
    _register_analyses(sub)
    _register_reports(sub)
    _register_replay(sub)
    _register_view(sub)


def _experiment_parser(
    sub: argparse._SubParsersAction, name: str, help_: str
) -> argparse.ArgumentParser:
    """A command taking an experiment file (or a bundled experiment's name) and ``--set``."""
    p = sub.add_parser(name, help=help_, description=help_)
    p.add_argument(
        "file",
        type=_experiment,
        help="experiment YAML file, or the name of a "
        "bundled experiment (`stiffcast configs` lists them)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY.PATH=VALUE",
        help="override one config value (YAML syntax); repeatable",
    )
    return p


def _register_runners(sub: argparse._SubParsersAction) -> None:
    """validate, run, sweep, campaign."""
    p = _experiment_parser(sub, "validate", "check an experiment file without running it")
    p.set_defaults(func=_cmd_validate)
    for name, func, help_ in (
        ("run", _cmd_run, "run one experiment"),
        ("sweep", _cmd_sweep, "run every point of a config's sweep block"),
        ("campaign", _cmd_campaign, "run a randomised campaign of episodes (campaign: block)"),
    ):
        p = _experiment_parser(sub, name, help_)
        p.add_argument(
            "--root",
            type=output_dir_argument,
            default=None,
            help="run store folder (default: the config's outputs.root)",
        )
        p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
        if name == "run":
            _robot_arguments(p)
            p.add_argument(
                "--video",
                action="store_true",
                help="also render the episode to figures/replay.mp4 (stiffcast replay)",
            )
        else:
            p.add_argument(
                "--workers",
                type=positive_int,
                default=None,
                help="parallel runs (default: the number of cores; 1 = serial)",
            )
            p.add_argument(
                "--executor",
                choices=["pool", "ray"],
                default="pool",
                help="a local process pool (default) or Ray tasks",
            )
            p.add_argument(
                "--address", default=None, help="an existing Ray cluster (with --executor ray)"
            )
        if name == "sweep":
            p.add_argument(
                "--resume",
                default=None,
                metavar="DIR",
                help="complete an interrupted sweep folder: only missing points run",
            )
        p.set_defaults(func=func)


def _robot_arguments(p: argparse.ArgumentParser) -> None:
    """``run``'s options for real robots (``backend.kind: franka``)."""
    p.add_argument(
        "--backend",
        choices=["pybullet", "franka"],
        default=None,
        help="what to run on (default: the config's backend.kind)",
    )
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="with --backend franka: everything but connecting (the plan, the limits "
        "in force, the stability check, the kernels compiled)",
    )
    p.add_argument(
        "--yes", action="store_true", help="move real robots without asking for confirmation"
    )


def _register_analyses(sub: argparse._SubParsersAction) -> None:
    """stability, transfer-check: what a config predicts, before any simulation."""
    p = _experiment_parser(
        sub, "stability", "closed-loop poles of the sawing axis along one stroke"
    )
    p.add_argument("--samples", type=positive_int, default=11, help="positions along the stroke")
    p.set_defaults(func=_cmd_stability)

    p = _experiment_parser(
        sub,
        "transfer-check",
        "each robot's stiffness along its planned path, before any simulation",
    )
    p.add_argument(
        "-o",
        "--output",
        type=output_dir_argument,
        default=".",
        help="folder of transfer_check.png (default .)",
    )
    p.set_defaults(func=_cmd_transfer_check)


def _register_replay(sub: argparse._SubParsersAction) -> None:
    """replay: an episode rendered from its log."""
    p = sub.add_parser(
        "replay",
        help="render a run's episode to a video from its log",
        description="render a run's episode to a video from its log (no re-simulation)",
    )
    p.add_argument("run", type=_existing_folder, help="a run folder of stiffcast run")
    p.add_argument("-o", "--output", required=True, type=output_file_argument, help="video (.mp4)")
    p.add_argument("--fps", type=positive_float, help="frames per second (default 30)")
    p.add_argument("--speed", type=positive_float, help="playback speed (default 1, real time)")
    p.add_argument("--size", type=_size, default=(640, 480), metavar="WxH", help="frame size")
    p.add_argument("--camera-distance", type=positive_float, help="[m] from the wood (2.5)")
    p.add_argument("--camera-yaw", type=float, help="[deg] about W's z (80: from the side)")
    p.add_argument("--camera-pitch", type=float, help="[deg] (−18: from above)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_replay)


def _register_view(sub: argparse._SubParsersAction) -> None:
    """view: a recording or a run on a Rerun timeline."""
    p = sub.add_parser(
        "view",
        help="a recording or a run as a 3D timeline (Rerun)",
        description="log a recording (a folder or an Azure Kinect .mkv: its depth, with --tracks "
        "the subjects' joints and CDS) or a run folder (robots, targets, forces, stiffness, "
        "saw, leader) to a Rerun timeline; pip install 'stiffcast[view]'",
    )
    p.add_argument(
        "source",
        type=_existing_folder_or_mkv,
        help="a run folder, a recording folder or an Azure Kinect recording (.mkv)",
    )
    p.add_argument("-o", "--output", type=output_file_argument, help="Rerun file (.rrd)")
    p.add_argument("--tracks", help="a tracks file of the recording (stiffcast extract)")
    p.add_argument(
        "--camera-pose", help="camera_pose.yaml of a recording (default: the recording's own)"
    )
    p.add_argument("--spawn", action="store_true", help="also open a Rerun viewer")
    p.add_argument(
        "--stride", type=positive_int, default=4, help="every Nth depth pixel in the cloud"
    )
    p.set_defaults(func=_cmd_view)


def _existing_folder_or_mkv(text: str) -> str:
    from perception.pipeline import is_azure_kinect

    if is_azure_kinect(Path(text)) and Path(text).is_file():
        return text
    return _existing_folder(text)


def _existing_folder(text: str) -> str:
    if not Path(text).is_dir():
        raise argparse.ArgumentTypeError(f"{text}: not a folder")
    return text


def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: not WxH (e.g. 640x480)") from None
    if not (16 <= width <= 3840 and 16 <= height <= 2160 and width % 2 == 0 and height % 2 == 0):
        raise argparse.ArgumentTypeError(f"{text}: even sizes from 16x16 to 3840x2160")
    return width, height


def _register_reports(sub: argparse._SubParsersAction) -> None:
    """report, list, configs, demo."""
    p = sub.add_parser("report", help="print a metrics table of runs or sweeps")
    p.add_argument("runs", nargs="+", help="run or sweep folders")
    p.add_argument(
        "--markdown",
        metavar="FILE",
        type=output_file_argument,
        help="also write the table as markdown",
    )
    p.add_argument(
        "--roles",
        metavar="PNG",
        type=output_file_argument,
        help="also draw E_y, F_y, K_yy of both robots, one column per run (run "
        "folders only), as the paper's role-allocation figures",
    )
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser("list", help="list registered things")
    p.add_argument("what", choices=["plugins"])
    p.set_defaults(func=_cmd_list)

    p = sub.add_parser("configs", help="list the bundled experiments, or copy them to a folder")
    p.add_argument(
        "--copy",
        metavar="DIR",
        type=output_dir_argument,
        default=None,
        help="copy the bundled configs and the data they use into DIR/configs, DIR/data",
    )
    p.set_defaults(func=_cmd_configs)

    p = sub.add_parser("demo", help="the end-to-end demonstration that `make demo` runs")
    p.add_argument(
        "-o",
        "--output",
        type=output_dir_argument,
        default="runs/demo",
        help="output folder (default runs/demo)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_demo)
