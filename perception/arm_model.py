r"""One model of a subject's arm, fitted to the whole recording by robust least squares.

The arm is three joint centres per frame — shoulder S_t, elbow E_t, wrist W_t [m] in the
camera's optical frame — and five constants of the person: the upper-arm and forearm lengths
L_u, L_f, the limb radii r_u, r_f (each segment a cylinder about the line of its joints) and
ρ_s, how deep the shoulder's centre lies behind the surface seen at its keypoint (a sphere).
All of them are estimated together, over every frame, by minimising

.. math::

    \sum w_i\, ρ\Big(\frac{z_i − \hat z_i(θ)}{σ_z(z_i)}\Big)
    + \sum c_{tj} \Big\|\frac{π(J_{tj}) − k_{tj}}{σ_{px}}\Big\|^2
    + \sum \Big(\frac{|E_t − S_t| − L_u}{σ_L}\Big)^2 + \Big(\frac{|W_t − E_t| − L_f}{σ_L}\Big)^2
    + \sum \Big\|\frac{J_{t+1} − 2J_t + J_{t−1}}{σ_a Δt^2}\Big\|^2 + \text{priors}

* **depth** — pixels sampled along and across each segment of the detected 2D arm (and around
  the shoulder keypoint) read the depth z_i [m] the sensor measured; the model predicts ẑ_i,
  where the pixel's ray enters that segment's cylinder (the shoulder's sphere), so a limb
  slanted toward the camera, a sample off the axis and the limb's radius are all in the model.
  ρ is Cauchy's robust loss: a reading the model cannot explain — the forearm in front of its
  own wrist, a torso in front of an elbow, the other person, the background beside a thin limb
  — costs a bounded amount instead of pulling the joint (occlusion is what the residuals say,
  not a rule). σ_z grows with depth squared (structured-light and stereo sensors). w_i is
  how likely the reading is of the limb at all, from its silhouette
  (:func:`silhouette_weight`): a limb stands in front of what is behind it, so a reading
  continuous with the surface beside the limb is of something wider — the torso the arm
  is hidden behind — and counts little, where Cauchy's loss alone would still pull the limb
  onto it.
* **2D** — each joint projects onto its detected keypoint (σ_px, weighted by the detector's
  confidence c); a missing keypoint has no term.
* **bones** — the segment lengths are constants of the person (σ_L: the looseness of a
  keypoint's definition along the bone).
* **smooth motion** — second differences of every joint (σ_a [m/s²], Δt the frame period),
  which also carries a joint through frames where it was not seen.
* **priors** — the anthropometric segment lengths (from a given height, else an adult's), and
  adult limb radii and shoulder depth, each a Gaussian.

:meth:`ArmRecording.fit` solves it by Levenberg–Marquardt on iteratively reweighted least
squares (:func:`solve_irls`) with the Jacobian assembled block by block: each frame's joints
touch only their frame's residuals and their neighbours' smoothness terms, the five constants
touch all, so the damped normal equations are banded in time and a sparse LU solves them. The result holds the fitted constants with
their standard deviation (from the Gauss–Newton covariance at the solution) and, per frame,
the fraction of its depth samples the model explains (``inlier_fraction``): the frame's
confidence.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse
from numba import njit

#: Constants of the person, in the order of the parameter vector's tail.
CONSTANTS = ("upper_arm", "forearm", "upper_arm_radius", "forearm_radius", "shoulder_depth")


@dataclass(frozen=True)
class ArmFitSettings:
    """Noise and prior scales of the arm model (SI units)."""

    pixel_sigma: float = 2.0  # σ_px [px]: the detector's keypoint noise
    depth_sigma_near: float = 0.005  # σ_z = near + per_m2 · z² [m]
    depth_sigma_per_m2: float = 0.003  # [1/m]
    bone_sigma: float = 0.015  # σ_L [m]
    acceleration_sigma: float = 15.0  # σ_a [m/s²]
    along: tuple[float, ...] = (0.15, 0.25, 0.35, 0.45, 0.55, 0.65, 0.75, 0.85)  # sample fractions
    across_radii: tuple[float, ...] = (-0.6, 0.0, 0.6)  # sample offsets across, in radii
    shoulder_samples_px: float = 2.0  # half-size of the shoulder's sample square [px]
    # the limb's surroundings are read at these radii from its axis, either side, the
    # nearest to the limb that has a reading (the silhouette contrast: :func:`silhouette_weight`)
    context_radii: tuple[float, ...] = (2.0, 3.0, 4.0, 6.0)
    # the weight of a reading continuous with its surroundings (:func:`silhouette_weight`).
    # Measured: 0 keeps the drawn sawing's limbs hidden behind their own torso off it
    # (seeds 1–5: wrist p95 1.9–7 cm, 3–24 at 0.25) but takes the depth from a real Kinect's
    # arms hanging beside the chest (wrists 4–9 cm, 2.2–5.6 at 0.1)
    continuous_weight: float = 0.1
    inlier_sigmas: float = 3.0  # a sample the model explains is within this many σ_z
    # [m] the fit has converged when a step moves no joint coordinate by more than this.
    # Measured on real Kinect recordings: 0.2 mm stops within 1 mm of the fit run to a
    # 1e-10 relative cost change, in a third of its iterations; 1 mm left shoulders 2–3 mm
    # short of it (a slow slide along the rays)
    joint_step_tolerance: float = 0.0002
    # constants held at their prior's value instead of estimated (see radius_prior)
    held: tuple[str, ...] = ("upper_arm_radius", "forearm_radius", "shoulder_depth")
    length_prior: dict[str, tuple[float, float]] = field(
        default_factory=lambda: {"upper_arm": (0.31, 0.05), "forearm": (0.255, 0.045)}
    )
    # The radii and the shoulder's depth are nearly unobservable in the depth itself: a ray
    # meets the surface at axis − r, so r trades against the axis's depth, and a limb a few
    # pixels wide on a sensor that smooths over ~9 px (Kinect v1 at 3 m) shows no curvature
    # across it. Left free (σ 1.5 cm) they drifted to the 1 cm bound on every real Kinect
    # recording, the joints 3 cm too shallow, and a 3 mm prior did not hold them either (the
    # thousands of samples' small misfits outweigh it); so they are held (``held``) at what
    # was measured (the limbs' silhouette widths, :mod:`perception.extraction`) or at an
    # adult's values.
    radius_prior: dict[str, tuple[float, float]] = field(
        default_factory=lambda: {
            "upper_arm_radius": (0.045, 0.003),
            "forearm_radius": (0.037, 0.003),
            "shoulder_depth": (0.06, 0.005),
        }
    )


@dataclass(frozen=True)
class ArmFit:
    """The fitted arm of one subject.

    Attributes:
        joints: (T, 3, 3) shoulder, elbow, wrist [m] in the optical frame (NaN: no frame data).
        constants: name → (value, std) [m] (:data:`CONSTANTS`).
        inlier_fraction: (T,) fraction of the frame's depth samples within
            ``inlier_sigmas`` σ_z of the model (NaN: no samples).
        samples: (T,) depth samples per frame.
        cost: final cost; ``iterations``: function evaluations.
    """

    joints: np.ndarray
    constants: dict[str, tuple[float, float]]
    inlier_fraction: np.ndarray
    samples: np.ndarray
    cost: float
    iterations: int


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


@njit(cache=True)
def _silhouette(z: float, near: float, radius: float, floor: float) -> float:
    """:func:`silhouette_weight` of one reading z [m], ``near`` the nearer surroundings."""
    return floor + (1.0 - floor) * min(max((near - z) / radius, 0.0), 1.0)


@njit(cache=True)
def silhouette_weight(
    depth: np.ndarray, context: np.ndarray, radius: np.ndarray, floor: float
) -> np.ndarray:
    r"""How likely a reading z on a limb is of the limb itself, from what surrounds it:
    w = f + (1 − f) clip((min(z_left, z_right) − z) / r, 0, 1), z_left/right (``context``
    (N, 2)) the nearest readings outside the limb on either side (NaN: none found — nothing
    within the sensor's reach, as deep as a reading can be), r the limb's radius [m], f the
    ``floor``. A limb is a solid in front of what is behind it: its silhouette is a step
    back on both sides. A reading continuous with a side's surroundings is of a surface wider
    than the limb — a torso, the saw, the other person in front of it — and says little of
    where the limb is behind it: only ``floor``, the chance that it is the limb's own
    after all (an arm hanging beside the chest at its depth, a step under the sensor's
    resolution)."""
    out = np.empty(len(depth))
    for i in range(len(depth)):
        near = np.inf
        for side in range(context.shape[1]):
            if np.isfinite(context[i, side]):
                near = min(near, context[i, side])
        out[i] = _silhouette(depth[i], near, radius[i], floor)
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
            np.asarray(settings.context_radii, float),
            depths[t],
            fx,
            settings.continuous_weight,
        )
        ray = np.column_stack(
            [(pixels[:, 0] - cx) / fx, (pixels[:, 1] - cy) / fy, np.ones(len(part))]
        )
        out.append(DepthSamples(np.full(len(part), t), part, ray, z, weight))
    return DepthSamples.concatenate(out, [0] * len(out))


@njit(cache=True)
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


@njit(cache=True)
def _frame_samples(uv, radius_px, along, across, half, context, image, fx, floor):
    """One frame's samples (part (N,), pixels (N, 2), z (N,), weight (N,)), readings only:
    along each detected segment (parts 0, 1) at ``along`` fractions and ``across`` radii
    (``radius_px`` (2,) [px]) either side, weighted by their surroundings (the first reading
    at the ``context`` radii either side of the axis, :func:`silhouette_weight`); and a 3×3
    grid of spacing ``half`` [px] around the shoulder (part 2, weight 1)."""
    n_max = 2 * len(along) * len(across) + 9
    part = np.empty(n_max, np.int64)
    pixels = np.empty((n_max, 2))
    z = np.empty(n_max)
    weight = np.empty(n_max)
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
            near = np.inf  # the nearer of the two sides' first readings outward
            for side in (-1.0, 1.0):
                for k in range(len(context)):
                    c = _depth_at(image, ax + side * context[k] * nx, ay + side * context[k] * ny)
                    if np.isfinite(c):
                        near = min(near, c)
                        break
            for j in range(len(across)):
                u, v = ax + across[j] * nx, ay + across[j] * ny
                zz = _depth_at(image, u, v)
                if np.isfinite(zz):
                    part[n], pixels[n, 0], pixels[n, 1], z[n] = p, u, v, zz
                    weight[n] = _silhouette(zz, near, radius_px[p] * zz / fx, floor)
                    n += 1
    if np.isfinite(uv[0]).all():
        for du in (-half, 0.0, half):
            for dv in (-half, 0.0, half):
                zz = _depth_at(image, uv[0, 0] + du, uv[0, 1] + dv)
                if np.isfinite(zz):
                    part[n], pixels[n, 0], pixels[n, 1], z[n] = 2, uv[0, 0] + du, uv[0, 1] + dv, zz
                    weight[n] = 1.0
                    n += 1
    return part[:n], pixels[:n], z[:n], weight[:n]


@njit(cache=True)
def _sphere_z(rx, ry, rz, cx, cy, cz, radius, miss):
    """z where the ray (rx, ry, rz = 1) enters the sphere; ``miss`` where it does not (NaN:
    the z of its closest approach to the centre)."""
    uu = rx * rx + ry * ry + rz * rz
    uc = rx * cx + ry * cy + rz * cz
    disc = uc * uc - uu * (cx * cx + cy * cy + cz * cz - radius * radius)
    if disc < 0.0:
        return uc / uu if np.isnan(miss) else miss
    return (uc - np.sqrt(disc)) / uu


@njit(cache=True)
def _capsule_z(rx, ry, rz, ax, ay, az, bx, by, bz, radius):
    """z where the ray (z = 1) enters the capsule a–b of ``radius``: the nearer of its side
    within the segment and its end spheres; where it misses, the z of the ray's closest
    approach to the segment's line (continuous at the tangent)."""
    dx, dy, dz = bx - ax, by - ay, bz - az
    length = max(np.sqrt(dx * dx + dy * dy + dz * dz), 1e-9)
    wx, wy, wz = dx / length, dy / length, dz / length
    uw = rx * wx + ry * wy + rz * wz
    aw = ax * wx + ay * wy + az * wz
    px, py, pz = rx - uw * wx, ry - uw * wy, rz - uw * wz
    qx, qy, qz = ax - aw * wx, ay - aw * wy, az - aw * wz
    uu = max(px * px + py * py + pz * pz, 1e-12)
    ua = px * qx + py * qy + pz * qz
    disc = ua * ua - uu * (qx * qx + qy * qy + qz * qz - radius * radius)
    side = (ua - np.sqrt(max(disc, 0.0))) / uu
    hit = np.inf
    if disc >= 0.0:
        along = (side * rx - ax) * wx + (side * ry - ay) * wy + (side * rz - az) * wz
        if 0.0 <= along <= length:
            hit = side
    hit = min(
        hit,
        _sphere_z(rx, ry, rz, ax, ay, az, radius, np.inf),
        _sphere_z(rx, ry, rz, bx, by, bz, radius, np.inf),
    )
    return hit if np.isfinite(hit) else side


@njit(cache=True)
def entry_depth(ray: np.ndarray, a: np.ndarray, b: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """z [m] where each ray (N, 3) (camera at the origin, z = 1) enters the capsule of
    ``radius`` (N,) about the segment a–b (N, 3): the nearer of its side (within the
    segment) and its two end spheres. Where the ray misses it, the z of the closest approach
    of the ray to the segment's line, continuous at the tangent. A limb seen end-on (the ray
    along its axis) meets its near end sphere."""
    out = np.empty(len(ray))
    for i in range(len(ray)):
        out[i] = _capsule_z(
            ray[i, 0],
            ray[i, 1],
            ray[i, 2],
            a[i, 0],
            a[i, 1],
            a[i, 2],
            b[i, 0],
            b[i, 1],
            b[i, 2],
            radius[i],
        )
    return out


@njit(cache=True)
def entry_depth_gradient(ray, a, b, radius) -> tuple[np.ndarray, np.ndarray]:
    """(z, ∂z/∂(a, b, r)) (N,), (N, 7) of :func:`entry_depth`, by central differences of the
    exact intersection (h = 1 µm)."""
    n = len(ray)
    z = np.empty(n)
    g = np.empty((n, 7))
    h = 1e-6
    p = np.empty(7)
    for i in range(n):
        p[0], p[1], p[2], p[3], p[4], p[5], p[6] = (
            a[i, 0],
            a[i, 1],
            a[i, 2],
            b[i, 0],
            b[i, 1],
            b[i, 2],
            radius[i],
        )
        rx, ry, rz = ray[i, 0], ray[i, 1], ray[i, 2]
        z[i] = _capsule_z(rx, ry, rz, p[0], p[1], p[2], p[3], p[4], p[5], p[6])
        for k in range(7):
            p[k] += h
            up = _capsule_z(rx, ry, rz, p[0], p[1], p[2], p[3], p[4], p[5], p[6])
            p[k] -= 2 * h
            down = _capsule_z(rx, ry, rz, p[0], p[1], p[2], p[3], p[4], p[5], p[6])
            p[k] += h
            g[i, k] = (up - down) / (2 * h)
    return z, g


@njit(cache=True)
def sphere_entry_depth(ray: np.ndarray, centre: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """z [m] where each ray (z = 1) enters the sphere; where it misses, the z of its closest
    approach to the centre (continuous at the tangent)."""
    out = np.empty(len(ray))
    for i in range(len(ray)):
        out[i] = _sphere_z(
            ray[i, 0],
            ray[i, 1],
            ray[i, 2],
            centre[i, 0],
            centre[i, 1],
            centre[i, 2],
            radius[i],
            np.nan,
        )
    return out


@njit(cache=True)
def sphere_entry_gradient(ray, centre, radius) -> tuple[np.ndarray, np.ndarray]:
    """(z, ∂z/∂(centre, r)) (N,), (N, 4) of :func:`sphere_entry_depth` (central differences)."""
    n = len(ray)
    z = np.empty(n)
    g = np.empty((n, 4))
    h = 1e-6
    p = np.empty(4)
    for i in range(n):
        p[0], p[1], p[2], p[3] = centre[i, 0], centre[i, 1], centre[i, 2], radius[i]
        rx, ry, rz = ray[i, 0], ray[i, 1], ray[i, 2]
        z[i] = _sphere_z(rx, ry, rz, p[0], p[1], p[2], p[3], np.nan)
        for k in range(4):
            p[k] += h
            up = _sphere_z(rx, ry, rz, p[0], p[1], p[2], p[3], np.nan)
            p[k] -= 2 * h
            down = _sphere_z(rx, ry, rz, p[0], p[1], p[2], p[3], np.nan)
            p[k] += h
            g[i, k] = (up - down) / (2 * h)
    return z, g


class _Problem:
    """Residuals of the arm model and their Jacobian, for :func:`solve_irls`; ``priors`` the
    (value, std) [m] of every constant of :data:`CONSTANTS`."""

    def __init__(
        self,
        keypoints,
        samples: DepthSamples,
        intr,
        dt: float,
        settings: ArmFitSettings,
        priors: dict[str, tuple[float, float]],
    ):
        self.T = len(keypoints)
        self.k = keypoints
        self.s = samples
        self.fx, self.fy, self.cx, self.cy = intr
        self.settings = settings
        self.sigma_z = settings.depth_sigma_near + settings.depth_sigma_per_m2 * samples.depth**2
        seen = np.isfinite(keypoints[:, :, :2]).all(-1)  # (T, 3)
        self.seen = seen
        self.weight = np.sqrt(np.where(seen, np.clip(np.nan_to_num(keypoints[:, :, 2]), 0, 1), 0))
        self.acc = settings.acceleration_sigma * dt**2
        self.prior = np.array([priors[n] for n in CONSTANTS])  # (5, 2)

    def unpack(self, x):
        return x[: 9 * self.T].reshape(self.T, 3, 3), x[9 * self.T :]

    def residuals(self, x: np.ndarray) -> np.ndarray:
        J, c = self.unpack(x)
        s = self.s
        # 2D
        uv = np.stack(
            [self.cx + self.fx * J[..., 0] / J[..., 2], self.cy + self.fy * J[..., 1] / J[..., 2]],
            -1,
        )
        r2d = (uv - np.nan_to_num(self.k[:, :, :2])) / self.settings.pixel_sigma
        r2d = (r2d * self.weight[..., None]).ravel()
        # depth
        upper, fore = s.part == 0, s.part == 1
        zhat = np.empty(len(s.depth))
        f = s.frame
        zhat[upper] = entry_depth(
            s.ray[upper], J[f[upper], 0], J[f[upper], 1], np.full(upper.sum(), c[2])
        )
        zhat[fore] = entry_depth(
            s.ray[fore], J[f[fore], 1], J[f[fore], 2], np.full(fore.sum(), c[3])
        )
        sh = s.part == 2
        zhat[sh] = sphere_entry_depth(s.ray[sh], J[f[sh], 0], np.full(sh.sum(), c[4]))
        rz = (zhat - s.depth) / self.sigma_z
        # bones
        lu = np.linalg.norm(J[:, 1] - J[:, 0], axis=-1) - c[0]
        lf = np.linalg.norm(J[:, 2] - J[:, 1], axis=-1) - c[1]
        rb = np.concatenate([lu, lf]) / self.settings.bone_sigma
        # smoothness
        ra = ((J[2:] - 2 * J[1:-1] + J[:-2]) / self.acc).ravel()
        rp = (c - self.prior[:, 0]) / self.prior[:, 1]
        return np.concatenate([rz, r2d, rb, ra, rp])

    def jacobian(self, x: np.ndarray) -> scipy.sparse.csr_matrix:
        """The residuals' Jacobian, assembled block by block (depth by local central
        differences of the entry depth, the rest exactly)."""
        J, c = self.unpack(x)
        T, s = self.T, self.s
        rows, cols, vals = [], [], []
        col = lambda t, j: 9 * t[:, None] + 3 * j + np.arange(3)[None]  # noqa: E731
        # depth
        n = len(s.depth)
        f = s.frame
        for part, (ja, jb, ci) in enumerate(((0, 1, 2), (1, 2, 3))):
            sel = np.flatnonzero(s.part == part)
            if not len(sel):
                continue
            a, b = J[f[sel], ja], J[f[sel], jb]
            r = np.full(len(sel), c[ci])
            _, g = entry_depth_gradient(s.ray[sel], a, b, r)
            g = g / self.sigma_z[sel, None]  # (m, 7)
            cc = np.concatenate(
                [col(f[sel], ja), col(f[sel], jb), np.full((len(sel), 1), 9 * T + ci)], 1
            )
            rows.append(np.repeat(sel, 7))
            cols.append(cc.ravel())
            vals.append(g.ravel())
        sel = np.flatnonzero(s.part == 2)
        if len(sel):
            _, g = sphere_entry_gradient(s.ray[sel], J[f[sel], 0], np.full(len(sel), c[4]))
            g = g / self.sigma_z[sel, None]
            cc = np.concatenate([col(f[sel], 0), np.full((len(sel), 1), 9 * T + 4)], 1)
            rows.append(np.repeat(sel, 4))
            cols.append(cc.ravel())
            vals.append(g.ravel())
        r0 = n
        # 2D: u = cx + fx X/Z, v = cy + fy Y/Z
        X, Y, Z = J[..., 0], J[..., 1], J[..., 2]
        w = self.weight / self.settings.pixel_sigma  # (T, 3)
        t_idx, j_idx = np.meshgrid(np.arange(T), np.arange(3), indexing="ij")
        base = 9 * t_idx + 3 * j_idx  # (T, 3)
        ru = r0 + 2 * (3 * t_idx + j_idx)
        for rr, cc, vv in (
            (ru, base, w * self.fx / Z),
            (ru, base + 2, -w * self.fx * X / Z**2),
            (ru + 1, base + 1, w * self.fy / Z),
            (ru + 1, base + 2, -w * self.fy * Y / Z**2),
        ):
            rows.append(rr.ravel())
            cols.append(cc.ravel())
            vals.append(vv.ravel())
        r0 += 6 * T
        # bones
        tt = np.arange(T)
        for k, (ja, jb, ci) in enumerate(((0, 1, 0), (1, 2, 1))):
            d = J[:, jb] - J[:, ja]
            u = (
                d
                / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
                / self.settings.bone_sigma
            )
            rr = r0 + k * T + tt
            rows += [np.repeat(rr, 3), np.repeat(rr, 3), rr]
            cols += [col(tt, jb).ravel(), col(tt, ja).ravel(), np.full(T, 9 * T + ci)]
            vals += [u.ravel(), -u.ravel(), np.full(T, -1.0 / self.settings.bone_sigma)]
        r0 += 2 * T
        # smoothness
        if T > 2:
            m = 9 * (T - 2)
            rr = r0 + np.arange(m)
            base = np.repeat(np.arange(T - 2), 9) * 9 + np.tile(np.arange(9), T - 2)
            for offset, coef in ((0, 1.0), (9, -2.0), (18, 1.0)):
                rows.append(rr)
                cols.append(base + offset)
                vals.append(np.full(m, coef / self.acc))
            r0 += m
        rows.append(r0 + np.arange(5))
        cols.append(9 * T + np.arange(5))
        vals.append(1.0 / self.prior[:, 1])
        r0 += 5
        rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
        return scipy.sparse.csr_matrix((vals, (rows, cols)), shape=(r0, 9 * T + 5))

    @property
    def n_depth(self) -> int:
        return len(self.s.depth)


@njit(cache=True)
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


class ArmRecording:
    """One subject's arm over a recording, frame by frame, for :meth:`fit`: the detected 2D
    keypoints, a first lift and the depth samples (the depth images themselves are not kept).

    Args:
        intr: (fx, fy, cx, cy) [px].
        settings: noise and prior scales.
    """

    def __init__(
        self, intr: tuple[float, float, float, float], settings: ArmFitSettings | None = None
    ):
        self.intr = intr
        self.settings = settings or ArmFitSettings()
        prior = {**self.settings.length_prior, **self.settings.radius_prior}
        self._c0 = np.array([prior[n][0] for n in CONSTANTS])
        self.keypoints: list[np.ndarray] = []
        self.lifts: list[np.ndarray] = []
        self._samples: list[DepthSamples] = []

    def add(
        self, keypoints: np.ndarray, depth: np.ndarray, sample_at: np.ndarray | None = None
    ) -> None:
        """Frame ``len(self)``: ``keypoints`` (3, 3) u, v, c as detected (NaN: missing), its
        depth image [m] (NaN: no reading), and where to sample it (``sample_at``, e.g. the
        keypoints smoothed over time; default the detections)."""
        c0 = self._c0
        at = np.asarray(keypoints if sample_at is None else sample_at, float)
        self.keypoints.append(np.asarray(keypoints, float))
        lift = surface_lift(at, depth, self.intr, np.array([c0[4], c0[2], c0[3]]))
        self.lifts.append(lift)
        z = lift[:, 2]
        radius_px = np.array(
            [
                [
                    self.intr[0] * c0[2] / np.nanmean(z[:2]) if np.isfinite(z[:2]).any() else 4.0,
                    self.intr[0] * c0[3] / np.nanmean(z[1:]) if np.isfinite(z[1:]).any() else 3.0,
                ]
            ]
        )
        one = sample_depths(at[None], [depth], *self.intr, self.settings, radius_px)
        self._samples.append(one)

    def __len__(self) -> int:
        return len(self.keypoints)

    def fit(
        self,
        dt: float,
        length_prior: dict[str, tuple[float, float]] | None = None,
        radius_prior: dict[str, tuple[float, float]] | None = None,
    ) -> ArmFit:
        """Fit the arm model (module docstring) to every frame added; ``dt`` the frame period
        [s], ``length_prior`` segment-length priors (value, std) [m] replacing the adult
        defaults (from a given body height), ``radius_prior`` the radii and shoulder depth
        (e.g. measured from the silhouettes) replacing the settings'."""
        settings = self.settings
        prior = {
            **(length_prior or settings.length_prior),
            **(radius_prior or settings.radius_prior),
        }
        c0 = np.array([prior[n][0] for n in CONSTANTS])
        keypoints = np.array(self.keypoints).reshape(-1, 3, 3)
        J0 = np.array(self.lifts).reshape(-1, 3, 3)
        T = len(J0)
        for j in range(3):
            for k in range(3):
                ok = np.isfinite(J0[:, j, k])
                if not ok.any():
                    raise ValueError("no frame has a keypoint with a depth reading")
                J0[:, j, k] = np.interp(np.arange(T), np.flatnonzero(ok), J0[ok, j, k])
        samples = DepthSamples.concatenate(self._samples, list(range(len(self._samples))))
        problem = _Problem(keypoints, samples, self.intr, dt, settings, prior)
        J0 = search_along_rays(problem, J0, c0)
        x0 = np.concatenate([J0.ravel(), c0])
        lower = np.full(len(x0), -np.inf)
        lower[2 : 9 * T : 3] = 0.1  # every joint in front of the camera
        lower[9 * T :] = [0.1, 0.1, 0.01, 0.01, 0.0]
        upper = np.full(len(x0), np.inf)
        upper[9 * T :] = [0.6, 0.5, 0.12, 0.1, 0.2]
        for i, name in enumerate(CONSTANTS):
            if name in settings.held:
                lower[9 * T + i] = upper[9 * T + i] = c0[i]
        result = solve_irls(problem, x0, lower, upper, step_tol=settings.joint_step_tolerance)
        J, c = problem.unpack(result.x)
        rz = result.fun[: problem.n_depth]
        inlier = np.abs(rz) < settings.inlier_sigmas
        counts = np.bincount(samples.frame, minlength=T)
        fraction = np.bincount(samples.frame, weights=inlier, minlength=T) / np.maximum(counts, 1)
        fraction[counts == 0] = np.nan
        std = _constant_std(result, T, [n in settings.held for n in CONSTANTS])
        constants = {n: (float(c[i]), float(std[i])) for i, n in enumerate(CONSTANTS)}
        return ArmFit(J.copy(), constants, fraction, counts, float(result.cost), int(result.nfev))


#: Depths tried along a joint's ray by :func:`search_along_rays`, relative to its first lift [m]:
#: an occluder only brings a reading forward, so the search reaches further behind it.
RAY_SEARCH = np.arange(-0.10, 0.40001, 0.01)


def search_along_rays(
    problem: _Problem, J0: np.ndarray, c: np.ndarray, passes: int = 2
) -> np.ndarray:
    """A start for the fit that the nearest local minimum cannot trap: in every frame at once,
    each joint in turn is put at the depth along its keypoint's ray (:data:`RAY_SEARCH` around
    its first lift) that minimises the frame's own robust cost — the depth samples of the
    segments it ends (and the shoulder's sphere), the bone lengths to its neighbours — with
    the other joints held. An elbow read on the torso in front of it, a wrist read on its own
    forearm, start where the arm's surfaces and bones agree instead of on the occluder."""
    s, T, K = problem.s, problem.T, len(RAY_SEARCH)
    J = J0.copy()
    kp = problem.k
    rays = np.stack(
        [
            (kp[..., 0] - problem.cx) / problem.fx,
            (kp[..., 1] - problem.cy) / problem.fy,
            np.ones(kp.shape[:2]),
        ],
        -1,
    )  # (T, 3, 3)
    seen = np.isfinite(rays).all(-1)
    sigma_b = problem.settings.bone_sigma
    segments = ((0, 1, 2, 0, 0), (1, 2, 3, 1, 1))  # joints a, b, radius, length, sample part
    for _ in range(passes):
        for j in range(3):
            z = np.maximum(J[:, j, 2][:, None] + RAY_SEARCH[None], 0.1)  # (T, K)
            cand = z[..., None] * np.nan_to_num(rays[:, j])[:, None, :]  # (T, K, 3)
            cost = np.zeros((T, K))
            for a, b, ci, li, part in segments:
                if j not in (a, b):
                    continue
                other = J[:, b if j == a else a]  # (T, 3)
                cost += ((np.linalg.norm(cand - other[:, None], axis=-1) - c[li]) / sigma_b) ** 2
                sel = np.flatnonzero(s.part == part)
                f = s.frame[sel]
                pa = cand[f] if j == a else np.broadcast_to(other[f][:, None], (len(sel), K, 3))
                pb = cand[f] if j == b else np.broadcast_to(other[f][:, None], (len(sel), K, 3))
                zhat = entry_depth(
                    np.repeat(s.ray[sel], K, 0),
                    pa.reshape(-1, 3),
                    pb.reshape(-1, 3),
                    np.full(len(sel) * K, c[ci]),
                ).reshape(len(sel), K)
                r = (zhat - s.depth[sel, None]) / problem.sigma_z[sel, None]
                np.add.at(cost, f, s.weight[sel, None] * np.log1p(r**2))
            if j == 0:
                sel = np.flatnonzero(s.part == 2)
                f = s.frame[sel]
                zhat = sphere_entry_depth(
                    np.repeat(s.ray[sel], K, 0), cand[f].reshape(-1, 3), np.full(len(sel) * K, c[4])
                ).reshape(len(sel), K)
                r = (zhat - s.depth[sel, None]) / problem.sigma_z[sel, None]
                np.add.at(cost, f, s.weight[sel, None] * np.log1p(r**2))
            best = cand[np.arange(T), np.argmin(cost, axis=1)]
            J[:, j] = np.where(seen[:, j, None], best, J[:, j])
    return J


def fit_arm(
    keypoints: np.ndarray,
    depths,
    intr: tuple[float, float, float, float],
    dt: float,
    settings: ArmFitSettings | None = None,
    length_prior: dict[str, tuple[float, float]] | None = None,
) -> ArmFit:
    """:class:`ArmRecording` of ``keypoints`` (T, 3, 3) and ``depths`` (T images), fitted."""
    recording = ArmRecording(intr, settings)
    for kp, depth in zip(keypoints, depths, strict=True):
        recording.add(kp, depth)
    return recording.fit(dt, length_prior)


@dataclass
class _Solution:
    x: np.ndarray
    fun: np.ndarray
    jac: scipy.sparse.csr_matrix
    cost: float
    nfev: int


def robust_cost(r: np.ndarray, weight: np.ndarray) -> float:
    """½ [Σ w_i log(1 + r_i²) over the depth residuals (the first ``len(weight)``, w their
    silhouette weights) + Σ r_i² over the rest]."""
    n = len(weight)
    return 0.5 * float(np.sum(weight * np.log1p(r[:n] ** 2)) + np.sum(r[n:] ** 2))


def solve_irls(
    problem: _Problem,
    x0,
    lower,
    upper,
    max_iter: int = 60,
    tol: float = 1e-7,
    step_tol: float = 0.0,
):
    """Levenberg–Marquardt on iteratively reweighted least squares: each step weighs the depth
    residuals by w_i / (1 + r²) (Cauchy's, times the silhouette weight) and solves the
    damped normal equations (A + λ diag A) δ = −g (:func:`solve_bordered_banded`); λ follows
    the gain ratio ϱ of the cost's actual to its predicted decrease (Nielsen's rule:
    λ ← λ max(1/3, 1 − (2ϱ − 1)³) on success, λ ← νλ, ν ← 2ν on failure). Stops when a step
    lowers the cost by less than ``tol`` (relative) or moves no joint coordinate by more
    than ``step_tol`` [m]."""
    n, v = problem.n_depth, problem.s.weight
    x = np.clip(x0, lower, upper)
    r = problem.residuals(x)
    cost = robust_cost(r, v)
    lam, nu, nfev = 1e-3, 2.0, 1
    jac = problem.jacobian(x)
    for _ in range(max_iter):
        w = np.ones(len(r))
        w[:n] = v / (1.0 + r[:n] ** 2)
        sw = scipy.sparse.diags(np.sqrt(w))
        Jw = sw @ jac
        A = (Jw.T @ Jw).tocsc()
        g = Jw.T @ (np.sqrt(w) * r)
        diag = A.diagonal()
        improved = False
        for _ in range(8):
            scale = lam * np.maximum(diag, 1e-9)
            damped = A + scipy.sparse.diags(scale)
            step, _ = solve_bordered_banded(damped.tocsc(), -g, problem.T)
            x_new = np.clip(x + step, lower, upper)
            r_new = problem.residuals(x_new)
            nfev += 1
            cost_new = robust_cost(r_new, v)
            if cost_new < cost:
                improved = True
                break
            lam *= nu
            nu *= 2.0
        if not improved:
            break
        decrease = (cost - cost_new) / max(cost, 1e-12)
        moved = float(np.abs(x_new - x)[: 9 * problem.T].max(initial=0.0))
        predicted = 0.5 * float(step @ (scale * step - g))
        gain = (cost - cost_new) / max(predicted, 1e-300)
        x, r, cost = x_new, r_new, cost_new
        lam, nu = max(lam * max(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3), 1e-9), 2.0
        jac = problem.jacobian(x)
        if decrease < tol or moved <= step_tol:
            break
    w = np.ones(len(r))
    w[:n] = v / (1.0 + r[:n] ** 2)
    return _Solution(x, r, scipy.sparse.diags(np.sqrt(w)) @ jac, cost, nfev)


#: Half-bandwidth of the joints' block of the normal equations: a second difference couples a
#: frame's 9 coordinates with those two frames away.
BANDWIDTH = 26


def solve_bordered_banded(A: scipy.sparse.csc_matrix, g: np.ndarray, T: int):
    """Solve A x = g for the normal equations of the arm model: the joints' block A_jj (9T
    unknowns) is banded (:data:`BANDWIDTH`), the constants border it. By the Schur
    complement S = A_cc − A_cj A_jj⁻¹ A_jc, with banded Cholesky solves. Returns (x, S⁻¹):
    S⁻¹ is the constants' block of A⁻¹ (their covariance when A is JᵀJ)."""
    n = 9 * T
    coo = A.tocoo()
    inner = (coo.row < n) & (coo.col < n) & (coo.row <= coo.col)
    band = np.zeros((BANDWIDTH + 1, n))
    i, j = coo.row[inner], coo.col[inner]
    band[BANDWIDTH + i - j, j] = coo.data[inner]
    Ajc = A[:n, n:].toarray()
    Acc = A[n:, n:].toarray()
    rhs = np.column_stack([g[:n], Ajc])
    solved = solve_banded_spd(band, rhs)
    y, Z = solved[:, 0], solved[:, 1:]
    schur = Acc - Ajc.T @ Z
    cov = np.linalg.inv(schur)
    dc = cov @ (g[n:] - Ajc.T @ y)
    return np.concatenate([y - Z @ dc, dc]), cov


@njit(cache=True)
def solve_banded_spd(upper: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """x with A x = rhs for a symmetric positive definite banded A, given in LAPACK's upper
    form (``upper[kd + i − j, j] = A[i, j]``, i ≤ j ≤ i + kd): the banded Cholesky
    factorisation A = L Lᵀ (n·kd²/2 multiply-adds, L's rows stored contiguously), then two
    triangular solves per column of ``rhs`` (n, m). LAPACK's unblocked ``pbtrf`` took 2–6×
    longer at this band width. Raises ``np.linalg.LinAlgError`` when A is not positive
    definite."""
    kd, n = upper.shape[0] - 1, upper.shape[1]
    rows = np.zeros((n, kd + 1))  # rows[i, kd − (i − k)] = L[i, k], k = i − kd … i
    for i in range(n):
        for k in range(max(0, i - kd), i + 1):
            rows[i, kd - i + k] = upper[kd + k - i, i]  # A[k, i], k ≤ i
    for i in range(n):
        for j in range(max(0, i - kd), i + 1):
            s = rows[i, kd - i + j]
            lo = max(0, i - kd)
            for k in range(lo, j):
                s -= rows[i, kd - i + k] * rows[j, kd - j + k]
            if j < i:
                rows[i, kd - i + j] = s / rows[j, kd]
            elif s > 0.0:
                rows[i, kd] = np.sqrt(s)
            else:
                raise np.linalg.LinAlgError("the banded matrix is not positive definite")
    x = rhs.copy()
    for c in range(x.shape[1]):
        for i in range(n):  # L y = b
            s = x[i, c]
            for k in range(max(0, i - kd), i):
                s -= rows[i, kd - i + k] * x[k, c]
            x[i, c] = s / rows[i, kd]
        for i in range(n - 1, -1, -1):  # Lᵀ x = y
            s = x[i, c]
            for k in range(i + 1, min(n, i + kd + 1)):
                s -= rows[k, kd - k + i] * x[k, c]
            x[i, c] = s / rows[i, kd]
    return x


def _constant_std(result, T: int, held: list[bool]) -> np.ndarray:
    """Standard deviations of the constants: the diagonal of their block of (JᵀJ)⁻¹ at the
    solution (the Gauss–Newton covariance, the depth residuals weighted as in the last step),
    the held constants' columns removed (their std is 0: they were not estimated)."""
    jac = scipy.sparse.csc_matrix(result.jac)
    keep = np.ones(jac.shape[1], bool)
    keep[9 * T :][np.asarray(held)] = False
    normal = (jac[:, keep].T @ jac[:, keep]).tocsc()
    out = np.zeros(5)
    free = ~np.asarray(held)
    try:
        _, cov = solve_bordered_banded(normal, np.zeros(int(keep.sum())), T)
    except (np.linalg.LinAlgError, ValueError):
        out[free] = np.nan
        return out
    out[free] = np.sqrt(np.maximum(np.diag(cov), 0.0))
    return out
