"""The saw's plane the wrists move in, and the limb radii measured from their widths."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perception.camera import CameraPose
from perception.extraction.saw_plane import saw_planes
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


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), noise=st.floats(0.002, 0.02))
def test_the_saw_planes_are_the_wrists_planes(seed, noise):
    """Drawn sawing (bodies, stance and camera drawn) with range noise on each wrist: the normal
    is horizontal and across the saw (W's x), each subject's offset the true wrists' within
    noise / 3 plus the hand's 5 mm tremor about the handle."""
    rng = np.random.default_rng(seed)
    arms, pose = drawn_arms(seed)
    wrists = {}
    for name, arm in arms.items():
        rays = arm[:, 2] / np.linalg.norm(arm[:, 2], axis=1)[:, None]
        wrists[name] = arm[:, 2] + noise * rng.normal(size=len(arm))[:, None] * rays
    planes = saw_planes(wrists, pose.rotation[2])
    assert set(planes) == {"A", "B"}
    normal_w = pose.rotation @ planes["A"].normal  # horizontal, across the saw
    assert abs(normal_w[0]) == pytest.approx(1.0, abs=0.02)
    for name, plane in planes.items():
        truth = float(np.median(arms[name][:, 2] @ plane.normal))
        assert plane.offset == pytest.approx(truth, abs=noise / 3 + 0.005)


def test_no_saw_plane_without_both_subjects():
    arms, pose = drawn_arms(0)
    assert saw_planes({"A": arms["A"][:, 2]}, pose.rotation[2]) == {}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_limb_radii_from_widths_that_are_the_limbs_and_not_others(seed):
    """Per-frame radii: a forearm of r with 5 % scatter is measured as r; widths outside any
    adult limb (a silhouette merged with the torso, one cut to a sliver) are left out; a site
    whose widths scatter like merged silhouettes is not measurable and takes the other site's
    radius; with neither, none (an adult's); a radius given replaces the measured one. The upper arm, seen against a background
    in a third of the frames (merged with the torso in the others), is measured; never seen so,
    it is the forearm's / 0.8."""
    from perception.anthropometry import FOREARM_TO_UPPER_ARM
    from perception.extraction.limb_widths import (
        MAX_RADIUS_SPREAD,
        MIN_WIDTHS,
        measured_radii,
        plausible_site_radii,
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
    radii, unmeasured, _ = measured_radii(widths)
    assert radii["forearm"] == pytest.approx(forearm, rel=0.04) and not unmeasured
    assert radii["hand"] == pytest.approx(hand, rel=0.04)
    assert radii["upper_arm"] == pytest.approx(upper, rel=0.04)
    merged = [{**w, "upper_arm": np.nan} for w in widths]
    radii, unmeasured, _ = measured_radii(merged)
    assert unmeasured == ["upper_arm"]
    assert radii["upper_arm"] == pytest.approx(radii["forearm"] / FOREARM_TO_UPPER_ARM)
    scattered = [{**w, "hand": hand * rng.uniform(0.5, 2.0)} for w in widths]
    assert (
        1.4826 * np.median(np.abs(np.log([w["hand"] / hand for w in scattered])))
        > MAX_RADIUS_SPREAD
    )
    radii, unmeasured, _ = measured_radii(scattered)
    assert unmeasured == ["hand"] and radii["hand"] == radii["forearm"]
    few = widths[: MIN_WIDTHS - 1]
    none, unmeasured, _ = measured_radii([{**w, "hand": np.nan} for w in few])
    assert none is None and set(unmeasured) == {"forearm", "hand"}
    given, unmeasured, _ = measured_radii([{**w, "hand": np.nan} for w in few], {"forearm": 0.03})
    assert given["forearm"] == given["hand"] == 0.03 and unmeasured == ["hand", "upper_arm"]
    with pytest.raises(ValueError, match="unknown width site 'fore_arm'"):
        plausible_site_radii(widths, "fore_arm")  # a misspelt site is not "never measured"


@pytest.mark.parametrize("seed", [0, 1])
def test_measured_radii_are_held_and_guessed_ones_estimated(seed):
    """The arm model's radius priors per subject: no width measured — an adult's radii, both
    estimated; the forearm measured — held at it; only its hand — estimated about the hand's
    (± HAND_STAND_IN_SIGMA); the upper arm held where it was measured too and estimated where
    it is only the forearm's over the girth ratio."""
    from perception.anthropometry import FOREARM_TO_UPPER_ARM
    from perception.arm_model import ArmRecording
    from perception.extraction.arm_models import HAND_STAND_IN_SIGMA, _radius_prior
    from perception.extraction.limb_widths import measured_radii

    rng = np.random.default_rng(seed)
    recording = ArmRecording((525.0, 525.0, 320.0, 240.0))
    adult = recording.settings.radius_prior
    prior, held, _ = _radius_prior(recording, None, ["forearm", "hand"], None)
    assert prior == adult and held == ()
    forearm = rng.uniform(0.025, 0.05)
    widths = [{"forearm": forearm, "hand": forearm * 1.1, "upper_arm": np.nan}] * 20
    radii, unmeasured, _ = measured_radii(widths)
    prior, held, _ = _radius_prior(recording, radii, unmeasured, None)
    assert held == ("forearm_radius",)
    assert prior["forearm_radius"][0] == pytest.approx(forearm)
    assert prior["upper_arm_radius"][0] == pytest.approx(forearm / FOREARM_TO_UPPER_ARM)
    assert prior["upper_arm_radius"][1] == adult["upper_arm_radius"][1]
    seen = [{**w, "upper_arm": forearm / 0.85} for w in widths]
    radii, unmeasured, _ = measured_radii(seen)
    _, held, _ = _radius_prior(recording, radii, unmeasured, None)
    assert held == ("forearm_radius", "upper_arm_radius")
    hand_only = [{**w, "forearm": np.nan} for w in seen]
    radii, unmeasured, _ = measured_radii(hand_only)
    prior, held, _ = _radius_prior(recording, radii, unmeasured, None)
    assert held == ("upper_arm_radius",)
    assert prior["forearm_radius"] == pytest.approx((forearm * 1.1, HAND_STAND_IN_SIGMA))
