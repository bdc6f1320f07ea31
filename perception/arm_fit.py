r"""One model of a subject's arm, fitted to the whole recording by robust least squares.

The arm is three joint centres per frame — shoulder S_t, elbow E_t, wrist W_t [m] in the
camera's optical frame — and five constants of the person: the upper-arm and forearm lengths
L_u, L_f, the limb radii r_u, r_f (each segment a cylinder about the line of its joints) and
ρ_s, how deep the shoulder's centre lies behind the surface seen at its keypoint (a sphere).
All of them are estimated together, over every frame, by minimising

.. math::

    \sum ρ\Big(\frac{z_i − \hat z_i(θ)}{σ_z(z_i)}\Big)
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
  not a rule). σ_z grows with depth squared (structured-light and stereo sensors).
* **2D** — each joint projects onto its detected keypoint (σ_px, weighted by the detector's
  confidence c); a missing keypoint has no term.
* **bones** — the segment lengths are constants of the person (σ_L: the looseness of a
  keypoint's definition along the bone).
* **smooth motion** — second differences of every joint (σ_a [m/s²], Δt the frame period),
  which also carries a joint through frames where it was not seen.
* **priors** — the anthropometric segment lengths (from a given height, else an adult's), and
  adult limb radii and shoulder depth, each a Gaussian.

:func:`fit_arm` solves it with ``scipy.optimize.least_squares`` (trust-region reflective,
sparse Jacobian: each frame's joints touch only their frame's residuals and their neighbours'
smoothness terms; the five constants touch all). The result holds the fitted constants with
their standard deviation (from the Gauss–Newton covariance at the solution) and, per frame,
the fraction of its depth samples the model explains (``inlier_fraction``): the frame's
confidence.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.optimize
import scipy.sparse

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
    inlier_sigmas: float = 3.0  # a sample the model explains is within this many σ_z
    length_prior: dict[str, tuple[float, float]] = field(
        default_factory=lambda: {"upper_arm": (0.31, 0.05), "forearm": (0.255, 0.045)}
    )
    radius_prior: dict[str, tuple[float, float]] = field(
        default_factory=lambda: {"upper_arm_radius": (0.045, 0.015),
                                 "forearm_radius": (0.035, 0.012),
                                 "shoulder_depth": (0.06, 0.03)}  # fmt: skip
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
    """

    frame: np.ndarray
    part: np.ndarray
    ray: np.ndarray
    depth: np.ndarray


def sample_depths(keypoints: np.ndarray, depths, fx: float, fy: float, cx: float, cy: float,
                  settings: ArmFitSettings, radius_px: np.ndarray) -> DepthSamples:  # fmt: skip
    """Pixels along and across each detected segment, and around the shoulder, with their
    depth (NaN and 0 readings dropped). ``keypoints`` (T, 3, 3) u, v, c (NaN: missing);
    ``depths[t]`` the frame's depth image [m] (NaN: no reading); ``radius_px`` (T, 2) each
    segment's radius in pixels, for the across offsets."""
    frames, parts, us, vs = [], [], [], []
    along = np.asarray(settings.along)
    across = np.asarray(settings.across_radii)
    for t in range(len(keypoints)):
        uv = keypoints[t, :, :2]
        for part, (a, b) in enumerate(((0, 1), (1, 2))):
            if not np.isfinite(uv[[a, b]]).all():
                continue
            d = uv[b] - uv[a]
            n = np.linalg.norm(d)
            if n < 1.0:
                continue
            normal = np.array([-d[1], d[0]]) / n
            pts = (uv[a] + along[:, None, None] * d
                   + (across[None, :, None] * radius_px[t, part]) * normal).reshape(-1, 2)  # fmt: skip
            frames.append(np.full(len(pts), t))
            parts.append(np.full(len(pts), part))
            us.append(pts[:, 0])
            vs.append(pts[:, 1])
        if np.isfinite(uv[0]).all():
            h = settings.shoulder_samples_px
            grid = np.array([(du, dv) for du in (-h, 0, h) for dv in (-h, 0, h)])
            frames.append(np.full(len(grid), t))
            parts.append(np.full(len(grid), 2))
            us.append(uv[0, 0] + grid[:, 0])
            vs.append(uv[0, 1] + grid[:, 1])
    if not frames:
        empty = np.zeros(0)
        return DepthSamples(empty.astype(int), empty.astype(int), np.zeros((0, 3)), empty)
    frame, part = np.concatenate(frames), np.concatenate(parts)
    u, v = np.concatenate(us), np.concatenate(vs)
    z = np.full(len(u), np.nan)
    for t in np.unique(frame):
        sel = frame == t
        image = depths[t]
        h, w = image.shape
        ui, vi = np.rint(u[sel]).astype(int), np.rint(v[sel]).astype(int)
        inside = (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
        values = np.full(sel.sum(), np.nan)
        values[inside] = image[vi[inside], ui[inside]]
        z[sel] = values
    keep = np.isfinite(z) & (z > 0)
    ray = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], axis=-1)
    return DepthSamples(frame[keep], part[keep], ray[keep], z[keep])


