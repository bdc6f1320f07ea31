"""People followed through a video with identities that last: detection, following, and
assignment by motion and appearance.

Each frame:

1. every tracked person's keypoints are *predicted* forward at their velocity;
2. the :class:`PersonFinder` looks for each of them in a window about the prediction
   (:meth:`PersonFinder.find_in`; all of them side by side where the finder can,
   :func:`find_each`), and, every ``redetect_every`` frames (every frame of the
   first ``redetect_every``: nobody is known yet, and a detector's slip on the first frame
   would hide a person until the next search), at once when someone
   seen in the previous frame is missed (a detector's slip), and every
   :data:`MISSING_SEARCH_EVERY` while a person is missing or was lost less than
   :data:`RECENTLY_LOST` ago, for newcomers in the whole image, the people found painted out
   (:meth:`PersonFinder.find_all`); candidates that are the same person seen twice
   (``same_person``) are merged;
3. candidates are *assigned* to the people tracked by the optimal assignment
   (:func:`scipy.optimize.linear_sum_assignment`) of the cost ``d / s + w_a · a`` — ``d`` the
   mean distance [px] of the keypoints to the prediction, ``s`` the person's size in the image
   (:func:`body_scale`), ``a`` the Bhattacharyya distance of the torsos' colour
   (:mod:`perception.tracking.appearance`; ``unknown_appearance`` where a torso is unknown or
   overlaps someone else's) — with pairs beyond the motion gate (``d / s > gate``) excluded;
4. a person left without a candidate whose window holds someone assigned to another (two
   overlap, a detector sees the more prominent) is looked for again with that one's
   silhouette painted out (:func:`~perception.tracking.body.paint_person`), and what that
   finds may go to this person only; someone lost less than :data:`RECENTLY_LOST` ago behind
   a person found now is looked for where they were lost, in the same way;
5. a search's candidate left over and not within ``duplicate`` of someone assigned is a
   person seen before if its torso matches one who was lost within ``reid_time``
   (``a < reid_threshold``; optimal assignment again), else a new person with a new id; a track
   younger than :data:`YOUNG_FRAMES` whose mean torso comes to match someone lost before it
   began takes that person's id (:attr:`PeopleTracker.aliases`, :meth:`PeopleTracker.identity`);
6. a person not found for ``coast_time`` is lost; their window is given up, their appearance is
   kept for step 5. With ``max_followed``, only that many are followed (those seen in the most
   frames); the others are lost as well.

A person's appearance is the mean of their torso descriptors (a running mean after the first
ten), taken only while their box overlaps nobody else's (a crossing must not mix the two).
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import cv2
import numpy as np
import pydantic
from scipy.optimize import linear_sum_assignment

from perception.tracking.appearance import appearance_distance, torso_descriptor
from perception.tracking.body import body_scale, bounding_box, keypoint_distance, near_any, seen

#: Cost given to an excluded pair (above any admissible one).
EXCLUDED = 1e6
#: [frames] while someone tracked is missing or was lost less than :data:`RECENTLY_LOST` ago,
#: the whole image is searched this often.
MISSING_SEARCH_EVERY = 3
RECENTLY_LOST = 2.0  # [s]
#: Two people's boxes overlapping by more than this (of the smaller) make neither torso a
#: look to compare or keep.
CROWDED = 0.2
#: [frames] a track this young is still compared with the people lost before it began.
YOUNG_FRAMES = 30


class PersonFinder(Protocol):
    """Where the tracker's people come from: each a (25, 3) BODY_25 array
    (:mod:`perception.tracking.body`) in the image's pixels."""

    def find_all(self, image: np.ndarray, hidden: list[np.ndarray]) -> list[np.ndarray]:
        """Every person of the RGB ``image`` but the people ``hidden`` (found already; hide
        them with :func:`~perception.tracking.body.paint_person`)."""

    def find_in(
        self, image: np.ndarray, key: int, box: np.ndarray, hidden: list[np.ndarray]
    ) -> np.ndarray | None:
        """The person about ``box`` (u0, v0, u1, v1), continuing what was found for ``key``
        before, with the people ``hidden`` painted out."""

    def forget(self, key: int) -> None:
        """``key`` is no longer followed (release what :meth:`find_in` kept for it)."""


