"""The people tracker on drawn videos: identities through a crossing, an exit and return, and
one person hidden behind another; the torso descriptor; naming and the files written."""

from __future__ import annotations

import collections
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import linear_sum_assignment

from perception.extraction.settings import SubjectSeed
from perception.openpose import people_arms
from perception.tracking.appearance import appearance_distance, torso_descriptor
from perception.tracking.body import body_from_blazepose, keypoint_distance
from perception.tracking.output import (
    frame_json,
    read_tracks_2d,
    write_keypoint_folder,
    write_tracks_2d,
)
from perception.tracking.people import TrackedPeople, most_persistent, name_subjects
from perception.tracking.tracker import PeopleTracker
from tests.perception.drawn_people import DrawnFinder, draw_frame, drawn_people

SIZE = (640, 480)
FPS = 30.0
TRIALS = settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def run(people, rng, frames: int):
    """Track the drawn ``people``; per frame, the drawn person → tracker id (visible ones)."""
    finder = DrawnFinder(rng)
    tracker = PeopleTracker(finder)
    ids_of: list[dict[int, int | None]] = []
    for i in range(frames):
        image, labels, areas = draw_frame(people, i, SIZE, rng)
        truth = [p.keypoints(i) for p in people]
        finder.set_frame(truth, labels, areas)
        found = tracker.step(i / FPS, image)
        visible = [k for k in range(len(people)) if in_view(finder, k)]
        tids = list(found)
        cost = np.array([[keypoint_distance(found[t], truth[k]) for t in tids] for k in visible])
        frame_ids: dict[int, int | None] = dict.fromkeys(visible)
        if tids and visible:  # found people to drawn ones one to one, nearest first
            for r, c in zip(*linear_sum_assignment(np.minimum(cost, 1e6)), strict=True):
                if cost[r, c] < 0.1 * people[visible[r]].height:
                    frame_ids[visible[r]] = tids[c]
        ids_of.append(frame_ids)
    # a track found later to be someone seen before takes their id (as track_video does)
    return [{k: None if t is None else tracker.identity(t) for k, t in f.items()} for f in ids_of]


def in_view(finder: DrawnFinder, k: int) -> bool:
    """Drawn person ``k`` is in view in this frame: half its drawn area visible."""
    return finder._visible(k) >= 0.5


def assert_identities(ids_of, n_people: int, kept: float = 0.9) -> None:
    """Each drawn person keeps one id in ≥ ``kept`` of the frames it is visible in, the ids
    differ, and no id is ever given to another drawn person."""
    main = {}
    for k in range(n_people):
        given_ids = [f[k] for f in ids_of if k in f]
        counts = collections.Counter(given_ids)
        main[k], n = counts.most_common(1)[0]
        assert main[k] is not None, f"person {k} never tracked"
        assert n >= kept * len(given_ids), f"person {k}: ids {dict(counts)}"
    assert len(set(main.values())) == n_people, main
    for f in ids_of:
        for k, tid in f.items():
            others = [j for j in range(n_people) if j != k]
            assert tid is None or tid not in [main[j] for j in others], (k, tid, main)


def walk(start, end, frames, start_frame=0, end_frame=None):
    end_frame = frames if end_frame is None else end_frame
    s = np.clip((np.arange(frames) - start_frame) / max(end_frame - start_frame, 1), 0, 1)
    return np.outer(1 - s, start) + np.outer(s, end)


@TRIALS
@given(seed=st.integers(0, 2**31 - 1))
def test_two_people_crossing_keep_their_ids(seed: int):
    """A walks left to right in front of B, who walks right to left farther away (smaller and
    higher in the image, as a camera sees depth): at the crossing B is partly behind A and the
    two are at the same place in u."""
    rng = np.random.default_rng(seed)
    frames = 90
    v = rng.uniform(400, 440)
    height = rng.uniform(240, 300)
    far = rng.uniform(0.7, 0.85)  # B's size relative to A's
    people = drawn_people(
        rng,
        [walk((80, v), (560, v + 10), frames), walk((560, v - 60), (80, v - 50), frames)],
        [np.full(frames, 2.0), np.full(frames, 2.0 / far)],
        (height, far * height),
    )
    assert_identities(run(people, rng, frames), 2)