def entry_depth(ray: np.ndarray, a: np.ndarray, b: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """z [m] where each ray (N, 3) (camera at the origin) enters the infinite cylinder of
    ``radius`` (N,) about the line a→b (N, 3); where it misses, the z of its closest approach
    to the axis (continuous at the tangent)."""
    w = b - a
    w = w / np.maximum(np.linalg.norm(w, axis=-1, keepdims=True), 1e-9)
    u_perp = ray - np.sum(ray * w, -1, keepdims=True) * w
    a_perp = a - np.sum(a * w, -1, keepdims=True) * w
    uu = np.maximum(np.sum(u_perp * u_perp, -1), 1e-12)
    ua = np.sum(u_perp * a_perp, -1)
    disc = ua**2 - uu * (np.sum(a_perp * a_perp, -1) - radius**2)
    return (ua - np.sqrt(np.maximum(disc, 0.0))) / uu  # ray z is 1: the parameter is z


def sphere_entry_depth(ray: np.ndarray, centre: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """z [m] where each ray enters the sphere (closest approach where it misses)."""
    uu = np.sum(ray * ray, -1)
    uc = np.sum(ray * centre, -1)
    disc = uc**2 - uu * (np.sum(centre * centre, -1) - radius**2)
    return (uc - np.sqrt(np.maximum(disc, 0.0))) / uu


class _Problem:
    """Residuals of the arm model for :func:`scipy.optimize.least_squares`."""

    def __init__(self, keypoints, samples: DepthSamples, intr, dt: float, settings: ArmFitSettings,
                 length_prior: dict[str, tuple[float, float]]):  # fmt: skip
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
        priors = {**length_prior, **settings.radius_prior}
        self.prior = np.array([priors[n] for n in CONSTANTS])  # (5, 2)

    def unpack(self, x):
        return x[: 9 * self.T].reshape(self.T, 3, 3), x[9 * self.T :]

    def residuals(self, x: np.ndarray) -> np.ndarray:
        J, c = self.unpack(x)
        s = self.s
        # 2D
        uv = np.stack([self.cx + self.fx * J[..., 0] / J[..., 2],
                       self.cy + self.fy * J[..., 1] / J[..., 2]], -1)  # fmt: skip
        r2d = (uv - np.nan_to_num(self.k[:, :, :2])) / self.settings.pixel_sigma
        r2d = (r2d * self.weight[..., None]).ravel()
        # depth
        upper, fore = s.part == 0, s.part == 1
        zhat = np.empty(len(s.depth))
        f = s.frame
        zhat[upper] = entry_depth(s.ray[upper], J[f[upper], 0], J[f[upper], 1], np.full(upper.sum(), c[2]))
        zhat[fore] = entry_depth(s.ray[fore], J[f[fore], 1], J[f[fore], 2], np.full(fore.sum(), c[3]))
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

    @property
    def n_depth(self) -> int:
        return len(self.s.depth)

    def sparsity(self) -> scipy.sparse.csr_matrix:
        """Which parameters each residual depends on (the order of :meth:`residuals`)."""
        T, s = self.T, self.s
        rows, cols = [], []
        r = 0

        def add(row_ids, col_ids):
            rows.append(np.repeat(row_ids, col_ids.shape[1]))
            cols.append(col_ids.ravel())

        joint_cols = lambda t, j: 9 * t[:, None] + 3 * np.asarray(j)[:, None] + np.arange(3)[None]  # noqa: E731
        n = len(s.depth)
        ids = np.arange(n)
        first = np.where(s.part == 2, 0, s.part)  # upper: S, E; fore: E, W; shoulder: S
        second = np.where(s.part == 2, 0, s.part + 1)
        const = np.where(s.part == 0, 9 * T + 2, np.where(s.part == 1, 9 * T + 3, 9 * T + 4))
        add(ids, np.concatenate([joint_cols(s.frame, first), joint_cols(s.frame, second),
                                 const[:, None]], 1))  # fmt: skip
        r += n
        t = np.repeat(np.arange(T), 3)
        j = np.tile(np.arange(3), T)
        ids = r + 2 * np.arange(3 * T)
        add(ids, joint_cols(t, j))
        add(ids + 1, joint_cols(t, j))
        r += 6 * T
        tt = np.arange(T)
        add(r + tt, np.concatenate([joint_cols(tt, np.zeros(T, int)), joint_cols(tt, np.ones(T, int)),
                                    np.full((T, 1), 9 * T)], 1))  # fmt: skip
        add(r + T + tt, np.concatenate([joint_cols(tt, np.ones(T, int)),
                                        joint_cols(tt, np.full(T, 2)), np.full((T, 1), 9 * T + 1)], 1))  # fmt: skip
        r += 2 * T
        if T > 2:
            ids = r + np.arange(9 * (T - 2))
            base = np.repeat(np.arange(T - 2), 9) * 9 + np.tile(np.arange(9), T - 2)
            add(ids, np.stack([base, base + 9, base + 18], 1))
            r += 9 * (T - 2)
        add(r + np.arange(5), (9 * T + np.arange(5))[:, None])
        r += 5
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        return scipy.sparse.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(r, 9 * T + 5))


def initial_joints(keypoints: np.ndarray, depths, intr, offsets: np.ndarray) -> np.ndarray:
    """A first lift: the median valid depth of a 5×5 window at each keypoint plus the joint's
    offset behind the surface, back-projected; gaps filled by interpolation over time."""
    fx, fy, cx, cy = intr
    T = len(keypoints)
    J = np.full((T, 3, 3), np.nan)
    for t in range(T):
        image = depths[t]
        h, w = image.shape
        for j in range(3):
            u, v = keypoints[t, j, :2]
            if not np.isfinite([u, v]).all():
                continue
            ui, vi = int(round(u)), int(round(v))
            win = image[max(vi - 2, 0): max(min(vi + 3, h), 0), max(ui - 2, 0): max(min(ui + 3, w), 0)]
            win = win[np.isfinite(win) & (win > 0)]
            if len(win):
                z = float(np.median(win)) + offsets[j]
                J[t, j] = [(u - cx) * z / fx, (v - cy) * z / fy, z]
    for j in range(3):
        for k in range(3):
            col = J[:, j, k]
            ok = np.isfinite(col)
            if ok.any():
                J[:, j, k] = np.interp(np.arange(T), np.flatnonzero(ok), col[ok])
    return J


def fit_arm(keypoints: np.ndarray, depths, intr: tuple[float, float, float, float], dt: float,
            settings: ArmFitSettings | None = None,
            length_prior: dict[str, tuple[float, float]] | None = None) -> ArmFit:  # fmt: skip
    """Fit the arm model (module docstring) to one subject's recording.

    Args:
        keypoints: (T, 3, 3) detected shoulder, elbow, wrist: u, v [px], confidence (NaN: missing).
        depths: T depth images [m] (NaN: no reading), indexable by frame.
        intr: (fx, fy, cx, cy) [px].
        dt: frame period [s].
        settings: noise and prior scales.
        length_prior: segment-length priors (value, std) [m] replacing the adult defaults
            (from a given body height).
    """
    settings = settings or ArmFitSettings()
    length_prior = length_prior or settings.length_prior
    prior = {**length_prior, **settings.radius_prior}
    c0 = np.array([prior[n][0] for n in CONSTANTS])
    J0 = initial_joints(keypoints, depths, intr, np.array([c0[4], c0[2], c0[3]]))
    if not np.isfinite(J0).all():
        raise ValueError("no frame has a keypoint with a depth reading")
    fx = intr[0]
    radius_px = np.stack([fx * c0[2] / J0[:, 0, 2], fx * c0[3] / J0[:, 1, 2]], 1)
    samples = sample_depths(keypoints, depths, *intr, settings, radius_px)
    problem = _Problem(keypoints, samples, intr, dt, settings, length_prior)
    x0 = np.concatenate([J0.ravel(), c0])
    lower = np.full(len(x0), -np.inf)
    lower[2 : 9 * problem.T : 3] = 0.1  # every joint in front of the camera
    lower[9 * problem.T :] = [0.1, 0.1, 0.01, 0.01, 0.0]
    upper = np.full(len(x0), np.inf)
    upper[9 * problem.T :] = [0.6, 0.5, 0.12, 0.1, 0.2]
    result = scipy.optimize.least_squares(
        problem.residuals, x0, jac_sparsity=problem.sparsity(), bounds=(lower, upper),
        loss=cauchy_on_first(problem.n_depth), method="trf", x_scale="jac", max_nfev=400,
    )  # fmt: skip
    J, c = problem.unpack(result.x)
    rz = result.fun[: problem.n_depth]
    inlier = np.abs(rz) < settings.inlier_sigmas
    counts = np.bincount(samples.frame, minlength=problem.T)
    fraction = np.bincount(samples.frame, weights=inlier, minlength=problem.T) / np.maximum(counts, 1)
    fraction[counts == 0] = np.nan
    std = _constant_std(result, problem.T)
    constants = {n: (float(c[i]), float(std[i])) for i, n in enumerate(CONSTANTS)}
    return ArmFit(J.copy(), constants, fraction, counts, float(result.cost), int(result.nfev))


def cauchy_on_first(n: int):
    """A loss for ``least_squares``: Cauchy's ρ(z) = log(1 + z) on the first ``n`` squared
    residuals (the depth readings), plain z on the others (2D, bones, motion, priors keep
    their Gaussian weight). Returns ρ, ρ′, ρ″ as ``least_squares`` expects."""

    def loss(z: np.ndarray) -> np.ndarray:
        out = np.empty((3, len(z)))
        out[0], out[1], out[2] = z, 1.0, 0.0
        zd = z[:n]
        out[0, :n] = np.log1p(zd)
        out[1, :n] = 1.0 / (1.0 + zd)
        out[2, :n] = -1.0 / (1.0 + zd) ** 2
        return out

    return loss


def _constant_std(result, T: int) -> np.ndarray:
    """Standard deviations of the constants from (JᵀJ)⁻¹ at the solution (the last columns),
    by sparse solves; NaN where it is singular."""
    import scipy.sparse.linalg

    jac = scipy.sparse.csr_matrix(result.jac)
    normal = (jac.T @ jac).tocsc() + scipy.sparse.identity(jac.shape[1]) * 1e-12
    n = jac.shape[1]
    out = np.full(5, np.nan)
    try:
        lu = scipy.sparse.linalg.splu(normal)
    except RuntimeError:
        return out
    for i in range(5):
        e = np.zeros(n)
        e[9 * T + i] = 1.0
        out[i] = np.sqrt(max(lu.solve(e)[9 * T + i], 0.0))
    return out
