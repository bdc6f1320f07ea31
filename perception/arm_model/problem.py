"""The arm model's residuals (depth, 2D, bones, smooth motion, priors, the lengths' ratio)
and their sparse Jacobian over a whole recording."""

from __future__ import annotations

import numpy as np
import scipy.sparse
from numba import njit

from perception.arm_model.samples import DepthSamples
from perception.arm_model.scales import keypoint_noise
from perception.arm_model.settings import CONSTANTS, ArmFitSettings
from perception.arm_model.surface import SHAPES, shape_radii, surface_depth, surface_gradient

RowBlock = tuple[np.ndarray, np.ndarray, np.ndarray]
"""Rows of a sparse Jacobian with k entries each: their indices (m,), columns (m, k) and
values (m, k) (a column may repeat within a row: its entries add)."""

#: Per shape of :data:`SHAPES`: its first joint, its second (the sphere: the first again, its
#: gradient's columns 3–5 are 0) and its constant's index in :data:`CONSTANTS`.
_SHAPE_FIRST, _SHAPE_SECOND, _SHAPE_CONSTANT = (
    np.array(column)
    for column in zip(*((a, a if b < 0 else b, k) for a, b, k in SHAPES), strict=True)
)


@njit(cache=True, nogil=True)
def _shape_columns(frame: np.ndarray, shape: np.ndarray, T: int) -> np.ndarray:
    """The parameter columns (N, 7) of each sample's seen ``shape`` in its ``frame``: its
    first joint's x, y, z, its second's, its constant (:data:`_SHAPE_FIRST` …)."""
    out = np.empty((len(frame), 7), dtype=np.int64)
    for i in range(len(frame)):
        k = shape[i]
        a, b = 9 * frame[i] + 3 * _SHAPE_FIRST[k], 9 * frame[i] + 3 * _SHAPE_SECOND[k]
        for d in range(3):
            out[i, d], out[i, 3 + d] = a + d, b + d
        out[i, 6] = 9 * T + _SHAPE_CONSTANT[k]
    return out


def _columns(frames: np.ndarray, joint: int) -> np.ndarray:
    """The x, y, z columns of ``joint`` (0 shoulder, 1 elbow, 2 wrist) in ``frames``: (m, 3)."""
    return 9 * frames[:, None] + 3 * joint + np.arange(3)[None]