@TRIALS
@given(seed=st.integers(0, 2**31 - 1))
def test_person_who_leaves_and_comes_back_gets_the_old_id(seed: int):
    """A stands 1 s, walks out of the image on the right, stays away 1.5 s, comes back and
    stays; B stands."""
    rng = np.random.default_rng(seed)
    frames = 180
    out = walk((400, 420), (800, 420), frames, 30, 60)
    back = walk((800, 420), (420, 430), frames, 105, 140)
    path = np.where((np.arange(frames) < 90)[:, None], out, back)
    people = drawn_people(
        rng,
        [path, np.tile((150, 430), (frames, 1))],
        [np.full(frames, 2.5), np.full(frames, 2.5)],
        rng.uniform(220, 300, 2),
    )
    ids_of = run(people, rng, frames)
    assert_identities(ids_of, 2)
    assert any(0 in f for f in ids_of[:20]) and any(0 in f for f in ids_of[-10:])


@TRIALS
@given(seed=st.integers(0, 2**31 - 1))
def test_person_hidden_for_a_second_gets_the_old_id(seed: int):
    """B walks behind A, stays hidden behind A for 1 s, and walks out on the other side."""
    rng = np.random.default_rng(seed)
    frames = 120
    a = np.tile((320, 440), (frames, 1))
    b = np.where(
        (np.arange(frames) < 60)[:, None],
        walk((120, 420), (322, 420), frames, 0, 30),
        walk((322, 420), (540, 420), frames, 60, 90),
    )
    people = drawn_people(rng, [a, b], [np.full(frames, 2.0), np.full(frames, 3.0)], (300.0, 280.0))
    ids_of = run(people, rng, frames)
    hidden = [f for f in ids_of[35:55] if 1 in f]
    assert not hidden, "B is drawn fully hidden here"
    assert_identities(ids_of, 2)


@TRIALS
@given(seed=st.integers(0, 2**31 - 1))
def test_a_person_found_again_elsewhere_is_at_once_the_same_person(seed: int):
    """A jumps in the image by more than the motion gate (a stretch of video dropped, the
    camera shaken): the window where A was finds nothing, the search finds A elsewhere as a
    new track. A's old track, not seen since, is still coasting; the torsos match, so the new
    track is A at once — not two tracks of one person until the old one is given up (their
    windows then compete for A's detections; at a video's end A would stay two people)."""
    rng = np.random.default_rng(seed)
    frames, jump_at = 40, 25
    height = rng.uniform(240, 300)
    path = np.tile((rng.uniform(140.0, 160.0), 430.0), (frames, 1))
    path[jump_at:, 0] += rng.uniform(1.3, 1.5) * height
    other = np.tile((40.0, 300.0), (frames, 1))
    people = drawn_people(
        rng, [path, other], [np.full(frames, 2.0), np.full(frames, 2.5)], (height, 0.6 * height)
    )
    finder = DrawnFinder(rng)
    tracker = PeopleTracker(finder)
    before = after = None
    for i in range(frames):
        image, labels, areas = draw_frame(people, i, SIZE, rng)
        truth = [q.keypoints(i) for q in people]
        finder.set_frame(truth, labels, areas)
        found = tracker.step(i / FPS, image)
        near = [t for t, body in found.items() if keypoint_distance(body, truth[0]) < 0.1 * height]
        if near and i == jump_at - 1:
            before = tracker.identity(near[0])
        if near and jump_at + 3 <= i < jump_at + 10:  # well within the coast time (15 frames)
            after = tracker.identity(near[0])
            assert len(tracker.active) == 2, [k.id for k in tracker.active]
    assert before is not None and after == before


