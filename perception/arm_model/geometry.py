"""Where a camera ray enters a limb: a capsule about a segment, a sphere about a joint
(camera at the origin, rays with z = 1), and the entry depth's derivatives."""

from __future__ import annotations

import numpy as np
from numba import njit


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
