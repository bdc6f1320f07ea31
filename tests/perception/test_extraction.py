from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from framework.core.keypoint_tracks import load_tracks
from perception.anthropometry import FOREARM_TO_UPPER_ARM
from perception.errors import PerceptionError
from perception.extraction import SubjectSeed
from perception.extraction.depth_sampling import window_depths
from perception.extraction.identity import IdentityTracker
from perception.openpose import BODY25_ARM
from perception.pipeline import extract_recording
from perception.recording import RecordingFolder


@pytest.fixture(scope="module")
def extracted(recording):
    folder, truth = recording
    tracks, report = extract_recording(folder, progress=False)
    return tracks, report, truth


def errors(tracks, truth, name, kp):
    s, g = tracks.subjects[name], truth.subjects[name]
    return np.linalg.norm(getattr(s, kp)[s.valid] - getattr(g, kp)[s.valid], axis=1)


@pytest.mark.parametrize("kp", ["shoulder", "elbow", "wrist"])
def test_extracted_3d_within_1cm_median_3cm_p95(extracted, kp):
    """20 % depth holes and 2 px keypoint noise (the conftest recording); the elbows are
    behind the torso in about a third of the frames."""
    tracks, report, truth = extracted
    for name in ("A", "B"):
        assert report.subjects[name].valid >= 0.95 * report.subjects[name].frames
        e = errors(tracks, truth, name, kp)
        assert np.median(e) < 0.01 and np.percentile(e, 95) < 0.03


def test_elbows_behind_the_torso_are_where_the_arm_puts_them(recording, extracted):
    """The frames where the depth at the true elbow's pixel reads something more than 3 cm
    (3 σ of the sensor's noise) in front of the elbow's own surface — the torso it is drawn
    back behind, measured from the recording and its truth, not from what the extractor
    says: B's, in 30 % of the frames — have their elbows within 1.5 cm median and 3 cm p95
    of the truth (measured 0.7 / 1.4 cm)."""
    from perception.recording import RecordingFolder
    from perception.synthetic_recording import draw_render_spec
    from tests.perception.conftest import BODY_SEED

    folder, truth = recording
    tracks, _, _ = extracted
    rec = RecordingFolder(folder)
    depths = [frame.depth for frame in rec.frames(color=False)]
    bodies = draw_render_spec(BODY_SEED).bodies
    hidden_somewhere = 0
    for name in ("A", "B"):
        elbow = rec.camera_pose.to_camera(truth.subjects[name].elbow)
        uv = np.rint(rec.intrinsics.project(elbow)).astype(int)
        reading = np.array([d[v, u] for d, (u, v) in zip(depths, uv, strict=True)])
        hidden = reading < elbow[:, 2] - bodies[name].upper_arm - 0.03
        if hidden.mean() < 0.1:
            continue
        hidden_somewhere += 1
        s, g = tracks.subjects[name], truth.subjects[name]
        assert s.valid[hidden].mean() >= 0.9
        seen = hidden & s.valid
        e = np.linalg.norm(s.elbow[seen] - g.elbow[seen], axis=1)
        assert np.median(e) < 0.015 and np.percentile(e, 95) < 0.03, (name, np.median(e))
    assert hidden_somewhere  # the recording has elbows behind a torso


#: The shoulder, elbow and wrist [m] of a bent arm 2.4 m in front of the camera (optical frame),
#: and its segments' radii: upper arm 5 cm, forearm 4 cm, hand 4.5 cm.
S, E, W = np.array([-0.15, -0.05, 2.4]), np.array([0.1, 0.1, 2.45]), np.array([0.3, -0.05, 2.3])
ARM_PARTS = [(S, E, 0.05), (E, W, 0.04), (W, W, 0.045)]


def _scene(parts):
    """The arm's keypoints (3, 3) u, v, c and the depth image [m] of ``parts`` — capsules
    (a, b, radius) in the optical frame — before a wall 4 m away (typical intrinsics)."""
    from perception.camera import TYPICAL_INTRINSICS as intr
    from perception.synthetic_recording import _capsule_depth

    depth = np.full((intr.height, intr.width), 4.0)
    rays = intr.rays()
    for a, b, r in parts:
        d = _capsule_depth(rays, a, b, r)
        depth = np.where(np.isfinite(d) & (d < depth), d, depth)
    return np.column_stack([intr.project(np.stack([S, E, W])), np.ones(3)]), depth


def _radii(draw) -> tuple[float, float, float]:
    """An arm's radii [m] as people differ: upper arm 3–6 cm, forearm 70–90 % of it, the hand
    95–125 % of the forearm."""
    upper = draw(st.floats(0.03, 0.06))
    fore = upper * draw(st.floats(0.7, 0.9))
    return upper, fore, fore * draw(st.floats(0.95, 1.25))