def find_each(
    finder: PersonFinder, image: np.ndarray, requests: list[tuple[int, np.ndarray, list]]
) -> list[np.ndarray | None]:
    """:meth:`PersonFinder.find_in` for each (key, box, hidden) of ``requests``: by the
    finder's own ``find_each`` where it has one (side by side), else one after the other."""
    own = getattr(finder, "find_each", None)
    if own is not None:
        return own(image, requests)
    return [finder.find_in(image, *request) for request in requests]


class TrackerSettings(pydantic.BaseModel):
    """How people are followed (module docstring); times in seconds of the video."""

    model_config = pydantic.ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    redetect_every: int = pydantic.Field(5, ge=1)  # [frames] look for newcomers this often
    coast_time: float = pydantic.Field(0.5, gt=0.0)  # [s] missing this long: lost
    reid_time: float = pydantic.Field(30.0, ge=0.0)  # [s] a lost person can come back this long
    gate: float = pydantic.Field(0.5, gt=0.0)  # motion gate, keypoint distance / person size
    appearance_weight: float = pydantic.Field(1.0, ge=0.0)
    # the appearance cost of a pair where either torso is unknown: about what the same person
    # scores under changing light, so an unknown look neither wins nor loses against a known one
    unknown_appearance: float = pydantic.Field(0.2, ge=0.0, le=1.0)
    reid_threshold: float = pydantic.Field(0.35, gt=0.0, le=1.0)  # Bhattacharyya distance
    same_person: float = pydantic.Field(0.06, gt=0.0)  # candidates closer than this: merged
    duplicate: float = pydantic.Field(0.15, gt=0.0)  # a newcomer this close to someone: them
    window_margin: float = pydantic.Field(0.2, ge=0.0)  # window about a person, × their size
    min_keypoints: int = pydantic.Field(4, ge=1, le=25)  # fewer present: not a person
    appearance_rate: float = pydantic.Field(0.1, gt=0.0, le=1.0)  # running-mean weight
    max_followed: int | None = pydantic.Field(None, ge=1)  # follow only the most persistent


@dataclasses.dataclass
class Track:
    """One person followed: where last seen and how they look."""

    id: int
    body: np.ndarray  # (25, 3) last seen keypoints
    t_seen: float  # [s] when last seen
    velocity: np.ndarray  # (2,) [px/s] the keypoints' mean velocity (a running mean)
    appearance: np.ndarray | None
    frames_seen: int = 0
    lost: bool = False
    t_first: float = 0.0  # [s] when first seen
    looks: int = 0  # torso descriptors averaged into ``appearance``

    def predicted(self, t: float) -> np.ndarray:
        body = self.body.copy()
        body[:, :2] += self.velocity * (t - self.t_seen)
        return body