class ArmProblem:
    """Residuals of the arm model and their Jacobian, for :func:`solve_irls`; ``priors`` the
    (value, std) [m] of every constant of :data:`CONSTANTS`; ``plane`` (n, c), when given, the
    plane n·p = c (n unit, optical frame) the wrist moves in — a hand on a saw runs in the
    saw's kerf — with the residual (n·w_t − c)/σ_plane in every frame. One residual ties the
    two lengths: (L_f / (q̄ L_u) − 1)/σ_q (``length_ratio_prior``), the forearm's length
    where the depth never shows it; one the two radii: (r_f / (ḡ r_u) − 1)/σ_g
    (``radius_ratio_prior``), an upper arm's thickness where it is seen only beside the
    torso.

    The parameter vector x (:meth:`pack`, :meth:`unpack`) holds each frame's shoulder as the
    point P_t = S_t − ρ_s û_t, the shoulder sphere's front along its keypoint's ray û_t (unit,
    fixed), then elbow, wrist and the constants: S_t = P_t + ρ_s û_t. The readings at the
    shoulder fix P_t; ρ_s then slides every shoulder along its ray at once. In the joints
    themselves that is a valley — ρ_s and all T shoulders must move together — along which
    Levenberg–Marquardt's damped steps crawl: on drawn thin girdles (4.2–4.8 cm) it stopped
    within 0.2 cm of the 6 cm prior it started from, the shoulders 1.1–1.7 cm too deep,
    where the cost is lower at the drawn depth."""

    def __init__(
        self,
        keypoints,
        samples: DepthSamples,
        intr,
        dt: float,
        settings: ArmFitSettings,
        priors: dict[str, tuple[float, float]],
        plane: tuple[np.ndarray, float] | None = None,
        occluder: np.ndarray | None = None,
    ):
        self.T = len(keypoints)
        self.k = keypoints
        self.s = samples
        self.fx, self.fy, self.cx, self.cy = intr
        self.settings = settings
        #: σ_px [px]: the settings', or measured from the keypoints (:func:`keypoint_noise`)
        self.pixel_sigma = (
            keypoint_noise(keypoints) if settings.pixel_sigma is None else settings.pixel_sigma
        )
        self.sigma_z = settings.depth_sigma(samples.depth)
        seen = np.isfinite(keypoints[:, :, :2]).all(-1)  # (T, 3)
        self.seen = seen
        self.weight = np.sqrt(np.where(seen, np.clip(np.nan_to_num(keypoints[:, :, 2]), 0, 1), 0))
        self.dt = dt
        self.acc = settings.acceleration_sigma * dt**2
        self.prior = np.array([priors[n] for n in CONSTANTS])  # (5, 2)
        self.plane = plane
        self.occluder = np.full(len(samples.depth), np.inf) if occluder is None else occluder
        # each keypoint's ray (x/z, y/z, 1) (T, 3, 3), NaN where it was not detected
        self.keypoint_rays = np.stack(
            [
                (keypoints[..., 0] - self.cx) / self.fx,
                (keypoints[..., 1] - self.cy) / self.fy,
                np.ones(keypoints.shape[:2]),
            ],
            -1,
        )
        ray = self.keypoint_rays[:, 0].copy()
        ray[~np.isfinite(ray).all(-1)] = (0.0, 0.0, 1.0)  # no keypoint: any fixed direction
        self.shoulder_ray = ray / np.linalg.norm(ray, axis=1, keepdims=True)  # û_t (T, 3)
        #: ∂S_t/∂ρ_s = û_t: per parameter, what a joint's Jacobian entry there adds to ρ_s's
        #: column, times the entry (û_t's component at S_t's coordinates, else 0)
        self.chain = np.zeros(9 * self.T + len(CONSTANTS))
        self.chain[_columns(np.arange(self.T), 0).ravel()] = self.shoulder_ray.ravel()
        #: ρ_s's column in the parameter vector
        self.rho_column = 9 * self.T + CONSTANTS.index("shoulder_depth")

    def pack(self, J: np.ndarray, c: np.ndarray) -> np.ndarray:
        """The parameter vector of joints ``J`` (T, 3, 3) and constants ``c`` (class docstring)."""
        P = np.array(J, float)
        P[:, 0] -= c[CONSTANTS.index("shoulder_depth")] * self.shoulder_ray
        return np.concatenate([P.ravel(), c])

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(joints (T, 3, 3), constants) of the parameter vector ``x`` (:meth:`pack`)."""
        J = x[: 9 * self.T].reshape(self.T, 3, 3).copy()
        c = x[9 * self.T :]
        J[:, 0] += c[CONSTANTS.index("shoulder_depth")] * self.shoulder_ray
        return J, c

    def residuals(self, x: np.ndarray) -> np.ndarray:
        J, c = self.unpack(x)
        s = self.s
        # 2D
        uv = np.stack(
            [self.cx + self.fx * J[..., 0] / J[..., 2], self.cy + self.fy * J[..., 1] / J[..., 2]],
            -1,
        )
        r2d = (uv - np.nan_to_num(self.k[:, :, :2])) / self.pixel_sigma
        r2d = (r2d * self.weight[..., None]).ravel()
        # depth
        zhat, _ = surface_depth(s.ray, s.part, s.frame, J, self.radii(c), self.occluder)
        rz = (zhat - s.depth) / self.sigma_z
        # bones
        lu = np.linalg.norm(J[:, 1] - J[:, 0], axis=-1) - c[0]
        lf = np.linalg.norm(J[:, 2] - J[:, 1], axis=-1) - c[1]
        rb = np.concatenate([lu, lf]) / self.settings.bone_sigma
        # smoothness
        ra = ((J[2:] - 2 * J[1:-1] + J[:-2]) / self.acc).ravel()
        rp = (c - self.prior[:, 0]) / self.prior[:, 1]
        q, spread = self.settings.length_ratio_prior
        g, g_spread = self.radius_ratio_prior
        rq = [(c[1] / (q * c[0]) - 1.0) / spread, (c[3] / (g * c[2]) - 1.0) / g_spread]
        return np.concatenate([rz, r2d, rb, ra, rp, rq, self.plane_residuals(J)])

    def radii(self, c: np.ndarray) -> np.ndarray:
        """The shapes' radii (:func:`~perception.arm_model.surface.shape_radii`) of the
        constants ``c``, the limbs tapered by ``settings.taper``."""
        return shape_radii(c[2:5], self.settings.taper)

    @property
    def radius_ratio_prior(self) -> tuple[float, float]:
        """(ḡ', σ_g/ḡ) on r_f / r_u: the settings' ratio of the limbs' mid-radii r (1 + τ)/2
        (the girths it is of) taken to their proximal radii, ḡ' = ḡ (1 + τ_u)/(1 + τ_f)."""
        g, spread = self.settings.radius_ratio_prior
        tau_u, tau_f = self.settings.taper
        return g * (1.0 + tau_u) / (1.0 + tau_f), spread

    def plane_residuals(self, J: np.ndarray) -> np.ndarray:
        """(n·w_t − c)/σ_plane of every frame's wrist (T,); none without a plane."""
        if self.plane is None:
            return np.zeros(0)
        normal, offset = self.plane
        return (J[:, 2] @ normal - offset) / self.settings.plane_sigma

    def jacobian_rows(self, x: np.ndarray) -> list[RowBlock]:
        """The residuals' Jacobian block by block in the residuals' order (depth by local
        central differences of the entry depth, the rest exactly), with respect to the joints
        S, E, W and the constants; :attr:`chain` takes it to the parameters (class
        docstring)."""
        J, c = self.unpack(x)
        T = self.T
        blocks = [self._depth_jacobian(J, c)]
        r0 = len(self.s.depth)
        blocks += self._pixel_jacobian(J, r0)
        r0 += 6 * T
        blocks += self._bone_jacobian(J, r0)
        r0 += 2 * T
        if T > 2:
            blocks.append(self._smoothness_jacobian(r0))
            r0 += 9 * (T - 2)
        blocks.append((r0 + np.arange(5), 9 * T + np.arange(5)[:, None], 1.0 / self.prior[:, 1:]))
        r0 += 5
        for (q, spread), (a, b) in (
            (self.settings.length_ratio_prior, (0, 1)),  # ∂/∂(L_u, L_f)
            (self.radius_ratio_prior, (2, 3)),  # ∂/∂(r_u, r_f)
        ):
            d_ratio = np.array([[-c[b] / c[a], 1.0]]) / (q * spread * c[a])
            blocks.append((np.array([r0]), 9 * T + np.array([[a, b]]), d_ratio))
            r0 += 1
        if self.plane is not None:
            n = self.plane[0] / self.settings.plane_sigma
            blocks.append((r0 + np.arange(T), _columns(np.arange(T), 2), np.tile(n, (T, 1))))
        return blocks

    def jacobian(self, x: np.ndarray) -> scipy.sparse.csr_matrix:
        """The residuals' Jacobian with respect to the parameters, one sparse matrix:
        :meth:`jacobian_rows` chained — a shoulder coordinate's entry enters ρ_s's column
        too, times :attr:`chain` (∂S_t/∂ρ_s = û_t)."""
        rows, cols, vals = [], [], []
        for r, cc, v in self.jacobian_rows(x):
            rows += [np.repeat(r, cc.shape[1]), r]
            cols += [cc.ravel(), np.full(len(r), self.rho_column)]
            vals += [np.ravel(v), (v * self.chain[cc]).sum(1)]
        rows, cols, vals = (np.concatenate(part) for part in (rows, cols, vals))
        shape = (int(rows.max()) + 1, 9 * self.T + len(CONSTANTS))
        return scipy.sparse.csr_matrix((vals, (rows, cols)), shape=shape)

    def _depth_jacobian(self, J: np.ndarray, c: np.ndarray) -> RowBlock:
        """d(depth residual)/d(joints, constant) of the shape each sample's ray sees
        (:func:`surface_gradient`): a capsule's two joints and radius (7 columns), or the
        shoulder's sphere: the shoulder and its depth behind the surface (4, padded with 0)."""
        s, T, f = self.s, self.T, self.s.frame
        _, shape, g = surface_gradient(s.ray, s.part, f, J, self.radii(c), self.occluder)
        cc = _shape_columns(f, shape, T)
        return np.arange(len(f)), cc, g / self.sigma_z[:, None]

    def _pixel_jacobian(self, J: np.ndarray, r0: int) -> list[RowBlock]:
        """d(2D residual)/d(joint) of u = cx + fx X/Z, v = cy + fy Y/Z, weighted by the
        keypoint's confidence / ``pixel_sigma``; rows from ``r0``."""
        X, Y, Z = (J[..., k].ravel() for k in range(3))
        w = (self.weight / self.pixel_sigma).ravel()  # (3T,)
        base = 3 * np.arange(3 * self.T)  # each frame's joint's x column
        ru = r0 + 2 * np.arange(3 * self.T)
        return [
            (
                ru,
                np.column_stack([base, base + 2]),
                np.column_stack([w * self.fx / Z, -w * self.fx * X / Z**2]),
            ),
            (
                ru + 1,
                np.column_stack([base + 1, base + 2]),
                np.column_stack([w * self.fy / Z, -w * self.fy * Y / Z**2]),
            ),
        ]

    def _bone_jacobian(self, J: np.ndarray, r0: int) -> list[RowBlock]:
        """d((|j_b − j_a| − L)/σ_L)/d(joints, L) for the upper arm and the forearm."""
        T, sigma = self.T, self.settings.bone_sigma
        tt = np.arange(T)
        blocks = []
        for k, (ja, jb, ci) in enumerate(((0, 1, 0), (1, 2, 1))):
            d = J[:, jb] - J[:, ja]
            u = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9) / sigma
            cols = np.column_stack([_columns(tt, jb), _columns(tt, ja), np.full(T, 9 * T + ci)])
            vals = np.column_stack([u, -u, np.full(T, -1.0 / sigma)])
            blocks.append((r0 + k * T + tt, cols, vals))
        return blocks

    def _smoothness_jacobian(self, r0: int) -> RowBlock:
        """d((x_{t} − 2 x_{t+1} + x_{t+2})/(σ_a Δt²))/dx: the constant second-difference band."""
        base = np.arange(9 * (self.T - 2))  # frame t's coordinates come first in 9t … 9t + 8
        cols = np.column_stack([base, base + 9, base + 18])
        vals = np.broadcast_to(np.array([1.0, -2.0, 1.0]) / self.acc, cols.shape)
        return r0 + base, cols, vals

    @property
    def n_depth(self) -> int:
        return len(self.s.depth)
