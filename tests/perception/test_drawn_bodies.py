"""Extraction on recordings whose bodies, cameras and holes the extractor was not built from.

``draw_render_spec(seed)`` draws each subject's height (1.55–1.95 m), arm proportions, stance,
limb radii, shoulder girdle and torso, the camera's distance, height and yaw (framing both
people), and blob-shaped depth holes; the extractor is never told them. Measured on seeds 1–8
(median / p95 over valid frames, each subject): shoulders 0.3–0.8 / 0.6–1.0 cm, elbows
0.4–0.8 / 0.8–1.8 cm, wrists 0.4–0.7 / 0.8–1.2 cm, CDS 1.1–2.5 % — the bounds below are the
issue's 1 cm median and 3 cm p95 (on seeds 9–22 two elbows' p95 exceed it: README).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from framework.core.keypoint_tracks import KEYPOINTS, load_tracks
from perception.pipeline import extract_recording
from perception.synthetic_recording import draw_render_spec, write_synthetic_recording

pytestmark = pytest.mark.slow

#: The issue's bounds [m]: every joint within 1 cm median and 3 cm p95.
ISSUE_BOUNDS = dict.fromkeys(("shoulder", "elbow", "wrist"), (0.01, 0.03))
SEEDS = (1, 2, 3, 4)  # 4: its A's upper arm is seen against the wall often enough to measure


def drawn_and_extracted(spec, tmp_path_factory, name: str):
    """``spec`` rendered into a fresh folder and extracted: (tracks, report, ground truth)."""
    folder = tmp_path_factory.mktemp(name) / "recording"
    write_synthetic_recording(folder, spec, progress=False)
    tracks, report = extract_recording(folder, progress=False)
    return tracks, report, load_tracks(folder / "ground_truth.npz")


@pytest.fixture(scope="module", params=SEEDS)
def drawn(request, tmp_path_factory):
    spec = draw_render_spec(request.param, duration=8.0)  # 8 s: at least 5 strokes
    return spec, *drawn_and_extracted(spec, tmp_path_factory, f"drawn{request.param}")


def errors(tracks, truth, name, keypoint):
    valid = tracks.subjects[name].valid
    return np.linalg.norm(
        getattr(tracks.subjects[name], keypoint)[valid]
        - getattr(truth.subjects[name], keypoint)[valid],
        axis=1,
    )


def assert_within(tracks, truth, bounds: dict[str, tuple[float, float]], label: str = "") -> None:
    """Both subjects valid in at least 90 % of the frames (blob holes: gaps filled by the arm
    model), every joint's error within its ``bounds`` (median, p95) [m], no identity swap (a
    wrist never 15 cm off: the other subject's is ≈ 0.9 m away)."""
    for name in ("A", "B"):
        assert tracks.subjects[name].valid.mean() >= 0.9, (label, name)
        for keypoint, (median, p95) in bounds.items():
            e = errors(tracks, truth, name, keypoint)
            assert np.median(e) <= median, (label, name, keypoint, np.median(e))
            assert np.percentile(e, 95) <= p95, (label, name, keypoint, np.percentile(e, 95))
        assert errors(tracks, truth, name, "wrist").max() < 0.15, (label, name)


def test_keypoints_on_drawn_bodies_and_cameras(drawn):
    _, tracks, _, truth = drawn
    assert_within(tracks, truth, ISSUE_BOUNDS)


def test_the_limb_radii_are_measured_not_assumed(drawn):
    """The forearm and hand radii and the shoulder joint's depth behind its surface (the drawn
    girdle, 4–8 cm; the configured default is 5 cm) that the extractor reports match the drawn
    ones it was not told."""
    spec, tracks, report, _ = drawn
    for name in ("A", "B"):
        measured, body = report.subjects[name].limb_radii, spec.bodies[name]
        assert measured is not None
        assert measured["forearm"] == pytest.approx(body.forearm, rel=0.15)
        assert measured["hand"] == pytest.approx(body.hand, rel=0.15)
        if "upper_arm" not in report.subjects[name].unmeasured_radii:  # seen against a background
            assert measured["upper_arm"] == pytest.approx(body.upper_arm, rel=0.15)
        depth, spread = report.subjects[name].shoulder_depth
        assert depth == pytest.approx(body.shoulder, abs=0.012) and spread < 0.02
        assert tracks.subjects[name].body["shoulder_depth_m"] == [depth, spread]


