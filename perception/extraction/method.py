"""The method, step by step: a recording's frames → the tracks file."""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np
from tqdm import tqdm

from framework.core.keypoint_tracks import KeypointTracks, SubjectTrack
from perception.anthropometry import segment_length_priors
from perception.camera import CameraPose, Intrinsics
from perception.errors import PerceptionError
from perception.extraction.arm_models import fit_arm_models
from perception.extraction.bones import (
    elbows_from_bone_lengths,
    fill_gaps_with_bones,
    median_and_spread,
    segment_lengths,
)
from perception.extraction.depth_sampling import (
    lift_from_depths,
    task_frame_from_saw_line,
)
from perception.extraction.limb_widths import limb_radius_spread, measured_settings
from perception.extraction.reading import FrameReader
from perception.extraction.report import ExtractionReport, SubjectQuality
from perception.extraction.saw_plane import (
    MIN_MODEL_FRAMES,
    SHOULDER_DEPTH_BANDWIDTH,
    saw_planes,
    shallowest_mode,
)
from perception.extraction.settings import ExtractionSettings, SubjectSeed
from perception.extraction.smoothing import (
    fill_gaps,
    frame_rate,
    longest_run,
    smooth_runs,
    smoothing_window,
)


def extract_tracks(
    frames: Iterable,
    n_frames: int,
    intr: Intrinsics,
    camera_pose: CameraPose | None,
    seeds: dict[str, SubjectSeed],
    detect: Callable[[object, dict[str, np.ndarray]], list[dict[str, np.ndarray]]],
    settings: ExtractionSettings | None = None,
    progress: bool = True,
    source: str = "",
) -> tuple[KeypointTracks, ExtractionReport]:
    """Run the method of this package over ``frames`` (objects with ``t``, ``depth``;
    ``detect(frame, regions)`` gives each frame's people as ``{"right": (3, 3), "left": (3, 3)}``
    u, v, c, given where each subject was last seen): read → bodies → (the arm model, or: first
    lift → shoulder depths → wrist planes → lift) → tracks."""
    settings = settings if settings is not None else ExtractionSettings()
    reader = FrameReader(intr, seeds, settings)
    for frame in tqdm(frames, total=n_frames, desc="extract", unit="frame", disable=not progress):
        reader.add(frame, detect)
    reader.finish()
    if not reader.times:
        raise PerceptionError("the recording has no usable frames")
    used, body = _subject_bodies(reader, seeds, settings)
    up = np.array([0.0, -1.0, 0.0]) if camera_pose is None else camera_pose.rotation[2]
    if reader.models:
        fitted = fit_arm_models(reader.models, body, reader.quality, reader.times, settings, up)
        points = {name: joints for name, (joints, _) in fitted.items()}
        filled = {name: mask for name, (_, mask) in fitted.items()}
        return _tracks(reader, points, camera_pose, seeds, settings, source, filled)
    first = _first_lift(reader, used)
    used = _shoulders_behind_their_surface(first, used, reader.quality)
    planes = {}
    if settings.saw_plane:
        wrists = {
            n: np.array([np.full(3, np.nan) if f is None else f.points[2] for f in first[n]])
            for n in seeds
        }
        planes = saw_planes(wrists, up)
    points = {}
    for name in seeds:
        points[name] = _lift_subject(reader, name, used[name], planes.get(name), settings)
    return _tracks(reader, points, camera_pose, seeds, settings, source)


def _subject_bodies(
    reader: FrameReader, seeds: dict[str, SubjectSeed], settings: ExtractionSettings
) -> tuple[dict[str, ExtractionSettings], dict[str, dict | None]]:
    """Step 2: each subject's body — measured from its limbs' widths, or as configured — as the
    settings its lift uses, and the radii measured (None: not measured), both recorded in the
    subject's quality with the radii given in subjects.yaml."""
    used, body = {}, {}
    for name, seed in seeds.items():
        subject_quality = reader.quality[name]
        subject_quality.height = seed.height
        if seed.height is not None:
            subject_quality.length_priors = segment_length_priors(seed.height)
        used[name], body[name], subject_quality.unmeasured_radii = (
            measured_settings(settings, reader.widths[name], seed.body)
            if settings.body_model == "measured" or seed.body
            else (settings, None, [])
        )
        subject_quality.limb_radii, subject_quality.given_radii = body[name], seed.body
        if body[name] is not None:
            subject_quality.limb_radii_spread = limb_radius_spread(
                reader.widths[name], subject_quality.unmeasured_radii
            )
    return used, body


def _first_lift(reader: FrameReader, used: dict[str, ExtractionSettings]) -> dict[str, list]:
    """Step 3: a quick lift of every frame (no occlusion check), to measure what the recording
    holds of each subject: where its shoulders and wrists are."""
    first = {}
    for name, readings in reader.readings.items():
        quick = used[name].model_copy(update={"occlusion_check": False})
        first[name] = [
            None if r is None else lift_from_depths(*r, reader.intr, quick) for r in readings
        ]
    return first


