r"""Azure Kinect recordings (``k4arecorder``'s Matroska ``.mkv``), read with PyAV.

A recording holds a ``COLOR`` track (MJPG, NV12, YUY2 or BGRA), a ``DEPTH`` track (16-bit
big-endian, ``b16g``, millimetres along the depth camera's optical axis) and the device's
``calibration.json`` attachment. The two cameras differ, so the depth is *registered to the
colour camera*, as the SDK's ``k4a_transformation_depth_image_to_color_camera`` does:

1. **Mode-specific intrinsics** (the SDK's ``mode_specific_calibration.c``): the attachment's
   unitized (cx, cy, fx, fy) scaled to the mode's binned resolution, less its crop offset and
   half a pixel, c_x = c̃_x W_b − o_x − ½, f_x = f̃_x W_b (likewise y): the depth camera's
   mode by its image size (NFOV 640×576 / 320×288, WFOV 1024² / 512²), the colour camera's
   4:3 sensor scaled to the image width and cropped about its centre to 16:9.
2. **Depth pixels to points**: each pixel's ray undistorted through the depth camera's
   Brown–Conrady model (OpenCV's rational model: k₁…k₆, p₁, p₂), P_d = Z (x_n, y_n, 1) [m].
3. **Into the colour camera**: P_c = R P_d + t (the attachment's extrinsics, metres), projected
   through the *undistorted* colour camera (its mode-specific K, no distortion) and z-buffered
   (nearest wins), each point covering :data:`SPLAT_PX` × :data:`SPLAT_PX` pixels — a depth
   pixel spans 1.1–1.4 colour pixels at 720p.
4. **The colour image undistorted** to that same pinhole camera (a remap computed once).

Frames are the colour images with their registered depth, paired by time
(:func:`~perception.recording.pair_by_time`): the recording's intrinsics are the colour
camera's, pinhole, at the colour resolution. There is no OpenPose JSON: use an image backend
(``mediapipe``).
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
from numba import njit

from framework.core.pose_backend import Frame
from perception.camera import Intrinsics, require_depth_image
from perception.errors import PerceptionError
from perception.recording import pair_by_time, paired_images

#: The depth camera's modes by their image size: (binned resolution, crop offset) [px] of the
#: 1024 × 1024 sensor (the SDK's ``transformation_get_mode_specific_depth_camera_calibration``).
DEPTH_MODES = {
    (640, 576): ((1024, 1024), (192, 180)),  # NFOV unbinned
    (320, 288): ((512, 512), (96, 90)),  # NFOV 2×2 binned
    (1024, 1024): ((1024, 1024), (0, 0)),  # WFOV unbinned, passive IR
    (512, 512): ((512, 512), (0, 0)),  # WFOV 2×2 binned
}
#: The colour sensor's full resolution [px], 4:3; the 16:9 modes are its centre rows.
COLOR_SENSOR = (4096, 3072)
#: Side [px] of the square each registered depth point covers in the colour image.
SPLAT_PX = 2
#: A track's ``title`` in a k4arecorder file.
COLOR_TRACK, DEPTH_TRACK = "COLOR", "DEPTH"


def mode_intrinsics(unitized: np.ndarray, binned: tuple[int, int], crop: tuple[int, int]):
    """(fx, fy, cx, cy) [px] of a mode from the attachment's unitized (cx, cy, fx, fy):
    c = c̃ W_b − o − ½, f = f̃ W_b per axis (module docstring, step 1)."""
    cx, cy, fx, fy = (float(v) for v in unitized[:4])
    (wb, hb), (ox, oy) = binned, crop
    return fx * wb, fy * hb, cx * wb - ox - 0.5, cy * hb - oy - 0.5


def color_mode(width: int, height: int) -> tuple[tuple[int, int], tuple[int, int]]:
    """(binned resolution, crop offset) of the colour camera at ``width`` × ``height``: the
    4:3 sensor scaled to the width, the rows cropped about the centre."""
    binned_h = round(COLOR_SENSOR[1] * width / COLOR_SENSOR[0])
    if binned_h < height or (binned_h - height) % 2:
        raise PerceptionError(f"no Azure Kinect colour mode is {width}×{height}")
    return (width, binned_h), (0, (binned_h - height) // 2)


class Camera:
    """One camera of the calibration: its mode's pinhole K (3, 3), OpenCV distortion
    (k₁, k₂, p₁, p₂, k₃, k₄, k₅, k₆) and the pose (R, t [m]) of the depth camera in it."""

    def __init__(self, entry: dict, size: tuple[int, int], mode, where: str):
        intrinsics = entry.get("Intrinsics", {})
        if intrinsics.get("ModelType") != "CALIBRATION_LensDistortionModelBrownConrady":
            raise PerceptionError(f"{where}: lens model {intrinsics.get('ModelType')!r} unknown")
        p = np.asarray(intrinsics.get("ModelParameters", []), dtype=float)
        if len(p) < 14 or not np.isfinite(p[:14]).all():
            raise PerceptionError(f"{where}: a camera needs 14 finite model parameters")
        if p[10] != 0.0 or p[11] != 0.0:
            raise PerceptionError(f"{where}: a distortion centre off the principal point")
        fx, fy, cx, cy = mode_intrinsics(p, *mode)
        self.size = size
        self.K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        # [cx, cy, fx, fy, k1..k6, codx, cody, p2, p1] → OpenCV's (k1, k2, p1, p2, k3..k6)
        self.distortion = np.array([p[4], p[5], p[13], p[12], p[6], p[7], p[8], p[9]])
        rt = entry.get("Rt", {})
        self.R = np.asarray(rt.get("Rotation", []), dtype=float).reshape(3, 3)
        self.t = np.asarray(rt.get("Translation", []), dtype=float).reshape(3)

    @property
    def intrinsics(self) -> Intrinsics:
        """The camera as the pinhole the extraction assumes (its distortion undone)."""
        (fx, _, cx), (_, fy, cy) = self.K[0], self.K[1]
        return Intrinsics(fx, fy, cx, cy, self.size[0], self.size[1], 0.001)


def read_calibration(
    text: bytes, depth_size: tuple[int, int], color_size: tuple[int, int], where: str
) -> tuple[Camera, Camera]:
    """The (depth, colour) cameras of a ``calibration.json`` at these image sizes."""
    try:
        cameras = json.loads(text)["CalibrationInformation"]["Cameras"]
        by_location = {c["Location"]: c for c in cameras}
        depth_entry = by_location["CALIBRATION_CameraLocationD0"]
        color_entry = by_location["CALIBRATION_CameraLocationPV0"]
    except (ValueError, KeyError, TypeError) as exc:
        raise PerceptionError(f"{where}: not an Azure Kinect calibration ({exc})") from None
    if depth_size not in DEPTH_MODES:
        raise PerceptionError(
            f"{where}: no Azure Kinect depth mode is {depth_size[0]}×{depth_size[1]}"
        )
    try:
        depth = Camera(depth_entry, depth_size, DEPTH_MODES[depth_size], where)
        color = Camera(color_entry, color_size, color_mode(*color_size), where)
    except (ValueError, TypeError) as exc:  # an Rt of the wrong size
        raise PerceptionError(f"{where}: a malformed camera entry ({exc})") from None
    return depth, color


def monotone_radius(distortion: np.ndarray, limit: float = 4.0) -> float:
    """The undistorted radius r = |(x_n, y_n)| up to which the lens model's radial part
    r (1 + k₁r² + k₂r⁴ + k₃r⁶)/(1 + k₄r² + k₅r⁴ + k₆r⁶) still grows; beyond it the model
    folds back (it was fitted inside; the SDK keeps a "metric radius" for it) and a pixel
    there is not the ray the model says."""
    k1, k2, _, _, k3, k4, k5, k6 = distortion
    r = np.linspace(0.0, limit, 4001)
    r2 = r * r
    radial = r * (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    falling = np.flatnonzero((np.diff(radial) <= 0) | ~np.isfinite(radial[1:]))
    return float(r[falling[0]]) if len(falling) else limit


class DepthToColor:
    """The registration of a depth image to the colour camera (module docstring, steps 2–4);
    pixels beyond either lens model's :func:`monotone_radius` carry nothing."""

    def __init__(self, depth: Camera, color: Camera):
        self.color = color
        w, h = depth.size
        pixels = np.stack(np.meshgrid(np.arange(w), np.arange(h)), -1).reshape(-1, 1, 2)
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-12)
        normalized = cv2.undistortPoints(
            pixels.astype(np.float64), depth.K, depth.distortion, criteria=criteria
        )
        # a ray is the pixel's only where the model maps it back onto the pixel
        back, _ = cv2.projectPoints(
            np.concatenate([normalized, np.ones((len(normalized), 1, 1))], -1),
            np.zeros(3),
            np.zeros(3),
            depth.K,
            depth.distortion,
        )
        normalized = normalized.reshape(h, w, 2)
        good = (np.linalg.norm(back.reshape(h, w, 2) - pixels.reshape(h, w, 2), axis=-1) < 0.1) & (
            np.linalg.norm(normalized, axis=-1) < monotone_radius(depth.distortion)
        )
        #: each depth pixel's ray (x_n, y_n, 1) in the depth camera (h, w, 3), and where it is one
        self.rays, self.valid = np.concatenate([normalized, np.ones((h, w, 1))], -1), good
        # the camera a depth point lands in, relative to the depth camera: R, t
        self.R, self.t = color.R @ depth.R.T, color.t - color.R @ depth.R.T @ depth.t
        cw, ch = color.size
        map_x, map_y = cv2.initUndistortRectifyMap(
            color.K, color.distortion, None, color.K, (cw, ch), cv2.CV_32FC1
        )
        u, v = np.meshgrid(np.arange(cw), np.arange(ch))
        radius = np.hypot((u - color.K[0, 2]) / color.K[0, 0], (v - color.K[1, 2]) / color.K[1, 1])
        folded = radius >= monotone_radius(color.distortion)
        map_x[folded] = map_y[folded] = -1.0  # outside: black
        self.maps = (map_x, map_y)

    def depth(self, millimetres: np.ndarray) -> np.ndarray:
        """The depth image [mm, uint16, 0: none] registered to the colour camera [m, NaN: none]."""
        ok = (millimetres > 0) & self.valid
        z = millimetres[ok].astype(np.float64) * 0.001
        points = self.rays[ok] * z[:, None] @ self.R.T + self.t
        cw, ch = self.color.size
        out = np.full((ch, cw), np.inf)
        splat(points, self.color.K, out, SPLAT_PX)
        out[~np.isfinite(out)] = np.nan
        return out

    def color_image(self, image: np.ndarray) -> np.ndarray:
        """The colour image undistorted to the registered depth's pinhole camera."""
        return cv2.remap(image, *self.maps, cv2.INTER_LINEAR)