def _first_half_kyy(k_yy: np.ndarray, valid: np.ndarray, t: np.ndarray, y: np.ndarray):
    """Mean K_yy over the first half of each stroke of the saw (A's wrist along y) — where the
    leader is decided (the transfer check's rule) — NaN where too few frames are valid."""
    from learning.demonstrations import segment_strokes

    means = []
    for stroke in segment_strokes(t, y):
        sel = np.zeros(len(t), bool)
        sel[stroke.start : (stroke.start + stroke.end) // 2 + 1] = True
        sel &= valid
        means.append(k_yy[sel].mean() if sel.sum() >= 5 else np.nan)
    return np.array(means)


def test_the_stiffness_of_the_extracted_arms_and_its_leader_phase(drawn):
    """What the robots get: the CDS of the extracted tracks against the CDS of the truth (median
    relative Frobenius error ≤ 5 %, the issue's target; seeds 1–8 measure 1.1–2.5 %, README),
    and which subject's K_yy is larger over each stroke's first half — equal to the truth's in
    at least 90 % of the strokes the truth decides: where the two subjects' K_yy differ by
    more than that 5 % (seed 4's fifth stroke differs by 1.9 %: a tie within the error the
    stiffness is held to); on the others the extracted difference is within 5 % too."""
    from learning.cds import cds_stiffness, subject_parameters

    _, tracks, _, truth = drawn
    params = subject_parameters("paper-default")
    k_yy = {}
    for name in ("A", "B"):
        s, g = tracks.subjects[name], truth.subjects[name]
        extracted = cds_stiffness(s.shoulder, s.elbow, s.wrist, params).K
        true = cds_stiffness(g.shoulder, g.elbow, g.wrist, params).K
        v = s.valid
        relative = np.linalg.norm(extracted[v] - true[v], axis=(1, 2)) / np.linalg.norm(
            true[v], axis=(1, 2)
        )
        assert np.median(relative) <= 0.05, (name, np.median(relative))
        k_yy[name] = (extracted[:, 1, 1], true[:, 1, 1], v)
    t, y = truth.subjects["A"].t, truth.subjects["A"].wrist[:, 1]
    both = k_yy["A"][2] & k_yy["B"][2]
    every = np.ones(len(t), bool)
    a, b = _first_half_kyy(k_yy["A"][0], both, t, y), _first_half_kyy(k_yy["B"][0], both, t, y)
    true_a, true_b = (_first_half_kyy(k_yy[n][1], every, t, y) for n in ("A", "B"))
    scale = 0.5 * (true_a + true_b)
    decided = np.abs(true_a - true_b) > 0.05 * scale
    assert decided.sum() >= 3
    assert np.mean((a > b)[decided] == (true_a > true_b)[decided]) >= 0.9
    assert np.all(np.abs(a - b)[~decided] < 0.05 * scale[~decided])


#: Bounds on a freshly drawn recording, (median, p95) [m] per joint: about 1.3× the worst
#: subject measured on seeds 16–45 (60 subjects drawn after the method was written; 31–45 at
#: 6 s): shoulders 1.55 / 2.18 cm (girdles over upper arms merged with the torso), elbows
#: 1.62 / 2.79 cm (hidden behind their own torso in a side view), wrists 1.60 / 2.13 cm
#: (docs/perception.md). Not the issue's 1 / 3 cm, which seeds 1–4 meet above.
FRESH_BOUNDS = {"shoulder": (0.02, 0.03), "elbow": (0.021, 0.036), "wrist": (0.021, 0.028)}


@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(100, 2**31 - 1))
def test_freshly_drawn_bodies_and_cameras(seed, tmp_path_factory):
    """A recording drawn afresh (body, camera, holes — seeds no one measured): at least 90 %
    of the frames valid, every joint within :data:`FRESH_BOUNDS`, no identity swap."""
    spec = draw_render_spec(seed, duration=6.0)
    tracks, _, truth = drawn_and_extracted(spec, tmp_path_factory, "fresh")
    assert_within(tracks, truth, FRESH_BOUNDS, f"seed {seed}")


