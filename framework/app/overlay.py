r"""``stiffcast overlay RECORDING TRACKS -o overlay.mp4``: did the extractor put the elbow on the
elbow? The recording's frames with what was detected and what was fitted, side by side.

For every frame (the colour image, or the depth coloured where the recording has no colour):

* the frame's 2D detections (its OpenPose JSON, when the recording has one): each person's
  shoulder–elbow–wrist in thin grey, and the one nearest a subject's fitted shoulder in that
  subject's colour, labelled with its name (the 2D arm that subject was matched to);
* each subject's fitted 3D joints (the tracks file, in W) taken back into the camera by its
  pose and projected with the intrinsics, π(R_cᵀ (X − t_c)): filled dots and thick bones — a
  wrong depth shows as a gap between the 2D arm and the reprojected one (a depth error Δz at
  a lateral offset x moves a joint by f·x·Δz / z² px);
* frames where a subject is not valid marked in its caption (``invalid``);
* an inset per subject: its arm triangle in the plane of the arm (shoulder at the origin, the
  shoulder–wrist line along the horizontal) and its CDS (:func:`learning.cds.cds_stiffness`)
  as the ellipse of K restricted to that plane, semi-axes √λ scaled to the inset.

Encoded by PyAV (H.264) into a temporary file renamed into place when complete.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from framework.core.errors import StiffcastError
from framework.core.extras import import_extra
from framework.core.keypoint_tracks import KeypointTracks, SubjectTrack
from framework.core.npz_io import atomic_path

COLOURS = {"A": (40, 40, 220), "B": (220, 120, 30)}  # BGR
OTHER = (60, 200, 60)
INSET = 150  # [px] side of a subject's inset


def write_overlay(
    recording_path: Path,
    tracks: KeypointTracks,
    output: Path,
    fps: float | None = None,
    progress: bool = False,
    video: Path | None = None,
    camera_pose: Path | None = None,
) -> int:
    """Draw ``tracks`` over the recording at ``recording_path`` into ``output`` (.mp4); returns
    the frame count. ``fps`` defaults to the recording's frame rate; ``video`` and
    ``camera_pose`` as for ``extract`` (colour from a video file, another camera pose)."""
    from tqdm import tqdm

    from learning.cds import cds_stiffness
    from perception.camera import load_camera_pose
    from perception.pipeline import open_recording

    av = import_extra("av", "video", "overlay", "PyAV")
    recording = open_recording(Path(recording_path), video=video)
    if camera_pose is not None:
        recording.camera_pose = load_camera_pose(Path(camera_pose))
    pose, intr = recording.camera_pose, recording.intrinsics
    if pose is None:
        raise StiffcastError(
            f"{recording_path}: no camera_pose.yaml: the fitted joints (in W) cannot be projected"
        )
    cds = {n: cds_stiffness(s.shoulder, s.elbow, s.wrist) for n, s in tracks.subjects.items()}
    t_any = next(iter(tracks.subjects.values())).t
    rate = fps or (1.0 / float(np.median(np.diff(t_any))) if len(t_any) > 1 else 30.0)
    frames = 0
    with atomic_path(output) as tmp, av.open(str(tmp), mode="w", format="mp4") as container:
        stream = container.add_stream("libx264", rate=round(rate))
        stream.width, stream.height = intr.width - intr.width % 2, intr.height - intr.height % 2
        stream.pix_fmt = "yuv420p"
        for frame in tqdm(
            recording.frames(),
            total=len(recording),
            desc="overlay",
            unit="frame",
            disable=not progress,
            leave=False,
        ):
            image = _background(frame)
            _draw_detections(image, frame, tracks, pose, intr)
            for name, subject in tracks.subjects.items():
                _draw_subject(image, name, subject, cds[name], frame.t, pose, intr)
            image = image[: stream.height, : stream.width]
            rgb = np.ascontiguousarray(image[:, :, ::-1])
            for packet in stream.encode(av.VideoFrame.from_ndarray(rgb, format="rgb24")):
                container.mux(packet)
            frames += 1
        for packet in stream.encode():
            container.mux(packet)
    return frames


def _background(frame) -> np.ndarray:
    """The colour image (BGR), or the depth coloured (near warm, far cool; holes black)."""
    if frame.color is not None:
        return frame.color.copy()
    depth = frame.depth
    finite = np.isfinite(depth)
    image = np.zeros((*depth.shape, 3), np.uint8)
    if finite.any():
        lo, hi = np.percentile(depth[finite], [2, 98])
        scaled = np.clip((depth - lo) / max(hi - lo, 1e-6), 0, 1)
        coloured = cv2.applyColorMap(
            (255 * (1 - np.nan_to_num(scaled))).astype(np.uint8), cv2.COLORMAP_JET
        )
        image[finite] = coloured[finite]
    return image


def _row(subject: SubjectTrack, t: float) -> int | None:
    """The subject's row at time ``t`` (None: it has none within 1 ms)."""
    i = int(np.argmin(np.abs(subject.t - t)))
    return i if abs(subject.t[i] - t) <= 1e-3 else None


def _projected(subject: SubjectTrack, i: int, pose, intr) -> np.ndarray:
    """Shoulder, elbow, wrist of row ``i`` in pixels (3, 2): π(R_cᵀ (X − t_c))."""
    joints = np.array([subject.shoulder[i], subject.elbow[i], subject.wrist[i]])
    return intr.project(pose.to_camera(joints))


