"""The recording-level arm model: wrists on the saw's plane, elbows from the bone lengths, the
deepest and shallowest modes of one-sided readings, segment lines through samples brought forward — against ground-truth arms of drawn people and cameras,
with readings brought forward along their rays as an occluder does."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perception.camera import CameraPose
from perception.extraction import ExtractionSettings
from perception.extraction.bones import elbows_from_bone_lengths
from perception.extraction.saw_plane import deepest_mode, saw_planes, shallowest_mode
from perception.extraction.segment_lines import (
    _along_ray_to_line,
    _one_sided_line,
    _principal_direction,
)
from perception.synthetic_motion import SawingMotionSpec, synthesize_sawing
from perception.synthetic_recording import draw_subject


def drawn_arms(seed: int) -> tuple[dict[str, np.ndarray], CameraPose]:
    """Both subjects' true (T, 3, 3) shoulder/elbow/wrist in a drawn camera's optical frame."""
    rng = np.random.default_rng(seed)
    motion = SawingMotionSpec(duration=8.0, seed=seed)
    motion = dataclasses.replace(
        motion, subject_a=draw_subject(rng, -1.0, motion), subject_b=draw_subject(rng, 1.0, motion)
    )
    yaw, distance = np.deg2rad(rng.uniform(-30, 30)), rng.uniform(1.8, 3.0)
    target = np.array([0.0, 0.0, 1.1])
    eye = target + np.array(
        [distance * np.cos(yaw), distance * np.sin(yaw), rng.uniform(-0.3, 0.5)]
    )
    pose = CameraPose.looking_at(eye, target)
    truth = synthesize_sawing(motion)
    arms = {
        n: np.stack(
            [pose.to_camera(getattr(tr, k)) for k in ("shoulder", "elbow", "wrist")], axis=1
        )
        for n, tr in truth.subjects.items()
    }
    return arms, pose


def brought_forward(
    points: np.ndarray, rng: np.random.Generator, share: float, noise: float = 0.004
) -> tuple[np.ndarray, np.ndarray]:
    """``points`` (T, 3) with range noise and ``share`` of them 3–12 cm toward the camera along
    their rays (an occluder's depth); returns (readings, which were occluded)."""
    occluded = rng.random(len(points)) < share
    shift = noise * rng.normal(size=len(points)) - occluded * rng.uniform(0.03, 0.12, len(points))
    rays = points / np.linalg.norm(points, axis=1)[:, None]
    return points + shift[:, None] * rays, occluded


@settings(max_examples=40, deadline=None)
@given(st.floats(-2.0, 4.0), st.floats(0.0, 0.6), st.integers(0, 2**31 - 1))
def test_the_deepest_mode_is_the_unoccluded_cluster(centre, share, seed):
    rng = np.random.default_rng(seed)
    n = 200
    occluded = rng.random(n) < share
    values = centre + 0.004 * rng.normal(size=n) - occluded * rng.uniform(0.03, 0.15, n)
    assert deepest_mode(values, 0.01) == pytest.approx(centre, abs=0.004)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.03, 0.25), st.integers(0, 2**31 - 1))
def test_the_shallowest_mode_is_the_untilted_cluster(tail, seed):
    """Shoulder depths of frames whose line tilted (an arm's far half behind the torso) spread
    only deeper than the frames that saw the arm whole."""
    rng = np.random.default_rng(seed)
    n = 120
    tilted = rng.random(n) < 0.45
    values = 0.06 + 0.003 * rng.normal(size=n) + tilted * rng.uniform(0.005, tail, n)
    assert shallowest_mode(values, 0.005) == pytest.approx(0.06, abs=0.003)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(0, 2), st.integers(0, 2))