@settings(max_examples=8, deadline=None)
@given(data=st.data())
def test_limb_widths_of_an_arm_against_a_background_and_beside_a_torso(data):
    """Seen against a wall 1.6 m behind, each segment's silhouette gives its drawn radius
    (3–6 cm upper arm, thinner forearm and hand) to a pixel. With a drawn torso just behind the
    upper arm, touching it (its surface at the arm's axis), the upper arm's width is either not
    measured (its edges are no depth steps) or still the arm's, never the torso's; the
    forearm's is measured."""
    from perception.camera import TYPICAL_INTRINSICS as intr
    from perception.extraction.limb_widths import limb_radii, plausible_site_radii

    upper, fore, hand = _radii(data.draw)
    parts = [(S, E, upper), (E, W, fore), (W, W, hand)]
    arm, depth = _scene(parts)
    radii = limb_radii(arm, depth, intr)
    # each silhouette edge is found to a pixel: every radius within 5 % or one pixel at the
    # arm's depth (3.9 mm here), whichever is larger
    pixel = np.mean([S[2], E[2], W[2]]) / intr.fx
    # at the wrist the forearm's capsule ends in its own cap: the silhouette there is the
    # wider of the forearm and the hand
    for name, radius in (("upper_arm", upper), ("forearm", fore), ("hand", max(fore, hand))):
        assert radii[name] == pytest.approx(radius, rel=0.05, abs=pixel), name
    torso = data.draw(st.floats(0.14, 0.22))
    behind, along = np.array([0.0, 0.0, torso]), 0.3 * (E - S) / np.linalg.norm(E - S)
    _, beside = _scene([*parts, (S + behind - along, E + behind + along, torso)])
    radii = limb_radii(arm, beside, intr)
    for radius in plausible_site_radii([radii], "upper_arm"):  # none, or the arm's: not the torso's
        assert radius == pytest.approx(upper, rel=0.05, abs=pixel)
    assert radii["forearm"] == pytest.approx(fore, rel=0.05, abs=pixel)


@settings(max_examples=8, deadline=None)
@given(data=st.data())
def test_a_forearm_that_narrows_toward_the_wrist_is_measured_so(data):
    """A forearm drawn as a round cone (its radius at the wrist 50–100 % of the one at the
    elbow) against a wall, in ten frames: its widths near either end (each to a pixel,
    2–3 % here) give its taper to 0.15 and its radius at the elbow to 10 %; the
    mid-forearm's radius, r (1 + τ)/2, still gives the upper arm's over the girth ratio
    where the upper arm's own width is not measurable."""
    from perception.camera import TYPICAL_INTRINSICS as intr
    from perception.extraction.limb_widths import (
        FOREARM_TAPER_FRACTIONS,
        PLAUSIBLE_RADIUS,
        limb_radii,
        measured_radii,
    )

    upper, fore, hand = _radii(data.draw)
    taper = data.draw(st.floats(0.5, 1.0))
    # a forearm thinner than an adult's near the wrist is not measured (PLAUSIBLE_RADIUS)
    assume(fore * (1 + (taper - 1) * FOREARM_TAPER_FRACTIONS[-1]) > 1.1 * PLAUSIBLE_RADIUS[0])
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    widths = []
    for _ in range(10):  # ten frames, the arm moved by a few cm: its pixels not the same
        s, e, w = (joint + rng.uniform(-0.03, 0.03, 3) for joint in (S, E, W))
        parts = [(s, e, upper), (e, w, (fore, taper * fore)), (w, w, 0.8 * hand)]
        depth = _scene(parts)[1]
        arm = np.column_stack([intr.project(np.stack([s, e, w])), np.ones(3)])
        widths.append(limb_radii(arm, depth, intr))
    radii, unmeasured, measured_taper = measured_radii(widths)
    assert "forearm" not in unmeasured
    assert measured_taper == pytest.approx(taper, abs=0.15)
    assert radii["forearm"] == pytest.approx(fore, rel=0.1)
    no_upper, _, no_upper_taper = measured_radii([{**w, "upper_arm": np.nan} for w in widths])
    mid = 0.5 * (1.0 + no_upper_taper) * no_upper["forearm"]
    assert no_upper["upper_arm"] == pytest.approx(mid / FOREARM_TO_UPPER_ARM, rel=1e-12)


@settings(max_examples=8, deadline=None)
@given(data=st.data())
def test_keypoints_off_the_limbs_are_measured_so_against_their_silhouettes(data):
    """Keypoints moved together by d px (a detector's bias) off an arm seen against a wall:
    at every site of the upper arm and the forearm the segment between them passes n·d from
    the limb's axis (n the segment's normal), which the silhouette's edges give to a pixel
    (each edge a whole pixel) — times 1 / √((1 − s)² + s²) at the site's fraction s, the
    offset's share of two independent keypoint errors; keypoints on the joints: within a
    pixel of 0; the depth given at each site is the scene's there."""
    from perception.camera import TYPICAL_INTRINSICS as intr
    from perception.extraction.limb_widths import (
        FOREARM_TAPER_FRACTIONS,
        OFFSET_SITES,
        UPPER_ARM_WIDTH_FRACTIONS,
        limb_silhouettes,
    )

    upper, fore, hand = _radii(data.draw)
    arm, depth = _scene([(S, E, upper), (E, W, fore), (W, W, hand)])
    half_px = intr.fx * fore / W[2]  # the thinner limb's half-width
    angle = data.draw(st.floats(0.0, 2 * np.pi))
    shift = data.draw(st.floats(0.0, 0.5)) * half_px * np.array([np.cos(angle), np.sin(angle)])
    moved = arm.copy()
    moved[:, :2] += shift
    _, offsets, depths = limb_silhouettes(moved, depth, intr)
    _, on_joints, _ = limb_silhouettes(arm, depth, intr)
    across, share = [], []  # n·d at each site, and the offset's share of it
    for (i, j), fractions in (
        ((0, 1), UPPER_ARM_WIDTH_FRACTIONS),
        ((1, 2), FOREARM_TAPER_FRACTIONS),
    ):
        du, dv = arm[j, :2] - arm[i, :2]
        normal = np.array([-dv, du]) / np.hypot(du, dv)
        s = np.asarray(fractions)
        across += [-(normal @ shift)] * len(s)
        share += list(np.sqrt((1 - s) ** 2 + s**2))
    assert np.isfinite(offsets).all() and np.isfinite(on_joints).all()
    assert offsets * np.array(share) == pytest.approx(np.array(across), abs=1.0)
    assert np.abs(on_joints * np.array(share)).max() <= 1.0
    # the depth at each site is the rendered surface's at that point of the moved segment
    for k, (i, j, s) in enumerate(OFFSET_SITES):
        u, v = np.rint((1 - s) * moved[i, :2] + s * moved[j, :2]).astype(int)
        assert depths[k] == pytest.approx(depth[v, u], abs=0.005), k


