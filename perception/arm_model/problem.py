"""The arm model's residuals (depth, 2D, bones, smooth motion, priors) and their sparse
Jacobian over a whole recording."""

from __future__ import annotations

import numpy as np
import scipy.sparse

from perception.arm_model.samples import DepthSamples
from perception.arm_model.settings import CONSTANTS, ArmFitSettings
from perception.arm_model.surface import SHAPES, surface_depth, surface_gradient

_Block = tuple[np.ndarray, np.ndarray, np.ndarray]
"""A piece of a sparse Jacobian: its rows, columns and values (COO)."""

#: Per shape of :data:`SHAPES`: its first joint, its second (the sphere: the first again, its
#: gradient's columns 3–5 are 0) and its constant's index in :data:`CONSTANTS`.
_SHAPE_FIRST, _SHAPE_SECOND, _SHAPE_CONSTANT = (
    np.array(column)
    for column in zip(*((a, a if b < 0 else b, k) for a, b, k in SHAPES), strict=True)
)


def _columns(frames: np.ndarray, joint: int) -> np.ndarray:
    """The x, y, z columns of ``joint`` (0 shoulder, 1 elbow, 2 wrist) in ``frames``: (m, 3)."""
    return 9 * frames[:, None] + 3 * joint + np.arange(3)[None]


