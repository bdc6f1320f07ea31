r"""The arm's visible surface: the union of its three shapes — the shoulder's sphere (radius
ρ_s about S), the upper arm's round cone (r_u at S, τ_u r_u at E) and the forearm's (r_f at
E, τ_f r_f at W): limbs that narrow toward the wrist (τ = 1: capsules). A
pixel's ray sees the nearest of them, so a reading sampled on one segment's 2D line can be of
another: the deltoid bulging over the upper arm's first centimetres, an upper arm in front of
the forearm folded behind it, a forearm across the shoulder.

:math:`\hat z(u) = \min_k z_k(u)` over the shapes the ray enters; where it enters none, the
sample's own shape's closest approach (continuous at the tangent, so a limb the ray just
misses is still pulled onto it). The derivative is the nearest shape's."""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from perception.arm_model.geometry import (
    _cone_gradient,
    _cone_z,
    _sphere_gradient,
    _sphere_z,
    may_enter_swept,
)

#: The shapes, in the order of a sample's ``part``: (first joint, second joint or −1, constant).
SHAPES = ((0, 1, 2), (1, 2, 3), (0, -1, 4))


def shape_radii(radii, taper) -> np.ndarray:
    """The shapes' radii as this module's functions take them (5,) [m]: r_u, r_f, ρ_s (the
    constants ``radii``), then the limbs' at their distal joints, τ_u r_u and τ_f r_f
    (``taper`` (τ_u, τ_f))."""
    r_u, r_f, rho = (float(v) for v in radii)
    return np.array([r_u, r_f, rho, taper[0] * r_u, taper[1] * r_f])


@njit(cache=True, nogil=True)
def _shape_z(k, rx, ry, rz, joints, radii, miss):
    """z where the ray enters shape ``k`` of the arm ``joints`` (3, 3) (``miss`` where it
    does not; NaN: its closest approach)."""
    if k == 2:
        c = joints[0]
        return _sphere_z(rx, ry, rz, c[0], c[1], c[2], radii[2], miss)
    a, b = joints[k], joints[k + 1]
    return _cone_z(rx, ry, rz, a[0], a[1], a[2], b[0], b[1], b[2], radii[k], radii[3 + k], miss)


@njit(cache=True, nogil=True)
def _nearest_shape(part, rx, ry, rz, joints, radii, occluder):
    """(z, shape) the ray sees first: the nearest of the shapes it enters and the
    ``occluder`` (shape −1), else its own ``part``'s closest approach."""
    z, shape = _shape_z(part, rx, ry, rz, joints, radii, np.inf), part
    for k in range(3):
        if k != part:
            zk = _shape_z(k, rx, ry, rz, joints, radii, np.inf)
            if zk < z:
                z, shape = zk, k
    if occluder < z:
        return occluder, -1
    if not np.isfinite(z):
        z = _shape_z(part, rx, ry, rz, joints, radii, np.nan)
    return z, shape


@njit(cache=True, nogil=True)
def surface_depth(ray, part, frame, joints, radii, occluder) -> tuple[np.ndarray, np.ndarray]:
    """(ẑ, shape) (N,) of every sample: ``ray`` (N, 3) (z = 1), ``part`` (N,) its own shape
    (0 upper arm, 1 forearm, 2 shoulder sphere), ``frame`` (N,) into ``joints`` (T, 3, 3)
    [m]; ``radii`` (5,) [m] (:func:`shape_radii`); ``occluder`` (N,) the z [m] where the ray
    enters a surface the arm's parameters do not move (the torso; inf: none) — nearer, it is
    seen (shape −1)."""
    n = len(ray)
    z = np.empty(n)
    shape = np.empty(n, dtype=np.int64)
    for i in range(n):
        z[i], shape[i] = _nearest_shape(
            part[i], ray[i, 0], ray[i, 1], ray[i, 2], joints[frame[i]], radii, occluder[i]
        )
    return z, shape


@njit(cache=True, nogil=True)
def surface_gradient(ray, part, frame, joints, radii, occluder):
    """(ẑ, shape, ∂ẑ/∂θ) of :func:`surface_depth`: the derivative (N, 7) with respect to the
    seen shape's own parameters — a limb's two joints and radius r (its distal τ r moving
    with it), or the sphere's centre (columns 0–2) and radius (column 6; 3–5 are 0); 0 where
    the occluder is seen (its shape reported as the sample's own ``part``, so its columns
    stay the arm's)."""
    n = len(ray)
    z = np.empty(n)
    shape = np.empty(n, dtype=np.int64)
    g = np.zeros((n, 7))
    p = np.empty(7)
    for i in range(n):
        rx, ry, rz = ray[i, 0], ray[i, 1], ray[i, 2]
        J = joints[frame[i]]
        _, k = _nearest_shape(part[i], rx, ry, rz, J, radii, occluder[i])
        shape[i] = k
        if k == -1:  # the occluder: nothing of the arm moves it (its columns the sample's own)
            z[i], shape[i] = occluder[i], part[i]
        elif k == 2:
            z[i] = _sphere_gradient(rx, ry, rz, J[0, 0], J[0, 1], J[0, 2], radii[2], g[i, :4])
            g[i, 6], g[i, 3] = g[i, 3], 0.0  # the radius last, as a capsule's
        else:
            a, b = J[k], J[k + 1]
            taper = radii[3 + k] / radii[k]
            z[i] = _cone_gradient(
                rx, ry, rz, a[0], a[1], a[2], b[0], b[1], b[2], radii[k], taper, g[i], p
            )
    return z, shape, g


