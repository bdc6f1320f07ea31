"""The arm model's residuals (depth, 2D, bones, smooth motion, priors) and their sparse
Jacobian over a whole recording."""

from __future__ import annotations

import numpy as np
import scipy.sparse

from perception.arm_model.geometry import (
    entry_depth,
    entry_depth_gradient,
    sphere_entry_depth,
    sphere_entry_gradient,
)
from perception.arm_model.samples import DepthSamples
from perception.arm_model.settings import CONSTANTS, ArmFitSettings


class ArmProblem:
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