@njit(cache=True)
def splat(points: np.ndarray, K: np.ndarray, out: np.ndarray, size: int) -> None:
    """z-buffer ``points`` (N, 3) [m] of a camera into its image ``out`` (H, W) (in place, the
    nearest wins; inf: nothing), each over the ``size`` × ``size`` pixels from its own."""
    h, w = out.shape
    for i in range(points.shape[0]):
        z = points[i, 2]
        if z <= 0.0:
            continue
        u = int(np.floor(K[0, 0] * points[i, 0] / z + K[0, 2] + 0.5 - 0.5 * (size - 1)))
        v = int(np.floor(K[1, 1] * points[i, 1] / z + K[1, 2] + 0.5 - 0.5 * (size - 1)))
        for dv in range(size):
            for du in range(size):
                x, y = u + du, v + dv
                if 0 <= x < w and 0 <= y < h and z < out[y, x]:
                    out[y, x] = z


class AzureKinectRecording:
    """An Azure Kinect ``.mkv`` read as paired frames (the
    :class:`~perception.recording.Recording` protocol): colour undistorted, depth registered to
    it (module docstring)."""

    def __init__(self, path: str | Path, tolerance: float | None = None):
        self.path = Path(path)
        self.camera_pose = None
        stamps: dict[str, list[float]] = {COLOR_TRACK: [], DEPTH_TRACK: []}
        with self._open() as (container, streams):
            color, depth = streams[COLOR_TRACK], streams[DEPTH_TRACK]
            calibration = [
                s for s in container.streams if s.type == "attachment" and _is_calibration(s)
            ]
            if not calibration:
                raise PerceptionError(f"{self.path}: no calibration.json attachment")
            cameras = read_calibration(
                bytes(calibration[0].data),
                (depth.codec_context.width, depth.codec_context.height),
                (color.codec_context.width, color.codec_context.height),
                str(self.path),
            )
            for packet in container.demux(color, depth):
                if packet.pts is not None and packet.size:
                    stamps[packet.stream.metadata["title"]].append(
                        float(packet.pts * packet.time_base)
                    )
        self._registration = DepthToColor(*cameras)
        self.intrinsics = cameras[1].intrinsics
        color_t, depth_t = (np.array(stamps[k]) for k in (COLOR_TRACK, DEPTH_TRACK))
        if not len(color_t) or not len(depth_t):
            raise PerceptionError(f"{self.path}: needs colour and depth frames")
        if np.any(np.diff(color_t) <= 0) or np.any(np.diff(depth_t) <= 0):
            raise PerceptionError(f"{self.path}: frame timestamps must increase")
        self._pairs = pair_by_time(color_t, depth_t, tolerance)
        self._times = color_t
        self.dropped = len(color_t) - len(self._pairs)

    @contextlib.contextmanager
    def _open(self):
        """The file open with its COLOR and DEPTH video tracks; an unreadable file or a missing
        track is one error naming the file."""
        try:
            import av
        except ImportError:
            raise PerceptionError(
                f"{self.path}: reading Azure Kinect recordings needs PyAV: "
                "pip install 'stiffcast[video]'"
            ) from None
        try:
            container = av.open(str(self.path))
        except (av.error.FFmpegError, OSError) as exc:
            raise PerceptionError(f"{self.path}: not a readable recording ({exc})") from None
        try:
            tracks = {s.metadata.get("title"): s for s in container.streams.video}
            missing = [k for k in (COLOR_TRACK, DEPTH_TRACK) if k not in tracks]
            if missing:
                raise PerceptionError(
                    f"{self.path}: not an Azure Kinect recording (no {' or '.join(missing)} "
                    f"track; tracks {sorted(str(k) for k in tracks)})"
                )
            yield container, tracks
        except av.error.FFmpegError as exc:
            raise PerceptionError(f"{self.path}: corrupt recording ({exc})") from None
        finally:
            container.close()

    def __len__(self) -> int:
        return len(self._pairs)

    def frames(self, color: bool = True) -> Iterator[Frame]:
        """The paired frames in time order: the colour image undistorted (always decoded: the
        backends that read it are the only ones a recording without OpenPose JSON can use) and
        the depth registered to it."""
        due = 0
        with self._open() as (container, streams):
            messages = (
                (p.stream.metadata["title"], lambda n, p=p: self._decode(p, n))
                for p in container.demux(streams[COLOR_TRACK], streams[DEPTH_TRACK])
                if p.pts is not None and p.size
            )
            for colour, depth in paired_images(messages, self._pairs, (COLOR_TRACK, DEPTH_TRACK)):
                yield Frame(due, float(self._times[self._pairs[due][0]]), colour, depth)
                due += 1
        if due < len(self._pairs):
            raise PerceptionError(f"{self.path}: the recording ends before frame {due}")

    def _decode(self, packet, n: int) -> np.ndarray:
        """Colour frame ``n`` undistorted (BGR), or depth frame ``n`` registered [m]."""
        track = packet.stream.metadata["title"]
        frames = packet.decode()
        if not frames:
            raise PerceptionError(f"{self.path}: {track.lower()} frame {n} does not decode")
        frame = frames[0]
        if track == COLOR_TRACK:
            return self._registration.color_image(frame.to_ndarray(format="bgr24"))
        raw = require_depth_image(frame.to_ndarray(), f"{self.path}: depth frame {n}")
        return self._registration.depth(raw)


def _is_calibration(stream) -> bool:
    name = stream.metadata.get("filename", "") or stream.metadata.get("K4A_CALIBRATION_FILE", "")
    return name == "calibration.json"