def test_a_measured_taper_is_said_and_kept_with_the_body():
    """The summary line says how much a limb narrows where its taper was measured, and the
    tracks file's body (``S_body``) keeps it; without one, neither mentions it."""
    from perception.extraction.report import SubjectQuality

    radii = {"forearm": 0.041, "hand": 0.04, "upper_arm": 0.05}
    tapered = SubjectQuality(
        frames=10, limb_radii=radii, limb_taper={"forearm": 0.642}, unmeasured_radii=["upper_arm"]
    )
    assert "forearm narrowing to 64 % at its distal joint" in tapered.line("A")
    # the upper arm's stand-in is the mid-forearm's radius over the girth ratio, not the
    # forearm's at the elbow that the line reports
    assert "upper_arm not measurable: the mid-forearm's / 0.8" in tapered.line("A")
    assert tapered.body_estimates()["limb_taper"] == {"forearm": 0.642}
    round_ = SubjectQuality(frames=10, limb_radii=radii, unmeasured_radii=["upper_arm"])
    assert "narrowing" not in round_.line("A") and "limb_taper" not in round_.body_estimates()
    assert "upper_arm not measurable: the forearm's / 0.8" in round_.line("A")


def test_identities_follow_continuity_not_detection_order(extracted):
    tracks, _, truth = extracted
    # the JSON lists the people in random order; a swap would put A's wrist 1 m away
    for name in ("A", "B"):
        assert errors(tracks, truth, name, "wrist").max() < 0.05


def _right_arm_at(u: float) -> dict[str, np.ndarray]:
    """One detected person: a vertical right arm at image column u, no left arm."""
    right = np.array([[u, 200, 1], [u, 250, 1], [u, 300, 1]], float)
    return {"right": right, "left": np.full((3, 3), np.nan)}


def test_identity_kept_through_a_crossing():
    seeds = {"A": SubjectSeed("right", (100.0, 200.0)), "B": SubjectSeed("right", (500.0, 200.0))}
    tracker = IdentityTracker(seeds, max_jump=150.0)
    for k in range(41):  # A moves right, B left; they cross at frame 20
        ua, ub = 100.0 + 20 * k, 500.0 - 20 * k
        people = [_right_arm_at(ub), _right_arm_at(ua)]
        if k % 2 == 0:
            people.reverse()
        out = tracker.assign(people)
        assert out["A"][0, 0] == pytest.approx(ua) and out["B"][0, 0] == pytest.approx(ub)


@settings(max_examples=20, deadline=None)
@given(
    gap=st.integers(3, 30),
    jump=st.floats(150.0, 400.0),
    ids=st.tuples(st.integers(0, 99), st.integers(0, 99)).filter(lambda p: p[0] != p[1]),
)
def test_the_backends_ids_keep_the_subjects_through_a_swap_continuity_cannot_see(gap, jump, ids):
    """A and B hidden for ``gap`` frames and back at each other's places (they crossed
    behind something): by continuity alone each would take the other's person; with the
    backend's ids (OpenPose ``person_id``, ``stiffcast track``) each keeps its own — also
    when the backend hands a person a new id, continuity then decides."""
    seeds = {"A": SubjectSeed("right", (100.0, 200.0)), "B": SubjectSeed("right", (500.0, 200.0))}
    with_ids, without = IdentityTracker(seeds, jump), IdentityTracker(seeds, jump)

    def frame(ua, ub, id_a, id_b):
        a, b = _right_arm_at(ua), _right_arm_at(ub)
        return [{**b, "id": id_b}, {**a, "id": id_a}]

    for k in range(10):
        people = frame(100.0 + k, 500.0 - k, *ids)
        with_ids.assign(people)
        without.assign([{s: p[s] for s in ("right", "left")} for p in people])
    for _ in range(gap):
        with_ids.assign([])
        without.assign([])
    swapped = frame(500.0, 100.0, *ids)  # A now where B was
    out = with_ids.assign(swapped)
    assert out["A"][0, 0] == pytest.approx(500.0) and out["B"][0, 0] == pytest.approx(100.0)
    plain = without.assign([{s: p[s] for s in ("right", "left")} for p in swapped])
    assert plain["A"] is None or plain["A"][0, 0] == pytest.approx(100.0)  # continuity: wrong
    renamed = frame(500.0, 101.0, ids[0], 100)  # B's person under a new id: continuity
    out = with_ids.assign(renamed)
    assert out["A"][0, 0] == pytest.approx(500.0) and out["B"][0, 0] == pytest.approx(101.0)


