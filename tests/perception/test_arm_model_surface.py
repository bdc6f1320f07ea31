"""The arm's surface as the union of its shapes (``perception.arm_model.surface``): against
the renderer's own z-buffer of the three shapes, its derivative against central differences,
and the ray search's cost against the residuals' cost computed sample by sample."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from perception.arm_model.geometry import may_enter_swept
from perception.arm_model.solver import depth_cost
from perception.arm_model.surface import (
    ray_search_cost,
    shape_radii,
    surface_depth,
    surface_gradient,
)
from perception.synthetic_recording import _capsule_depth


def none(ray: np.ndarray) -> np.ndarray:
    """No occluder on any of the rays."""
    return np.full(len(ray), np.inf)


def drawn_arm(rng: np.random.Generator):
    """An arm 1.5–3.5 m away in any pose (the forearm folded in front of or behind the upper
    arm at times), limb radii 3–6 cm, the deltoid 0–9 cm; in half the arms the limbs taper
    (to 50–110 % of their radius at the distal joint), in the others capsules."""
    S = np.array([rng.uniform(-0.4, 0.4), rng.uniform(-0.3, 0.3), rng.uniform(1.5, 3.5)])
    E = S + rng.normal(size=3) / np.sqrt(3) * rng.uniform(0.25, 0.35)
    W = E + rng.normal(size=3) / np.sqrt(3) * rng.uniform(0.2, 0.3)
    r_u = rng.uniform(0.03, 0.06)
    taper = rng.uniform(0.5, 1.1, 2) if rng.uniform() < 0.5 else (1.0, 1.0)
    radii = shape_radii([r_u, r_u * rng.uniform(0.7, 0.95), rng.uniform(0.0, 0.09)], taper)
    return np.stack([S, E, W]), radii


def rays_at(joints, radii, rng, n: int):
    """Rays toward the arm's segments and shoulder (most hit, some miss), each labelled with
    the segment it was drawn on (0 upper arm, 1 forearm, 2 shoulder)."""
    part = rng.integers(0, 3, n)
    s = rng.uniform(0, 1, (n, 1))
    a = joints[np.minimum(part, 1)]
    b = np.where(part[:, None] == 2, joints[0], joints[np.minimum(part, 1) + 1])
    points = a + s * (b - a) + rng.normal(scale=1.2 * radii.max(), size=(n, 3))
    return points / points[:, 2:3], part


def zbuffer(ray, joints, radii) -> np.ndarray:
    """The renderer's depth (N, 3) of each of the three shapes along each ray (inf: missed)."""
    S, E, W = joints
    z = [
        _capsule_depth(ray[:, None], a, b, r)[:, 0] if np.min(r) > 0 else np.full(len(ray), np.nan)
        for a, b, r in (
            (S, E, tuple(radii[[0, 3]])),
            (E, W, tuple(radii[[1, 4]])),
            (S, S, radii[2]),
        )
    ]
    return np.where(np.isnan(np.stack(z, 1)), np.inf, np.stack(z, 1))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_each_ray_sees_the_nearest_of_the_arms_shapes(seed):
    """Where the ray meets the arm, its depth and shape are the renderer's z-buffer of the
    three shapes, whatever segment the sample was taken on."""
    rng = np.random.default_rng(seed)
    joints, radii = drawn_arm(rng)
    ray, part = rays_at(joints, radii, rng, 500)
    z, shape = surface_depth(
        ray, part, np.zeros(len(ray), np.int64), joints[None], radii, none(ray)
    )
    shapes = zbuffer(ray, joints, radii)
    truth, nearest, second = shapes.min(1), shapes.argmin(1), np.sort(shapes, 1)[:, 1]
    hit = np.isfinite(truth)
    np.testing.assert_allclose(z[hit], truth[hit], rtol=1e-9)
    # a ray through where two shapes' surfaces cross may name either
    tie = np.abs(second - np.where(hit, truth, 0.0)) < 1e-9
    assert np.all((shape == nearest)[hit & ~tie])


def test_a_ray_that_misses_the_arm_is_pulled_onto_its_own_segment():
    """A ray past every shape reads its own segment's closest approach: continuous at the
    tangent, whatever the other shapes are."""
    joints = np.array([[0.0, 0.0, 2.0], [0.3, 0.0, 2.0], [0.55, 0.0, 2.0]])
    radii = shape_radii([0.05, 0.04, 0.07], (1.0, 1.0))
    ray = np.array([[0.075, 0.2 / 2.0, 1.0], [0.2, 0.2 / 2.0, 1.0]])  # above each segment
    z, shape = surface_depth(
        ray, np.array([0, 1]), np.zeros(2, np.int64), joints[None], radii, none(ray)
    )
    # the ray (x, 0.1, 1)z nearest the axis (y = 0, z = 2): min (0.1 z)² + (z − 2)²
    np.testing.assert_allclose(z, [2.0 / 1.01, 2.0 / 1.01], rtol=1e-9)
    np.testing.assert_array_equal(shape, [0, 1])


