"""The fit's start, found along the keypoints' rays: each joint, in every frame, at the depth
of the smoothest path through the frames that the arm's surfaces, bones and plane explain
best — a start the nearest local minimum cannot trap."""

from __future__ import annotations

import numpy as np
from numba import njit

from perception.arm_model.problem import ArmProblem
from perception.arm_model.surface import ray_search_cost

#: Depths tried along a joint's ray by :func:`search_along_rays`, relative to its first lift [m]:
#: an occluder only brings a reading forward, so the search reaches further behind it.
#: (Coarse to fine — every 2nd or 4th, then ±2–3 cm at 1 cm about the path found — gave the
#: drawn recordings within 0.03 cm and a fit 0.6 s faster per 60 s subject, but a real Kinect
#: push's wrist 6.2 → 6.5 cm, 1.2 cm past the naive lift's.)
RAY_SEARCH = np.arange(-0.10, 0.40001, 0.01)


def search_along_rays(
    problem: ArmProblem,
    J0: np.ndarray,
    c: np.ndarray,
    passes: int = 2,
    joints: tuple[int, ...] = (0, 1, 2),
    follow: bool = False,
) -> np.ndarray:
    """A start for the fit that the nearest local minimum cannot trap: each joint in turn is
    put, in every frame, at a depth along its keypoint's ray (:data:`RAY_SEARCH` around its
    first lift) — the path through the frames (:func:`smoothest_path`) that minimises each
    frame's own robust cost (the depth samples, the bone lengths to its neighbours, the
    wrist's plane if any; the other joints held) plus its moves between frames. An elbow read
    on the torso in front of it, a wrist read on its own forearm, start where the arm's
    surfaces and bones agree instead of on the occluder, and a joint whose two roots cost
    about the same does not flip between them. With ``follow`` (a start from an earlier
    fit), a frame without the keypoint moves as its neighbours on the ray did: left where
    the earlier fit had it — on its other root, 40 cm off, a wrist behind its own back —
    the next fit's smoothness dragged its neighbours back there (wrist 16 cm median). (For
    the first fit's start, the lifts interpolated between the frames with a keypoint, it
    took MediaPipe's shaded side view's wrists 4.7 → 5.6 cm.)"""
    rays = problem.keypoint_rays  # (T, 3, 3)
    seen = np.isfinite(rays).all(-1)
    J = J0.copy()
    for _ in range(passes):
        for j in joints:
            ray = np.nan_to_num(rays[:, j])
            on = seen[:, j]
            if not on.any():
                continue
            z = J[:, j, 2][:, None] + RAY_SEARCH[None]
            moved = _best_on_ray(problem, J, c, j, ray, z)[on] - J[on, j]
            J[on, j] += moved
            if follow:  # a frame without the keypoint moves as its neighbours did
                for k in range(3):
                    J[~on, j, k] += np.interp(np.flatnonzero(~on), np.flatnonzero(on), moved[:, k])
    return J


def _best_on_ray(
    problem: ArmProblem, J: np.ndarray, c: np.ndarray, j: int, ray: np.ndarray, z: np.ndarray
) -> np.ndarray:
    """Joint ``j``'s smoothest path (T, 3) over the candidates at depths ``z`` (T, K) [m] along
    its ``ray`` (T, 3) (z = 1), the rest of the arm ``J`` and the constants ``c`` held."""
    s, T = problem.s, problem.T
    cand = np.maximum(z, 0.1)[..., None] * ray[:, None, :]  # (T, K, 3)
    radii = problem.radii(c)
    cost = ray_search_cost(
        s.ray,
        s.part,
        s.frame,
        s.depth,
        problem.sigma_z,
        s.weight,
        J,
        j,
        cand,
        radii,
        problem.occluder,
    )
    for a, b, li in ((0, 1, 0), (1, 2, 1)):  # the bones: joints a, b, length
        if j in (a, b):
            other = J[:, b if j == a else a]  # (T, 3)
            cost += (
                (np.linalg.norm(cand - other[:, None], axis=-1) - c[li])
                / problem.settings.bone_sigma
            ) ** 2
    if j == 2 and problem.plane is not None:
        normal, offset = problem.plane
        cost += ((cand @ normal - offset) / problem.settings.plane_sigma) ** 2
    path = smoothest_path(cost, cand, problem.settings.search_speed_sigma * problem.dt)
    return cand[np.arange(T), path]


@njit(cache=True, nogil=True)
def smoothest_path(cost: np.ndarray, candidates: np.ndarray, step_sigma: float) -> np.ndarray:
    """The candidate of every frame (T,) that minimises Σ_t cost[t, k_t] + Σ_t (|p_{t+1} −
    p_t| / σ)², p_t = ``candidates``[t, k_t] (T, K, 3) [m], σ = ``step_sigma`` [m] the
    expected move between frames — by dynamic programming (Viterbi) over the K candidates: a
    frame's own best depth that would make the joint jump and jump back is not taken."""
    T, K = cost.shape
    back = np.zeros((T, K), dtype=np.int64)
    total = cost[0].copy()
    inverse = 1.0 / step_sigma**2
    for t in range(1, T):
        new = np.empty(K)
        for b in range(K):
            best, arg = np.inf, 0
            bx, by, bz = candidates[t, b, 0], candidates[t, b, 1], candidates[t, b, 2]
            for a in range(K):
                dx = candidates[t - 1, a, 0] - bx
                dy = candidates[t - 1, a, 1] - by
                dz = candidates[t - 1, a, 2] - bz
                c = total[a] + (dx * dx + dy * dy + dz * dz) * inverse
                if c < best:
                    best, arg = c, a
            back[t, b] = arg
            new[b] = best + cost[t, b]
        total = new
    path = np.empty(T, dtype=np.int64)
    path[-1] = int(np.argmin(total))
    for t in range(T - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    return path