@pytest.mark.parametrize("missing", [(1, 2), (2,), (1,)])
def test_identity_kept_when_one_person_loses_keypoints_next_to_the_other(missing):
    """A and B 80 px apart (arms hanging, A to the left); A's elbow and/or wrist drop out in
    frame 10 and frames 20–21 while both drift right. Comparing detection centres, A's centre
    jumps to its shoulder (90 px up) and the next prediction runs off with that jump, so A is
    lost the frame after (the former tracker did); compared joint by joint it stays A."""
    seeds = {"A": SubjectSeed("right", (200.0, 100.0)), "B": SubjectSeed("right", (280.0, 100.0))}
    tracker = IdentityTracker(seeds, max_jump=150.0)

    def arm(u, drop=()):
        a = np.array([[u, 100, 1], [u + 10, 190, 1], [u + 20, 280, 1]], float)
        for k in drop:
            a[k, :2] = np.nan
        return {"right": a, "left": np.full((3, 3), np.nan)}

    for k in range(30):
        ua, ub = 200.0 + 2 * k, 280.0 + 2 * k
        drop = missing if k in (10, 20, 21) else ()
        people = [arm(ub), arm(ua, drop)] if k % 2 else [arm(ua, drop), arm(ub)]
        out = tracker.assign(people)
        assert out["A"] is not None and out["B"] is not None, k
        assert out["A"][0, 0] == pytest.approx(ua) and out["B"][0, 0] == pytest.approx(ub), k


def test_depth_window_skips_holes():
    depth = np.full((10, 10), np.nan)
    depth[4, 4], depth[5, 6] = 2.0, 2.2

    def keypoint_depth(d, u, v, window):
        return window_depths(d, np.array([u], float), np.array([v], float), window)[0]

    assert keypoint_depth(depth, 5.0, 5.0, 2) == pytest.approx(2.1)
    assert np.isnan(keypoint_depth(np.full((10, 10), np.nan), 5, 5, 2))
    assert np.isnan(keypoint_depth(depth, 50, 5, 2))


def _without_b(folder, tmp_path, frames):
    """A copy of the recording in which subject B is missing from the OpenPose JSON of ``frames``."""
    copy = tmp_path / "rec"
    shutil.copytree(folder, copy)
    for i in frames:
        path = copy / "openpose" / f"{i:06d}_keypoints.json"
        data = json.loads(path.read_text())
        data["people"] = [
            p
            for p in data["people"]
            if np.asarray(p["pose_keypoints_2d"]).reshape(-1, 3)[5, 0] < 320
        ]
        path.write_text(json.dumps(data))
    return copy


def test_one_person_missing_gives_invalid_frames_without_nan(recording, tmp_path):
    """A gap longer than ``max_model_gap`` (12 frames) stays invalid."""
    folder, _ = recording
    tracks, report = extract_recording(_without_b(folder, tmp_path, range(10, 30)), progress=False)
    b = tracks.subjects["B"]
    assert not b.valid[11:29].any() and b.valid[:10].all()
    assert report.subjects["B"].longest_gap >= 18
    assert not b.filled[10:30].any()
    for kp in ("shoulder", "elbow", "wrist"):
        assert np.isfinite(getattr(b, kp)).all()  # invalid frames carry zeros, never NaN
    assert tracks.subjects["A"].valid.mean() > 0.95


def test_a_gap_of_several_frames_is_filled_by_the_arm_model_and_marked(recording, tmp_path):
    """An 8-frame gap without B's keypoints: filled by the arm model's fit (its smooth motion
    and constant bones carry the joints through), marked in ``filled``, counted, within 3 cm
    of the truth, the bones kept; the file keeps the marks and the body estimates."""
    folder, truth = recording
    gap = range(20, 28)
    tracks, report = extract_recording(_without_b(folder, tmp_path, gap), progress=False)
    b, g = tracks.subjects["B"], truth.subjects["B"]
    assert b.valid[list(gap)].all() and b.filled[list(gap)].all()
    assert report.subjects["B"].model_filled >= len(gap)
    assert "by the arm model" in report.summary()
    lengths = b.body["segment_length_m"]
    for kp in ("shoulder", "elbow", "wrist"):
        error = np.linalg.norm(getattr(b, kp)[list(gap)] - getattr(g, kp)[list(gap)], axis=1)
        assert error.max() < 0.03, kp
    upper = np.linalg.norm(b.elbow[list(gap)] - b.shoulder[list(gap)], axis=1)
    np.testing.assert_allclose(upper, lengths["upper_arm"][0], rtol=0.05)  # smoothing aside
    from framework.core.keypoint_tracks import save_tracks

    again = load_tracks(save_tracks(tracks, tmp_path / "tracks.npz")).subjects["B"]
    np.testing.assert_array_equal(again.filled, b.filled)
    assert again.body == b.body
    radius, spread = again.body["limb_radius_m"]["forearm"]
    assert 0.02 < radius < 0.07 and 0.0 <= spread < radius


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (
            lambda d: (d / "openpose" / "000003_keypoints.json").write_text("{not json"),
            "not valid JSON",
        ),
        (
            lambda d: (d / "depth" / "000004.png").write_bytes(b"\x89PNG broken"),
            "not a readable PNG",
        ),
        (lambda d: (d / "color" / "000005.png").unlink(), "missing frame"),
        (  # an 8-bit depth image: its millimetres cannot be read
            lambda d: cv2.imwrite(str(d / "depth" / "000006.png"), np.zeros((480, 640), np.uint8)),
            r"depth.000006\.png: depth must be a 16-bit single-channel image, not uint8",
        ),
        (lambda d: (d / "intrinsics.yaml").write_text("fx: 1\\n"), "missing keys"),
    ],
)
def test_corrupt_inputs_raise_naming_the_file(recording, tmp_path, damage, message):
    folder, _ = recording
    copy = tmp_path / "rec"
    shutil.copytree(folder, copy)
    damage(copy)
    with pytest.raises(PerceptionError, match=message):
        extract_recording(copy, progress=False)