#: Bounds through a real depth camera's measurement model (:data:`perception.depth_sensor.SENSORS`:
#: noise ∝ Z², disparity quantisation, flying and missing pixels at silhouettes), (median, p95)
#: [m] per joint: 1.3× the worst subject of 18 draws each (seeds 1–10, 201–208, 6 s):
#: a Kinect v1 at 320×240 and 15 Hz — shoulders 2.54 / 3.38 cm, elbows 2.31 / 4.82, wrists
#: 2.64 / 4.17 (a pixel is ≈ 1 cm at 2.5 m) —; a RealSense D4xx at 640×480 and 15 Hz —
#: 1.80 / 2.26, 2.09 / 2.85, 1.45 / 2.21 (docs/perception.md).
SENSOR_BOUNDS = {
    "kinect-v1": (
        0.5,
        {"shoulder": (0.033, 0.044), "elbow": (0.03, 0.063), "wrist": (0.034, 0.054)},
    ),
    "realsense-d4xx": (
        1.0,
        {"shoulder": (0.023, 0.029), "elbow": (0.027, 0.037), "wrist": (0.019, 0.029)},
    ),
}


@settings(max_examples=2, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(300, 2**31 - 1), sensor=st.sampled_from(sorted(SENSOR_BOUNDS)))
def test_freshly_drawn_bodies_through_real_depth_sensors(seed, sensor, tmp_path_factory):
    """A recording drawn afresh and seen through a real sensor's depth at its resolution and
    15 Hz: at least 90 % of the frames valid, every joint within :data:`SENSOR_BOUNDS`, no
    identity swap."""
    import dataclasses

    from perception.camera import Intrinsics

    scale, bounds = SENSOR_BOUNDS[sensor]
    spec = draw_render_spec(seed, duration=6.0)
    i = spec.intrinsics
    intr = Intrinsics(
        i.fx * scale,
        i.fy * scale,
        i.cx * scale,
        i.cy * scale,
        int(i.width * scale),
        int(i.height * scale),
        i.depth_scale,
    )
    motion = dataclasses.replace(spec.motion, rate=15.0)
    spec = dataclasses.replace(spec, intrinsics=intr, sensor=sensor, motion=motion)
    tracks, _, truth = drawn_and_extracted(spec, tmp_path_factory, "sensor")
    assert_within(tracks, truth, bounds, f"{sensor}, seed {seed}")


#: Bounds with a noisier pose detector (keypoints 3–5 px, 640×480, 30 Hz), (median, p95) [m]
#: per joint: 1.25–1.4× the worst subject of seeds 1–6 at 5 px (12 subjects, 10 s) —
#: shoulders 0.98 / 1.36 cm, elbows 1.47 / 2.22, wrists 1.94 / 3.19 —, the keypoints' noise measured
#: from their jitter (:func:`perception.arm_model.scales.keypoint_noise`; with σ_px fixed at
#: 2 px the same recordings gave 1.2–2.8 cm median, p95 up to 4.9 cm, a wrist 11 cm off).
NOISY_KEYPOINT_BOUNDS = {"shoulder": (0.013, 0.019), "elbow": (0.019, 0.03), "wrist": (0.024, 0.04)}


@settings(max_examples=2, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(400, 2**31 - 1), noise=st.floats(3.0, 5.0))
def test_freshly_drawn_bodies_with_a_noisier_pose_detector(seed, noise, tmp_path_factory):
    """A recording drawn afresh whose keypoints carry ``noise`` px (a pose detector less
    precise than the 2 px the drawings default to): the noise measured within 15 % (the
    report), at least 90 % of the frames valid, every joint within
    :data:`NOISY_KEYPOINT_BOUNDS`, no identity swap."""
    import dataclasses

    spec = dataclasses.replace(draw_render_spec(seed, duration=6.0), keypoint_noise_px=noise)
    tracks, report, truth = drawn_and_extracted(spec, tmp_path_factory, "noisy")
    for name in ("A", "B"):
        assert report.subjects[name].keypoint_noise == pytest.approx(noise, rel=0.15)
    assert_within(tracks, truth, NOISY_KEYPOINT_BOUNDS, f"{noise:.1f} px, seed {seed}")


