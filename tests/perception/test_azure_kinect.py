"""Azure Kinect recordings: a drawn scene written as k4arecorder writes it (an MJPG colour track,
a 16-bit big-endian depth track, the calibration attachment), read back with its depth
registered to the colour camera."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perception.azure_kinect import (
    COLOR_SENSOR,
    DEPTH_MODES,
    AzureKinectRecording,
    color_mode,
    mode_intrinsics,
)
from perception.errors import PerceptionError
from perception.pipeline import extract_recording

av = pytest.importorskip("av")

DEPTH_SIZE, COLOR_SIZE = (320, 288), (640, 360)  # NFOV 2×2 binned; a 4:3 sensor cropped


def camera_entry(location: str, params, sensor, rotation=None, translation=None) -> dict:
    """One camera of a calibration.json: Brown–Conrady ``params`` (14: cx, cy, fx, fy unitized,
    k₁…k₆, codx, cody, p₂, p₁), its sensor size and (with ``rotation``) its Rt."""
    entry = {
        "Location": location,
        "SensorWidth": sensor[0],
        "SensorHeight": sensor[1],
        "Intrinsics": {
            "ModelType": "CALIBRATION_LensDistortionModelBrownConrady",
            "ModelParameterCount": 14,
            "ModelParameters": [float(v) for v in params],
        },
    }
    if rotation is not None:
        entry["Rt"] = {"Rotation": list(rotation), "Translation": list(translation)}
    return entry


def drawn_calibration(rng: np.random.Generator) -> dict:
    """A calibration.json of drawn cameras: unitized intrinsics about a real device's, wide
    depth distortion (k₁ 0.3–0.6 with k₄ compensating), a colour lens of a real device's
    rational shape (k₁ 0.3–0.5, k₂ −2…−2.6, …), the colour camera 2–4 cm beside the depth
    camera, tilted 4–6° about x."""

    def camera(location, fx, fy, k, sensor):
        cx, cy = rng.uniform(0.49, 0.52, 2)
        p1, p2 = rng.normal(0, 1e-4, 2)
        return camera_entry(location, [cx, cy, fx, fy, *k, 0.0, 0.0, p2, p1], sensor)

    k1 = rng.uniform(0.3, 0.6)
    depth = camera(
        "CALIBRATION_CameraLocationD0",
        *rng.uniform(0.48, 0.50, 2),
        [k1, -0.02, 0.0, k1 + 0.35, 0.08, -0.01],
        (1024, 1024),
    )
    depth["Rt"] = {"Rotation": np.eye(3).ravel().tolist(), "Translation": [0.0, 0.0, 0.0]}
    color = camera(
        "CALIBRATION_CameraLocationPV0",
        rng.uniform(0.47, 0.49),
        rng.uniform(0.63, 0.65),
        [
            rng.uniform(0.3, 0.5),
            -rng.uniform(2.0, 2.6),
            rng.uniform(1.2, 1.6),
            rng.uniform(0.1, 0.3),
            -rng.uniform(2.0, 2.5),
            rng.uniform(1.1, 1.5),
        ],
        COLOR_SENSOR,
    )
    angle = np.deg2rad(rng.uniform(4.0, 6.0))
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])
    t = np.array([-rng.uniform(0.02, 0.04), -0.002, 0.004])
    color["Rt"] = {"Rotation": R.ravel().tolist(), "Translation": t.tolist()}
    return {"CalibrationInformation": {"Cameras": [depth, color]}}


def camera_matrices(calibration: dict):
    """Per camera (depth, colour): K of its mode, OpenCV distortion, R, t — from the drawn
    calibration by the SDK's rules, written out here independently of the reader."""
    out = []
    for entry, size in zip(
        calibration["CalibrationInformation"]["Cameras"], (DEPTH_SIZE, COLOR_SIZE), strict=True
    ):
        p = entry["Intrinsics"]["ModelParameters"]
        if size == DEPTH_SIZE:  # NFOV 2×2 binned: 512² binned, crop (96, 90)
            wb, hb, ox, oy = 512, 512, 96, 90
        else:  # the 4:3 sensor at the image width, the rows cropped about the centre
            wb, hb = size[0], size[0] * 3 // 4
            ox, oy = 0, (hb - size[1]) // 2
        K = np.array(
            [[p[2] * wb, 0, p[0] * wb - ox - 0.5], [0, p[3] * hb, p[1] * hb - oy - 0.5], [0, 0, 1]]
        )
        dist = np.array([p[4], p[5], p[13], p[12], p[6], p[7], p[8], p[9]])
        R = np.array(entry["Rt"]["Rotation"]).reshape(3, 3)
        out.append((K, dist, R, np.array(entry["Rt"]["Translation"])))
    return out