def test_recording_reader_pairs_and_converts(recording):
    folder, _ = recording
    rec = RecordingFolder(folder)
    assert rec.dropped == 0 and len(rec) == 80
    frame = next(rec.frames())
    assert frame.depth.dtype == float and np.isnan(frame.depth).mean() == pytest.approx(
        0.2, abs=0.02
    )
    assert frame.color.shape == (480, 640, 3) and len(frame.openpose["people"]) == 2
    assert load_tracks(folder / "ground_truth.npz").subjects["B"].side == "left"


def test_extract_cli_writes_tracks_and_reports_quality(recording, tmp_path):
    from tests.framework.test_cli import stiffcast

    folder, _ = recording
    out = stiffcast("extract", str(folder), "-o", str(tmp_path / "t.npz"), "-q")
    assert out.returncode == 0, out.stderr
    assert "subject A:" in out.stdout and "frames valid" in out.stdout
    assert load_tracks(tmp_path / "t.npz").subjects["A"].valid.all()
    out = stiffcast("plot-tracks", str(tmp_path / "t.npz"), "-o", str(tmp_path / "fig"))
    assert out.returncode == 0 and (tmp_path / "fig" / "tracks_B.png").is_file()
    out = stiffcast("extract", str(tmp_path / "nope"), "-o", str(tmp_path / "x.npz"))
    assert out.returncode == 2 and "recording folder not found" in out.stderr
    assert not (tmp_path / "x.npz").exists()


def test_video_plus_depth_folder(recording, tmp_path):
    import cv2

    folder, _ = recording
    copy = tmp_path / "rec"
    shutil.copytree(folder, copy)
    video = tmp_path / "color.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 20.0, (640, 480))
    assert writer.isOpened()
    for i in range(80):
        writer.write(cv2.imread(str(copy / "color" / f"{i:06d}.png")))
    writer.release()
    shutil.rmtree(copy / "color")
    rec = RecordingFolder(copy, video=video)
    frames = list(rec.frames())
    assert len(frames) == 80 and frames[-1].color.shape == (480, 640, 3)
    tracks, _ = extract_recording(copy, progress=False, video=video)
    assert tracks.subjects["A"].valid.mean() > 0.95
    with pytest.raises(PerceptionError, match="video file not found"):
        RecordingFolder(copy, video=tmp_path / "none.avi")


def test_task_frame_estimated_from_the_saw_line_without_camera_pose(recording, tmp_path, extracted):
    folder, truth = recording
    copy = tmp_path / "rec"
    shutil.copytree(folder, copy)
    (copy / "camera_pose.yaml").unlink()
    tracks, report = extract_recording(copy, progress=False)
    assert report.frame == "estimated" and "saw line" in report.summary()
    reference, _, _ = extracted
    # same geometry up to the frame: segment lengths agree, y runs from A to B — to 2 mm: the
    # wrists' saw plane and the torso are vertical, and without a camera pose the optical −y
    # is taken for up (this camera is pitched 4.8°; measured: 0.8 mm at most)
    for name in ("A", "B"):
        a, b = tracks.subjects[name], reference.subjects[name]
        for ja, jb in (("shoulder", "wrist"), ("shoulder", "elbow"), ("elbow", "wrist")):
            la = np.linalg.norm(getattr(a, jb) - getattr(a, ja), axis=1)
            lb = np.linalg.norm(getattr(b, jb) - getattr(b, ja), axis=1)
            np.testing.assert_allclose(la, lb, atol=2e-3)
    assert tracks.subjects["B"].wrist[:, 1].mean() > tracks.subjects["A"].wrist[:, 1].mean() + 0.5
    # the saw line is along W's y in the truth, so y motion is reproduced, centred at 0
    np.testing.assert_allclose(
        tracks.subjects["A"].wrist[:, 1].mean(), truth.subjects["A"].wrist[:, 1].mean(), atol=0.05
    )


def test_extract_cli_passes_backend_parameters_and_names_a_bad_one(recording, tmp_path):
    from tests.framework.test_cli import stiffcast

    folder, _ = recording
    out = tmp_path / "tracks.npz"
    strict = stiffcast("extract", str(folder), "-o", str(out), "-q", "--param", "threshold=0.99")
    # every keypoint's confidence is below 0.95: nobody is detected, so nothing is written
    assert strict.returncode == 1 and "too few valid frames" in strict.stderr, strict.stderr
    assert not out.exists()
    bad = stiffcast("extract", str(folder), "-o", str(tmp_path / "no.npz"), "--param", "thresold=1")
    assert bad.returncode == 2 and "backend.thresold: unknown key" in bad.stderr
    assert not (tmp_path / "no.npz").exists()


def test_extract_cli_takes_extraction_settings_and_refuses_bad_ones(recording, tmp_path):
    from tests.framework.test_cli import stiffcast

    folder, _ = recording
    out = stiffcast(
        "extract",
        str(folder),
        "-o",
        str(tmp_path / "t.npz"),
        "-q",
        "--setting",
        "max_model_gap=0",
    )
    assert out.returncode == 0, out.stderr
    assert "0 filled by the arm model" in out.stdout  # the keypoints' dropouts are left out
    bad = stiffcast(
        "extract",
        str(folder),
        "-o",
        str(tmp_path / "no.npz"),
        "--setting",
        "max_model_gap=-1",
        "--setting",
        "min_inlier_fraction=2",
    )
    assert bad.returncode == 2
    assert "settings.max_model_gap" in bad.stderr and "settings.min_inlier_fraction" in bad.stderr
    assert not (tmp_path / "no.npz").exists()