def _overlap(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection of two boxes over the smaller one's area."""
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    if w <= 0 or h <= 0:
        return 0.0
    smaller = min((a[2] - a[0]) * (a[3] - a[1]), (b[2] - b[0]) * (b[3] - b[1]))
    return float(w * h / max(smaller, 1.0))


class PeopleTracker:
    """Follows everyone through a video (module docstring); :meth:`step` once per frame."""

    def __init__(self, finder: PersonFinder, settings: TrackerSettings | None = None):
        self.finder = finder
        self.settings = settings or TrackerSettings()
        self.tracks: list[Track] = []
        self._next_id = 0
        self._frame = 0
        self._last_search = -1
        self._t_last = -np.inf  # [s] the previous frame
        #: a track found to be someone seen before, after it started: its id → the old id
        self.aliases: dict[int, int] = {}

    @property
    def active(self) -> list[Track]:
        return [k for k in self.tracks if not k.lost]

    def window(self, body: np.ndarray) -> np.ndarray:
        """The window (u0, v0, u1, v1) [px] a person is looked for in."""
        box = bounding_box(body)
        pad = self.settings.window_margin * body_scale(body)
        return box + np.array([-pad, -pad, pad, pad])

    def step(self, t: float, image: np.ndarray) -> dict[int, np.ndarray]:
        """The people of the RGB ``image`` at time ``t`` [s]: id → (25, 3) keypoints."""
        active = self.active
        predicted = [k.predicted(t) for k in active]
        windows = [self.window(body) for body in predicted]
        followed, just_missed = self._follow(image, active, windows)
        searched = self._search(t, image, followed, len(active), just_missed)
        candidates = self._merged(followed + searched)
        # only a whole-image search may bring someone new: a window's find that fits no one
        # is another person's limb or a drift of the window
        may_be_new = [any(c is n for n in searched) for c in candidates]
        looks = self._looks(image, candidates)
        only_for: list[int | None] = [None] * len(candidates)
        assigned = self._assign(active, predicted, candidates, looks, only_for)
        if self._second_look(image, active, windows, candidates, looks, only_for, assigned):
            may_be_new += [False] * (len(candidates) - len(may_be_new))
            assigned = self._assign(active, predicted, candidates, looks, only_for)
        self._look_where_lost(t, image, candidates, looks, may_be_new, assigned)
        # a search's find close to someone assigned is them seen again (a detector that finds
        # a person through the paint over them), not a newcomer
        taken = [candidates[j] for j in assigned.values()]
        for j in range(len(candidates)):
            if near_any(candidates[j], taken, self.settings.duplicate):
                may_be_new[j] = False
        left = [j for j in range(len(candidates)) if j not in assigned.values() and may_be_new[j]]
        assigned.update(self._reidentified(t, left, candidates, looks))
        for j in range(len(candidates)):
            if j not in assigned.values() and may_be_new[j]:
                track = Track(self._next_id, candidates[j], t, np.zeros(2), looks[j], t_first=t)
                self._next_id += 1
                self.tracks.append(track)
                assigned[track.id] = j
        by_id = {k.id: k for k in self.tracks}
        for tid, j in assigned.items():
            self._update(by_id[tid], t, candidates[j], looks[j])
        self._retire(t, active, assigned)
        return {tid: candidates[j] for tid, j in sorted(assigned.items())}

    def _follow(
        self, image: np.ndarray, active: list[Track], windows: list
    ) -> tuple[list[np.ndarray], bool]:
        """Each active track's find in its predicted window; whether one seen last frame was
        missed now (most likely the detector's slip: worth a whole-image search)."""
        followed, just_missed = [], False
        requests = [(track.id, window, []) for track, window in zip(active, windows, strict=True)]
        finds = find_each(self.finder, image, requests)
        for track, found in zip(active, finds, strict=True):
            if found is not None and seen(found).sum() >= self.settings.min_keypoints:
                followed.append(found)
            else:
                just_missed |= track.t_seen >= self._t_last
        return followed, just_missed

    def _search(
        self, t: float, image: np.ndarray, followed: list, n_active: int, just_missed: bool
    ) -> list[np.ndarray]:
        """The whole-image search's finds, when one is due: each of the first
        ``redetect_every`` frames, then every ``redetect_every`` frames, someone missing or
        recently lost, or a slip just now."""
        s = self.settings
        searched = []
        since = self._frame - self._last_search
        recently_lost = any(k.lost and t - k.t_seen < RECENTLY_LOST for k in self.tracks)
        missing = (len(followed) < n_active or recently_lost) and since >= MISSING_SEARCH_EVERY
        self._t_last = t
        starting = self._frame < s.redetect_every
        if starting or since >= s.redetect_every or missing or just_missed:
            new = self.finder.find_all(image, followed)
            searched = [c for c in new if seen(c).sum() >= s.min_keypoints]
            self._last_search = self._frame
        self._frame += 1
        return searched

    @staticmethod
    def _looks(image: np.ndarray, candidates: list[np.ndarray]) -> list:
        """Each candidate's torso descriptor; None where its box overlaps another's by more
        than ``CROWDED`` (that torso holds the other's colours too: not a look to use)."""
        hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV) if candidates else None
        looks = [torso_descriptor(hsv, c) for c in candidates]
        boxes = [bounding_box(c) for c in candidates]
        for j in range(len(candidates)):
            if any(_overlap(boxes[j], boxes[i]) > CROWDED for i in range(len(boxes)) if i != j):
                looks[j] = None
        return looks

    def _retire(self, t: float, active: list[Track], assigned: dict[int, int]) -> None:
        """Lose the tracks unseen for ``coast_time``, promote the young, and keep at most
        ``max_followed`` (the most persistent) followed; ``assigned`` loses the dropped."""
        s = self.settings
        for track in active:
            if track.id not in assigned and t - track.t_seen > s.coast_time:
                self._lose(track)
        self._recognise_young(t)
        if s.max_followed is not None:
            ranked = sorted(self.active, key=lambda k: (-k.frames_seen, k.id))
            for track in ranked[s.max_followed :]:
                self._lose(track)
                assigned.pop(track.id, None)

    def _look_behind(self, image, key, window, others, too_close) -> np.ndarray | None:
        """The find in ``window`` for ``key`` with the people of ``others`` overlapping it
        painted out (their silhouettes), or None: nobody overlaps, nothing was found, or what
        was found is within ``too_close`` (relative to size) of one of them — their fringe,
        not someone behind them."""
        inside = [c for c in others if _overlap(bounding_box(c), window) > 0.5]
        if not inside:
            return None
        found = self.finder.find_in(image, key, window, inside)
        if found is None or seen(found).sum() < self.settings.min_keypoints:
            return None
        return None if near_any(found, others, too_close) else found

    def _second_look(self, image, active, windows, candidates, looks, only_for, assigned) -> bool:
        """Step 4, first part: a person left without a candidate whose window holds someone
        assigned to another (two people overlap; the finder saw the more prominent) is looked
        for again with that one painted out. What this finds shows only what the other leaves
        in view, so it may go to this person only (``only_for``); it is appended to
        ``candidates``. True when anything was."""
        others = [candidates[j] for j in assigned.values()]
        added = False
        for track, window in zip(active, windows, strict=True):
            if track.id in assigned:
                continue
            found = self._look_behind(image, track.id, window, others, self.settings.same_person)
            if found is not None:
                candidates.append(found)
                looks.append(None)  # part of a torso: not compared
                only_for.append(track.id)
                added = True
        return added

    def _look_where_lost(self, t, image, candidates, looks, may_be_new, assigned) -> None:
        """Step 4, second part: someone lost less than :data:`RECENTLY_LOST` ago behind a
        person found now is looked for where they were last seen, that person painted out;
        what is found there is them (they step out from behind)."""
        others = [candidates[j] for j in assigned.values()]
        for track in self.tracks:
            if not track.lost or t - track.t_seen >= RECENTLY_LOST:
                continue
            window = self.window(track.body)
            found = self._look_behind(image, track.id, window, others, self.settings.duplicate)
            if found is not None:
                candidates.append(found)
                looks.append(None)
                may_be_new.append(False)
                assigned[track.id] = len(candidates) - 1
                others.append(found)

    def _recognise_young(self, t: float) -> None:
        """Step 5 again, on better evidence: a person tracked for fewer than
        :data:`YOUNG_FRAMES` frames whose torso (its running mean, steadier than the first
        sight) now matches someone not seen since before they appeared — lost, or still
        coasting (a person the search found again before their own track was given up: the
        two were never seen together) — is that person: the track takes the old id
        (:attr:`aliases`) and the old track ends."""
        s = self.settings
        for young in [k for k in self.active if k.frames_seen < YOUNG_FRAMES]:
            if young.lost or young.appearance is None:  # lost: taken over by another just now
                continue
            gone = self._remembered(young.t_first, coasting=True)
            if not gone:
                continue
            d = [appearance_distance(k.appearance, young.appearance) for k in gone]
            best = int(np.argmin(d))
            if d[best] < s.reid_threshold:
                old = gone[best]
                if not old.lost:
                    self._lose(old)
                self.aliases[young.id] = old.id
                self.tracks.remove(old)
                young.frames_seen += old.frames_seen
                young.t_first = old.t_first

    def _remembered(self, t: float, coasting: bool = False) -> list[Track]:
        """The people lost before ``t`` [s] (with ``coasting``, also those still followed but
        not seen since before ``t``), within ``reid_time`` of it, whose torso is known: those
        a person first seen at ``t`` may be."""
        return [
            k
            for k in self.tracks
            if (k.lost or coasting)
            and k.appearance is not None
            and k.t_seen < t
            and t - k.t_seen <= self.settings.reid_time
        ]

    def identity(self, track_id: int) -> int:
        """The id a track's person has: the first id they were tracked under."""
        while track_id in self.aliases:
            track_id = self.aliases[track_id]
        return track_id

    def _lose(self, track: Track) -> None:
        track.lost = True
        self.finder.forget(track.id)

    def _merged(self, candidates: list[np.ndarray]) -> list[np.ndarray]:
        """Candidates less than ``same_person`` apart (relative to size) kept once: the one
        with more keypoints."""
        order = sorted(candidates, key=lambda c: -int(seen(c).sum()))
        kept: list[np.ndarray] = []
        for c in order:
            if not near_any(c, kept, self.settings.same_person):
                kept.append(c)
        return kept

    def _assign(self, active, predicted, candidates, looks, only_for) -> dict[int, int]:
        """Step 3: track id → candidate index (``only_for[j]``: the one track candidate ``j``
        may go to, or None)."""
        if not active or not candidates:
            return {}
        s = self.settings
        cost = np.full((len(active), len(candidates)), EXCLUDED)
        for i, (track, body) in enumerate(zip(active, predicted, strict=True)):
            scale = max(body_scale(body), 1.0)
            for j, c in enumerate(candidates):
                motion = keypoint_distance(body, c) / scale
                if motion > s.gate or only_for[j] not in (None, track.id):
                    continue
                looks_apart = s.unknown_appearance
                if track.appearance is not None and looks[j] is not None:
                    looks_apart = appearance_distance(track.appearance, looks[j])
                cost[i, j] = motion + s.appearance_weight * looks_apart
        rows, cols = linear_sum_assignment(cost)
        return {
            active[i].id: int(j) for i, j in zip(rows, cols, strict=True) if cost[i, j] < EXCLUDED
        }

    def _reidentified(self, t, left, candidates, looks) -> dict[int, int]:
        """Step 5: lost track id → candidate index, by appearance alone."""
        s = self.settings
        lost = self._remembered(t)
        usable = [j for j in left if looks[j] is not None]
        if not lost or not usable:
            return {}
        cost = np.full((len(lost), len(usable)), EXCLUDED)
        for i, track in enumerate(lost):
            for jj, j in enumerate(usable):
                d = appearance_distance(track.appearance, looks[j])
                if d < s.reid_threshold:
                    cost[i, jj] = d
        rows, cols = linear_sum_assignment(cost)
        out = {}
        for i, jj in zip(rows, cols, strict=True):
            if cost[i, jj] < EXCLUDED:
                out[lost[i].id] = usable[jj]
        return out

    def _update(self, track: Track, t: float, body: np.ndarray, look: np.ndarray | None):
        dt = t - track.t_seen
        both = seen(body) & seen(track.body)
        if dt > 0 and not track.lost and both.any():
            velocity = np.mean(body[both, :2] - track.body[both, :2], axis=0) / dt
            track.velocity = 0.5 * track.velocity + 0.5 * velocity
        else:
            track.velocity = np.zeros(2)
        track.body, track.t_seen, track.lost = body, t, False
        track.frames_seen += 1
        if look is not None:
            track.looks += 1
            if track.appearance is None:
                track.appearance = look
            else:  # the mean of the first looks, then a running mean
                rate = max(1.0 / track.looks, self.settings.appearance_rate)
                track.appearance = (1 - rate) * track.appearance + rate * look