class ArmProblem:
    """Residuals of the arm model and their Jacobian, for :func:`solve_irls`; ``priors`` the
    (value, std) [m] of every constant of :data:`CONSTANTS`; ``plane`` (n, c), when given, the
    plane n·p = c (n unit, optical frame) the wrist moves in — a hand on a saw runs in the
    saw's kerf — with the residual (n·w_t − c)/σ_plane in every frame.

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
        # ∂S/∂x: the identity, and û_t in the shoulder's rows of ρ_s's column
        n = 9 * self.T + len(CONSTANTS)
        rho = 9 * self.T + CONSTANTS.index("shoulder_depth")
        self._chain = scipy.sparse.csr_matrix(
            (
                np.concatenate([np.ones(n), self.shoulder_ray.ravel()]),
                (
                    np.concatenate([np.arange(n), _columns(np.arange(self.T), 0).ravel()]),
                    np.concatenate([np.arange(n), np.full(3 * self.T, rho)]),
                ),
            ),
            shape=(n, n),
        )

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
        r2d = (uv - np.nan_to_num(self.k[:, :, :2])) / self.settings.pixel_sigma
        r2d = (r2d * self.weight[..., None]).ravel()
        # depth
        zhat, _ = surface_depth(s.ray, s.part, s.frame, J, c[2:5], self.occluder)
        rz = (zhat - s.depth) / self.sigma_z
        # bones
        lu = np.linalg.norm(J[:, 1] - J[:, 0], axis=-1) - c[0]
        lf = np.linalg.norm(J[:, 2] - J[:, 1], axis=-1) - c[1]
        rb = np.concatenate([lu, lf]) / self.settings.bone_sigma
        # smoothness
        ra = ((J[2:] - 2 * J[1:-1] + J[:-2]) / self.acc).ravel()
        rp = (c - self.prior[:, 0]) / self.prior[:, 1]
        return np.concatenate([rz, r2d, rb, ra, rp, self.plane_residuals(J)])

    def plane_residuals(self, J: np.ndarray) -> np.ndarray:
        """(n·w_t − c)/σ_plane of every frame's wrist (T,); none without a plane."""
        if self.plane is None:
            return np.zeros(0)
        normal, offset = self.plane
        return (J[:, 2] @ normal - offset) / self.settings.plane_sigma

    def jacobian(self, x: np.ndarray) -> scipy.sparse.csr_matrix:
        """The residuals' Jacobian, assembled block by block in the residuals' order (depth by
        local central differences of the entry depth, the rest exactly) with respect to the
        joints, then chained to the parameters (class docstring)."""
        J, c = self.unpack(x)
        T = self.T
        blocks = self._depth_jacobian(J, c)
        r0 = len(self.s.depth)
        blocks += self._pixel_jacobian(J, r0)
        r0 += 6 * T
        blocks += self._bone_jacobian(J, r0)
        r0 += 2 * T
        if T > 2:
            blocks += self._smoothness_jacobian(r0)
            r0 += 9 * (T - 2)
        blocks.append((r0 + np.arange(5), 9 * T + np.arange(5), 1.0 / self.prior[:, 1]))
        r0 += 5
        if self.plane is not None:
            tt = np.arange(T)
            n = self.plane[0] / self.settings.plane_sigma
            blocks.append((np.repeat(r0 + tt, 3), _columns(tt, 2).ravel(), np.tile(n, T)))
            r0 += T
        rows, cols, vals = (np.concatenate(part) for part in zip(*blocks, strict=True))
        jac = scipy.sparse.csr_matrix((vals, (rows, cols)), shape=(r0, 9 * T + 5))
        return jac @ self._chain

    def _depth_jacobian(self, J: np.ndarray, c: np.ndarray) -> list[_Block]:
        """d(depth residual)/d(joints, constant) of the shape each sample's ray sees
        (:func:`surface_gradient`): a capsule's two joints and radius (7 columns), or the
        shoulder's sphere: the shoulder and its depth behind the surface (4, padded with 0)."""
        s, T, f = self.s, self.T, self.s.frame
        _, shape, g = surface_gradient(s.ray, s.part, f, J, c[2:5], self.occluder)
        cc = np.concatenate(
            [
                _columns(f, 0) + 3 * _SHAPE_FIRST[shape, None],
                _columns(f, 0) + 3 * _SHAPE_SECOND[shape, None],
                (9 * T + _SHAPE_CONSTANT[shape])[:, None],
            ],
            1,
        )
        n = len(f)
        return [(np.repeat(np.arange(n), 7), cc.ravel(), (g / self.sigma_z[:, None]).ravel())]

    def _pixel_jacobian(self, J: np.ndarray, r0: int) -> list[_Block]:
        """d(2D residual)/d(joint) of u = cx + fx X/Z, v = cy + fy Y/Z, weighted by the
        keypoint's confidence / ``pixel_sigma``; rows from ``r0``."""
        T = self.T
        X, Y, Z = J[..., 0], J[..., 1], J[..., 2]
        w = self.weight / self.settings.pixel_sigma  # (T, 3)
        t_idx, j_idx = np.meshgrid(np.arange(T), np.arange(3), indexing="ij")
        base = 9 * t_idx + 3 * j_idx  # (T, 3)
        ru = r0 + 2 * (3 * t_idx + j_idx)
        return [
            (rr.ravel(), cc.ravel(), vv.ravel())
            for rr, cc, vv in (
                (ru, base, w * self.fx / Z),
                (ru, base + 2, -w * self.fx * X / Z**2),
                (ru + 1, base + 1, w * self.fy / Z),
                (ru + 1, base + 2, -w * self.fy * Y / Z**2),
            )
        ]

    def _bone_jacobian(self, J: np.ndarray, r0: int) -> list[_Block]:
        """d((|j_b − j_a| − L)/σ_L)/d(joints, L) for the upper arm and the forearm."""
        T, sigma = self.T, self.settings.bone_sigma
        tt = np.arange(T)
        blocks = []
        for k, (ja, jb, ci) in enumerate(((0, 1, 0), (1, 2, 1))):
            d = J[:, jb] - J[:, ja]
            u = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9) / sigma
            rr = r0 + k * T + tt
            blocks.append((np.repeat(rr, 3), _columns(tt, jb).ravel(), u.ravel()))
            blocks.append((np.repeat(rr, 3), _columns(tt, ja).ravel(), -u.ravel()))
            blocks.append((rr, np.full(T, 9 * T + ci), np.full(T, -1.0 / sigma)))
        return blocks

    def _smoothness_jacobian(self, r0: int) -> list[_Block]:
        """d((x_{t} − 2 x_{t+1} + x_{t+2})/(σ_a Δt²))/dx: the constant second-difference band."""
        m = 9 * (self.T - 2)
        rr = r0 + np.arange(m)
        base = np.repeat(np.arange(self.T - 2), 9) * 9 + np.tile(np.arange(9), self.T - 2)
        return [
            (rr, base + offset, np.full(m, coef / self.acc))
            for offset, coef in ((0, 1.0), (9, -2.0), (18, 1.0))
        ]

    @property
    def n_depth(self) -> int:
        return len(self.s.depth)
