"""Who is subject A and who is B, and which arm each saws with, from a recording's first frame
(``stiffcast extract`` without ``subjects.yaml``).

Of the people the pose backend finds in the whole first frame (:meth:`PoseBackend.detect_all`),
the two with the most keypoints (ties: the larger shoulder-to-wrist span) are the sawyers.
Each saws with the arm whose wrist is nearer the other person's shoulders (the saw runs between
them). The task frame decides the names: with a camera pose, A is the one whose shoulder is at
−y in W (its depth read as in the extraction); without one, A is the one on the image's left
(the side of W's −y for the usual camera, in front of the saw looking along −x) — the choice and
the reason are returned for the report.
"""

from __future__ import annotations

import numpy as np

from perception.camera import CameraPose, Intrinsics
from perception.errors import PerceptionError
from perception.extraction import SubjectSeed
from perception.extraction.depth_sampling import window_depths

SIDES = ("right", "left")


def _keypoints(person: dict[str, np.ndarray]) -> int:
    return sum(int(np.isfinite(person[s][:, 0]).sum()) for s in SIDES)


def _span(person: dict[str, np.ndarray]) -> float:
    spans = [np.linalg.norm(person[s][0, :2] - person[s][2, :2]) for s in SIDES]
    spans = [v for v in spans if np.isfinite(v)]
    return max(spans) if spans else 0.0


def _shoulders(person: dict[str, np.ndarray]) -> np.ndarray:
    """Mean pixel of the person's visible shoulders (else of every visible keypoint)."""
    rows = np.array([person[s][0, :2] for s in SIDES])
    rows = rows[np.isfinite(rows[:, 0])]
    if len(rows) == 0:
        rows = np.concatenate([person[s][:, :2] for s in SIDES])
        rows = rows[np.isfinite(rows[:, 0])]
    return rows.mean(axis=0)


def _sawing_side(person: dict[str, np.ndarray], other: np.ndarray) -> str:
    """The arm whose wrist (else elbow) is nearer ``other`` [px] and whose shoulder is seen."""
    best, best_distance = None, np.inf
    for side in SIDES:
        arm = person[side]
        if not np.isfinite(arm[0, 0]):
            continue
        hand = arm[2] if np.isfinite(arm[2, 0]) else arm[1]
        distance = np.linalg.norm(hand[:2] - other) if np.isfinite(hand[0]) else np.inf
        if best is None or distance < best_distance:
            best, best_distance = side, distance
    if best is None:
        raise PerceptionError("a sawyer in the first frame shows no shoulder")
    return best


def seed_subjects(
    people: list[dict[str, np.ndarray]],
    depth: np.ndarray,
    intr: Intrinsics,
    camera_pose: CameraPose | None,
) -> tuple[dict[str, SubjectSeed], str]:
    """Seeds of subjects A and B from the first frame's ``people``; (seeds, what was decided)."""
    if len(people) < 2:
        raise PerceptionError(
            f"no subjects.yaml and {len(people)} person(s) found in the first frame: seeding "
            f"needs the two sawyers (write subjects.yaml: A/B with side and seed_pixel)"
        )
    two = sorted(people, key=lambda p: (_keypoints(p), _span(p)), reverse=True)[:2]
    centres = [_shoulders(p) for p in two]
    sides = [_sawing_side(p, c) for p, c in zip(two, centres[::-1], strict=True)]
    pixels = [two[k][sides[k]][0, :2] for k in range(2)]
    if camera_pose is not None:
        z = window_depths(
            depth, np.array([p[0] for p in pixels]), np.array([p[1] for p in pixels]), 3
        )
        if not np.isfinite(z).all():
            raise PerceptionError(
                "no depth at a sawyer's shoulder in the first frame: write subjects.yaml"
            )
        world = camera_pose.to_world(
            intr.deproject(np.array([p[0] for p in pixels]), np.array([p[1] for p in pixels]), z)
        )
        order = np.argsort(world[:, 1])
        reason = (
            f"A is the sawyer at −y in W (shoulders at y = {world[order[0], 1]:+.2f} m and "
            f"{world[order[1], 1]:+.2f} m)"
        )
    else:
        order = np.argsort([p[0] for p in pixels])
        reason = "no camera pose: A is the sawyer on the image's left"
    seeds = {
        name: SubjectSeed(sides[k], (float(pixels[k][0]), float(pixels[k][1])))
        for name, k in zip(("A", "B"), order, strict=True)
    }
    text = "; ".join(
        f"{n}: {s.side} arm, shoulder at ({s.seed_pixel[0]:.0f}, {s.seed_pixel[1]:.0f}) px"
        for n, s in seeds.items()
    )
    return (
        seeds,
        f"subjects seeded from the first frame ({len(people)} people found): {text}; {reason}",
    )