class Scene:
    """A wall at Z = ``wall`` [m] of the colour camera and a ball in front of it."""

    def __init__(self, rng):
        self.wall = rng.uniform(1.6, 2.4)
        self.centre = np.array(
            [
                rng.choice([-1, 1]) * rng.uniform(0.25, 0.35),
                rng.uniform(-0.15, 0.15),
                rng.uniform(0.9, 1.3),
            ]
        )
        self.radius = rng.uniform(0.12, 0.2)

    def depth_along(self, rays: np.ndarray) -> np.ndarray:
        """The Z [m] each ray (…, 3), z = 1, of the colour camera meets: the ball, else the wall."""
        d = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
        b = d @ self.centre
        disc = b**2 - (self.centre @ self.centre - self.radius**2)
        hit = np.where(disc > 0, b - np.sqrt(np.maximum(disc, 0)), np.inf)
        ball = hit * d[..., 2]
        return np.minimum(np.where(disc > 0, ball, np.inf), self.wall)

    def ball_points(self, step: float = 0.0015) -> np.ndarray:
        """The ball's surface, a point about every ``step`` [m] (colour-camera frame)."""
        n = int(4 * np.pi * self.radius**2 / step**2)
        g = np.random.default_rng(0).normal(size=(n, 3))
        return self.centre + self.radius * g / np.linalg.norm(g, axis=1, keepdims=True)

    def points(self, step: float = 0.003) -> np.ndarray:
        """The wall sampled every ``step`` [m] (a depth pixel is 5–8 mm wide on it) and the
        ball (colour-camera frame)."""
        half = 0.8 * self.wall  # beyond the depth camera's NFOV (±37°, ±33°)
        u = np.arange(-half, half, step)
        X, Y = np.meshgrid(u, u * 0.9)
        wall = np.stack([X, Y, np.full_like(X, self.wall)], -1).reshape(-1, 3)
        return np.concatenate([wall, self.ball_points(0.5 * step)])


def depth_image(scene: Scene, K, dist, R, t) -> np.ndarray:
    """The drawn depth camera's image [mm, uint16]: the scene's surface points put into the depth
    frame and projected forward through its distortion (cv2.projectPoints), nearest kept."""
    p_color = scene.points()
    p_depth = (p_color - t) @ R  # x_c = R x_d + t
    uv, _ = cv2.projectPoints(p_depth, np.zeros(3), np.zeros(3), K, dist)
    uv = np.rint(uv.reshape(-1, 2)).astype(int)
    w, h = DEPTH_SIZE
    z = p_depth[:, 2]
    keep = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h) & (z > 0)
    img = np.full((h, w), np.inf)
    order = np.argsort(-z[keep])  # nearest written last
    img[uv[keep][order, 1], uv[keep][order, 0]] = z[keep][order]
    return np.where(np.isfinite(img), np.rint(img * 1000), 0).astype(np.uint16)


def colour_image(scene: Scene, K, dist) -> np.ndarray:
    """The drawn colour camera's image (BGR): a grey wall, the ball white — its surface points
    projected forward through the camera's distortion (cv2.projectPoints)."""
    w, h = COLOR_SIZE
    image = np.full((h, w, 3), 100, np.uint8)
    ball = scene.ball_points()
    ball = ball[(ball - scene.centre) @ -scene.centre > 0]  # the camera's side of it
    uv, _ = cv2.projectPoints(ball, np.zeros(3), np.zeros(3), K, dist)
    uv = np.rint(uv.reshape(-1, 2)).astype(int)
    keep = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    ball = np.zeros((h, w), np.uint8)
    ball[uv[keep, 1], uv[keep, 0]] = 1
    ball = cv2.morphologyEx(ball, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))  # no speckle
    image[ball > 0] = 255
    return image