def _shoulders_behind_their_surface(
    first: dict[str, list], used: dict[str, ExtractionSettings], quality: dict[str, SubjectQuality]
) -> dict[str, ExtractionSettings]:
    """Step 4: each subject's shoulder depth behind its surface, the shallowest well-supported
    mode of where the first lift's upper-arm axis put it (:func:`shallowest_mode`) — one
    frame's axis is noisier than the recording's; the lift then places every shoulder that
    depth behind its surface."""
    out = dict(used)
    for name, lifted in first.items():
        depths = np.array([f.shoulder_depth for f in lifted if f is not None])
        depths = depths[np.isfinite(depths)]
        if len(depths) < MIN_MODEL_FRAMES:
            continue
        quality[name].shoulder_depth = (
            shallowest_mode(depths, SHOULDER_DEPTH_BANDWIDTH),
            median_and_spread(depths)[1],
        )
        offsets = {**used[name].surface_offset, "shoulder": quality[name].shoulder_depth[0]}
        out[name] = used[name].model_copy(
            update={"surface_offset": offsets, "shoulder_on_axis": False}
        )
    return out


def _lift_subject(
    reader: FrameReader,
    name: str,
    used: ExtractionSettings,
    plane,
    settings: ExtractionSettings,
) -> np.ndarray:
    """Step 5: every frame of one subject lifted to 3D (T, 3, 3) in the optical frame (NaN where
    not detected), wrists on its saw plane where hidden, elbows kept at its bone lengths."""
    subject_quality = reader.quality[name]
    points, elbow_readings = [], []
    for reading in reader.readings[name]:
        if reading is None:
            points.append(np.full((3, 3), np.nan))
            elbow_readings.append(np.nan)
            continue
        lifted, elbow, on_plane, _ = lift_from_depths(*reading, reader.intr, used, plane)
        points.append(lifted)
        elbow_readings.append(elbow)
        subject_quality.occluded_elbows += bool(np.linalg.norm(lifted[1]) > elbow)
        subject_quality.wrists_on_plane += on_plane
    if not settings.bone_check:
        return np.array(points)
    moved, points = elbows_from_bone_lengths(
        np.array(points), np.array(elbow_readings), settings, subject_quality.length_priors
    )
    subject_quality.elbows_from_bones = int(moved.sum())
    return np.array(points)


def _tracks(
    reader: FrameReader,
    points: dict[str, np.ndarray],
    camera_pose: CameraPose | None,
    seeds: dict[str, SubjectSeed],
    settings: ExtractionSettings,
    source: str,
    model_filled: dict[str, np.ndarray] | None = None,
) -> tuple[KeypointTracks, ExtractionReport]:
    """Step 6: each subject's lifted joints (T, 3, 3, optical frame, NaN where not valid) →
    the tracks in W, invalid frames zeroed, and the report. The arm model's joints are smooth
    and its gaps filled already (``model_filled``, the frames it filled); the rules' gaps are
    filled here (interpolation, the bones) and their runs smoothed."""
    intr, quality = reader.intr, reader.quality
    t = np.array(reader.times)
    camera_pose, frame_name = _world_frame(points, seeds, camera_pose)
    window = smoothing_window(settings.smoothing_cutoff, frame_rate(t))
    subjects = {}
    for name, seed in seeds.items():
        p = points[name]  # (T, 3, 3) optical frame
        if camera_pose is not None:
            p = camera_pose.to_world(p.reshape(-1, 3)).reshape(p.shape)
        valid = np.isfinite(p).all(axis=(1, 2))
        measured = valid & ~model_filled[name] if model_filled is not None else valid
        subject_quality = quality[name]
        subject_quality.segment_lengths = segment_lengths(p, measured)
        if model_filled is not None:
            filled, n_model_filled = 0, int(model_filled[name].sum())
        else:
            bones = subject_quality.bone_lengths()
            p, valid, filled = fill_gaps(p, measured, settings.max_gap)
            p, valid, n_model_filled = fill_gaps_with_bones(
                p,
                valid,
                settings.max_gap + 1,
                settings.max_model_gap,
                (bones["upper_arm"][0], bones["forearm"][0]),
                settings.max_fill_correction,
            )
            p = smooth_runs(p, valid, window)
        p[~valid] = 0.0  # invalid frames carry no NaN into the file (contract: valid mask)
        subject_quality.valid, subject_quality.filled, subject_quality.model_filled = (
            int(valid.sum()),
            filled,
            n_model_filled,
        )
        subject_quality.longest_gap = longest_run(~valid)
        subjects[name] = SubjectTrack(
            t=t,
            shoulder=p[:, 0],
            elbow=p[:, 1],
            wrist=p[:, 2],
            valid=valid,
            side=seed.side,
            filled=valid & ~measured,
            body=subject_quality.body_estimates(),
        )
    report = ExtractionReport(quality, frame=frame_name)
    return KeypointTracks(
        subjects, source=source, intrinsics=(intr.fx, intr.fy, intr.cx, intr.cy)
    ), report


def _world_frame(
    points: dict[str, np.ndarray], seeds: dict[str, SubjectSeed], camera_pose: CameraPose | None
) -> tuple[CameraPose | None, str]:
    """The camera's pose in W and what W is: the given pose ("W"); without one, the task frame
    estimated from the saw line between A's and B's mean wrists ("estimated"); with neither,
    the optical frame itself (None, "optical")."""
    if camera_pose is not None:
        return camera_pose, "W"
    if {"A", "B"} <= set(seeds):
        wrists = [np.nanmean(points[n][:, 2], axis=0) for n in ("A", "B")]
        return task_frame_from_saw_line(*wrists), "estimated"
    return None, "optical"
