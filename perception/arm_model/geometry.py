"""Where a camera ray enters a limb: a capsule about a segment, a sphere about a joint
(camera at the origin, rays with z = 1), and the entry depth's derivatives."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _sphere_z(rx, ry, rz, cx, cy, cz, radius, miss):
    """z where the ray (rx, ry, rz = 1) enters the sphere; ``miss`` where it does not (NaN:
    the z of its closest approach to the centre)."""
    uu = rx * rx + ry * ry + rz * rz
    uc = rx * cx + ry * cy + rz * cz
    disc = uc * uc - uu * (cx * cx + cy * cy + cz * cz - radius * radius)
    if disc < 0.0:
        return uc / uu if np.isnan(miss) else miss
    return (uc - np.sqrt(disc)) / uu


@njit(cache=True, nogil=True)
def _across_axis(rx, ry, rz, ax, ay, az, bx, by, bz):
    """The ray's direction p and the point a's position q without their components along the
    axis w = (b − a)/L: (p, q, w, L)."""
    dx, dy, dz = bx - ax, by - ay, bz - az
    length = max(np.sqrt(dx * dx + dy * dy + dz * dz), 1e-9)
    wx, wy, wz = dx / length, dy / length, dz / length
    uw = rx * wx + ry * wy + rz * wz
    aw = ax * wx + ay * wy + az * wz
    px, py, pz = rx - uw * wx, ry - uw * wy, rz - uw * wz
    qx, qy, qz = ax - aw * wx, ay - aw * wy, az - aw * wz
    return px, py, pz, qx, qy, qz, wx, wy, wz, length


@njit(cache=True, nogil=True)
def _capsule_z(rx, ry, rz, ax, ay, az, bx, by, bz, radius, miss=np.nan):
    """z where the ray (z = 1) enters the capsule a–b of ``radius``: the nearer of its side
    within the segment and its end spheres; where it misses, ``miss`` (NaN: the z of the
    ray's closest approach to the segment's line, continuous at the tangent)."""
    px, py, pz, qx, qy, qz, wx, wy, wz, length = _across_axis(rx, ry, rz, ax, ay, az, bx, by, bz)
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
    if np.isfinite(hit):
        return hit
    return side if np.isnan(miss) else miss


@njit(cache=True, nogil=True)
def _axis_closest_z(rx, ry, rz, ax, ay, az, bx, by, bz):
    """z of the ray's closest approach to the line a–b (what :func:`_capsule_z` returns for
    a ray that misses)."""
    px, py, pz, qx, qy, qz, _, _, _, _ = _across_axis(rx, ry, rz, ax, ay, az, bx, by, bz)
    return (px * qx + py * qy + pz * qz) / max(px * px + py * py + pz * pz, 1e-12)


@njit(cache=True, nogil=True)
def _cone_z(rx, ry, rz, ax, ay, az, bx, by, bz, radius_a, radius_b, miss=np.nan):
    """z where the ray (z = 1) enters the round cone of the spheres (a, ``radius_a``) and
    (b, ``radius_b``) — their convex hull, a limb that tapers —; the capsule
    (:func:`_capsule_z`) where the radii are equal. Its side is the cone tangent to both
    spheres, entered where the quadratic's first root lies between the tangent circles
    (Íñigo Quílez's ray–round-cone intersection), else the nearer end sphere; where it
    misses, ``miss`` (NaN: the ray's closest approach to the axis)."""
    if radius_a == radius_b:
        return _capsule_z(rx, ry, rz, ax, ay, az, bx, by, bz, radius_a, miss)
    norm = np.sqrt(rx * rx + ry * ry + rz * rz)
    ux, uy, uz = rx / norm, ry / norm, rz / norm
    bax, bay, baz = bx - ax, by - ay, bz - az
    rr = radius_a - radius_b
    m0 = bax * bax + bay * bay + baz * baz
    d2 = m0 - rr * rr
    hit = np.inf
    if d2 > 0.0:  # else one sphere holds the other: the hull is the larger sphere
        m1 = -(bax * ax + bay * ay + baz * az)  # (b − a)·(o − a), o = 0
        m2 = bax * ux + bay * uy + baz * uz
        m3 = -(ux * ax + uy * ay + uz * az)
        m5 = ax * ax + ay * ay + az * az
        k2 = d2 - m2 * m2
        k1 = d2 * m3 - m1 * m2 + m2 * rr * radius_a
        k0 = d2 * m5 - m1 * m1 + 2.0 * m1 * rr * radius_a - m0 * radius_a * radius_a
        h = k1 * k1 - k0 * k2
        if h >= 0.0 and k2 != 0.0:
            t = (-np.sqrt(h) - k1) / k2
            y = m1 - radius_a * rr + t * m2
            if 0.0 < y < d2:
                hit = t * uz
    if not np.isfinite(hit):
        hit = min(
            _sphere_z(rx, ry, rz, ax, ay, az, radius_a, np.inf),
            _sphere_z(rx, ry, rz, bx, by, bz, radius_b, np.inf),
        )
    if np.isfinite(hit):
        return hit
    return _axis_closest_z(rx, ry, rz, ax, ay, az, bx, by, bz) if np.isnan(miss) else miss


@njit(cache=True, nogil=True)
def _segment_distance(px, py, pz, qx, qy, qz):
    """Distance [m] from the origin to the segment p–q."""
    dx, dy, dz = qx - px, qy - py, qz - pz
    dd = dx * dx + dy * dy + dz * dz
    s = 0.0 if dd == 0.0 else min(max(-(px * dx + py * dy + pz * dz) / dd, 0.0), 1.0)
    x, y, z = px + s * dx, py + s * dy, pz + s * dz
    return np.sqrt(x * x + y * y + z * z)


@njit(cache=True, nogil=True)
def may_enter_swept(rx, ry, rz, fx, fy, fz, dx, dy, dz, near, far, radius) -> bool:
    """Whether the ray (rx, ry, rz) from the camera may enter any capsule of ``radius`` from
    the fixed joint f to a joint anywhere on the camera ray d (z = 1) between depths ``near``
    and ``far`` [m] — False only where none can be entered. Every such capsule lies within
    ``radius`` of the triangle T = (f, near·d, far·d); the ray is farther than that from T
    where m·sin θ > radius, m the distance from the camera to T, θ the angle from the ray to
    T's directions (the arc from f̂ to d̂ in their plane). A sphere about the moving joint
    is the case f = near·d. A millimetre of margin beyond the exact entry test's rounding."""
    ax, ay, az = near * dx, near * dy, near * dz
    m = min(
        np.sqrt(ax * ax + ay * ay + az * az),
        _segment_distance(fx, fy, fz, ax, ay, az),
        _segment_distance(fx, fy, fz, far * dx, far * dy, far * dz),
    )
    reach = radius + 1e-3
    if m <= reach:
        return True
    uu = np.sqrt(rx * rx + ry * ry + rz * rz)
    nx, ny, nz = fy * dz - fz * dy, fz * dx - fx * dz, fx * dy - fy * dx  # f × d
    nn = np.sqrt(nx * nx + ny * ny + nz * nz)
    ff = np.sqrt(fx * fx + fy * fy + fz * fz)
    dd = np.sqrt(dx * dx + dy * dy + dz * dz)
    inside = False
    if nn > 1e-9 * ff * dd:  # u between f and d seen from n: (f × u)·n ≥ 0, (u × d)·n ≥ 0
        fu = (fy * rz - fz * ry) * nx + (fz * rx - fx * rz) * ny + (fx * ry - fy * rx) * nz
        ud = (ry * dz - rz * dy) * nx + (rz * dx - rx * dz) * ny + (rx * dy - ry * dx) * nz
        inside = fu >= 0.0 and ud >= 0.0
    if inside:
        sine = abs(rx * nx + ry * ny + rz * nz) / (uu * nn)
    else:
        cosine = max(
            (rx * fx + ry * fy + rz * fz) / (uu * ff), (rx * dx + ry * dy + rz * dz) / (uu * dd)
        )
        if cosine <= 0.0:  # T behind the camera's side of the ray: farther than m
            return False
        sine = np.sqrt(max(1.0 - cosine * cosine, 0.0))
    return m * sine <= reach


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
def _entry_derivative(rx, ry, rz, z, cx, cy, cz, radius):
    """(e = z u − c, 1 / (u·e)) at the entry point z u of a surface at ``radius`` from c (a
    point, or its foot on an axis); 1/(u·e) is NaN where the ray grazes the surface (u·e ≈ 0:
    the derivative is unbounded)."""
    ex, ey, ez = z * rx - cx, z * ry - cy, z * rz - cz
    ue = rx * ex + ry * ey + rz * ez
    if not ue < -1e-6 * radius:  # entering: the distance to the core decreases along u
        return ex, ey, ez, np.nan
    return ex, ey, ez, 1.0 / ue


@njit(cache=True, nogil=True)
def _cone_central_differences(rx, ry, rz, p, taper, g, h):
    """∂z/∂(a, b, r) of :func:`_cone_z` with radii (r, ``taper`` r) at ``p`` (7,) into ``g``
    (7,), central differences of step ``h`` [m] (``p`` is restored); at taper 1 the
    capsule's (:func:`_cone_z` is :func:`_capsule_z` at equal radii)."""
    for k in range(7):
        p[k] += h
        up = _cone_z(rx, ry, rz, p[0], p[1], p[2], p[3], p[4], p[5], p[6], taper * p[6])
        p[k] -= 2 * h
        down = _cone_z(rx, ry, rz, p[0], p[1], p[2], p[3], p[4], p[5], p[6], taper * p[6])
        p[k] += h
        g[k] = (up - down) / (2 * h)


@njit(cache=True, nogil=True)
def _capsule_gradient(rx, ry, rz, ax, ay, az, bx, by, bz, r, g, p):
    """z of :func:`_capsule_z` and its derivative ∂z/∂(a, b, r) into ``g`` (7,) (``p`` (7,)
    scratch): analytic where the ray enters, central differences where it misses or grazes."""
    zi = _capsule_z(rx, ry, rz, ax, ay, az, bx, by, bz, r)
    g[:] = 0.0
    inv = np.nan
    if zi == _sphere_z(rx, ry, rz, ax, ay, az, r, np.inf):  # the end sphere at a
        ex, ey, ez, inv = _entry_derivative(rx, ry, rz, zi, ax, ay, az, r)
        g[0], g[1], g[2] = ex * inv, ey * inv, ez * inv
    elif zi == _sphere_z(rx, ry, rz, bx, by, bz, r, np.inf):  # the end sphere at b
        ex, ey, ez, inv = _entry_derivative(rx, ry, rz, zi, bx, by, bz, r)
        g[3], g[4], g[5] = ex * inv, ey * inv, ez * inv
    else:  # the side, or a miss (the closest approach to the axis)
        dx, dy, dz = bx - ax, by - ay, bz - az
        length = max(np.sqrt(dx * dx + dy * dy + dz * dz), 1e-9)
        wx, wy, wz = dx / length, dy / length, dz / length
        ex, ey, ez = zi * rx - ax, zi * ry - ay, zi * rz - az
        along = ex * wx + ey * wy + ez * wz
        fx, fy, fz = ax + along * wx, ay + along * wy, az + along * wz  # foot on the axis
        ex, ey, ez, inv = _entry_derivative(rx, ry, rz, zi, fx, fy, fz, r)
        if abs(ex * ex + ey * ey + ez * ez - r * r) > 1e-9 * r * r:
            inv = np.nan  # not on the side's surface: a miss
        s = along / length
        g[0], g[1], g[2] = ex * (1 - s) * inv, ey * (1 - s) * inv, ez * (1 - s) * inv
        g[3], g[4], g[5] = ex * s * inv, ey * s * inv, ez * s * inv
    if np.isnan(inv):
        p[0], p[1], p[2], p[3], p[4], p[5], p[6] = ax, ay, az, bx, by, bz, r
        _cone_central_differences(rx, ry, rz, p, 1.0, g, 1e-6)
    else:
        g[6] = r * inv
    return zi


@njit(cache=True, nogil=True)
def _cone_gradient(rx, ry, rz, ax, ay, az, bx, by, bz, r, taper, g, p):
    r"""z of :func:`_cone_z` with radii (r, ``taper`` r) at a and b, and ∂z/∂(a, b, r) into
    ``g`` (7,) (``p`` (7,) scratch); the capsule's (:func:`_capsule_gradient`) at taper 1.

    The round cone is the union of the spheres (c_λ, r_λ) = ((1 − λ) a + λ b, (1 − λ) r_a +
    λ r_b), λ ∈ [0, 1], so its surface is F = min_λ |p − c_λ| − r_λ = 0 and, by the envelope
    theorem, with λ* the touching sphere's (n·w = (r_a − r_b)/L along the axis w; clamped: a
    cap) and e = zu − c_λ*: :math:`∂z/∂a = (1 - λ^*)\,e/(u·e)`, :math:`∂z/∂b = λ^* e/(u·e)`,
    :math:`∂z/∂r = ((1 - λ^*) + λ^* τ)\,|e|/(u·e)`. Central differences where the ray
    misses or grazes it."""
    if taper == 1.0:
        return _capsule_gradient(rx, ry, rz, ax, ay, az, bx, by, bz, r, g, p)
    r_b = taper * r
    zi = _cone_z(rx, ry, rz, ax, ay, az, bx, by, bz, r, r_b)
    g[:] = 0.0
    dx, dy, dz = bx - ax, by - ay, bz - az
    length = max(np.sqrt(dx * dx + dy * dy + dz * dz), 1e-9)
    wx, wy, wz = dx / length, dy / length, dz / length
    qx, qy, qz = zi * rx - ax, zi * ry - ay, zi * rz - az
    along = qx * wx + qy * wy + qz * wz
    cx, cy, cz = qx - along * wx, qy - along * wy, qz - along * wz
    across = np.sqrt(cx * cx + cy * cy + cz * cz)
    sine = min(max((r - r_b) / length, -0.999), 0.999)
    lam = min(max((along - across * sine / np.sqrt(1.0 - sine * sine)) / length, 0.0), 1.0)
    radius = r + lam * (r_b - r)
    fx, fy, fz = ax + lam * dx, ay + lam * dy, az + lam * dz  # the touching sphere's centre
    ex, ey, ez, inv = _entry_derivative(rx, ry, rz, zi, fx, fy, fz, radius)
    if abs(ex * ex + ey * ey + ez * ez - radius * radius) > 1e-9 * radius * radius:
        inv = np.nan  # not on the surface: a miss
    if np.isnan(inv):
        p[0], p[1], p[2], p[3], p[4], p[5], p[6] = ax, ay, az, bx, by, bz, r
        _cone_central_differences(rx, ry, rz, p, taper, g, 1e-6)
        return zi
    g[0], g[1], g[2] = ex * (1 - lam) * inv, ey * (1 - lam) * inv, ez * (1 - lam) * inv
    g[3], g[4], g[5] = ex * lam * inv, ey * lam * inv, ez * lam * inv
    g[6] = ((1 - lam) + lam * taper) * radius * inv
    return zi


@njit(cache=True, nogil=True)
def entry_depth_gradient(ray, a, b, radius) -> tuple[np.ndarray, np.ndarray]:
    r"""(z, ∂z/∂(a, b, r)) (N,), (N, 7) of :func:`entry_depth`.

    Where the ray enters through the side, z solves :math:`|P(zu - a)|^2 = r^2` (P the
    projector across the axis w = (b − a)/L); with e = P(zu − a) and s the entry's fraction
    along the axis, implicit differentiation gives :math:`∂z/∂a = (1 - s)\,e/(u·e)`,
    :math:`∂z/∂b = s\,e/(u·e)`, :math:`∂z/∂r = r/(u·e)`; through an end sphere about c,
    :math:`∂z/∂c = e/(u·e)` with e = zu − c. Where the ray misses or grazes the capsule,
    central differences of the exact intersection (h = 1 µm)."""
    n = len(ray)
    z = np.empty(n)
    g = np.zeros((n, 7))
    p = np.empty(7)
    for i in range(n):
        z[i] = _capsule_gradient(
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
            g[i],
            p,
        )
    return z, g


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
def _sphere_gradient(rx, ry, rz, cx, cy, cz, r, g):
    """z of the sphere's entry (the closest approach where the ray misses) and ∂z/∂(c, r)
    into ``g`` (4,)."""
    zi = _sphere_z(rx, ry, rz, cx, cy, cz, r, np.nan)
    ex, ey, ez, inv = _entry_derivative(rx, ry, rz, zi, cx, cy, cz, r)
    if np.isnan(inv):  # a miss (or a grazing ray): the closest approach
        uu = rx * rx + ry * ry + rz * rz
        g[0], g[1], g[2], g[3] = rx / uu, ry / uu, rz / uu, 0.0
    else:
        g[0], g[1], g[2], g[3] = ex * inv, ey * inv, ez * inv, r * inv
    return zi


@njit(cache=True, nogil=True)
def sphere_entry_gradient(ray, centre, radius) -> tuple[np.ndarray, np.ndarray]:
    r"""(z, ∂z/∂(centre, r)) (N,), (N, 4) of :func:`sphere_entry_depth`: with e = zu − c,
    :math:`∂z/∂c = e/(u·e)`, :math:`∂z/∂r = r/(u·e)` (implicit differentiation of
    :math:`|zu - c|^2 = r^2`); where the ray misses, z = u·c / u·u: ∂z/∂c = u / u·u, ∂z/∂r = 0."""
    n = len(ray)
    z = np.empty(n)
    g = np.zeros((n, 4))
    for i in range(n):
        z[i] = _sphere_gradient(
            ray[i, 0],
            ray[i, 1],
            ray[i, 2],
            centre[i, 0],
            centre[i, 1],
            centre[i, 2],
            radius[i],
            g[i],
        )
    return z, g
