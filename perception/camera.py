r"""Pinhole camera: intrinsics, deprojection, projection, and the camera's pose in W.

A pixel (u, v) [px] with depth Z [m] along the optical axis deprojects to the optical-frame
point :math:`X = (u - c_x) Z / f_x,\ Y = (v - c_y) Z / f_y,\ Z` (x right, y down, z forward;
REP 103 "optical"). A 16-bit depth image stores Z / ``depth_scale`` (``depth_scale`` = 0.001:
millimetres; 0 = no depth, REP 118).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from numba import njit

from framework.core.input_limits import parse_yaml, regular_file, short
from perception.errors import PerceptionError


@njit(cache=True, nogil=True)
def _metres(raw: np.ndarray, scale: float, out: np.ndarray) -> None:
    for i in range(raw.size):
        out[i] = raw[i] * scale if raw[i] else np.nan


def require_depth_image(raw: np.ndarray, where: str) -> np.ndarray:
    """``raw`` if it is a depth image — 16-bit, one channel (H, W) —, else a
    :class:`PerceptionError` naming ``where`` (a file, a recording's frame) and what it is."""
    if raw.dtype != np.uint16 or raw.ndim != 2:
        raise PerceptionError(
            f"{where}: depth must be a 16-bit single-channel image, not {raw.dtype} of shape "
            f"{raw.shape}"
        )
    return raw


@dataclass(frozen=True)
class Intrinsics:
    fx: float  # [px]
    fy: float  # [px]
    cx: float  # [px]
    cy: float  # [px]
    width: int  # [px]
    height: int  # [px]
    depth_scale: float = 0.001  # [m per depth unit]

    def __post_init__(self) -> None:
        numbers = (self.fx, self.fy, self.cx, self.cy, self.depth_scale)
        if not (
            all(np.isfinite(numbers))
            and self.fx > 0
            and self.fy > 0
            and self.width > 0
            and self.height > 0
            and self.depth_scale > 0
        ):
            raise PerceptionError(
                f"invalid intrinsics {self}: fx, fy, depth_scale must be "
                f"finite and positive, cx, cy finite, the size positive"
            )

    def depth_metres(self, raw: np.ndarray, where: str = "Intrinsics.depth_metres") -> np.ndarray:
        """A 16-bit depth image (depth units) → Z = raw × ``depth_scale`` [m], float64, NaN
        where raw = 0 (no reading): one compiled pass (0.05 ms at 640×480; NumPy's multiply
        and mask, or a lookup table, take 1–3 ms there). Anything else is refused naming
        ``where`` (:func:`require_depth_image`)."""
        raw = require_depth_image(np.asarray(raw), where)
        out = np.empty(raw.shape, dtype=np.float64)
        _metres(raw.reshape(-1), self.depth_scale, out.reshape(-1))
        return out

    def deproject(self, u: np.ndarray, v: np.ndarray, z: np.ndarray) -> np.ndarray:
        """(…,) pixels and depths [m] → (…, 3) points in the optical frame [m]."""
        u, v, z = np.asarray(u, float), np.asarray(v, float), np.asarray(z, float)
        return np.stack([(u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z], axis=-1)

    def project(self, points: np.ndarray) -> np.ndarray:
        """(…, 3) optical-frame points → (…, 2) pixels (u, v)."""
        p = np.asarray(points, float)
        return np.stack(
            [self.fx * p[..., 0] / p[..., 2] + self.cx, self.fy * p[..., 1] / p[..., 2] + self.cy],
            axis=-1,
        )

    def rays(self) -> np.ndarray:
        """(H, W, 3) optical-frame directions with z = 1 through every pixel centre."""
        u, v = np.meshgrid(np.arange(self.width, dtype=float), np.arange(self.height, dtype=float))
        return np.stack(
            [(u - self.cx) / self.fx, (v - self.cy) / self.fy, np.ones_like(u)], axis=-1
        )

    def as_dict(self) -> dict:
        return {
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "width": self.width,
            "height": self.height,
            "depth_scale": self.depth_scale,
        }


#: A typical 640×480 RGB-D camera (RealSense D435-class colour intrinsics).
TYPICAL_INTRINSICS = Intrinsics(fx=615.0, fy=615.0, cx=320.0, cy=240.0, width=640, height=480)


@dataclass(frozen=True)
class CameraPose:
    """The camera's optical frame in W: p_W = rotation @ p_C + translation."""

    rotation: np.ndarray  # (3, 3)
    translation: np.ndarray  # (3,) [m]

    def __post_init__(self) -> None:
        R = np.asarray(self.rotation, float)
        t = np.asarray(self.translation, float)
        if t.shape != (3,) or not np.all(np.isfinite(t)):
            raise PerceptionError("camera translation must be 3 finite numbers [m]")
        if (
            R.shape != (3, 3)
            or not np.all(np.isfinite(R))
            or not np.allclose(R @ R.T, np.eye(3), atol=1e-6)
            or np.linalg.det(R) < 0
        ):
            raise PerceptionError("camera rotation must be a 3x3 rotation matrix")

    def to_world(self, points: np.ndarray) -> np.ndarray:
        return np.asarray(points, float) @ np.asarray(self.rotation).T + self.translation

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        return (np.asarray(points, float) - self.translation) @ np.asarray(self.rotation)

    @classmethod
    def looking_at(cls, eye: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> CameraPose:
        """Optical frame at ``eye`` with z toward ``target`` and image-up along ``up``."""
        z = np.asarray(target, float) - np.asarray(eye, float)
        z /= np.linalg.norm(z)
        x = np.cross(z, np.asarray(up, float))
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        return cls(np.column_stack([x, y, z]), np.asarray(eye, float))


def read_yaml_mapping(path: Path) -> dict:
    try:
        data = parse_yaml(regular_file(path, "YAML file").read_text(encoding="utf-8"), path)
    except FileNotFoundError:
        raise PerceptionError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise PerceptionError(f"{path}: not readable YAML ({short(str(exc))})") from None
    if not isinstance(data, dict):
        raise PerceptionError(f"{path}: expected a mapping")
    return data


def load_intrinsics(path: Path) -> Intrinsics:
    data = read_yaml_mapping(path)
    keys = ("fx", "fy", "cx", "cy", "width", "height", "depth_scale")
    missing = [k for k in keys if k not in data]
    unknown = sorted(set(data) - set(keys))
    if missing or unknown:
        raise PerceptionError(f"{path}: missing keys {missing}, unknown keys {unknown}")
    try:
        return Intrinsics(
            *(float(data[k]) for k in keys[:4]),
            int(data["width"]),
            int(data["height"]),
            float(data["depth_scale"]),
        )
    except (TypeError, ValueError) as exc:
        raise PerceptionError(f"{path}: {exc}") from None


def load_camera_pose(path: Path) -> CameraPose:
    data = read_yaml_mapping(path)
    try:
        R = np.array(data["rotation"], dtype=float).reshape(3, 3)
        t = np.array(data["translation"], dtype=float).reshape(3)
    except (KeyError, ValueError, TypeError) as exc:
        raise PerceptionError(
            f"{path}: needs 'rotation' (3x3 row-major) and 'translation' (3): {exc}"
        ) from None
    return CameraPose(R, t)