def test_a_forearm_folded_behind_the_upper_arm_is_hidden_by_it():
    """The forearm folded straight back behind the upper arm: a forearm sample's ray meets the
    upper arm first (z − r_u), and the deltoid over the shoulder hides the upper arm's end."""
    S, E = np.array([0.0, 0.0, 2.0]), np.array([0.3, 0.0, 2.0])
    W = np.array([0.1, 0.0, 2.2])  # behind the upper arm
    joints, radii = np.stack([S, E, W]), shape_radii([0.05, 0.04, 0.07], (1.0, 1.0))
    ray = np.array([[0.15 / 2.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    z, shape = surface_depth(
        ray, np.array([1, 0]), np.zeros(2, np.int64), joints[None], radii, none(ray)
    )
    np.testing.assert_allclose(z, [2.0 - 0.05, 2.0 - 0.07], rtol=1e-9)
    np.testing.assert_array_equal(shape, [0, 2])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_the_surfaces_derivative_is_its_depths(seed):
    """∂ẑ/∂θ of the seen shape (its joints and radius, a tapered limb's distal radius moving in
    proportion) against central differences of
    :func:`surface_depth`, where a step of the difference does not change which shape is
    seen: equal to 1e-4 relative (the differences' own error near a grazing ray, where the
    derivative is unbounded) on 99 % of the rays."""
    rng = np.random.default_rng(seed)
    joints, radii = drawn_arm(rng)
    radii[2] = max(radii[2], 1e-3)
    ray, part = rays_at(joints, radii, rng, 300)
    frame = np.zeros(len(ray), np.int64)
    z, shape, g = surface_gradient(ray, part, frame, joints[None], radii, none(ray))
    np.testing.assert_array_equal(
        z, surface_depth(ray, part, frame, joints[None], radii, none(ray))[0]
    )
    h = 1e-6
    close, used = np.zeros(len(ray), bool), np.zeros(len(ray), bool)
    for i in range(len(ray)):
        k = shape[i]
        if k == 2:
            slots = [(("j", 0, c), c) for c in range(3)] + [(("r", 2), 6)]
        else:
            slots = [(("j", k, c), c) for c in range(3)]
            slots += [(("j", k + 1, c), 3 + c) for c in range(3)] + [(("r", k), 6)]
        numeric, same = np.zeros(7), True
        for what, slot in slots:
            values = []
            for sign in (1, -1):
                J, R = joints.copy(), radii.copy()
                if what[0] == "j":
                    J[what[1], what[2]] += sign * h
                elif what[1] == 2:
                    R[2] += sign * h
                else:  # the limb's radius r: its distal τ r moves with it
                    R[what[1]] += sign * h
                    R[3 + what[1]] += sign * h * radii[3 + what[1]] / radii[what[1]]
                zz, ss = surface_depth(
                    ray[i : i + 1], part[i : i + 1], frame[:1], J[None], R, none(ray[:1])
                )
                same &= ss[0] == k
                values.append(zz[0])
            numeric[slot] = (values[0] - values[1]) / (2 * h)
        if not same:
            continue
        used[i] = True
        close[i] = np.all(np.abs(g[i] - numeric) <= 1e-4 * (1 + np.abs(numeric).max()))
    assert used.sum() > 200
    assert close[used].mean() > 0.99, close[used].mean()


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_the_ray_searchs_cost_is_the_residuals_cost_at_each_candidate(seed):
    """Each frame's cost of a joint moved to each candidate on its camera ray is Σ
    depth_cost of the samples' residuals with the arm so moved, computed by
    :func:`surface_depth` one candidate at a time — up to a constant of each frame (the
    samples no candidate changes are left out), and with the samples that some candidate
    changes counted in full (their differences between candidates exact)."""
    rng = np.random.default_rng(seed)
    T, K, n = 3, 9, 200
    arms = [drawn_arm(rng) for _ in range(T)]
    joints = np.stack([a[0] for a in arms])
    radii = arms[0][1]
    frame = rng.integers(0, T, n)
    ray = np.empty((n, 3))
    part = np.empty(n, np.int64)
    for t in range(T):
        sel = frame == t
        ray[sel], part[sel] = rays_at(joints[t], radii, rng, int(sel.sum()))
    depth = rng.uniform(1.4, 3.6, n)
    sigma = rng.uniform(0.005, 0.03, n)
    weight = rng.uniform(0.0, 1.0, n)
    joint = int(rng.integers(0, 3))
    # the search's candidates: along the joint's camera ray, from 10 cm before to 40 cm behind
    z = joints[:, joint, 2:3] + np.linspace(-0.10, 0.40, K)[None]
    cand = z[..., None] * (joints[:, joint] / joints[:, joint, 2:3])[:, None]
    # a surface the arm does not move (the torso) in front of the arm on some rays
    occluder = np.where(rng.uniform(size=n) < 0.3, rng.uniform(1.0, 3.0, n), np.inf)
    cost = ray_search_cost(
        ray, part, frame, depth, sigma, weight, joints, joint, cand, radii, occluder
    )
    expected = np.zeros((T, K))
    for k in range(K):
        J = joints.copy()
        J[:, joint] = cand[:, k]
        z, _ = surface_depth(ray, part, frame, J, radii, occluder)
        np.add.at(expected[:, k], frame, depth_cost((z - depth) / sigma, weight))
    scale = np.abs(expected).max()
    np.testing.assert_allclose(
        cost - cost[:, :1], expected - expected[:, :1], rtol=1e-9, atol=1e-12 * scale
    )


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_a_ray_said_to_miss_a_swept_capsule_misses_every_capsule_of_the_sweep(seed):
    """:func:`may_enter_swept` says False only where no capsule from the fixed joint to the
    moving one, anywhere on its camera ray between the two depths, is entered (checked on
    400 capsules of the sweep by the renderer's own entry test); and it does say False for rays well
    away from the sweep (the search's saving)."""
    rng = np.random.default_rng(seed)
    joints, radii = drawn_arm(rng)
    fixed, moving, r = joints[1], joints[2], radii[1]
    if rng.uniform() < 0.3:  # the shoulder's sphere: a sweep from its own near point
        fixed, moving, r = None, joints[0], max(radii[2], 0.01)
    d = moving / moving[2]
    near, far = max(moving[2] - 0.10, 0.1), moving[2] + 0.40
    f = near * d if fixed is None else fixed
    ray, _ = rays_at(joints, radii, rng, 300)
    ray = np.concatenate([ray, ray * (1 + rng.normal(scale=0.2, size=(300, 1)))])  # some far
    ray[:, 2] = 1.0
    entered = np.zeros(len(ray), bool)
    for depth in np.linspace(near, far, 400):  # the renderer's capsule (NaN: missed)
        b = depth * d
        entered |= np.isfinite(_capsule_depth(ray[:, None], b if fixed is None else f, b, r)[:, 0])
    said = np.array([may_enter_swept(*u, *f, *d, near, far, r) for u in ray])
    assert not (entered & ~said).any()
    assert (~said).any() or entered.all()


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_an_occluder_in_front_of_the_arm_is_seen_and_moves_nothing(seed):
    """Where a surface the arm's parameters do not move (the torso) is nearer than every
    shape of the arm the ray enters — or the ray enters none — the ray sees it: ẑ is its
    depth and ∂ẑ/∂θ is 0; behind the arm it changes nothing."""
    rng = np.random.default_rng(seed)
    joints, radii = drawn_arm(rng)
    ray, part = rays_at(joints, radii, rng, 200)
    frame = np.zeros(len(ray), np.int64)
    bare, _, g_bare = surface_gradient(ray, part, frame, joints[None], radii, none(ray))
    entered = zbuffer(ray, joints, radii).min(axis=1)  # the renderer's: inf where all missed
    occluder = bare + rng.uniform(-0.5, 0.5, len(ray))
    z, shape, g = surface_gradient(ray, part, frame, joints[None], radii, occluder)
    front = occluder < entered
    assert front.any() and (~front).any()
    np.testing.assert_array_equal(z[front], occluder[front])
    np.testing.assert_array_equal(g[front], 0.0)
    np.testing.assert_array_equal(z[~front], bare[~front])
    np.testing.assert_array_equal(g[~front], g_bare[~front])
    depth, shape = surface_depth(ray, part, frame, joints[None], radii, occluder)
    np.testing.assert_array_equal(depth, z)
    assert (shape[front] == -1).all() and (shape[~front] >= 0).all()