def write_k4a(
    path: Path, calibration: dict | None, colour, depths, times, tracks=("COLOR", "DEPTH")
):
    """A Matroska file as k4arecorder writes one — MJPG colour, 16-bit depth, μs timestamps,
    the calibration attached — but for the depth track's codec: lossless FFV1, where the
    recorder writes raw big-endian frames (``b16g``), which PyAV's Matroska muxer does not
    write; the reader takes any codec that decodes to 16-bit grey (the raw track read by hand
    on a real recording, docs/perception.md)."""
    from fractions import Fraction

    with av.open(str(path), "w") as out:
        streams = {}
        for title, codec, fmt, size in (
            (tracks[0], "mjpeg", "yuvj422p", COLOR_SIZE),
            (tracks[1], "ffv1", "gray16le", DEPTH_SIZE),
        ):
            s = out.add_stream(codec, rate=30)
            s.width, s.height, s.pix_fmt = *size, fmt
            s.time_base = Fraction(1, 1_000_000)
            s.metadata["title"] = title
            streams[title] = s
        if calibration is not None:
            out.add_attachment(
                "calibration.json", "application/octet-stream", json.dumps(calibration).encode()
            )
        for image, depth, t in zip(colour, depths, times, strict=True):
            for title, frame in (
                (
                    tracks[0],
                    av.VideoFrame.from_ndarray(image, format="bgr24").reformat(format="yuvj422p"),
                ),
                (tracks[1], av.VideoFrame.from_ndarray(depth, format="gray16le")),
            ):
                frame.pts, frame.time_base = round(t * 1e6), Fraction(1, 1_000_000)
                for packet in streams[title].encode(frame):
                    out.mux(packet)
        for s in streams.values():
            for packet in s.encode():
                out.mux(packet)


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_the_depth_is_registered_to_the_colour_camera(seed, tmp_path_factory):
    """A ball before a wall drawn through two drawn cameras: the depth read back at each colour
    pixel is the scene's depth along that pixel's ray (computed from the scene, not from the
    reader's registration), within 5 mm on the wall and 1 cm on the ball's centre; the ball's
    silhouette within a pixel of the drawn one; the colour image undistorted onto the same
    camera; the intrinsics the mode's."""
    rng = np.random.default_rng(seed)
    calibration = drawn_calibration(rng)
    (Kd, dd, _, _), (Kc, dc, Rc, tc) = camera_matrices(calibration)
    scene = Scene(rng)
    depth = depth_image(scene, Kd, dd, Rc, tc)
    colour = colour_image(scene, Kc, dc)
    path = tmp_path_factory.mktemp("k4a") / "recording.mkv"
    write_k4a(path, calibration, [colour, colour], [depth, depth], [0.1, 0.133])
    recording = AzureKinectRecording(path)
    assert len(recording) == 2 and recording.dropped == 0
    intr = recording.intrinsics
    assert (intr.width, intr.height) == COLOR_SIZE
    np.testing.assert_allclose(
        [intr.fx, intr.fy, intr.cx, intr.cy], Kc[[0, 1, 0, 1], [0, 1, 2, 2]], rtol=1e-9
    )
    frames = list(recording.frames())
    assert [f.t for f in frames] == pytest.approx([0.1, 0.133])
    got = frames[0].depth
    u, v = np.meshgrid(np.arange(COLOR_SIZE[0]), np.arange(COLOR_SIZE[1]))
    rays = np.stack([(u - Kc[0, 2]) / Kc[0, 0], (v - Kc[1, 2]) / Kc[1, 1], np.ones(u.shape)], -1)
    truth = scene.depth_along(rays)
    on_ball = truth < scene.wall - 0.05
    seen = np.isfinite(got)
    assert seen.mean() > 0.6  # the depth camera's field covers most of the colour image
    wall = seen & ~on_ball & (np.abs(got - scene.wall) < 0.1)
    assert wall.sum() > 0.4 * seen.sum()
    assert np.median(np.abs(got[wall] - truth[wall])) < 0.005
    core = on_ball & cv2.erode(on_ball.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    assert np.median(np.abs(got[core & seen] - truth[core & seen])) < 0.01
    found = seen & (got < scene.wall - 0.05)
    drawn = on_ball & seen
    # the silhouettes agree to about a pixel: the outline's length × 1.5 px bounds their XOR
    outline = np.count_nonzero(
        cv2.morphologyEx(drawn.astype(np.uint8), cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8))
    )
    assert np.count_nonzero(found ^ drawn) < 1.5 * outline
    # the colour image undistorted to the same camera: the white ball (off the image's centre,
    # where the lens moves it most) where the scene has it, its centre within 0.5 px
    white = frames[0].color[..., 0] > 200
    centre = [np.array([u[m].mean(), v[m].mean()]) for m in (white, on_ball)]
    assert np.linalg.norm(centre[0] - centre[1]) < 0.5


