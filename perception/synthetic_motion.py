r"""Ground-truth motion of two people sawing: the kinematic core of the synthetic recording.

The task frame W: y along the saw, z up. Subject A stands at the −y end, B at the +y end, each
holding a handle of a rigid two-person saw with the right hand. The saw moves along y in
strokes of varying period, amplitude and jitter, starting at its +y extreme so that A pulls
first. Arm segment lengths follow anthropometric proportions of body height (upper arm 0.186 H,
forearm 0.146 H; Winter, *Biomechanics and Motor Control of Human Movement*). Shoulders sway
with the stroke. The elbow comes from the 2-link inverse kinematics of shoulder→wrist with a
swivel angle about the shoulder–wrist axis. The geometry puts each subject's arm near full
extension (≈ 95 % of reach) at the start of their pull and bent at its end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from framework.core.keypoint_tracks import KeypointTracks, SubjectTrack


@dataclass(frozen=True)
class SubjectSpec:
    """One person: height [m] and arm proportions (upper arm and forearm as fractions of the
    height), shoulder placement, swivel angle."""

    height: float
    shoulder: tuple[float, float, float]  # mean right-shoulder position in W [m]
    swivel_deg: float = 25.0  # elbow rotation about the shoulder–wrist axis, from straight down
    sway: float = 0.02  # [m] shoulder sway amplitude along y, in phase with the saw
    upper_arm_ratio: float = 0.186  # upper arm / height (Winter's segment table)
    forearm_ratio: float = 0.146  # forearm / height

    @property
    def upper_arm(self) -> float:
        return self.upper_arm_ratio * self.height

    @property
    def forearm(self) -> float:
        return self.forearm_ratio * self.height


@dataclass(frozen=True)
class SawingMotionSpec:
    """The demonstration: timing, strokes, saw geometry (SI units)."""

    duration: float = 20.0  # [s]
    rate: float = 20.0  # [Hz] frames per second (the reference RGB-D camera)
    stroke_period: float = 1.6  # [s] mean duration of one stroke (pull or push)
    period_jitter: float = 0.15  # [-] relative std of each stroke's duration
    stroke_amplitude: float = 0.28  # [m] mean travel of one stroke
    amplitude_jitter: float = 0.08  # [-] relative std of each stroke's travel
    hand_jitter: float = 0.002  # [m] std of the wrist's tremor about the handle
    saw_length: float = 1.0  # [m] handle to handle
    handle_height: float = 1.05  # [m]
    handle_dip: float = 0.015  # [m] the hands press down mid-stroke
    seed: int = 0
    subject_a: SubjectSpec = SubjectSpec(height=1.75, shoulder=(0.18, -0.78, 1.36))
    subject_b: SubjectSpec = SubjectSpec(
        height=1.72, shoulder=(-0.18, 0.77, 1.34), swivel_deg=-25.0
    )


def saw_stroke_profile(
    spec: SawingMotionSpec, t: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Saw centre y(t) [m] — half-cosine strokes between alternating extremes, from the +y
    extreme — and the stroke's dip profile sin(π·phase) ∈ [0, 1]."""
    boundaries, extremes = [0.0], []
    side = 1.0
    while boundaries[-1] < t[-1] + spec.stroke_period:
        boundaries.append(
            boundaries[-1] + spec.stroke_period * max(0.4, 1 + spec.period_jitter * rng.normal())
        )
        amplitude = spec.stroke_amplitude * max(0.3, 1 + spec.amplitude_jitter * rng.normal())
        extremes.append(side * 0.5 * amplitude)
        side = -side
    extremes.append(side * 0.5 * spec.stroke_amplitude)
    boundaries = np.array(boundaries)
    i = np.clip(np.searchsorted(boundaries, t, side="right") - 1, 0, len(boundaries) - 2)
    phase = (t - boundaries[i]) / (boundaries[i + 1] - boundaries[i])
    start, end = np.array(extremes)[i], np.array(extremes)[i + 1]
    return start + (end - start) * 0.5 * (1 - np.cos(np.pi * phase)), np.sin(np.pi * phase)


def elbow_position(
    shoulder: np.ndarray, wrist: np.ndarray, upper: float, fore: float, swivel: float
) -> np.ndarray:
    """2-link IK: the elbow on the circle of solutions, rotated by ``swivel`` [rad] from 'down'.

    Unreachable wrists (|w − s| ≥ upper + fore) are clamped to a straight arm along s→w.
    """
    d_vec = wrist - shoulder
    d = np.linalg.norm(d_vec, axis=-1, keepdims=True)
    u = d_vec / d
    d = np.minimum(d, upper + fore - 1e-6)
    along = (upper**2 - fore**2 + d**2) / (2 * d)
    radius = np.sqrt(np.maximum(upper**2 - along**2, 0.0))
    down = np.array([0.0, 0.0, -1.0])
    e1 = down - np.sum(down * u, axis=-1, keepdims=True) * u
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    e2 = np.cross(u, e1)
    return shoulder + along * u + radius * (np.cos(swivel) * e1 + np.sin(swivel) * e2)


def synthesize_sawing(spec: SawingMotionSpec = SawingMotionSpec()) -> KeypointTracks:
    """Ground-truth keypoint tracks of both subjects (all frames valid)."""
    rng = np.random.default_rng(spec.seed)
    t = np.arange(0.0, spec.duration, 1.0 / spec.rate)
    saw_y, saw_dip = saw_stroke_profile(spec, t, rng)
    subjects = {}
    for name, sub, sign in (("A", spec.subject_a, -1.0), ("B", spec.subject_b, 1.0)):
        handle = np.stack(
            [
                np.zeros_like(t),
                saw_y + sign * 0.5 * spec.saw_length,
                spec.handle_height - spec.handle_dip * saw_dip,
            ],
            axis=-1,
        )
        wrist = handle + spec.hand_jitter * rng.normal(size=handle.shape)
        sway = sub.sway * (saw_y / (0.5 * spec.stroke_amplitude))
        shoulder = np.array(sub.shoulder) + np.stack(
            [np.zeros_like(t), sway, -0.3 * np.abs(sway)], axis=-1
        )
        elbow = elbow_position(
            shoulder, wrist, sub.upper_arm, sub.forearm, np.deg2rad(sub.swivel_deg)
        )
        subjects[name] = SubjectTrack(
            t=t.copy(),
            shoulder=shoulder,
            elbow=elbow,
            wrist=wrist,
            valid=np.ones(len(t), dtype=bool),
            side="right",
        )
    return KeypointTracks(subjects, source=f"synthetic ground truth (seed {spec.seed})")