def test_a_segments_line_ignores_samples_brought_forward(seed, at_elbow, at_shoulder):
    """Axis samples at 20–60 % of a drawn segment (2–3 m away, any direction across the view)
    with 2 mm range noise; some at the elbow's end (an occluder: the torso the arm passes
    behind, the forearm) and at the shoulder's (a deltoid) brought 1.5–6 cm forward along their
    rays, as long as the others span the 30 % of the segment a line needs. The consensus line
    stays within 6 mm of the axis along the rays of the samples that were not moved."""
    if at_elbow + at_shoulder > 2:
        at_shoulder = 2 - at_elbow
    rng = np.random.default_rng(seed)
    start = np.array([rng.uniform(-0.4, 0.4), rng.uniform(-0.3, 0.3), rng.uniform(2.0, 3.0)])
    direction = rng.normal(size=3)
    direction[2] *= 0.5  # mostly across the view, as an arm seen by a recordist
    direction /= np.linalg.norm(direction)
    f = np.arange(0.2, 0.61, 0.05)
    axis = start + 0.3 * f[:, None] * direction
    rays = axis / np.linalg.norm(axis, axis=1)[:, None]
    shift = 0.002 * rng.normal(size=len(f))
    shift[len(f) - at_elbow :] -= rng.uniform(0.015, 0.06, at_elbow)
    shift[:at_shoulder] -= rng.uniform(0.015, 0.06, at_shoulder)
    samples = axis + shift[:, None] * rays

    clean = np.arange(at_shoulder, len(f) - at_elbow)

    def depth_error(centre: np.ndarray, unit: np.ndarray) -> float:
        """The most the line is off the axis along the clean samples' rays [m]."""
        return max(
            abs(_along_ray_to_line(rays[k], centre, unit) - np.linalg.norm(axis[k])) for k in clean
        )

    centre, unit, keep = _one_sided_line(samples, f, 0.007, False)
    assert depth_error(centre, unit) < 0.006
    assert keep.sum() >= len(f) - at_elbow - at_shoulder - 1  # one good sample lost at most
    forward = -(shift[:at_shoulder].sum() + shift[len(f) - at_elbow :].sum())
    if forward > 0.06:  # least squares through all of them is pulled off
        assert depth_error(*_principal_direction(samples, np.ones(len(f), bool))) > 0.006


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_wrists_brought_forward_go_back_to_their_saw_plane(seed):
    """Half of A's and a fifth of B's wrist readings are 3–12 cm in front (torso, other arm):
    the plane is found from the rest, every occluded wrist goes back within 1 cm, and few
    others move (only noise beyond the margin, and then onto the plane)."""
    from perception.extraction.saw_plane import SawPlane

    rng = np.random.default_rng(seed)
    arms, pose = drawn_arms(seed)
    readings, occluded = {}, {}
    for name, share in (("A", 0.5), ("B", 0.2)):
        readings[name], occluded[name] = brought_forward(arms[name][:, 2], rng, share)
    planes = saw_planes(readings, pose.rotation[2])
    assert set(planes) == {"A", "B"}
    normal_w = pose.rotation @ planes["A"].normal  # horizontal, across the saw (W's x)
    assert abs(normal_w[0]) == pytest.approx(1.0, abs=1e-3)
    policy = ExtractionSettings()
    for name, plane in planes.items():
        assert isinstance(plane, SawPlane)
        placed = []
        for truth, reading in zip(arms[name][:, 2], readings[name], strict=True):
            ray = truth / np.linalg.norm(truth)
            placed.append(plane.holds(reading, ray, policy))
            if placed[-1]:  # on the plane: within the hand's tremor about the handle
                assert np.linalg.norm(plane.depth_along(ray) * ray - truth) < 0.01
        placed = np.array(placed)
        assert placed[occluded[name]].all()
        assert placed[~occluded[name]].mean() < 0.05  # 4 mm noise, a 1 cm margin
        missing = plane.holds(
            np.full(3, np.nan), arms[name][0, 2] / np.linalg.norm(arms[name][0, 2]), policy
        )
        assert missing  # no depth at all: the plane places it


def test_no_saw_plane_without_both_subjects():
    arms, pose = drawn_arms(0)
    assert saw_planes({"A": arms["A"][:, 2]}, pose.rotation[2]) == {}


def conditioning(arm: np.ndarray) -> np.ndarray:
    """Σ cos² of the upper arm's and forearm's angles to the elbow's ray, per frame."""
    ray = arm[:, 1] / np.linalg.norm(arm[:, 1], axis=1)[:, None]
    return sum(
        (np.einsum("ij,ij->i", ray, d) / np.linalg.norm(d, axis=1)) ** 2
        for d in (arm[:, 1] - arm[:, 0], arm[:, 1] - arm[:, 2])
    )


