r"""``stiffcast replay RUN -o RUN.mp4``: an episode rendered from its log, without re-simulating.

The run folder's ``config.resolved.yaml`` rebuilds the scene (the same URDFs, saw and wood) in
a headless PyBullet client; each video frame takes the log row nearest its time and poses the
arms from the logged joint angles ``S_q``, the saw from ``saw_position``/``saw_rotation`` and
the kerf floor from ``cut_depth``. PyBullet's TinyRenderer draws it (no display needed); on top,
projected with the same camera (a 3D point p goes to pixels through the renderer's view and
projection matrices, x_clip = P V [p, 1]):

* each hand's desired (hollow) and actual (filled) TCP;
* its measured force F_τ (``S_reactive_force``) as an arrow, ``force_scale`` m per N;
* its commanded Cartesian stiffness as an ellipsoid about the TCP: the principal axes of K
  scaled by √λ_i · ``stiffness_scale`` (so a learned K_y swells and shrinks stroke by stroke),
  drawn as its three principal sections;
* the leader of the current stroke (from the measured forces, :func:`sim.metrics.stroke_leaders`)
  in red, the other robot in blue; a caption with time, stroke, phase, leader and each hand's
  z tracking error.

Frames are encoded by PyAV (FFmpeg inside its wheel; H.264) into a temporary file renamed
into place when complete (:func:`framework.core.npz_io.atomic_path`), so a failed replay leaves
no half-written video.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from framework.core.extras import import_extra
from framework.core.npz_io import atomic_path
from sim._pybullet import p, xyzw
from sim.episode_log import read_run

LEADER_COLOUR = (220, 40, 40)  # RGB
FOLLOWER_COLOUR = (40, 90, 220)
NEUTRAL_COLOUR = (90, 90, 90)


@dataclass(frozen=True)
class ReplayCamera:
    """Where the replay looks from: yaw/pitch [deg] about the target, distance [m]."""

    target: tuple[float, float, float] | None = None  # default: the wood's top centre
    distance: float = 2.5
    yaw_deg: float = 80.0
    pitch_deg: float = -18.0
    width: int = 640
    height: int = 480
    fov_deg: float = 50.0


@dataclass(frozen=True)
class ReplaySettings:
    """Frame rate [1/s], playback speed (2: twice real time), overlay scales."""

    fps: float = 30.0
    speed: float = 1.0
    force_scale: float = 0.01  # [m/N] arrow length per newton
    stiffness_scale: float = 0.004  # [m/√(N/m)] ellipsoid semi-axis per √(N/m)


class _Projector:
    """W → pixels through the renderer's column-major view and projection matrices."""

    def __init__(self, view: list[float], projection: list[float], width: int, height: int):
        self.matrix = np.array(projection).reshape(4, 4).T @ np.array(view).reshape(4, 4).T
        self.width, self.height = width, height

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) [m] → (N, 2) pixel coordinates (NaN behind the camera)."""
        points = np.atleast_2d(points)
        clip = np.c_[points, np.ones(len(points))] @ self.matrix.T
        w = np.where(clip[:, 3] > 1e-6, clip[:, 3], np.nan)
        ndc = clip[:, :2] / w[:, None]
        return np.c_[(ndc[:, 0] + 1) * 0.5 * self.width, (1 - ndc[:, 1]) * 0.5 * self.height]


def ellipsoid_sections(centre: np.ndarray, K: np.ndarray, scale: float, n: int = 48):
    """The three principal sections of the stiffness ellipsoid about ``centre`` [m]: semi-axes
    √λ_i · scale along K's eigenvectors; a list of three (n, 3) closed curves."""
    eigenvalues, vectors = np.linalg.eigh(0.5 * (K + K.T))
    axes = vectors * (np.sqrt(np.clip(eigenvalues, 0.0, None)) * scale)
    angle = np.linspace(0.0, 2.0 * math.pi, n)
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    return [centre + c * axes[:, i] + s * axes[:, j] for i, j in ((0, 1), (1, 2), (0, 2))]


