"""Perception commands: synth-demo, extract, overlay, detect, track, plot-tracks."""

from __future__ import annotations

import argparse
from pathlib import Path

from framework.app.arguments import (
    fraction,
    non_negative_float,
    non_negative_int,
    output_dir_argument,
    output_file_argument,
    positive_float,
    positive_int,
)


def _cmd_synth_demo(args: argparse.Namespace) -> int:
    import dataclasses

    from framework.core.errors import StiffcastError
    from perception.synthetic_recording import (
        RenderSpec,
        draw_render_spec,
        write_synthetic_recording,
    )

    shapes = {"--tapered": "tapered", "--flat": "flat forearms"}  # flag → what it draws
    shaped = [flag for flag in shapes if getattr(args, flag[2:])]
    if shaped and not args.drawn:
        raise StiffcastError(f"synth-demo: {' and '.join(shaped)} shape drawn bodies: add --drawn")
    if args.drawn:  # bodies, stance and camera drawn from the seed
        base = draw_render_spec(args.seed, args.duration, args.holes, args.tapered, args.flat)
        bodies = "drawn bodies" + "".join(f", {shapes[flag]}" for flag in shaped)
    else:
        base, bodies = RenderSpec(), "the default bodies"
    spec = dataclasses.replace(
        base,
        seed=args.seed,
        hole_fraction=args.holes,
        keypoint_noise_px=args.noise_px,
        motion=dataclasses.replace(base.motion, duration=args.duration, seed=args.seed),
    )
    tracks = write_synthetic_recording(args.output, spec, progress=not args.quiet)
    print(
        f"synthetic recording of subjects {', '.join(tracks.subjects)} "
        f"({len(tracks.subjects['A'].t)} frames, {bodies}) written to {args.output}, "
        f"ground truth in {Path(args.output) / 'ground_truth.npz'}"
    )
    return 0


def _key_values(pairs: list[str]) -> dict:
    """``["threshold=0.3", …]`` → ``{"threshold": 0.3}`` (values parsed as YAML)."""
    from framework.core.config.loader import parse_override

    return dict(parse_override(pair) for pair in pairs)


def _cmd_extract(args: argparse.Namespace) -> int:
    from framework.core.config.loader import validated
    from framework.core.keypoint_tracks import save_tracks
    from perception.extraction import ExtractionSettings
    from perception.pipeline import extract_recording

    settings = validated(
        ExtractionSettings, _key_values(args.setting), "settings", "extraction settings"
    )
    tracks, report = extract_recording(
        args.recording,
        args.backend,
        progress=not args.quiet,
        settings=settings,
        subjects=args.subjects,
        camera_pose=args.camera_pose,
        topics=tuple(args.topics) if args.topics else None,
        video=args.video,
        backend_params=_key_values(args.param),
    )
    print(report.summary())
    short = {
        n: q
        for n, q in report.subjects.items()
        if q.valid == 0 or q.valid < args.min_valid * q.frames
    }
    if short:
        from framework.core.errors import OutcomeError

        names = ", ".join(f"{n} ({q.valid}/{q.frames})" for n, q in short.items())
        raise OutcomeError(
            f"{args.recording}: too few valid frames for subject(s) {names}, "
            f"below --min-valid {args.min_valid:g}; nothing written"
        )
    save_tracks(tracks, args.output)
    print(f"keypoint tracks written to {args.output}")
    if args.overlay is not None:
        from framework.app.overlay import write_overlay

        write_overlay(
            Path(args.recording),
            tracks,
            Path(args.overlay),
            progress=not args.quiet,
            video=args.video,
            camera_pose=args.camera_pose,
        )
        print(f"overlay video written to {args.overlay}")
    return 0


def _cmd_overlay(args: argparse.Namespace) -> int:
    from framework.app.overlay import write_overlay
    from framework.core.keypoint_tracks import load_tracks

    frames = write_overlay(
        Path(args.recording),
        load_tracks(args.tracks),
        Path(args.output),
        fps=args.fps,
        progress=not args.quiet,
        video=args.video,
        camera_pose=args.camera_pose,
    )
    print(f"{frames} frames written to {args.output}")
    return 0