def _across_the_limbs(spec, truth, bias, name: str) -> float:
    """RMS [px] of the drawn detector ``bias``'s part across the limbs, as the silhouettes see
    it (:data:`~perception.extraction.limb_widths.OFFSET_SITES`): at each site s of the true
    2D segment i → j, n·((1 − s) b_i + s b_j) / √((1 − s)² + s²), n the segment's normal."""
    from perception.camera import CameraPose
    from perception.extraction.limb_widths import OFFSET_SITES

    pose = CameraPose.looking_at(np.array(spec.camera_eye), np.array(spec.camera_target))
    g = truth.subjects[name]
    uv = np.stack(
        [spec.intrinsics.project(pose.to_camera(getattr(g, k))) for k in KEYPOINTS], axis=1
    )
    b = np.array([bias.at(name, float(t)) for t in g.t])  # (T, 3, 2)
    across = []
    for i, j, s in OFFSET_SITES:
        d = uv[:, j] - uv[:, i]
        normal = np.stack([-d[:, 1], d[:, 0]], axis=-1) / np.linalg.norm(d, axis=-1)[:, None]
        error = (1 - s) * b[:, i] + s * b[:, j]
        across.append((normal * error).sum(-1) / np.sqrt((1 - s) ** 2 + s**2))
    return float(np.sqrt(np.mean(np.square(across))))


@settings(max_examples=2, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(500, 2**31 - 1), bias=st.floats(4.0, 6.0))
def test_freshly_drawn_bodies_with_a_pose_detector_off_for_seconds(seed, bias, tmp_path_factory):
    """A recording drawn afresh whose keypoints carry a detector's persistent error of
    ``bias`` px RMS per axis (:class:`~perception.synthetic_recording.DetectorBias`: what a
    detector that smooths its keypoints gets wrong for seconds; their jitter stays 2 px):
    the error measured off the limbs' depth silhouettes within 0.5–2 × its part across the
    limbs (:func:`_across_the_limbs`; drawn seeds 61–72 at 5 px: 0.69–1.40 — only the sites
    seen against a background count), the keypoints weighed by it, at least 90 % of the
    frames valid, and the mean of the six joints' medians (A's and B's) no larger than with
    the keypoints weighed by their jitter (seeds 61–72: 0.63–0.87 of it, the medians 1.4–3.4
    cm against 1.6–4.8, seed 70's B wrist on its other root either way, 15.5 against 17.5
    cm; a harder draw, its joints 2–7 cm off either way: 0.98)."""
    import dataclasses
    from unittest import mock

    from perception.synthetic_recording import DetectorBias

    spec = dataclasses.replace(draw_render_spec(seed, duration=6.0), keypoint_bias_px=bias)
    folder = tmp_path_factory.mktemp("biased") / "recording"
    truth = write_synthetic_recording(folder, spec, progress=False)
    tracks, report = extract_recording(folder, progress=False)
    with mock.patch("perception.extraction.arm_models.silhouette_noise", return_value=None):
        by_jitter, _ = extract_recording(folder, progress=False)
    drawn = DetectorBias(tuple(truth.subjects), bias, spec.seed)
    medians, jitter_medians = [], []
    for name in ("A", "B"):
        quality = report.subjects[name]
        ratio = quality.silhouette_keypoint_noise / _across_the_limbs(spec, truth, drawn, name)
        assert 0.5 <= ratio <= 2.0, (seed, name, ratio)
        assert quality.keypoint_noise >= quality.silhouette_keypoint_noise
        assert tracks.subjects[name].valid.mean() >= 0.9, (seed, name)
        for keypoint in KEYPOINTS:
            medians.append(np.median(errors(tracks, truth, name, keypoint)))
            jitter_medians.append(np.median(errors(by_jitter, truth, name, keypoint)))
    assert np.mean(medians) <= np.mean(jitter_medians), (seed, medians, jitter_medians)


