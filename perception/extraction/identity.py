"""Who is who: subjects A and B followed from frame to frame by continuity, and by the pose
backend's own identities where it has them."""

from __future__ import annotations

import itertools

import numpy as np

from perception.extraction.settings import SubjectSeed


class JointFilter:
    """A constant-velocity Kalman filter of one keypoint's image position (u and v independent,
    one frame per step): state (position [px], velocity [px/frame]) per axis, white-acceleration
    process noise of ``accel`` [px/frame²], measurement noise ``noise`` [px]. A joint not seen
    is predicted only, so its uncertainty grows while it coasts. The default 2 px/frame² is
    ≈ 2× a sawing wrist's peak acceleration (±0.15 m at 0.5 Hz: 1.5 m/s², ≈ 0.9 px/frame² at
    2.4 m and 20 Hz), 3 px ≈ the keypoint noise of a pose detector."""

    def __init__(self, accel: float = 2.0, noise: float = 3.0):
        self.x = np.full((2, 2), np.nan)  # rows u, v; columns position, velocity
        self.P = np.diag([noise**2, 100.0**2])  # velocity unknown until the second sighting
        g = np.array([0.5, 1.0])
        self.Q = accel**2 * np.outer(g, g)
        self.R = noise**2
        self.F = np.array([[1.0, 1.0], [0.0, 1.0]])

    @property
    def known(self) -> bool:
        return bool(np.isfinite(self.x[0, 0]))

    @property
    def predicted(self) -> np.ndarray:
        """Where the joint is expected in the next frame [px] (2,) (NaN: never seen)."""
        return self.x @ self.F[0]

    def step(self, z: np.ndarray | None) -> None:
        """Advance one frame, with the detected position ``z`` [px] (2,) or None (not seen)."""
        if not self.known:
            if z is not None:
                self.x[:, 0], self.x[:, 1] = z, 0.0
            return
        self.x = self.x @ self.F.T
        self.P = self.F @ self.P @ self.F.T + self.Q
        if z is None:
            return
        gain = self.P[:, 0] / (self.P[0, 0] + self.R)
        self.x += np.outer(z - self.x[:, 0], gain)
        self.P = self.P - np.outer(gain, self.P[0])


class IdentityTracker:
    """Keeps A/B identities by continuity, joint by joint.

    Each subject has a :class:`JointFilter` per keypoint (shoulder, elbow, wrist): a
    constant-velocity Kalman filter of its image position, which carries identities through a
    crossing and predicts a keypoint not seen (coasting, its uncertainty growing). A detection's
    distance to a subject is the mean, over the keypoints present in both, of the distance
    between the detected keypoint and that keypoint's prediction — so one missing elbow or wrist
    does not move the comparison to another point of the body (with no keypoint in common, the
    centres are compared); detections further than ``max_jump`` [px] are not that subject (the
    gate). The seed (``seed_pixel``, the shoulder in the first frame) is compared with the
    shoulder. The assignment minimises the summed distance over all subjects jointly.

    Where the backend gives its people ids (``"id"``: OpenPose JSON's ``person_id``, e.g. from
    ``stiffcast track``, or the MediaPipe tracker's), a subject keeps the id it was last given:
    while a person of that id is in the frame, that person is the subject's (at no cost, past
    the gate too — after a gap the prediction may have drifted) and no other subject's; the
    other subjects, and every subject whose id is not in the frame (the backend lost the
    person and gave them a new id), are assigned by continuity."""

    def __init__(self, seeds: dict[str, SubjectSeed], max_jump: float):
        self.seeds = seeds
        self.filters = {n: [JointFilter() for _ in range(3)] for n in seeds}
        self.seeded = {n: np.array(seed.seed_pixel, dtype=float) for n, seed in seeds.items()}
        self.max_jump = max_jump
        self.ids: dict[str, int] = {}  # the backend's id each subject was last given

    def _predicted(self, name: str) -> np.ndarray:
        """(3, 2) predicted keypoints [px]; before the first sighting, the seed as the shoulder."""
        predicted = np.array([f.predicted for f in self.filters[name]])
        if not np.isfinite(predicted[:, 0]).any():
            predicted[0] = self.seeded[name]
        return predicted

    @property
    def last(self) -> dict[str, np.ndarray]:
        """Where each subject is expected [px] (2,): the mean of its keypoints' predictions."""
        out = {}
        for n in self.seeds:
            predicted = self._predicted(n)
            out[n] = predicted[np.isfinite(predicted[:, 0])].mean(axis=0)
        return out

    def _distance(self, name: str, arm: np.ndarray) -> float:
        predicted = self._predicted(name)
        detected, known = np.isfinite(arm[:, 0]), np.isfinite(predicted[:, 0])
        both = detected & known
        if both.any():
            return float(np.mean(np.linalg.norm(arm[both, :2] - predicted[both], axis=1)))
        if detected.any() and known.any():  # no keypoint in common: the centres
            return float(
                np.linalg.norm(arm[detected, :2].mean(axis=0) - predicted[known].mean(axis=0))
            )
        return np.inf

    def assign(self, people: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray | None]:
        names = list(self.seeds)
        distance = [[self._distance(n, p[self.seeds[n].side]) for n in names] for p in people]
        ids = [p.get("id") for p in people]
        for k, n in enumerate(names):
            if n in self.ids and self.ids[n] in ids:
                own = ids.index(self.ids[n])
                for j in range(len(people)):
                    distance[j][k] = 0.0 if j == own else np.inf
                for m in range(len(names)):
                    if m != k:
                        distance[own][m] = np.inf
        best, best_cost = {}, np.inf
        for perm in _assignments(len(names), len(people)):
            cost, chosen = 0.0, {}
            for k, (n, j) in enumerate(zip(names, perm, strict=True)):
                d = self.max_jump if j is None else distance[j][k]
                if d > self.max_jump:
                    cost += self.max_jump
                    continue
                cost += d
                if j is not None:
                    chosen[n] = j
            if cost < best_cost:
                best, best_cost = chosen, cost
        out: dict[str, np.ndarray | None] = {}
        for n in names:
            j = best.get(n)
            out[n] = None if j is None else people[j][self.seeds[n].side]
            if j is not None and ids[j] is not None:
                self.ids[n] = ids[j]
            for k, joint in enumerate(self.filters[n]):
                seen = out[n] is not None and np.isfinite(out[n][k, 0])
                joint.step(out[n][k, :2].astype(float) if seen else None)
        return out


def _assignments(n_subjects: int, n_people: int):
    """Every injective map subject → person index or None."""

    slots = [*range(n_people), *([None] * n_subjects)]
    seen = set()
    for perm in itertools.permutations(slots, n_subjects):
        if perm not in seen:
            seen.add(perm)
            yield perm