def decidable(arm: np.ndarray, shift: np.ndarray, policy: ExtractionSettings) -> np.ndarray:
    """The elbows the bones must move: off by more than the margin at their conditioning (with
    20 % to spare), the segments not across the ray."""
    c = conditioning(arm)
    return (c >= max(policy.min_bone_conditioning, 0.2)) & (
        np.abs(shift) > 1.2 * policy.bone_margin / np.sqrt(c)
    )


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_elbows_brought_forward_go_back_by_the_bone_lengths(seed):
    """A third of the elbows 3–12 cm in front: the bone lengths move most of them back, to
    within 1.5 cm median / 2.5 cm p95, wherever the segments are not across the ray, and never
    in front of their readings."""
    rng = np.random.default_rng(seed)
    arms, _ = drawn_arms(seed)
    policy = ExtractionSettings()
    for name, arm in arms.items():
        points = arm + 0.003 * rng.normal(size=arm.shape)
        points[:, 1], occluded = brought_forward(arm[:, 1], rng, 1 / 3)
        readings = np.linalg.norm(points[:, 1], axis=1)
        moved, placed = elbows_from_bone_lengths(points, readings, policy)
        assert np.all(np.linalg.norm(placed[:, 1], axis=1) >= readings - 0.01 - 1e-9)
        error_before = np.linalg.norm(points[:, 1] - arm[:, 1], axis=1)
        error_after = np.linalg.norm(placed[:, 1] - arm[:, 1], axis=1)
        if moved.any():
            assert np.median(error_after[moved]) < 0.015
            assert np.percentile(error_after[moved], 95) < 0.025
        must = decidable(arm, np.linalg.norm(arm[:, 1], axis=1) - readings, policy)
        assert must.sum() < 10 or moved[must].mean() > 0.8, name
        assert np.median(error_after[~occluded]) <= np.median(error_before[~occluded]) + 1e-3


def test_an_elbow_a_line_put_too_deep_comes_back_but_not_in_front_of_its_reading():
    """Elbows read 2 cm in front and moved 10 cm too deep (a line tilted by a thick shoulder):
    the bones bring them back to within 1.5 cm. Read where they are (10 cm too deep), they stay:
    the bones never put an elbow in front of its reading."""
    arms, _ = drawn_arms(4)
    arm = arms["B"]  # segments well inclined to the rays here (Σ cos² ≈ 0.7)
    rays = arm[:, 1] / np.linalg.norm(arm[:, 1], axis=1)[:, None]
    true = np.linalg.norm(arm[:, 1], axis=1)
    policy = ExtractionSettings()
    deep = np.zeros(len(arm), bool)
    deep[::3] = True
    points = arm.copy()
    points[deep, 1] += 0.10 * rays[deep]
    must = deep & decidable(arm, np.full(len(arm), 0.10), policy)
    assert must.sum() >= 10
    moved, placed = elbows_from_bone_lengths(points, true - 0.02, policy)
    assert moved[must].mean() > 0.8
    assert np.median(np.linalg.norm(placed[must & moved, 1] - arm[must & moved, 1], axis=1)) < 0.015
    moved, placed = elbows_from_bone_lengths(points, np.linalg.norm(points[:, 1], axis=1), policy)
    assert not moved[deep].any()
    np.testing.assert_array_equal(placed[deep], points[deep])