def covering_spec(seed: int):
    """A drawn recording (:func:`draw_render_spec`) with its camera turned towards the saw's
    line until one subject covers at least 30 % of the other (its silhouette drawn alone,
    :func:`covered_fractions`) with both subjects' arms in the image: the near person seen
    from behind, their arm behind their own back; the far one partly behind the near one.
    None when no turn of 40–90° does."""
    from perception.synthetic_motion import synthesize_sawing
    from perception.synthetic_recording import covered_fractions, frames_both_arms, turned_camera

    spec = draw_render_spec(seed, duration=6.0)
    truth = synthesize_sawing(spec.motion)
    for yaw in np.arange(40.0, 91.0, 2.5):
        for sign in (1.0, -1.0):
            turned = turned_camera(spec, sign * yaw)
            eye, target = np.array(turned.camera_eye), np.array(turned.camera_target)
            if not frames_both_arms(turned.intrinsics, eye, target, truth):
                continue
            covered = covered_fractions(turned, every=30)
            if max(covered.values()) >= 0.3:
                return turned, covered
    return None


@pytest.mark.xfail(
    strict=True,
    reason="#22: with one person covering the other the issue's 1 / 3 cm is not met "
    "(drawn seeds 1-12: 5 of 24 subjects within, wrists up to 3.7 cm median and seed 11's "
    "near person's on its other root, 10 cm; docs/perception.md)",
)
def test_one_person_covering_the_other(tmp_path_factory):
    """Drawn seed 7 (the nearest to it of seeds 1–12), the camera turned towards the saw's line
    until the near person covers 46 % of the far one: every joint within the issue's 1 cm
    median and 3 cm p95, at least 90 % of the frames valid, no identity swap."""
    drawn = covering_spec(7)
    assert drawn is not None
    spec, covered = drawn
    assert max(covered.values()) >= 0.3
    tracks, _, truth = drawn_and_extracted(spec, tmp_path_factory, "covering")
    assert_within(tracks, truth, ISSUE_BOUNDS, f"covered {covered}")


@pytest.mark.xfail(
    strict=True,
    reason="#22: on limbs that taper the shoulders of subjects whose upper arm is never seen "
    "against a background (its radius from the forearm's over the girth ratio, its taper not "
    "measured) are up to 1.5 cm off: drawn seeds 301-306 tapered, 8 of 12 subjects within 1 cm "
    "median (7 with one radius per limb; 11 of 12 untapered) (docs/perception.md)",
)
def test_limbs_that_taper_toward_the_wrist(tmp_path_factory):
    """Drawn seed 304 with limbs that narrow as a person's do (``tapered``: the upper arm to
    75–95 % of its radius at the elbow, the forearm to 55–75 % at the wrist; untapered, its
    subjects are within 0.24–0.46 cm median; tapered, A's shoulder 1.3 cm): every joint within
    the issue's 1 cm median and 3 cm p95, at least 90 % of the frames valid, no identity swap."""
    spec = draw_render_spec(304, duration=3.0, tapered=True)
    tracks, _, truth = drawn_and_extracted(spec, tmp_path_factory, "tapered")
    assert_within(tracks, truth, ISSUE_BOUNDS, "tapered seed 304")


@pytest.mark.xfail(
    strict=True,
    reason="#22: a forearm wider than it is thick (flatness 1.25-1.5) is fitted as round, its "
    "silhouette's half-width taken for its depth behind the surface: drawn seeds 301-306 flat, "
    "9 of 12 subjects within 1 cm median (11 of 12 round), wrists up to 1.35 cm "
    "(docs/perception.md)",
)
def test_forearms_wider_than_they_are_thick(tmp_path_factory):
    """Drawn seed 302 with flat forearms (``flat``: 1.25–1.5 times as wide, in the vertical
    plane through the forearm, as thick; round, its subjects are within 0.61 cm median; flat,
    B's wrist 1.35 cm): every joint within the issue's 1 cm median and 3 cm p95, at least 90 %
    of the frames valid, no identity swap."""
    spec = draw_render_spec(302, duration=3.0, flat=True)
    tracks, _, truth = drawn_and_extracted(spec, tmp_path_factory, "flat")
    assert_within(tracks, truth, ISSUE_BOUNDS, "flat seed 302")