def render_replay(
    run: Path,
    output: Path,
    camera: ReplayCamera = ReplayCamera(),
    settings: ReplaySettings = ReplaySettings(),
    progress: bool = False,
) -> int:
    """Render the episode of run folder ``run`` to ``output`` (.mp4); returns the frame count."""
    from tqdm import tqdm

    av = import_extra("av", "video", "replay", "PyAV")
    log, config = read_run(run)
    frames = _frame_rows(log["t"], settings)
    from sim.metrics import stroke_leaders
    from sim.setup import build_scene
    from sim.world import SawingWorld

    scene = build_scene(config)
    world = SawingWorld(config, scene.saw_start, scene.initial_q)
    leaders = dict(enumerate(stroke_leaders(log)))
    try:
        view, projection = _camera_matrices(config, camera)
        project = _Projector(view, projection, camera.width, camera.height)
        with atomic_path(output) as tmp, av.open(str(tmp), mode="w", format="mp4") as container:
            stream = container.add_stream("libx264", rate=round(settings.fps))
            stream.width, stream.height, stream.pix_fmt = camera.width, camera.height, "yuv420p"
            for row in tqdm(frames, desc="replay", unit="frame", disable=not progress, leave=False):
                image = _render_row(world, log, row, view, projection, camera)
                _draw_overlays(image, log, row, project, leaders, settings)
                for packet in stream.encode(av.VideoFrame.from_ndarray(image, format="rgb24")):
                    container.mux(packet)
            for packet in stream.encode():
                container.mux(packet)
    finally:
        world.close()
    return len(frames)


def _frame_rows(t: np.ndarray, settings: ReplaySettings) -> np.ndarray:
    """The log row nearest each frame's time, t_f = t_0 + f · speed / fps."""
    times = np.arange(t[0], t[-1] + 1e-9, settings.speed / settings.fps)
    return np.clip(np.searchsorted(t, times), 0, len(t) - 1)


def _camera_matrices(config, camera: ReplayCamera):
    target = camera.target if camera.target is not None else tuple(config.world.wood.position)
    view = p.computeViewMatrixFromYawPitchRoll(
        list(target), camera.distance, camera.yaw_deg, camera.pitch_deg, 0.0, 2
    )
    projection = p.computeProjectionMatrixFOV(
        camera.fov_deg, camera.width / camera.height, 0.05, 10.0
    )
    return view, projection


def _render_row(world, log, row: int, view, projection, camera: ReplayCamera) -> np.ndarray:
    """Pose the scene as logged at ``row`` and render it (RGB, uint8)."""
    pb = world._pb
    for name, robot in world.robots.items():
        for j, angle in enumerate(log[f"{name}_q"][row]):
            pb.resetJointState(robot, j, float(angle), 0.0)
    rotation = log["saw_rotation"][row]
    pb.resetBasePositionAndOrientation(world.saw, log["saw_position"][row].tolist(), xyzw(rotation))
    world.move_floor(float(log["cut_depth"][row]))
    _, _, rgba, _, _ = pb.getCameraImage(
        camera.width, camera.height, view, projection, renderer=p.ER_TINY_RENDERER
    )
    return np.ascontiguousarray(np.reshape(rgba, (camera.height, camera.width, 4))[:, :, :3])


def _draw_overlays(image, log, row: int, project, leaders: dict, settings: ReplaySettings):
    stroke = int(log["stroke"][row])
    leader = leaders.get(stroke, "-") if stroke >= 0 else "-"
    for name in "AB":
        colour = (
            NEUTRAL_COLOUR
            if leader == "-"
            else LEADER_COLOUR
            if name == leader
            else FOLLOWER_COLOUR
        )
        x = log[f"{name}_position"][row]
        for curve in ellipsoid_sections(
            x, log[f"{name}_stiffness_commanded"][row], settings.stiffness_scale
        ):
            _polyline(image, project(curve), colour, 1)
        tip = x + settings.force_scale * np.nan_to_num(log[f"{name}_reactive_force"][row])
        start, end = project(np.array([x, tip]))
        if np.isfinite([*start, *end]).all():
            cv2.arrowedLine(image, _px(start), _px(end), colour, 2, tipLength=0.25)
        desired, actual = project(np.array([log[f"{name}_desired"][row], x]))
        if np.isfinite([*desired, *actual]).all():
            cv2.circle(image, _px(desired), 6, colour, 1)
            cv2.circle(image, _px(actual), 3, colour, -1)
    phase = str(log["phase_names"][int(log["phase"][row])]) if "phase_names" in log else ""
    caption = (
        f"t {log['t'][row]:5.2f} s  stroke {stroke if stroke >= 0 else '-'}  {phase}  "
        f"leader {leader}  e_z A {log['A_error'][row][2] * 100:+.1f} B "
        f"{log['B_error'][row][2] * 100:+.1f} cm"
    )
    cv2.rectangle(image, (0, 0), (image.shape[1], 22), (255, 255, 255), -1)
    cv2.putText(image, caption, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)


def _polyline(image, points: np.ndarray, colour, thickness: int) -> None:
    finite = np.isfinite(points).all(axis=1)
    if finite.sum() >= 2:
        pts = np.round(points[finite]).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(image, [pts], True, colour, thickness, cv2.LINE_AA)


def _px(point: np.ndarray) -> tuple[int, int]:
    return round(float(point[0])), round(float(point[1]))
