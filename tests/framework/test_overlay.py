"""``stiffcast overlay``: the fitted joints drawn where the camera saw them, invalid frames
without them, the arm's plane, clear errors and no half-written file."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

av = pytest.importorskip("av")

from framework.app.cli import main  # noqa: E402
from framework.app.overlay import COLOURS, _draw_subject, _projected, arm_plane, write_overlay  # noqa: E402
from framework.core.errors import StiffcastError  # noqa: E402
from framework.core.keypoint_tracks import KeypointTracks, save_tracks  # noqa: E402
from perception.recording import RecordingFolder  # noqa: E402
from perception.synthetic_recording import RenderSpec, write_synthetic_recording  # noqa: E402


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    base = RenderSpec()
    spec = dataclasses.replace(base, motion=dataclasses.replace(base.motion, duration=0.5))
    folder = tmp_path_factory.mktemp("overlay") / "rec"
    truth = write_synthetic_recording(folder, spec, progress=False)
    return folder, truth


def test_the_video_has_every_frame_of_the_recording(recording, tmp_path):
    folder, truth = recording
    out = tmp_path / "overlay.mp4"
    tracks = save_tracks(truth, tmp_path / "tracks.npz")
    assert main(["overlay", str(folder), str(tracks), "-o", str(out), "-q"]) == 0
    with av.open(str(out)) as container:
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    recording_ = RecordingFolder(folder)
    assert len(frames) == len(recording_) == len(truth.subjects["A"].t)
    assert frames[0].shape == (recording_.intrinsics.height, recording_.intrinsics.width, 3)
    assert not list(tmp_path.glob(".*.tmp"))


def test_the_fitted_joints_are_drawn_where_they_project_and_not_on_invalid_frames(recording):
    folder, truth = recording
    rec = RecordingFolder(folder)
    subject = truth.subjects["A"]
    i = len(subject.t) // 2
    pixels = _projected(subject, i, rec.camera_pose, rec.intrinsics)
    colour = np.array(COLOURS["A"])
    for valid in (True, False):
        image = np.full((rec.intrinsics.height, rec.intrinsics.width, 3), 255, np.uint8)
        track = dataclasses.replace(subject, valid=np.full(len(subject.t), valid))
        _draw_subject(
            image,
            "A",
            track,
            _no_cds(len(subject.t)),
            subject.t[i],
            rec.camera_pose,
            rec.intrinsics,
        )
        for u, v in np.round(pixels).astype(int):
            drawn = np.array_equal(image[v, u], colour)
            assert drawn == valid, (valid, u, v)


def test_a_depth_error_moves_the_reprojected_joint_by_f_x_dz_over_z_squared(recording):
    """What the overlay makes visible: a wrist fitted Δz deeper along the optical axis lands
    f·x·Δz/z² px nearer the principal point (first order)."""
    folder, truth = recording
    rec = RecordingFolder(folder)
    pose, intr = rec.camera_pose, rec.intrinsics
    subject = truth.subjects["A"]
    i, dz = 0, 0.05
    optical = pose.to_camera(subject.wrist[i][None])[0]
    moved = dataclasses.replace(subject, wrist=subject.wrist.copy())
    moved.wrist[i] = pose.to_world((optical + np.array([0.0, 0.0, dz]))[None])[0]
    du = _projected(moved, i, pose, intr)[2, 0] - _projected(subject, i, pose, intr)[2, 0]
    expected = -intr.fx * optical[0] * dz / optical[2] ** 2
    assert abs(du - expected) < 0.1 * abs(expected) + 0.05


@pytest.mark.parametrize("seed", range(10))
def test_the_arm_plane_keeps_the_triangle(seed):
    rng = np.random.default_rng(seed)
    s, e, w = rng.normal(size=(3, 3))
    basis = arm_plane(s, e, w)
    np.testing.assert_allclose(basis @ basis.T, np.eye(2), atol=1e-12)
    flat = [basis @ (p - s) for p in (s, e, w)]
    for a, b, p, q in ((0, 1, s, e), (1, 2, e, w), (0, 2, s, w)):
        np.testing.assert_allclose(np.linalg.norm(flat[a] - flat[b]), np.linalg.norm(p - q))
    assert flat[1][1] > 0  # the elbow on the positive side


def test_without_a_camera_pose_it_says_so_and_writes_nothing(recording, tmp_path):
    folder, truth = recording
    bare = tmp_path / "rec"
    bare.mkdir()
    for item in folder.iterdir():
        if item.name != "camera_pose.yaml":
            (bare / item.name).symlink_to(item)
    with pytest.raises(StiffcastError, match=r"no camera_pose.yaml"):
        write_overlay(bare, KeypointTracks(truth.subjects), tmp_path / "o.mp4")
    assert not (tmp_path / "o.mp4").exists()


def test_extract_writes_the_overlay_too(recording, tmp_path):
    folder, _ = recording
    out = tmp_path / "o.mp4"
    code = main(
        ["extract", str(folder), "-o", str(tmp_path / "t.npz"), "--overlay", str(out), "-q"]
    )
    assert code == 0 and out.stat().st_size > 0


def _no_cds(n: int):
    from learning.cds import CDSResult

    zeros = np.zeros(n)
    return CDSResult(
        np.zeros((n, 3, 3)), np.zeros((n, 3)), np.zeros((n, 3, 3)), np.zeros(n, bool), zeros, zeros
    )


def test_without_colour_the_depth_is_shown_coloured_with_its_holes_black():
    from types import SimpleNamespace

    from framework.app.overlay import _background

    depth = np.linspace(0.8, 3.0, 48 * 64).reshape(48, 64)
    depth[10:20, 10:20] = np.nan
    image = _background(SimpleNamespace(color=None, depth=depth))
    assert image.shape == (48, 64, 3) and image.dtype == np.uint8
    assert not image[10:20, 10:20].any()
    assert image[~np.isnan(depth)].any(axis=1).all()
    assert not np.array_equal(image[0, 0], image[-1, -1])  # near and far differ