@pytest.mark.parametrize(
    ("kept", "min_valid", "code"), [(0, "0.5", 1), (0, "0.0", 1), (None, "0.5", 0)]
)
def test_extract_refuses_a_subject_valid_in_too_few_frames(
    recording, tmp_path, kept, min_valid, code
):
    """Subject B found in no frame (``kept`` 0): exit 1, one line, no file, even at
    --min-valid 0; the intact recording passes."""
    from tests.framework.test_cli import stiffcast

    folder, _ = recording
    copy = tmp_path / "rec"
    shutil.copytree(folder, copy)
    if kept == 0:
        for path in (copy / "openpose").glob("*_keypoints.json"):
            data = json.loads(path.read_text())
            data["people"] = [
                p
                for p in data["people"]
                if np.asarray(p["pose_keypoints_2d"]).reshape(-1, 3)[5, 0] < 320
            ]
            path.write_text(json.dumps(data))
    out = tmp_path / "tracks.npz"
    result = stiffcast("extract", str(copy), "-o", str(out), "--min-valid", min_valid, "-q")
    assert result.returncode == code, result.stderr
    if code:
        assert "subject(s) B (0/" in result.stderr and "nothing written" in result.stderr
        assert "Traceback" not in result.stderr and not out.exists()
    else:
        assert out.is_file()


def test_a_subject_without_an_arm_model_is_told_which_joint_was_never_read(recording, tmp_path):
    """A's wrist keypoint dropped from every frame (a detector that labels the arm the other
    way would do this): no arm model can be fitted, every frame of A is invalid, and its line
    says which joint was never read, how often each was seen, and to check the side."""
    import yaml

    folder, _ = recording
    copy = tmp_path / "rec"
    shutil.copytree(folder, copy)
    side = yaml.safe_load((copy / "subjects.yaml").read_text())["A"]["side"]
    wrist = BODY25_ARM[side]["wrist"]
    seed_u = yaml.safe_load((copy / "subjects.yaml").read_text())["A"]["seed_pixel"][0]
    for path in (copy / "openpose").glob("*_keypoints.json"):
        data = json.loads(path.read_text())
        for person in data["people"]:
            kp = np.asarray(person["pose_keypoints_2d"], float).reshape(-1, 3)
            arm = kp[list(BODY25_ARM[side].values())]
            present = arm[arm[:, 2] > 0]
            if len(present) and abs(present[:, 0].mean() - seed_u) < 150:  # A's entry
                kp[wrist] = 0.0
                person["pose_keypoints_2d"] = kp.ravel().tolist()
        path.write_text(json.dumps(data))
    tracks, report = extract_recording(copy, progress=False)
    assert not tracks.subjects["A"].valid.any() and tracks.subjects["B"].valid.mean() > 0.9
    line = report.subjects["A"].line("A")
    frames = report.subjects["A"].frames
    assert "NO ARM MODEL: its wrist never had a keypoint with a depth reading" in line
    assert (
        "wrist 0 / 0" in line
        and "is its arm's side right, and does the detector find that arm?" in line
    )
    seen, read = report.subjects["A"].unfitted["shoulder"]
    assert frames * 0.9 <= seen <= frames and 0 < read <= seen
    assert "NO ARM MODEL" not in report.subjects["B"].line("B")


def test_the_arm_models_summary_says_what_it_did(recording, tmp_path):
    """The summary gives the radii taken from subjects.yaml, the fitted torso (also in
    ``S_body``), the keypoints' noise the fit weighed them by and their persistent error off
    the limbs' silhouettes (also in ``S_body``: on these drawn keypoints, 2 px of white noise,
    the silhouettes see less than the jitter, which weighs them), and no counts of rules the
    model does not have (elbows placed on a line or moved by the bones: those zeros would be
    claims)."""
    import yaml

    folder, _ = recording
    copy = tmp_path / "rec"
    shutil.copytree(folder, copy)
    subjects = yaml.safe_load((copy / "subjects.yaml").read_text())
    subjects["A"]["body"] = {"forearm": 0.035}
    (copy / "subjects.yaml").write_text(yaml.safe_dump(subjects))
    tracks, report = extract_recording(copy, progress=False)
    summary = report.summary()
    assert "forearm from subjects.yaml" in summary
    assert "elbows occluded" not in summary and "moved by the bone lengths" not in summary
    for name in ("A", "B"):
        torso = tracks.subjects[name].body["arm_model_torso_m"]
        assert 0.05 <= torso["radius"] <= 0.3 and len(torso["axis_offset"]) == 3
        assert f"torso radius {100 * torso['radius']:.1f} cm" in summary
        body = tracks.subjects[name].body
        off, used = body["silhouette_keypoint_noise_px"], body["keypoint_noise_px"]
        assert 0.0 < off < used and used == pytest.approx(2.0, rel=0.15)
        assert f"keypoint noise {used:.1f} px (off the limbs' silhouettes {off:.1f} px)" in summary


