"""The depth readings the arm model is fitted to: pixels along and across each detected
segment and around the shoulder, their depth, and how likely each is of the limb at all (its
silhouette); a first lift of each frame."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from perception.arm_model.settings import ArmFitSettings


@dataclass(frozen=True)
class DepthSamples:
    """The depth readings of every frame's arm, fixed before the fit.

    Attributes:
        frame, part: (N,) frame index and part (0 upper arm, 1 forearm, 2 shoulder sphere).
        ray: (N, 3) the pixel's ray (x/z, y/z, 1) in the optical frame.
        depth: (N,) measured z [m].
        weight: (N,) how likely the reading is of the limb's own surface, from its
            silhouette (:func:`silhouette_weight`; 1 for the shoulder's).
    """

    frame: np.ndarray
    part: np.ndarray
    ray: np.ndarray
    depth: np.ndarray
    weight: np.ndarray

    FIELDS = ("frame", "part", "ray", "depth", "weight")

    @classmethod
    def concatenate(cls, parts: list[DepthSamples], offsets: list[int]) -> DepthSamples:
        """The samples of several frames as one set, frame indices shifted by ``offsets``."""
        if not parts:
            return cls(*(np.zeros(0, int),) * 2, np.zeros((0, 3)), np.zeros(0), np.zeros(0))
        fields = {f: np.concatenate([getattr(p, f) for p in parts]) for f in cls.FIELDS}
        fields["frame"] = np.concatenate([p.frame + o for p, o in zip(parts, offsets, strict=True)])
        return cls(**fields)


@njit(cache=True, nogil=True)
def silhouette_weight(
    depth: np.ndarray, context: np.ndarray, radius: np.ndarray, floor: float
) -> np.ndarray:
    r"""How likely a reading z on a limb is of the limb itself, from what surrounds it:
    w = f + (1 − f) clip((min(z_left, z_right) − z) / r, 0, 1), z_left/right (``context``
    (N, 2)) the readings past the limb's edges on either side (:func:`surroundings`; NaN:
    none — nothing within the sensor's reach, as deep as a reading can be), r the limb's
    radius [m], f the ``floor``. A limb is a solid in front of what is behind it: its
    silhouette is a step back on both sides. A reading continuous with a side's surroundings
    is of a surface wider than the limb — a torso, the saw, the other person in front of it —
    and says little of where the limb is behind it: only ``floor``, the chance that it is the
    limb's own after all (an arm hanging beside the chest at its depth, a step under the
    sensor's resolution)."""
    out = np.empty(len(depth))
    for i in range(len(depth)):
        near = np.inf
        for side in range(context.shape[1]):
            if np.isfinite(context[i, side]):
                near = min(near, context[i, side])
        out[i] = floor + (1.0 - floor) * min(max((near - depth[i]) / radius[i], 0.0), 1.0)
    return out


def sample_depths(
    keypoints: np.ndarray,
    depths,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    settings: ArmFitSettings,
    radius_px: np.ndarray,
) -> DepthSamples:
    """Pixels along and across each detected segment, and around the shoulder, with their
    depth (NaN and 0 readings dropped) and silhouette weight. ``keypoints`` (T, 3, 3) u, v, c
    (NaN: missing); ``depths[t]`` the frame's depth image [m] (NaN or 0: no reading);
    ``radius_px`` (T, 2) each segment's radius in pixels, for the across offsets."""
    out = []
    for t in range(len(keypoints)):
        part, pixels, z, weight = _frame_samples(
            np.ascontiguousarray(keypoints[t, :, :2], dtype=float),
            np.asarray(radius_px[t], float),
            np.asarray(settings.along, float),
            np.asarray(settings.across_radii, float),
            float(settings.shoulder_samples_px),
            float(settings.edge_step),
            float(settings.limb_width),
            depths[t],
            fx,
            settings.continuous_weight,
        )
        ray = np.column_stack(
            [(pixels[:, 0] - cx) / fx, (pixels[:, 1] - cy) / fy, np.ones(len(part))]
        )
        out.append(DepthSamples(np.full(len(part), t), part, ray, z, weight))
    return DepthSamples.concatenate(out, [0] * len(out))


@njit(cache=True, nogil=True)
def _depth_at(image: np.ndarray, u: float, v: float) -> float:
    """The reading [m] at the pixel nearest (u, v); NaN outside the image, at a NaN pixel and
    where there is no reading (NaN or ≤ 0)."""
    if not (abs(u) < 1e9 and abs(v) < 1e9):  # also NaN
        return np.nan
    ui, vi = int(np.rint(u)), int(np.rint(v))
    if ui < 0 or vi < 0 or vi >= image.shape[0] or ui >= image.shape[1]:
        return np.nan
    z = float(image[vi, ui])
    return z if z > 0.0 else np.nan


@njit(cache=True, nogil=True)
def surroundings(
    image: np.ndarray,
    u: float,
    v: float,
    nx: float,
    ny: float,
    radius_px: float,
    fx: float,
    edge_step: float,
    limb_width: float,
) -> np.ndarray:
    """What a limb seen at pixel (u, v) stands in front of, either side (2,) [m]: the
    surface the pixel's reading z₀ is on ends, walking out pixel by pixel along ∓(nx, ny)
    (the normal, ``radius_px`` long), at the first reading more than ``edge_step`` radii
    behind z₀ (r = radius_px z₀ / fx; holes are walked over); past it, the deepest reading
    within a radius. A side whose walk leaves the image's readings for good is NaN (as deep
    as can be). Where that surface is wider than ``limb_width`` radii edge to edge, or a side
    has no edge within that width, the surface is wider than a limb — a torso, the other
    person — and both sides are z₀ (continuous). Found from the depth alone, the edges do not
    depend on where across the limb the detector put its keypoints."""
    out = np.full(2, np.nan)
    z0 = _depth_at(image, u, v)
    if not np.isfinite(z0):
        return out
    ux, uy = nx / radius_px, ny / radius_px
    step = edge_step * radius_px * z0 / fx
    reach = int(np.ceil(limb_width * radius_px))
    edge = np.zeros(2)
    for s in range(2):
        side = -1.0 if s == 0 else 1.0
        hole_from = 0
        for k in range(1, reach + 1):
            z = _depth_at(image, u + side * k * ux, v + side * k * uy)
            if not np.isfinite(z):
                hole_from = k if hole_from == 0 else hole_from
                continue
            hole_from = 0
            if z - z0 > step:
                edge[s] = k
                for kk in range(k + 1, k + int(np.ceil(radius_px)) + 1):
                    zz = _depth_at(image, u + side * kk * ux, v + side * kk * uy)
                    if np.isfinite(zz) and zz > z:
                        z = zz
                out[s] = z
                break
        if edge[s] == 0 and hole_from > 0:
            edge[s] = hole_from  # no reading from there on: as deep as can be (NaN)
    if edge[0] == 0 or edge[1] == 0 or edge[0] + edge[1] > limb_width * radius_px:
        out[:] = z0
    return out


@njit(cache=True, nogil=True)
def _frame_samples(uv, radius_px, along, across, half, edge_step, limb_width, image, fx, floor):
    """One frame's samples (part (N,), pixels (N, 2), z (N,), weight (N,)), readings only:
    along each detected segment (parts 0, 1) at ``along`` fractions and ``across`` radii
    (``radius_px`` (2,) [px]) either side, weighted by their surroundings (past the edges of
    the surface each sample's reading is on, :func:`surroundings`, :func:`silhouette_weight`);
    and a 3×3 grid of spacing ``half`` [px] around the shoulder (part 2: no surroundings,
    weight 1)."""
    n_max = 2 * len(along) * len(across) + 9
    part = np.empty(n_max, np.int64)
    pixels = np.empty((n_max, 2))
    z = np.empty(n_max)
    sides = np.full((n_max, 2), np.nan)  # each sample's surroundings, left and right [m]
    radius = np.empty(n_max)  # its limb's radius at its depth [m]
    n = 0
    for p in range(2):
        if not (np.isfinite(uv[p]).all() and np.isfinite(uv[p + 1]).all()):
            continue
        dx, dy = uv[p + 1, 0] - uv[p, 0], uv[p + 1, 1] - uv[p, 1]
        length = np.sqrt(dx * dx + dy * dy)
        if length < 1.0:
            continue
        nx, ny = -dy / length * radius_px[p], dx / length * radius_px[p]
        for i in range(len(along)):
            ax, ay = uv[p, 0] + along[i] * dx, uv[p, 1] + along[i] * dy
            for j in range(len(across)):
                u, v = ax + across[j] * nx, ay + across[j] * ny
                zz = _depth_at(image, u, v)
                if np.isfinite(zz):
                    part[n], pixels[n, 0], pixels[n, 1], z[n] = p, u, v, zz
                    sides[n] = surroundings(
                        image, u, v, nx, ny, radius_px[p], fx, edge_step, limb_width
                    )
                    radius[n] = radius_px[p] * zz / fx
                    n += 1
    if np.isfinite(uv[0]).all():
        for du in (-half, 0.0, half):
            for dv in (-half, 0.0, half):
                zz = _depth_at(image, uv[0, 0] + du, uv[0, 1] + dv)
                if np.isfinite(zz):
                    part[n], pixels[n, 0], pixels[n, 1], z[n] = 2, uv[0, 0] + du, uv[0, 1] + dv, zz
                    radius[n] = 1.0  # no surroundings: weight 1 whatever the radius
                    n += 1
    weight = silhouette_weight(z[:n], sides[:n], radius[:n], floor)
    return part[:n], pixels[:n], z[:n], weight


@njit(cache=True, nogil=True)
def surface_lift(keypoints: np.ndarray, depth: np.ndarray, intr, offsets: np.ndarray) -> np.ndarray:
    """A first lift of one frame: the median valid depth of a 5×5 window at each keypoint plus
    the joint's offset behind the surface, back-projected (NaN where there is no reading)."""
    fx, fy, cx, cy = intr
    J = np.full((3, 3), np.nan)
    window = np.empty(25)
    for j in range(3):
        u, v = keypoints[j, 0], keypoints[j, 1]
        n = 0
        for dv in range(-2, 3):
            for du in range(-2, 3):
                z = _depth_at(depth, np.rint(u) + du, np.rint(v) + dv)
                if np.isfinite(z):
                    window[n] = z
                    n += 1
        if n:
            z = np.median(window[:n]) + offsets[j]
            J[j, 0], J[j, 1], J[j, 2] = (u - cx) * z / fx, (v - cy) * z / fy, z
    return J


#: The grid of pixels around the shoulder keypoint sampled for the torso, in units of 30 cm
#: at the shoulder's depth: across, and down the image.
_AROUND_ACROSS = np.linspace(-1.0, 1.0, 7)
_AROUND_DOWN = np.linspace(-1.0 / 3.0, 4.0 / 3.0, 6)


def around_shoulder(uv: np.ndarray, z: float, depth: np.ndarray, intr) -> tuple:
    """The readings the torso is fitted to (:mod:`perception.arm_model.torso`): (rays (n, 3)
    (z = 1), readings (n,) [m]) of a grid of pixels around the shoulder keypoint ``uv`` [px]
    seen at depth ``z`` [m] — 60 cm across, 10 cm above to 40 cm below it at that depth
    (:data:`_AROUND_ACROSS`, :data:`_AROUND_DOWN`) —, pixels without a reading dropped; none
    where the keypoint or its depth is missing. ``intr`` (fx, fy, cx, cy) [px]."""
    if not (np.isfinite(uv).all() and np.isfinite(z)):
        return np.zeros((0, 3)), np.zeros(0)
    return _around(float(uv[0]), float(uv[1]), float(z), depth, *intr, _AROUND_ACROSS, _AROUND_DOWN)


@njit(cache=True, nogil=True)
def _around(u0, v0, z, depth, fx, fy, cx, cy, across, down):
    """:func:`around_shoulder`'s grid, row by row down the image (one compiled pass)."""
    step = 0.3 * fx / z
    rays = np.empty((len(across) * len(down), 3))
    reading = np.empty(len(across) * len(down))
    n = 0
    for dv in down:
        v = v0 + dv * step
        iv = int(np.rint(v))
        for du in across:
            u = u0 + du * step
            iu = int(np.rint(u))
            if 0 <= iu < depth.shape[1] and 0 <= iv < depth.shape[0]:
                r = depth[iv, iu]
                if np.isfinite(r) and r > 0:
                    rays[n, 0], rays[n, 1], rays[n, 2] = (u - cx) / fx, (v - cy) / fy, 1.0
                    reading[n] = r
                    n += 1
    return rays[:n].copy(), reading[:n].copy()