def test_torso_descriptor_tells_shirts_apart_and_ignores_size_and_light():
    rng = np.random.default_rng(3)
    people = drawn_people(rng, [[(200, 400)], [(450, 400)]], [[2.0], [2.0]], (250.0, 250.0))
    image, _, _ = draw_frame(people, 0, SIZE, rng)
    import cv2

    hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
    a, b = (torso_descriptor(hsv, p.keypoints(0)) for p in people)
    small = drawn_people(rng, [[(200, 400)]], [[2.0]], (150.0,))
    small[0].shirt, small[0].stripe = people[0].shirt, people[0].stripe
    image2, _, _ = draw_frame(small, 0, SIZE, rng)
    a2 = torso_descriptor(cv2.cvtColor(image2, cv2.COLOR_RGB2HSV), small[0].keypoints(0))
    assert appearance_distance(a, a) == pytest.approx(0.0, abs=1e-6)
    assert appearance_distance(a, a2) < 0.35 < appearance_distance(a, b)


def test_blazepose_landmarks_become_body25():
    landmarks = np.zeros((33, 3))
    landmarks[:, 0] = np.arange(33)
    landmarks[:, 1] = 100 + np.arange(33)
    landmarks[:, 2] = 0.9
    landmarks[13, 2] = 0.2  # left elbow hardly visible
    body = body_from_blazepose(landmarks, 0.5)
    assert body[2, 0] == 12 and body[5, 0] == 11  # shoulders: right = BlazePose 12
    assert body[1, 0] == pytest.approx(11.5)  # neck: the shoulders' midpoint
    assert body[8, 1] == pytest.approx(123.5)  # mid-hip
    assert np.isnan(body[6, 0]) and np.isnan(body[20, 0])  # hidden elbow, no small toe
    arms = people_arms({"people": [{"pose_keypoints_2d": np.nan_to_num(body).ravel().tolist()}]})[0]
    assert arms["right"][2, 0] == 16 and np.isnan(arms["left"][1, 0])


def _tracked(n_frames: int = 5) -> TrackedPeople:
    rng = np.random.default_rng(0)
    people = drawn_people(
        rng,
        [[(150, 400)] * n_frames, [(450, 400)] * n_frames],
        [[2.0] * n_frames] * 2,
        (250.0, 250.0),
    )
    kp = {
        7: np.stack([people[1].keypoints(i) for i in range(n_frames)]),
        3: np.stack([people[0].keypoints(i) for i in range(n_frames)]),
    }
    kp[7][2, :, :2] = np.nan
    kp[7][2, :, 2] = 0.0
    return TrackedPeople(np.arange(n_frames) / FPS, kp, fps=FPS)


def test_naming_by_position_and_by_seed():
    people, how = name_subjects(_tracked())
    assert people.names == {3: "A", 7: "B"} and "left" in how
    seeds = {
        "A": SubjectSeed("right", (450 - 0.11 * 250, 400 - 0.81 * 250)),
        "B": SubjectSeed("left", (150 + 0.11 * 250, 400 - 0.81 * 250)),
    }
    people, _ = name_subjects(_tracked(), seeds)
    assert people.names == {7: "A", 3: "B"}
    assert list(most_persistent(_tracked(), 1).keypoints) == [3]


def test_keypoint_folder_is_openpose_with_ids(tmp_path):
    people, how = name_subjects(_tracked())
    write_keypoint_folder(people, tmp_path / "kp", "drawn", how)
    frame2 = json.loads((tmp_path / "kp" / "000002_keypoints.json").read_text())
    assert [p["person_id"] for p in frame2["people"]] == [[3]]  # 7 not found in frame 2
    arms = people_arms(frame2)[0]
    np.testing.assert_allclose(arms["right"][0, :2], people.keypoints[3][2, 2, :2], atol=0.01)
    summary = json.loads((tmp_path / "kp" / "people.json").read_text())
    assert {p["id"]: p["frames_seen"] for p in summary["people"]} == {3: 5, 7: 4}
    assert frame_json(people, 0)["people"][1]["person_id"] == [7]
    with pytest.raises(Exception, match="not empty"):
        write_keypoint_folder(people, tmp_path / "kp", "drawn", how)