def test_the_mode_intrinsics_follow_the_sdk():
    """c = c̃ W_b − o − ½, f = f̃ W_b for every depth mode and the 16:9 colour modes."""
    unitized = np.array([0.51, 0.52, 0.49, 0.495])
    for (w, h), (binned, crop) in DEPTH_MODES.items():
        fx, fy, cx, cy = mode_intrinsics(unitized, binned, crop)
        assert (fx, fy) == (0.49 * binned[0], 0.495 * binned[1])
        assert (cx, cy) == (0.51 * binned[0] - crop[0] - 0.5, 0.52 * binned[1] - crop[1] - 0.5)
        assert w <= binned[0] and h <= binned[1]
    assert color_mode(1280, 720) == ((1280, 960), (0, 120))
    assert color_mode(3840, 2160) == ((3840, 2880), (0, 360))
    assert color_mode(2048, 1536) == ((2048, 1536), (0, 0))
    with pytest.raises(PerceptionError, match="colour mode"):
        color_mode(1280, 1000)


@pytest.mark.parametrize(
    "fault", ["no calibration", "no depth track", "bad calibration", "not a video", "openpose"]
)
def test_bad_recordings_say_what_is_wrong(fault, tmp_path):
    """Each malformed recording is one PerceptionError naming the file and what is wrong."""
    rng = np.random.default_rng(0)
    calibration = drawn_calibration(rng)
    path = tmp_path / "recording.mkv"
    colour = np.zeros((COLOR_SIZE[1], COLOR_SIZE[0], 3), np.uint8)
    depth = np.full((DEPTH_SIZE[1], DEPTH_SIZE[0]), 1500, np.uint16)
    expected = {
        "no calibration": "no calibration.json attachment",
        "no depth track": "no DEPTH track",
        "bad calibration": "not an Azure Kinect calibration",
        "not a video": "not a readable recording",
        "openpose": "use --backend mediapipe",
    }[fault]
    if fault == "not a video":
        path.write_bytes(b"\x1a\x45\xdf\xa3 not really matroska" * 10)
    else:
        write_k4a(
            path,
            None
            if fault == "no calibration"
            else {"Cameras": []}
            if fault == "bad calibration"
            else calibration,
            [colour],
            [depth],
            [0.0],
            tracks=("COLOR", "IR") if fault == "no depth track" else ("COLOR", "DEPTH"),
        )
    with pytest.raises(PerceptionError, match=expected) as info:
        if fault == "openpose":
            extract_recording(path, backend="openpose", progress=False)
        else:
            AzureKinectRecording(path)
    assert str(path) in str(info.value)