#: For each joint, whether each shape (in :data:`SHAPES` order) has it.
_HAS_JOINT = np.array([[k in (a, b) for a, b, _ in SHAPES] for k in range(3)])


@njit(cache=True, nogil=True)
def _sweep_reaches(rx, ry, rz, J, joint, d, near, far, radii) -> bool:
    """Whether the ray may enter a shape that moves with ``joint`` (of the arm ``J``) as it
    goes along the camera ray ``d`` from depth ``near`` to ``far`` (:func:`may_enter_swept`)."""
    for k in range(2):  # the capsules k–(k+1) with the joint at one end
        if joint == k or joint == k + 1:
            f = J[k + 1] if joint == k else J[k]
            reach = max(radii[k], radii[3 + k])
            if may_enter_swept(rx, ry, rz, f[0], f[1], f[2], d[0], d[1], d[2], near, far, reach):
                return True
    if joint == 0:  # the shoulder's sphere: its centre sweeps the segment
        a0, a1, a2 = near * d[0], near * d[1], near * d[2]
        return may_enter_swept(rx, ry, rz, a0, a1, a2, d[0], d[1], d[2], near, far, radii[2])
    return False


@njit(cache=True, parallel=True, nogil=True)
def ray_search_cost(
    ray, part, frame, depth, sigma_z, weight, joints, joint, candidates, radii, occluder
) -> np.ndarray:
    """cost (T, K): Σ over each frame's samples of the robust depth cost w log(1 + r²),
    r = (ẑ − z)/σ_z (w = 1 for a reading behind the surface, else its silhouette ``weight``),
    with ``joint`` of that frame's arm ``joints`` (T, 3, 3) put at each of its ``candidates``
    (T, K, 3) [m] (on one camera ray, depth increasing) and the others held; ``occluder`` as
    in :func:`surface_depth`. Up to a constant of each frame — which the search's path does
    not depend on: a sample whose own shape stays and whose ray enters no moving shape at any
    candidate (:func:`_sweep_reaches`) costs the same at every candidate and is left out. The
    shapes without the joint are traced once per sample, those with it once per candidate;
    frames in parallel."""
    T, K = candidates.shape[0], candidates.shape[1]
    moved = _HAS_JOINT[joint]
    order = np.argsort(frame, kind="mergesort")
    start = np.zeros(T + 1, dtype=np.int64)
    for i in range(len(frame)):
        start[frame[i] + 1] += 1
    start = np.cumsum(start)
    cost = np.zeros((T, K))
    for t in prange(T):
        J = joints[t].copy()
        near, far = candidates[t, 0, 2], candidates[t, K - 1, 2]
        d = candidates[t, K - 1] / far if far > 0.0 else candidates[t, K - 1]
        for n in range(start[t], start[t + 1]):
            i = order[n]
            rx, ry, rz = ray[i, 0], ray[i, 1], ray[i, 2]
            own = part[i]
            if not moved[own] and not _sweep_reaches(rx, ry, rz, J, joint, d, near, far, radii):
                continue
            fixed = occluder[i]  # the nearest entry into a surface the candidates do not move
            for k in range(3):
                if not moved[k]:
                    fixed = min(fixed, _shape_z(k, rx, ry, rz, J, radii, np.inf))
            own_fixed = np.nan if moved[own] else _shape_z(own, rx, ry, rz, J, radii, np.nan)
            for c in range(K):
                J[joint, 0] = candidates[t, c, 0]
                J[joint, 1] = candidates[t, c, 1]
                J[joint, 2] = candidates[t, c, 2]
                zhat = fixed
                for k in range(3):
                    if moved[k]:
                        zhat = min(zhat, _shape_z(k, rx, ry, rz, J, radii, np.inf))
                if not np.isfinite(zhat):  # no shape entered: the sample's own closest approach
                    zhat = (
                        own_fixed if not moved[own] else _shape_z(own, rx, ry, rz, J, radii, np.nan)
                    )
                r = (zhat - depth[i]) / sigma_z[i]
                w = 1.0 if r < 0.0 else weight[i]
                cost[t, c] += w * np.log1p(r * r)
    return cost