def test_tracks_2d_round_trip_and_bad_files(tmp_path):
    people, _ = name_subjects(_tracked())
    write_tracks_2d(people, tmp_path / "t.npz")
    back = read_tracks_2d(tmp_path / "t.npz")
    assert back.names == people.names
    for pid in people.keypoints:
        np.testing.assert_array_equal(back.keypoints[pid], people.keypoints[pid])
    np.savez(tmp_path / "bad.npz", t=np.zeros(3))
    with pytest.raises(Exception, match=r"bad.npz.*missing"):
        read_tracks_2d(tmp_path / "bad.npz")


def test_colour_frames_of_a_video_file_and_a_folder(tmp_path):
    import cv2

    from perception.errors import PerceptionError
    from perception.tracking.frames import ColourFrames

    rng = np.random.default_rng(5)
    images = [rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) for _ in range(6)]
    writer = cv2.VideoWriter(str(tmp_path / "v.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 25, (64, 48))
    for im in images:
        writer.write(im)
    writer.release()
    frames = list(ColourFrames(tmp_path / "v.avi"))
    assert len(frames) == 6 and frames[3].t == pytest.approx(3 / 25)
    assert frames[0].rgb.shape == (48, 64, 3)
    (tmp_path / "imgs").mkdir()
    for i, im in enumerate(images[:3]):
        cv2.imwrite(str(tmp_path / "imgs" / f"{i:03d}.png"), im)
    folder = list(ColourFrames(tmp_path / "imgs", fps=10))
    np.testing.assert_array_equal(folder[2].rgb, images[2][..., ::-1])
    (tmp_path / "bad.mp4").write_bytes(b"not a video")
    with pytest.raises(PerceptionError, match=r"bad\.mp4: not a readable video"):
        ColourFrames(tmp_path / "bad.mp4")
    (tmp_path / "imgs" / "003.png").write_bytes(b"broken")
    with pytest.raises(PerceptionError, match=r"003\.png: not a readable image"):
        list(ColourFrames(tmp_path / "imgs"))


def test_frames_read_ahead_come_in_order_and_stop_at_a_broken_one(tmp_path):
    """Frames decoded ahead on their own thread: every frame before a broken file, in order,
    then the error naming it; a reader left early does not hang."""
    import cv2

    from perception.errors import PerceptionError
    from perception.tracking.frames import READ_AHEAD, ColourFrames

    rng = np.random.default_rng(8)
    count = READ_AHEAD + 4
    images = [rng.integers(0, 255, (24, 32, 3), dtype=np.uint8) for _ in range(count)]
    for i, im in enumerate(images):
        cv2.imwrite(str(tmp_path / f"{i:03d}.png"), im)
    broken = READ_AHEAD + 1
    (tmp_path / f"{broken:03d}.png").write_bytes(b"broken")
    seen = []
    with pytest.raises(PerceptionError, match=rf"{broken:03d}\.png: not a readable image"):
        for frame in ColourFrames(tmp_path):
            seen.append(frame.index)
            np.testing.assert_array_equal(frame.rgb, images[frame.index][..., ::-1])
    assert seen == list(range(broken))
    first = next(iter(ColourFrames(tmp_path)))  # the rest never read: no hang, no error
    assert first.index == 0


def test_extract_on_a_video_or_a_folder_without_depth_points_to_track(tmp_path):
    from perception.errors import PerceptionError
    from perception.recording import RecordingFolder

    (tmp_path / "clip.mp4").write_bytes(b"x")
    with pytest.raises(PerceptionError, match=r"stiffcast track .*clip\.mp4"):
        RecordingFolder(tmp_path / "clip.mp4")
    (tmp_path / "rec" / "color").mkdir(parents=True)
    with pytest.raises(PerceptionError, match=r"no depth/ folder.*stiffcast track"):
        RecordingFolder(tmp_path / "rec")