def _cmd_detect(args: argparse.Namespace) -> int:
    import json

    import cv2

    from perception.errors import PerceptionError
    from perception.openpose import person_json
    from perception.pose_backends import make_backend

    backend = make_backend("mediapipe", {"static_image_mode": True, **_key_values(args.param)})
    try:
        for path in args.images:
            image = cv2.imread(path, cv2.IMREAD_COLOR)
            if image is None:
                raise PerceptionError(f"{path}: not a readable image")
            found = backend.people_in_image(cv2.cvtColor(image, cv2.COLOR_BGR2RGB))
            people = [person_json(arms, decimals=2) for arms in found]
            print(json.dumps({"image": path, "version": 1.3, "people": people}))
    finally:
        backend.close()
    return 0


def _cmd_track(args: argparse.Namespace) -> int:
    from framework.core.config.loader import validated
    from perception.pipeline import load_subjects
    from perception.pose_backends import MediaPipeFinder, MediaPipeParams
    from perception.tracking.frames import ColourFrames
    from perception.tracking.output import write_keypoint_folder, write_tracks_2d
    from perception.tracking.people import most_persistent, name_subjects, track_video
    from perception.tracking.tracker import TrackerSettings

    params = validated(MediaPipeParams, _key_values(args.param), "backend", "MediaPipe parameters")
    settings = validated(
        TrackerSettings,
        {"redetect_every": params.redetect_every, "max_followed": args.people}
        | _key_values(args.setting),
        "settings",
        "tracker settings",
    )
    seeds = load_subjects(Path(args.subjects)) if args.subjects else None
    frames = ColourFrames(args.video, fps=args.fps)
    finder = MediaPipeFinder(params)
    try:
        people = track_video(frames, finder, settings, progress=not args.quiet)
    finally:
        finder.close()
    if args.people is not None:
        people = most_persistent(people, args.people)
    people, naming = name_subjects(people, seeds)
    write_keypoint_folder(people, args.output, str(args.video), naming)
    if args.tracks_2d is not None:
        write_tracks_2d(people, args.tracks_2d)
    print(naming)
    for pid in people.keypoints:
        print(f"  {people.label(pid)}: seen in {people.frames_seen(pid)}/{len(people.t)} frames")
    print(f"keypoints of {len(people.keypoints)} people written to {args.output}")
    if args.tracks_2d is not None:
        print(f"2D tracks written to {args.tracks_2d}")
    return 0


def _cmd_plot_tracks(args: argparse.Namespace) -> int:
    from framework.core.keypoint_tracks import load_tracks
    from perception.figures import draw_tracks

    paths = draw_tracks(load_tracks(args.tracks), Path(args.output))
    print("figures: " + ", ".join(str(p) for p in paths))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    _register_synth_demo(sub)
    _register_extract(sub)
    _register_detect_and_plot(sub)
    _register_overlay(sub)
    _register_track(sub)


def _register_track(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "track",
        help="everyone in a video (no depth needed) tracked with ids → OpenPose JSON per frame",
    )
    p.add_argument("video", help="video file (.avi, .mp4, .mkv, …) or folder of images")
    p.add_argument(
        "-o", "--output", type=output_dir_argument, required=True, help="new keypoint folder"
    )
    p.add_argument(
        "--people",
        type=positive_int,
        help="follow and keep only the N people seen in the most frames (default: everyone)",
    )
    p.add_argument("--subjects", help="subjects.yaml: names A and B from their seed pixels")
    p.add_argument(
        "--fps", type=positive_float, help="frame rate (default: the video's; 30 for a folder)"
    )
    p.add_argument(
        "--2d",
        dest="tracks_2d",
        type=output_file_argument,
        metavar="FILE",
        help="also write the 2D tracks file (.npz: t, ids, names, keypoints N×T×25×3)",
    )
    p.add_argument(
        "--setting",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a tracker setting (perception.tracking.tracker.TrackerSettings); repeatable",
    )
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a MediaPipe parameter (visibility_threshold, min_detection_confidence, …)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_track)