def test_subjects_yaml_body_radii_replace_the_measured_ones(recording, tmp_path):
    """A subject's ``body`` in subjects.yaml replaces its measured radius (and moves its wrists
    by the difference); a wrong key or value is an error naming the file and the key."""
    import yaml

    folder, _ = recording
    copy = tmp_path / "rec"
    shutil.copytree(folder, copy)
    subjects = yaml.safe_load((copy / "subjects.yaml").read_text())
    base, base_report = extract_recording(copy, progress=False)
    subjects["A"]["body"] = {"forearm": 0.08, "hand": 0.08}
    (copy / "subjects.yaml").write_text(yaml.safe_dump(subjects))
    given, report = extract_recording(copy, progress=False)
    radii = report.subjects["A"].limb_radii
    assert radii["forearm"] == 0.08 and radii["hand"] == 0.08
    assert "from subjects.yaml" in report.summary()
    assert given.subjects["A"].body["given_in_subjects_yaml"] == ["forearm", "hand"]
    assert report.subjects["B"].limb_radii == base_report.subjects["B"].limb_radii
    moved = np.median(np.linalg.norm(given.subjects["A"].wrist - base.subjects["A"].wrist, axis=1))
    assert moved > 0.02  # the wrist now sits 8 cm behind its surface instead of ≈ 4.5
    for body, message in (
        ({"forarm": 0.04}, "body.forarm is not one of"),
        ({"hand": -1}, "body.hand must be a radius"),
        ({"hand": float("nan")}, "body.hand must be a radius"),
    ):
        subjects["A"]["body"] = body
        (copy / "subjects.yaml").write_text(yaml.safe_dump(subjects))
        with pytest.raises(PerceptionError, match=message) as info:
            extract_recording(copy, progress=False)
        assert "subjects.yaml" in str(info.value)