def test_an_elbow_whose_shoulder_is_off_stays_where_it_is():
    """Shoulders 6 cm up the upper arm for runs of 20 frames (a pose detector's landmark on the
    wrong part of the body) while the elbow reads 5 cm in front: no elbow with the subject's
    bone lengths is on those rays, so the bones leave them as read — without the tolerance
    they would move them all, to a worse place. (Not a guarantee for every geometry: a ray can
    meet both bones of a displaced shoulder.)"""
    arms, _ = drawn_arms(2)
    arm = arms["B"]
    points = arm.copy()
    off = np.zeros(len(arm), bool)
    for start in (20, 80, 130):
        off[start : start + 20] = True
    upper = (arm[:, 0] - arm[:, 1]) / np.linalg.norm(arm[:, 0] - arm[:, 1], axis=1)[:, None]
    points[off, 0] -= 0.06 * upper[off]
    points[off, 1] -= 0.05 * points[off, 1] / np.linalg.norm(points[off, 1], axis=1)[:, None]
    readings = np.linalg.norm(points[:, 1], axis=1)
    moved, placed = elbows_from_bone_lengths(points, readings, ExtractionSettings())
    assert not moved[off].any()
    np.testing.assert_array_equal(placed[off], points[off])
    loose, moved_anyway = elbows_from_bone_lengths(
        points, readings, ExtractionSettings(bone_tolerance=1.0)
    )
    assert loose[off].all()
    worse = np.linalg.norm(moved_anyway[off, 1] - arm[off, 1], axis=1)
    assert np.median(worse) > 0.06  # 5 cm as read


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_limb_radii_from_widths_that_are_the_limbs_and_not_others(seed):
    """Per-frame radii: a forearm of r with 5 % scatter is measured as r; widths outside any
    adult limb (a silhouette merged with the torso, one cut to a sliver) are left out; a site
    whose widths scatter like merged silhouettes is not measurable and takes the other site's
    radius; with neither, the configured body stays. The upper arm, seen against a background
    in a third of the frames (merged with the torso in the others), is measured; never seen so,
    it is the forearm's / 0.8."""
    from perception.extraction.limb_widths import (
        FOREARM_TO_UPPER_ARM,
        MAX_RADIUS_SPREAD,
        MIN_WIDTHS,
        measured_settings,
    )

    rng = np.random.default_rng(seed)
    forearm, hand = rng.uniform(0.025, 0.05), rng.uniform(0.025, 0.05)
    upper = forearm / rng.uniform(0.7, 0.9)
    n = 60
    widths = [
        {
            "forearm": forearm * (1 + 0.05 * rng.normal()),
            "hand": hand * (1 + 0.05 * rng.normal()),
            "upper_arm": upper * (1 + 0.05 * rng.normal()) if k % 3 == 0 else np.nan,
        }
        for k in range(n)
    ]
    for w in widths[::5]:
        w["forearm"] = rng.choice([0.002, 0.15, np.nan])  # merged, cut or not found
    policy = ExtractionSettings()
    used, radii, unmeasured = measured_settings(policy, widths)
    assert radii["forearm"] == pytest.approx(forearm, rel=0.04) and not unmeasured
    assert radii["hand"] == pytest.approx(hand, rel=0.04)
    assert radii["upper_arm"] == pytest.approx(upper, rel=0.04)
    assert used.segment_radius["upper_arm"] == radii["upper_arm"]
    assert used.surface_offset["wrist"] == pytest.approx(max(radii["forearm"], radii["hand"]))
    merged = [{**w, "upper_arm": np.nan} for w in widths]
    _, radii, unmeasured = measured_settings(policy, merged)
    assert unmeasured == ["upper_arm"]
    assert radii["upper_arm"] == pytest.approx(radii["forearm"] / FOREARM_TO_UPPER_ARM)
    scattered = [{**w, "hand": hand * rng.uniform(0.5, 2.0)} for w in widths]
    assert (
        1.4826 * np.median(np.abs(np.log([w["hand"] / hand for w in scattered])))
        > MAX_RADIUS_SPREAD
    )
    _, radii, unmeasured = measured_settings(policy, scattered)
    assert unmeasured == ["hand"] and radii["hand"] == radii["forearm"]
    few = widths[: MIN_WIDTHS - 1]
    kept, none, unmeasured = measured_settings(policy, [{**w, "hand": np.nan} for w in few])
    assert none is None and kept is policy and set(unmeasured) == {"forearm", "hand"}


def test_too_few_complete_frames_leave_the_elbows_as_they_are():
    arms, _ = drawn_arms(0)
    points = arms["A"].copy()
    readings = np.full(len(points), np.nan)
    readings[:5] = np.linalg.norm(points[:5, 1], axis=1)
    moved, placed = elbows_from_bone_lengths(points, readings, ExtractionSettings())
    assert not moved.any()
    np.testing.assert_array_equal(placed, points)