def test_extract_follows_two_people_through_an_azure_kinect_recording(tmp_path):
    """The shaded sawing scene rendered through a colour camera (640×360) and, 3.2 cm beside
    it, a depth camera (320×288; pinhole lenses), written as an Azure Kinect recording:
    ``extract`` with MediaPipe, the colour camera's pose given, seeds both people itself,
    finds them in every frame and places their joints within MediaPipe's side-view error
    (measured on this host, session 24: valid 1.00 / 1.00, shoulders 3.4 / 3.5, elbows
    3.4 / 5.4, wrists 0.8 / 3.3 cm median, A / B; the recording folder of the same colour
    view with its own depth: 4.3 / 3.3, 4.2 / 2.2, 1.8 / 2.0 cm) — a wrong depth unit, camera
    or pairing puts them off by far more. (Until session 24 the depth camera was drawn on
    the side opposite to its calibration's: the registered depth 6–8 px off the colour image,
    A's shoulder 16–24 cm behind its joint.)"""
    import dataclasses

    from framework.core.keypoint_tracks import load_tracks, save_tracks
    from perception.camera import CameraPose, Intrinsics
    from perception.synthetic_recording import RenderSpec, write_synthetic_recording

    colour_intr = Intrinsics(420.0, 420.0, 319.5, 179.5, *COLOR_SIZE)
    depth_intr = Intrinsics(210.0, 210.0, 159.5, 143.5, *DEPTH_SIZE)
    base = RenderSpec()
    motion = dataclasses.replace(base.motion, duration=2.0, rate=15.0)
    colour_spec = dataclasses.replace(base, shaded=True, intrinsics=colour_intr, motion=motion)
    t = np.array([-0.032, -0.002, 0.004])  # x_colour = x_depth + t
    pose = CameraPose.looking_at(np.array(base.camera_eye), np.array(base.camera_target))
    shift = pose.rotation @ t  # the depth camera's centre (x_colour = t there) in W
    depth_spec = dataclasses.replace(
        colour_spec,
        intrinsics=depth_intr,
        camera_eye=tuple(np.array(base.camera_eye) + shift),
        camera_target=tuple(np.array(base.camera_target) + shift),
    )
    write_synthetic_recording(tmp_path / "colour", colour_spec, progress=False)
    write_synthetic_recording(tmp_path / "depth", depth_spec, progress=False)
    colours = [cv2.imread(str(p)) for p in sorted((tmp_path / "colour" / "color").glob("*.png"))]
    depths = [
        cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        for p in sorted((tmp_path / "depth" / "depth").glob("*.png"))
    ]

    def entry(location, intr, binned, crop, sensor, rotation, translation):
        params = [
            (intr.cx + crop[0] + 0.5) / binned[0],
            (intr.cy + crop[1] + 0.5) / binned[1],
            intr.fx / binned[0],
            intr.fy / binned[1],
            *([0.0] * 10),
        ]
        return camera_entry(location, params, sensor, rotation, translation)

    identity = np.eye(3).ravel().tolist()
    calibration = {
        "CalibrationInformation": {
            "Cameras": [
                entry(
                    "CALIBRATION_CameraLocationD0",
                    depth_intr,
                    (512, 512),
                    (96, 90),
                    (1024, 1024),
                    identity,
                    [0.0] * 3,
                ),
                entry(
                    "CALIBRATION_CameraLocationPV0",
                    colour_intr,
                    (640, 480),
                    (0, 60),
                    COLOR_SENSOR,
                    identity,
                    t.tolist(),
                ),
            ]
        }
    }
    times = [round(k / 15.0, 3) for k in range(len(colours))]
    write_k4a(tmp_path / "sawing.mkv", calibration, colours, depths, times)
    tracks, report = extract_recording(
        tmp_path / "sawing.mkv",
        backend="mediapipe",
        progress=False,
        camera_pose=tmp_path / "colour" / "camera_pose.yaml",
    )
    assert "A is the sawyer at −y" in report.seeding
    truth = load_tracks(tmp_path / "colour" / "ground_truth.npz")
    bounds = {"shoulder": 0.08, "elbow": 0.07, "wrist": 0.07}
    for name in ("A", "B"):
        s, g = tracks.subjects[name], truth.subjects[name]
        assert report.subjects[name].detected >= 0.95 * report.subjects[name].frames
        assert s.valid.mean() > 0.8, name
        for joint, bound in bounds.items():
            error = np.linalg.norm(getattr(s, joint)[s.valid] - getattr(g, joint)[s.valid], axis=1)
            assert np.median(error) < bound, (name, joint, np.median(error))
    from framework.app.overlay import write_overlay  # the fitted joints over its frames

    pose_file = tmp_path / "colour" / "camera_pose.yaml"
    frames = write_overlay(
        tmp_path / "sawing.mkv", tracks, tmp_path / "o.mp4", camera_pose=pose_file
    )
    assert frames == len(colours) and (tmp_path / "o.mp4").stat().st_size > 0
    from framework.app.timeline import write_timeline  # and on a 3D timeline, with its tracks

    save_tracks(tracks, tmp_path / "tracks.npz")
    logged = write_timeline(
        tmp_path / "sawing.mkv", tmp_path / "t.rrd", tmp_path / "tracks.npz", camera_pose=pose_file
    )
    assert logged == len(colours) and (tmp_path / "t.rrd").stat().st_size > 0