def _register_synth_demo(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "synth-demo", help="synthetic two-person sawing RGB-D recording with ground truth"
    )
    p.add_argument(
        "-o", "--output", type=output_dir_argument, required=True, help="new recording folder"
    )
    p.add_argument("--duration", type=positive_float, default=20.0, help="[s] (> 0)")
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument(
        "--holes", type=fraction, default=0.2, help="fraction of depth pixels without depth [0, 1]"
    )
    p.add_argument(
        "--noise-px",
        type=non_negative_float,
        default=2.0,
        help="OpenPose keypoint noise [px] (≥ 0)",
    )
    p.add_argument(
        "--drawn",
        action="store_true",
        help="draw the people's bodies and stance and the camera from --seed (not told to extract)",
    )
    p.add_argument(
        "--tapered", action="store_true", help="with --drawn: limbs narrowing toward the wrist"
    )
    p.add_argument(
        "--flat", action="store_true", help="with --drawn: forearms wider than they are thick"
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_synth_demo)


def _register_extract(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("extract", help="recording folder → 3D arm keypoint tracks")
    p.add_argument("recording", help="recording folder")
    p.add_argument(
        "-o", "--output", type=output_file_argument, required=True, help="keypoint tracks (.npz)"
    )
    p.add_argument("--backend", default="openpose", help="2D pose backend (openpose, mediapipe, …)")
    p.add_argument("--subjects", help="subjects.yaml (default: the recording's own)")
    p.add_argument("--camera-pose", help="camera_pose.yaml (default: the recording's own)")
    p.add_argument(
        "--video", help="colour frames from this video instead of color/ (depth folder + video)"
    )
    p.add_argument(
        "--topics",
        nargs=3,
        metavar=("COLOR", "DEPTH", "INFO"),
        help="bag topics: colour Image, aligned depth Image, CameraInfo",
    )
    p.add_argument(
        "--setting",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an extraction setting (perception.extraction.ExtractionSettings, YAML "
        "value); repeatable",
    )
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a parameter of the pose backend (YAML value); repeatable",
    )
    p.add_argument(
        "--min-valid",
        type=fraction,
        default=0.5,
        help="fewest valid frames per subject, as a fraction (default 0.5): below it "
        "nothing is written and the exit code is 1",
    )
    p.add_argument(
        "--overlay",
        type=output_file_argument,
        metavar="VIDEO",
        help="also write the overlay video (stiffcast overlay) of the tracks on the recording",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_extract)


def _register_overlay(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "overlay",
        help="a recording with its 2D keypoints and the fitted 3D joints reprojected (.mp4)",
    )
    p.add_argument("recording", help="recording folder")
    p.add_argument("tracks", help="keypoint tracks (.npz) of that recording")
    p.add_argument("-o", "--output", type=output_file_argument, required=True, help="video (.mp4)")
    p.add_argument("--fps", type=positive_float, help="frame rate (default: the recording's)")
    p.add_argument("--video", help="colour frames from this video instead of color/")
    p.add_argument("--camera-pose", help="camera_pose.yaml (default: the recording's own)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_overlay)


def _register_detect_and_plot(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "detect", help="2D arm keypoints of images (MediaPipe) as OpenPose-style JSON"
    )
    p.add_argument("images", nargs="+")
    p.add_argument("--backend", choices=["mediapipe"], default="mediapipe")
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a parameter of the pose backend (YAML value); repeatable",
    )
    p.set_defaults(func=_cmd_detect)

    p = sub.add_parser("plot-tracks", help="raw x/y/z of shoulder, elbow, wrist per subject")
    p.add_argument("tracks", help="keypoint tracks (.npz)")
    p.add_argument(
        "-o", "--output", type=output_dir_argument, default="figures", help="output folder"
    )
    p.set_defaults(func=_cmd_plot_tracks)