def test_joint_filter_is_consistent_and_coasts_with_growing_uncertainty():
    """Tracks drawn from the filter's own model (white acceleration 2 px/frame², 3 px noise):
    the velocity error over 300 tracks has the variance the filter claims (normalised error
    squared ≈ 1 per axis, the Kalman consistency test); a joint then unseen for 5 frames is
    predicted along its velocity and its variance grows every frame."""
    from perception.extraction.identity import JointFilter

    rng = np.random.default_rng(11)
    nees = []
    for _ in range(300):
        joint = JointFilter()
        position, velocity = rng.uniform(100, 500, 2), rng.uniform(-10, 10, 2)
        for _ in range(40):
            joint.step(position + rng.normal(scale=3.0, size=2))
            acceleration = rng.normal(scale=2.0, size=2)
            position = position + velocity + 0.5 * acceleration
            velocity = velocity + acceleration
        # the filter's velocity is that of its last update: compare with the velocity then
        nees.append((joint.x[:, 1] - (velocity - acceleration)) ** 2 / joint.P[1, 1])
    assert 0.8 < np.mean(nees) < 1.25
    variances = []
    start = joint.predicted.copy()
    for _ in range(5):
        joint.step(None)
        variances.append(joint.P[0, 0])
    assert np.all(np.diff(variances) > 0)
    np.testing.assert_allclose(joint.predicted, start + 5 * joint.x[:, 1], atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_identity_kept_through_a_noisy_crossing_with_dropouts(seed):
    """Two people cross at 12 px/frame with 2 px keypoint noise; each keypoint drops out with
    probability 0.2 and the detection order is random: no frame swaps them."""
    rng = np.random.default_rng(seed)
    seeds = {"A": SubjectSeed("right", (100.0, 200.0)), "B": SubjectSeed("right", (560.0, 210.0))}
    tracker = IdentityTracker(seeds, max_jump=150.0)

    def arm(u, v):
        a = np.array([[u, v, 1], [u + 8, v + 60, 1], [u + 15, v + 120, 1]], float)
        a[:, :2] += rng.normal(scale=2.0, size=(3, 2))
        a[rng.random(3) < 0.2, :2] = np.nan
        return {"right": a, "left": np.full((3, 3), np.nan)}

    for k in range(39):
        ua, ub = 100.0 + 12 * k, 560.0 - 12 * k
        people = [arm(ua, 200.0), arm(ub, 210.0)]
        order = rng.permutation(2)
        out = tracker.assign([people[i] for i in order])
        for name, u in (("A", ua), ("B", ub)):
            if out[name] is None:
                continue
            seen = np.isfinite(out[name][:, 0])
            offsets = np.array([0.0, 8.0, 15.0])[seen]
            assert np.all(np.abs(out[name][seen, 0] - offsets - u) < 10.0), (k, name)


@pytest.mark.parametrize("frame_rate", [15.0, 20.0, 30.0, 60.0])
def test_smoothing_passes_the_arms_motion_and_stops_the_keypoint_noise(frame_rate):
    """The keypoints' smoothing window follows the frame rate: a 2 Hz sinusoid (faster than any
    sawing stroke's arm motion) keeps ≥ 70 % of its amplitude, a 7 Hz one (keypoint jitter)
    ≤ 60 % where the frame rate can show it; white noise loses more than 40 % of its standard
    deviation."""
    from perception.extraction.smoothing import smoothed_keypoints, smoothing_window

    window = smoothing_window(2.0, frame_rate)
    assert window >= 5
    half = window // 2
    t = np.arange(0.0, 6.0, 1.0 / frame_rate)

    def inner(n: int) -> range:
        return range(half, n - half)

    def smoothed(u: np.ndarray) -> np.ndarray:
        arms = np.zeros((len(u), 3, 3))
        arms[:, :, 0], arms[:, :, 2] = u[:, None], 1.0
        return np.array(
            [smoothed_keypoints(arms[k - half : k + half + 1])[0, 0] for k in inner(len(u))]
        )

    def gain(frequency: float) -> float:  # a 5 px wave: within the fit's 8 px outlier test
        return float(np.abs(smoothed(5.0 * np.sin(2 * np.pi * frequency * t))).max()) / 5.0

    assert gain(2.0) >= 0.7
    if frame_rate >= 20.0:
        assert gain(7.0) <= 0.6
    noise = np.random.default_rng(0).normal(size=2000)
    assert smoothed(noise).std() < 0.6 * noise[half:-half].std()
    assert smoothing_window(0.0, frame_rate) == 0  # off


def _keypoint_window(
    rng: np.random.Generator, half: int, noise: float
) -> tuple[np.ndarray, np.ndarray]:
    """A (2h + 1, 3, 3) window of one arm's keypoints moving as a sawing arm does (1 Hz, 40 px
    at 20 Hz, each keypoint its own phase) with ``noise`` px of detector noise; and the truth."""
    m = np.arange(-half, half + 1) / 20.0
    phase = rng.uniform(0, 2 * np.pi, 3)
    centre = rng.uniform(100, 500, (3, 2))
    truth = centre[None] + 40.0 * np.sin(2 * np.pi * m[:, None, None] + phase[None, :, None])
    window = np.concatenate(
        [truth + noise * rng.normal(size=truth.shape), np.ones((len(m), 3, 1))], axis=2
    )
    return window, truth[half]


def test_keypoints_smoothed_over_time_are_nearer_the_joints():
    """2 px of detector noise on a 1 Hz motion: the smoothed centre keypoints are nearer the
    truth (error ≤ 0.7 of the detections'); one detection 30 px off (a momentary mix-up) does
    not pull the others' fit; a keypoint missing at the centre stays missing, and one without
    samples on both sides of the centre keeps its detection."""
    from scipy.signal import savgol_coeffs

    from perception.extraction.smoothing import smoothed_keypoints

    rng = np.random.default_rng(3)
    raw, smooth = [], []
    for _ in range(300):
        window, truth = _keypoint_window(rng, 4, 2.0)
        raw.append(np.linalg.norm(window[4, :, :2] - truth, axis=1))
        smooth.append(np.linalg.norm(smoothed_keypoints(window)[:, :2] - truth, axis=1))
    assert np.mean(smooth) <= 0.7 * np.mean(raw)
    window, truth = _keypoint_window(rng, 4, 0.0)
    clean = smoothed_keypoints(window)
    window[2, 1, :2] += 30.0
    assert np.linalg.norm(smoothed_keypoints(window)[1, :2] - clean[1, :2]) < 1.0
    plain = savgol_coeffs(9, 2, use="dot") @ window[:, 1, :2]  # the same filter, kept in
    assert np.linalg.norm(plain - clean[1, :2]) > 2.0
    window[4, 0, :2] = np.nan
    window[5:, 2, :2] = np.nan
    out = smoothed_keypoints(window)
    assert np.isnan(out[0, :2]).all()
    np.testing.assert_array_equal(out[2], window[4, 2])


def test_the_frame_rate_from_timestamps():
    from perception.extraction.smoothing import frame_rate

    t = np.arange(40) / 30.0 + np.random.default_rng(0).normal(0, 1e-3, 40)
    assert frame_rate(t) == pytest.approx(30.0, rel=0.02)
    assert np.isnan(frame_rate([0.0])) and np.isnan(frame_rate([1.0, 1.0, 1.0]))


def test_the_frames_without_a_subject_are_said_with_why():
    """Each frame without a keypoint of a subject is counted by why: found (by the backend's
    id) with every arm keypoint below the confidence threshold, not found where it was
    expected in the image, or not found while it was expected outside it (walked out); the
    summary line says so."""
    from types import SimpleNamespace

    from perception.camera import Intrinsics
    from perception.extraction.reading import FrameReader
    from perception.extraction.settings import ExtractionSettings

    intr = Intrinsics(500.0, 500.0, 160.0, 120.0, 320, 240, 0.001)
    start = np.array([[100.0, 100.0], [110.0, 140.0], [120.0, 175.0]])
    reader = FrameReader(intr, {"A": SubjectSeed("right", (100.0, 100.0))}, ExtractionSettings())
    frames = []  # (arm or None) per frame
    for _ in range(12):  # stands
        frames.append(np.column_stack([start, np.ones(3)]))
    frames += [np.full((3, 3), np.nan)] * 2  # found (its id), every keypoint below threshold
    frames += [None] * 3  # gone where it stood: inside the image
    for k in range(8):  # walks out over the right edge, 30 px a frame
        frames.append(np.column_stack([start + np.array([30.0 * k, 0.0]), np.ones(3)]))
    frames += [None] * 6  # expected beyond u = 320 px: out of the image
    depth = np.full((240, 320), 2.0)
    for i, arm in enumerate(frames):
        person = {"right": arm, "left": np.full((3, 3), np.nan), "id": 3}
        people = [] if arm is None else [person]
        reader.add(SimpleNamespace(t=i / 30.0, depth=depth), lambda f, r, p=people: p)
    quality = reader.quality["A"]
    assert quality.missing == {"not found": 3, "out of the image": 6, "low confidence": 2}
    assert "no keypoint in 11: " in quality.line("A") and "low confidence" in quality.line("A")


def test_the_subjects_fitted_side_by_side_are_fitted_as_one_after_the_other(
    recording, extracted, monkeypatch
):
    """The arm models of A and B fitted on two threads (their kernels release the GIL) give
    what fitting them on one gives, to the last bit."""
    import perception.extraction.arm_models as arm_models

    monkeypatch.setattr(arm_models, "FIT_WORKERS", 1)
    folder, _ = recording
    alone, _ = extract_recording(folder, progress=False)
    side_by_side = extracted[0]
    for name in ("A", "B"):
        a, b = alone.subjects[name], side_by_side.subjects[name]
        for key in ("shoulder", "elbow", "wrist", "valid", "filled"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
