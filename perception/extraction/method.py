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
from perception.extraction.bones import segment_lengths
from perception.extraction.limb_widths import MeasuredRadii, limb_radius_spread, measured_radii
from perception.extraction.reading import FrameReader
from perception.extraction.report import ExtractionReport
from perception.extraction.saw_plane import task_frame_from_saw_line
from perception.extraction.settings import ExtractionSettings, SubjectSeed
from perception.extraction.smoothing import longest_run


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
    u, v, c, given where each subject was last seen): read → bodies → each subject's arm model
    fitted to the recording → tracks."""
    settings = settings if settings is not None else ExtractionSettings()
    reader = FrameReader(intr, seeds, settings)
    for frame in tqdm(frames, total=n_frames, desc="extract", unit="frame", disable=not progress):
        reader.add(frame, detect)
    reader.finish()
    if not reader.times:
        raise PerceptionError("the recording has no usable frames")
    body = _subject_bodies(reader, seeds, settings)
    up = np.array([0.0, -1.0, 0.0]) if camera_pose is None else camera_pose.rotation[2]
    offsets = {
        name: (np.array(reader.offsets[name]), np.array(reader.offset_depths[name]))
        for name in seeds
    }
    fitted = fit_arm_models(
        reader.models, body, reader.quality, reader.times, settings, up, offsets
    )
    return _tracks(reader, fitted, camera_pose, seeds, source)


def _subject_bodies(
    reader: FrameReader, seeds: dict[str, SubjectSeed], settings: ExtractionSettings
) -> dict[str, dict | None]:
    """Step 2: each subject's limb radii — measured from its limbs' widths, those given in
    subjects.yaml replacing them (None: an adult's, ``body_model: fixed`` or nothing
    measurable) — recorded in the subject's quality with the radii given and the height."""
    body = {}
    for name, seed in seeds.items():
        subject_quality = reader.quality[name]
        subject_quality.height = seed.height
        if seed.height is not None:
            subject_quality.length_priors = segment_length_priors(seed.height)
        measured = (
            measured_radii(reader.widths[name], seed.body)
            if settings.body_model == "measured" or seed.body
            else MeasuredRadii(None, [])
        )
        body[name], subject_quality.unmeasured_radii = measured.radii, measured.unmeasured
        if measured.forearm_taper is not None:
            subject_quality.limb_taper = {"forearm": measured.forearm_taper}
        subject_quality.limb_radii, subject_quality.given_radii = body[name], seed.body
        if body[name] is not None:
            subject_quality.limb_radii_spread = limb_radius_spread(
                reader.widths[name], subject_quality.unmeasured_radii
            )
    return body


def _tracks(
    reader: FrameReader,
    fitted: dict[str, tuple[np.ndarray, np.ndarray]],
    camera_pose: CameraPose | None,
    seeds: dict[str, SubjectSeed],
    source: str,
) -> tuple[KeypointTracks, ExtractionReport]:
    """Step 3: each subject's fitted joints (T, 3, 3, optical frame, NaN where not valid) and
    the frames the model filled → the tracks in W, invalid frames zeroed, and the report."""
    intr, quality = reader.intr, reader.quality
    t = np.array(reader.times)
    points = {name: joints for name, (joints, _) in fitted.items()}
    camera_pose, frame_name = _world_frame(points, seeds, camera_pose)
    subjects = {}
    for name, seed in seeds.items():
        p, filled = points[name], fitted[name][1]  # (T, 3, 3) optical frame, (T,)
        if camera_pose is not None:
            p = camera_pose.to_world(p.reshape(-1, 3)).reshape(p.shape)
        valid = np.isfinite(p).all(axis=(1, 2))
        subject_quality = quality[name]
        subject_quality.segment_lengths = segment_lengths(p, valid & ~filled)
        p[~valid] = 0.0  # invalid frames carry no NaN into the file (contract: valid mask)
        subject_quality.valid, subject_quality.model_filled = int(valid.sum()), int(filled.sum())
        subject_quality.longest_gap = longest_run(~valid)
        subjects[name] = SubjectTrack(
            t=t,
            shoulder=p[:, 0],
            elbow=p[:, 1],
            wrist=p[:, 2],
            valid=valid,
            side=seed.side,
            filled=valid & filled,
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
