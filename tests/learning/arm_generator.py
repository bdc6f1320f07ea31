"""Two-person sawing demonstrations from an arm model of the tests' own.

Independent of ``perception.synthetic_motion`` (which made the bundled data): segment lengths
from body height by Drillis & Contini's ratios (upper arm 0.186 H, forearm to wrist 0.146 H),
the shoulder placed so that the arm is at ``reach`` of its length at the far end of the
stroke and ``shoulder_drop`` above the handle, the elbow from two-link inverse kinematics with a swivel angle about the
shoulder–wrist axis that drifts over time, a saw stroke profile with jittered periods and a
small vertical bow of the wrist path. Both wrists hold one rigid saw: subject A at −y, B at +y.
Keypoint noise (isotropic, σ in metres) is added last.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from framework.core.keypoint_tracks import KeypointTracks, SubjectTrack


@dataclass(frozen=True)
class Body:
    height: float  # [m]
    reach: float  # |wrist − shoulder| / (L1 + L2) at the far end of the stroke [-]
    shoulder_x: float  # [m] across the blade
    shoulder_drop: float  # [m] shoulder height above the saw handle (the subject leans in)
    swivel_deg: float  # mean elbow swivel [deg]

    @property
    def lengths(self) -> tuple[float, float]:
        return 0.186 * self.height, 0.146 * self.height


def draw_body(rng: np.random.Generator) -> Body:
    height = rng.uniform(1.6, 1.9)
    return Body(
        height,
        rng.uniform(0.88, 0.96),
        rng.uniform(0.12, 0.22),
        rng.uniform(0.18, 0.30),
        rng.uniform(15.0, 35.0),
    )


def saw_displacement(
    t: np.ndarray, rng: np.random.Generator, half_stroke: float = 0.1, period: float = 1.5
) -> np.ndarray:
    """s(t) ∈ [−h, h]: minimum-jerk-like strokes with periods jittered by ±15 %."""
    bounds = [0.0]
    while bounds[-1] < t[-1]:
        bounds.append(bounds[-1] + period * rng.uniform(0.85, 1.15))
    s = np.empty_like(t)
    for k in range(len(bounds) - 1):
        sel = (t >= bounds[k]) & (t < bounds[k + 1])
        u = (t[sel] - bounds[k]) / (bounds[k + 1] - bounds[k])
        blend = 10 * u**3 - 15 * u**4 + 6 * u**5
        start, end = (half_stroke, -half_stroke) if k % 2 == 0 else (-half_stroke, half_stroke)
        s[sel] = start + (end - start) * blend
    return s


def arm(body: Body, wrist: np.ndarray, side: float, far_end_y: float, t: np.ndarray):
    """Shoulder, elbow (T, 3) for the wrist path; ``side`` −1 for A (at −y), +1 for B."""
    l1, l2 = body.lengths
    shoulder_z = wrist[:, 2].mean() + body.shoulder_drop
    horizontal = (body.reach * (l1 + l2)) ** 2 - body.shoulder_x**2 - body.shoulder_drop**2
    shoulder = np.array([body.shoulder_x, far_end_y + side * np.sqrt(horizontal), shoulder_z])
    shoulders = np.broadcast_to(shoulder, wrist.shape).copy()
    d_vec = wrist - shoulders
    d = np.linalg.norm(d_vec, axis=1)
    u = d_vec / d[:, None]
    a = (l1**2 - l2**2 + d**2) / (2 * d)
    r = np.sqrt(np.maximum(l1**2 - a**2, 0.0))
    down = np.array([0.0, 0.0, -1.0])
    v1 = down - (u @ down)[:, None] * u
    v1 /= np.linalg.norm(v1, axis=1)[:, None]
    v2 = np.cross(u, v1)
    swivel = np.deg2rad(body.swivel_deg + 8.0 * np.sin(2 * np.pi * t / 7.0))
    outward = np.sign(body.shoulder_x)
    elbow = (
        shoulders
        + a[:, None] * u
        + r[:, None] * (np.cos(swivel)[:, None] * v1 + outward * np.sin(swivel)[:, None] * v2)
    )
    return shoulders, elbow


def sawing_demonstration(
    seed: int, noise: float = 0.0, duration: float = 30.0, rate: float = 30.0
) -> KeypointTracks:
    """Tracks of subjects A and B (docs/DESIGN.md contract) with keypoint noise σ = ``noise`` [m]."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, 1.0 / rate)
    s = saw_displacement(t, rng)
    handle_y, handle_z = 0.45, rng.uniform(0.95, 1.05)
    subjects = {}
    for name, side, arm_side in (("A", -1.0, "right"), ("B", 1.0, "left")):
        body = draw_body(rng)
        bow = 0.012 * np.sin(np.pi * (s + 0.1) / 0.2)  # the wrist rises mid-stroke
        wrist = np.column_stack([np.zeros_like(t), side * handle_y + s, handle_z + bow])
        far_end_y = side * handle_y - side * 0.1  # the stroke end farthest from this shoulder
        shoulder, elbow = arm(body, wrist, side, far_end_y, t)
        points = [
            p + rng.normal(scale=noise, size=p.shape) if noise else p
            for p in (shoulder, elbow, wrist)
        ]
        subjects[name] = SubjectTrack(t.copy(), *points, np.ones(len(t), bool), arm_side)
    return KeypointTracks(subjects, source=f"tests arm generator (seed {seed}, noise {noise} m)")
