r"""The subject's torso, fitted to the readings around its shoulder: what an arm hidden behind
it is hidden behind.

The torso is a vertical capsule of radius ρ_t beside the shoulder, its top at the shoulder
joint's height, at a constant horizontal offset o from it: its axis runs from
S_t + o − ρ_t û to there − L û, û the vertical (up) in the optical frame, L the trunk
(shoulder to hip joint, 0.288 H, Winter) from the fitted upper arm (0.186 H). Its three
constants (o in the horizontal plane, ρ_t) are estimated once the arm is fitted, from the
arm's depth samples and a grid around the shoulder
(:func:`~perception.arm_model.samples.around_shoulder`), by the cost of what the union of
the arm and the torso predicts:

.. math::

    c_i = \begin{cases} \log(1 + r_i^2) & r_i < 0 \text{ (the reading is behind the model)}\\
    \min(\log(1 + r_i^2),\ M) & r_i ≥ 0 \text{ (in front: an occluder, at most } M)\\
    M & \text{the ray meets neither (the model says nothing is there)} \end{cases}

with r_i = (ẑ_i − z_i)/σ_z and M = log(1 + 3²): a reading the model explains within 3 σ is
worth covering, a torso through which the background is seen is not. The arm is then fitted
again with the torso as an occluder (:func:`torso_depth`): a reading of the torso in front of
the arm is the torso's, and no longer pulls the arm onto it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize
from numba import njit, prange

from perception.arm_model.geometry import _capsule_z
from perception.arm_model.surface import _shape_z

#: Trunk (shoulder joint to hip joint) over upper arm: (0.818 − 0.530) H / 0.186 H (Winter).
TRUNK_PER_UPPER_ARM = 0.288 / 0.186

#: A reading's cost when the model does not explain it (the ray meets none of its shapes, or
#: an occluder in front of it): Cauchy's at 3 σ.
UNEXPLAINED = float(np.log1p(9.0))

#: Candidate torsos of the grid search: axis distance from the shoulder [m], directions, radii.
_DISTANCES = (0.06, 0.10, 0.14, 0.18, 0.22, 0.26)
_DIRECTIONS = 16
_RADII = (0.08, 0.11, 0.14, 0.17, 0.20, 0.23)


@dataclass(frozen=True)
class Torso:
    """A fitted torso: its axis's horizontal offset o [m] from the shoulder joint (optical
    frame), radius [m], length [m], the vertical ``up``, and the cost it reached."""

    offset: np.ndarray
    radius: float
    length: float
    up: np.ndarray
    cost: float

    def axis(self, shoulders: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Its axis's top and bottom (T, 3) [m] for the shoulder joints ``shoulders`` (T, 3):
        the capsule reaches up to the shoulder joint's height, not over it (the shoulder's
        own sphere is the arm's)."""
        top = shoulders + self.offset - self.radius * self.up
        return top, top - self.length * self.up


@njit(cache=True, parallel=True, nogil=True)
def _torso_z(ray, frame, tops, bottoms, radius) -> np.ndarray:
    """z [m] where each ray enters its frame's torso capsule (inf: it misses)."""
    out = np.empty(len(ray))
    for i in prange(len(ray)):
        a, b = tops[frame[i]], bottoms[frame[i]]
        out[i] = _capsule_z(
            ray[i, 0], ray[i, 1], ray[i, 2], a[0], a[1], a[2], b[0], b[1], b[2], radius, np.inf
        )
    return out


def torso_depth(torso: Torso, ray, frame, shoulders) -> np.ndarray:
    """z [m] where each sample's ray (N, 3) enters the torso in its frame (N,) (inf: misses;
    also where the frame's shoulder is unknown)."""
    top, bottom = torso.axis(np.nan_to_num(shoulders, nan=-1e3))
    return _torso_z(ray, frame, top, bottom, torso.radius)


@njit(cache=True, parallel=True, nogil=True)
def _arm_z(ray, frame, joints, radii) -> np.ndarray:
    """z [m] where each ray enters the arm's union (inf: none of its shapes)."""
    out = np.empty(len(ray))
    for i in prange(len(ray)):
        z = np.inf
        for k in range(3):
            z = min(
                z, _shape_z(k, ray[i, 0], ray[i, 1], ray[i, 2], joints[frame[i]], radii, np.inf)
            )
        out[i] = z
    return out


def arm_depth(joints: np.ndarray, radii, ray: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """z [m] where each ray (N, 3) (z = 1) enters its frame's (N,) arm — the union of the
    shapes of ``joints`` (T, 3, 3) (NaN: no arm in that frame) with ``radii`` (5,) [m]
    (:func:`~perception.arm_model.surface.shape_radii`); inf where it enters none."""
    return _arm_z(ray, frame, np.nan_to_num(joints, nan=-1e3), np.asarray(radii, float))


@njit(cache=True, nogil=True)
def _cost(z_arm, z_torso, depth, sigma) -> float:
    """Σ of the module docstring's c_i over the samples."""
    total = 0.0
    for i in range(len(depth)):
        z = min(z_arm[i], z_torso[i])
        if not np.isfinite(z):
            total += UNEXPLAINED
            continue
        r = (z - depth[i]) / sigma[i]
        c = np.log1p(r * r)
        total += c if r < 0.0 else min(c, UNEXPLAINED)
    return total


def fit_torso(
    ray: np.ndarray,
    frame: np.ndarray,
    depth: np.ndarray,
    sigma: np.ndarray,
    joints: np.ndarray,
    radii: np.ndarray,
    upper_arm: float,
    up: np.ndarray,
) -> Torso:
    """The torso (module docstring) that best explains the samples (``ray``, ``frame``,
    ``depth``, ``sigma`` their σ_z) given the fitted arm ``joints`` (T, 3, 3) and ``radii``
    (5,) (:func:`~perception.arm_model.surface.shape_radii`): a grid over the axis's
    horizontal offset and the radius, then Nelder–Mead from the best of it."""
    up = np.asarray(up, float) / np.linalg.norm(up)
    e1 = np.cross(up, [0.0, 0.0, 1.0])
    if np.linalg.norm(e1) < 1e-6:
        e1 = np.cross(up, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up, e1)
    length = TRUNK_PER_UPPER_ARM * upper_arm
    z_arm = arm_depth(joints, radii, ray, frame)

    def torso(p) -> Torso:
        return Torso(p[0] * e1 + p[1] * e2, float(p[2]), length, up, np.nan)

    def cost(p) -> float:
        if not 0.05 <= p[2] <= 0.3 or p[0] ** 2 + p[1] ** 2 > 0.35**2:
            return np.inf
        return _cost(z_arm, torso_depth(torso(p), ray, frame, joints[:, 0]), depth, sigma)

    best = min(
        (
            (d * np.cos(a), d * np.sin(a), r)
            for d in _DISTANCES
            for a in np.linspace(0, 2 * np.pi, _DIRECTIONS, endpoint=False)
            for r in _RADII
        ),
        key=cost,
    )
    result = scipy.optimize.minimize(
        cost,
        np.array(best),
        method="Nelder-Mead",
        options={"xatol": 0.002, "fatol": 1e-3, "initial_simplex": _simplex(np.array(best))},
    )
    t = torso(result.x)
    return Torso(t.offset, t.radius, t.length, t.up, float(result.fun))


def _simplex(x: np.ndarray) -> np.ndarray:
    """Nelder–Mead's first simplex about ``x``: 3 cm steps in each constant."""
    return np.vstack([x] + [x + 0.03 * np.eye(3)[k] for k in range(3)])