def _draw_detections(image, frame, tracks: KeypointTracks, pose, intr) -> None:
    """Every 2D arm of the frame's OpenPose JSON; a subject's nearest one in its colour."""
    if frame.openpose is None:
        return
    from perception.openpose import BODY25_ARM, people_arms

    arms = [person[side] for person in people_arms(frame.openpose) for side in BODY25_ARM]
    arms = [a for a in arms if np.isfinite(a[:, :2]).all()]
    for arm in arms:
        _arm(image, arm[:, :2], (170, 170, 170), 1, radius=2)
    for name, subject in tracks.subjects.items():
        i = _row(subject, frame.t)
        if i is None or not subject.valid[i] or not arms:
            continue
        shoulder = _projected(subject, i, pose, intr)[0]
        nearest = min(arms, key=lambda a: float(np.linalg.norm(a[0, :2] - shoulder)))
        _arm(image, nearest[:, :2], OTHER, 1, radius=3)
        cv2.putText(
            image,
            f"{name} 2D",
            _px(nearest[2, :2] + (6, -6)),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4,
            OTHER,
            1,
            cv2.LINE_AA,
        )


def _draw_subject(image, name, subject: SubjectTrack, cds, t: float, pose, intr) -> None:
    colour = COLOURS.get(name, (200, 200, 200))
    i = _row(subject, t)
    slot = list(COLOURS).index(name) if name in COLOURS else 0
    label = (8, 18 + 16 * slot)
    if i is None or not subject.valid[i]:
        cv2.putText(
            image, f"{name}: invalid", label, cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA
        )
        return
    _arm(image, _projected(subject, i, pose, intr), colour, 2, radius=4)
    cv2.putText(
        image, f"{name}: fitted 3D", label, cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA
    )
    if cds.valid[i]:
        _inset(image, slot, name, subject, i, cds.K[i], colour)


def arm_plane(shoulder, elbow, wrist) -> np.ndarray:
    """An orthonormal basis (2, 3) of the arm's plane: e₁ along shoulder→wrist, e₂ toward the
    elbow's side."""
    e1 = (wrist - shoulder) / np.linalg.norm(wrist - shoulder)
    r = elbow - shoulder
    e2 = r - (r @ e1) * e1
    norm = np.linalg.norm(e2)
    e2 = e2 / norm if norm > 1e-9 else np.cross(e1, [0.0, 0.0, 1.0])
    return np.array([e1, e2 / np.linalg.norm(e2)])


def _inset(image, slot: int, name: str, subject: SubjectTrack, i: int, K, colour) -> None:
    """The arm triangle in its plane and the CDS ellipse of K restricted to it."""
    h, w = image.shape[:2]
    x0, y0 = w - INSET * (slot + 1) - 4 * slot, h - INSET
    if x0 < 0 or y0 < 0:
        return
    box = image[y0:h, x0 : x0 + INSET]
    box[:] = (box * 0.3 + 255 * 0.7).astype(np.uint8)
    s, e, wr = subject.shoulder[i], subject.elbow[i], subject.wrist[i]
    basis = arm_plane(s, e, wr)
    points = np.array([basis @ (p - s) for p in (s, e, wr)])
    extent = max(np.abs(points).max(), 1e-3)
    scale = 0.4 * INSET / extent
    centre = np.array([INSET * 0.15, INSET * 0.5])

    def to_px(p):
        return _px(centre + np.array([p[0], -p[1]]) * scale)

    pts = [to_px(p) for p in points]
    cv2.polylines(box, [np.array(pts, np.int32).reshape(-1, 1, 2)], True, colour, 1, cv2.LINE_AA)
    for pt in pts:
        cv2.circle(box, pt, 3, colour, -1)
    planar = basis @ K @ basis.T
    eigenvalues, vectors = np.linalg.eigh(0.5 * (planar + planar.T))
    root = np.sqrt(np.clip(eigenvalues, 0, None))
    radii = root / max(root.max(), 1e-9) * 0.25 * INSET
    angle = np.linspace(0, 2 * np.pi, 40)
    curve = (vectors * radii) @ np.array([np.cos(angle), np.sin(angle)])
    wrist_px = np.array(to_px(points[2]), float)
    ellipse = (wrist_px[:, None] + np.array([[1.0], [-1.0]]) * curve).T
    cv2.polylines(
        box, [np.round(ellipse).astype(np.int32).reshape(-1, 1, 2)], True, (0, 0, 0), 1, cv2.LINE_AA
    )
    cv2.putText(
        box,
        f"{name} CDS ({subject.side} arm)",
        (4, 12),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.35,
        (0, 0, 0),
        1,
        cv2.LINE_AA,
    )


def _arm(image, points: np.ndarray, colour, thickness: int, radius: int) -> None:
    if not np.isfinite(points).all():
        return
    pts = [_px(p) for p in points]
    cv2.polylines(
        image, [np.array(pts, np.int32).reshape(-1, 1, 2)], False, colour, thickness, cv2.LINE_AA
    )
    for p in pts:
        cv2.circle(image, p, radius, colour, -1)


def _px(point) -> tuple[int, int]:
    return round(float(point[0])), round(float(point[1]))
