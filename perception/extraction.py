"""From a recording to 3D arm keypoint tracks in W (``stiffcast extract``).

Per frame: 2D arm keypoints of every person (a pose backend) → identities A/B by continuity
(:class:`IdentityTracker`) → each subject's keypoints smoothed over time by the same filter as
the tracks below (``keypoint_smoothing``, :func:`smoothed_keypoints`; the depth is read half a
window later, when the frames after it are in) → depth at each keypoint: the median of the
valid depth pixels in a small window around it (the paper's "closest proximity pixels"; 0/NaN
pixels are skipped) →
outliers (depth further than ``outlier_depth`` from the median of that person's three
keypoints) dropped → deprojection of the visible surface point, which lies ``surface_offset``
in front of the joint centre, so the joint is that far further along the viewing ray (the
elbow's and wrist's offsets from the subject's measured limb radii, the shoulder's measured over
the recording from its upper arm's axis) → camera
to W (``camera_pose.yaml``). Without a camera pose the task frame is estimated from the saw line
(:func:`task_frame_from_saw_line`: y from subject A's mean wrist to subject B's, z the image's
up made orthogonal to it, origin between the wrists), and the report says so.

A limb that runs from a joint toward the camera hides the joint behind its own side: the ray
meets the cylinder r/sin θ before the joint rather than r (:func:`slanted_surface_offsets`,
from a first estimate of the arm). An elbow drawn back behind the torso takes the torso's
depth (2–3 cm too close on the synthetic recordings, in about a third of the frames): since
occlusion can only bring the measured depth forward, an elbow whose depth puts it more than
``occlusion_margin`` in front of the line of its visible upper arm is moved back along its ray
to that line (:func:`distance_to_upper_arm`), and the report counts the elbows so moved.

Over the recording, two one-sided models of the arm (a reading is never moved forward): each
wrist lies on its subject's plane parallel to the saw's kerf (:func:`saw_planes`), which places
wrists without depth or hidden in front of it; each elbow is kept at the subject's bone lengths
from its shoulder and wrist where the segments constrain its depth
(:func:`elbows_from_bone_lengths`). The report counts both.

Over time: gaps of at most ``max_gap`` frames between valid frames are filled by linear
interpolation; gaps of up to ``max_model_gap`` frames by the arm model
(:func:`fill_gaps_with_bones`: interpolation that keeps the subject's measured upper-arm and
forearm lengths, refused when it would move a joint more than ``max_fill_correction``); both
are counted in the report and marked in the tracks file (``S_filled``); longer gaps stay
invalid — nothing is invented silently. Each run of valid frames is then smoothed by a
quadratic Savitzky–Golay filter with its 3 dB cutoff at ``smoothing_cutoff`` (2 Hz: 9 frames
at 20 Hz, :func:`smoothing_window`): 2 px of keypoint noise is ≈ 1 cm at 2.5 m, and a sawing
stroke of 1–2 s moves the arm well below 2 Hz.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np
import pydantic
from numba import njit
from pydantic import NonNegativeFloat, NonNegativeInt, PositiveFloat
from tqdm import tqdm

from framework.core.keypoint_tracks import KeypointTracks, SubjectTrack
from perception.anthropometry import disagreement, fuse, implied_height, segment_length_priors
from perception.arm_model import ArmRecording
from perception.camera import CameraPose, Intrinsics
from perception.errors import PerceptionError
from perception.openpose import ARM_KEYPOINTS

#: Default distance joint centre → visible surface [m]: the radius of the thickest segment at
#: each joint of an adult arm (upper arm at shoulder and elbow, the hand at the wrist).
SURFACE_OFFSET = {"shoulder": 0.05, "elbow": 0.05, "wrist": 0.045}
#: Radii of the arm segments [m] (adult upper arm and forearm).
SEGMENT_RADIUS = {"upper_arm": 0.05, "forearm": 0.04}


@dataclass(frozen=True)
class SubjectSeed:
    """Which arm a subject saws with, where the subject is in the first frame [px], limb radii
    [m] given for it (``subjects.yaml`` ``body``: any of :data:`BODY_KEYS`), which replace the
    measured ones, and its body height [m] (``height``: priors on its segment lengths,
    :mod:`perception.anthropometry`)."""

    side: str
    seed_pixel: tuple[float, float]
    body: dict[str, float] | None = None
    height: float | None = None


#: Limb radii a subjects.yaml ``body`` may give [m].
BODY_KEYS = ("upper_arm", "forearm", "hand")


class ExtractionSettings(pydantic.BaseModel):
    """Parameters of the extraction (``stiffcast extract --setting KEY=VALUE``); SI units."""

    model_config = pydantic.ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    window: NonNegativeInt = 2  # [px] half-size of the depth neighbourhood (5×5)
    outlier_depth: PositiveFloat = 0.35  # [m]
    max_gap: NonNegativeInt = 3  # [frames] filled by interpolation
    max_model_gap: NonNegativeInt = 12  # [frames] filled by bone-length-constrained interpolation
    max_fill_correction: PositiveFloat = 0.03  # [m] the most that model moves a joint off the line
    max_jump: PositiveFloat = 150.0  # [px] a person further than this from where it was is not it
    # [Hz] 3 dB cutoff of the quadratic Savitzky–Golay filter over each run of valid frames
    # (:func:`smoothing_window`); 0 = off
    smoothing_cutoff: NonNegativeFloat = 2.0
    # each subject's 2D keypoints smoothed over time by the same filter before the depth is
    # read at them (:func:`smoothed_keypoints`): a pose detector's pixel noise otherwise puts
    # the depth samples off the limb's axis, onto its edge or past it
    keypoint_smoothing: bool = True
    surface_offset: dict[str, NonNegativeFloat] = pydantic.Field(
        default_factory=lambda: dict(SURFACE_OFFSET)
    )  # [m] per joint
    segment_radius: dict[str, PositiveFloat] = pydantic.Field(
        default_factory=lambda: dict(SEGMENT_RADIUS)
    )  # [m] per segment
    # "measured": each subject's limb radii (elbow and wrist offsets, segment radii) from the
    # widths of its limbs in the depth images, median over the recording; "fixed": the values
    # above
    body_model: Literal["measured", "fixed"] = "measured"
    slant_correction: bool = True
    # the shoulder joint's depth behind its visible surface measured as where the upper arm's
    # axis meets the shoulder's ray (:func:`distance_to_upper_arm`), over the recording
    # (:func:`shallowest_mode`), rather than ``surface_offset["shoulder"]``
    shoulder_on_axis: bool = True
    # an elbow whose depth puts it in front of the line of its visible upper arm is taken as
    # occluded and moved back along its ray to that line (:func:`distance_to_upper_arm`)
    occlusion_check: bool = True
    occlusion_margin: NonNegativeFloat = 0.01  # [m] how far behind its depth estimate, to move
    # a wrist with no depth, or in front of the plane its subject's wrist moves in (the saw's
    # kerf), is placed on that plane (:func:`saw_planes`)
    saw_plane: bool = True
    # an elbow goes where the subject's bone lengths (medians over the recording) put it, when
    # that is more than bone_margin / √(Σ cos²) from its estimate and not in front of its
    # reading (:func:`elbows_from_bone_lengths`)
    bone_check: bool = True
    # [m] at Σ cos² = 1: about twice the bones' own uncertainty (shoulder and wrist ≈ 0.5 cm
    # each with the keypoints smoothed, the lengths ≈ 0.5 cm), which grows as 1/√(Σ cos²) along
    # the ray, and so does this margin
    bone_margin: NonNegativeFloat = 0.02
    # least Σ cos² of the two segments to the elbow's ray for the bone lengths to decide (a
    # segment across the ray hardly constrains the depth along it)
    min_bone_conditioning: pydantic.confloat(gt=0.0, le=2.0) = 0.15
    # [m] both bones must be kept this well where they put the elbow: a ray that no elbow with
    # the subject's lengths is on means its shoulder or wrist is off, not the elbow (a pose
    # detector's landmarks 5–45 px from the joints: MediaPipe's elbow p95 10.7 → 18.7 cm without)
    bone_tolerance: PositiveFloat = 0.015
    max_occlusion_shift: PositiveFloat = 0.2  # [m] the most an occluded elbow is moved back
    # upper-arm samples in front of a depth step larger than this are on an occluder and not
    # used for the arm's line (:func:`in_front_of_a_depth_step`)
    occluder_step: PositiveFloat = 0.025  # [m]
    # 2σ of an axis sample about its segment's line: the one-sided consensus
    # (:func:`_one_sided_line`) scores residuals in σ and refits through the samples within
    # this of the best line; ≈ 2σ of a 3×3 median depth sample at 2.4 m with 1.5 mm·Z² noise
    line_trim: PositiveFloat = 0.007  # [m]
    min_upper_arm_span: pydantic.confloat(gt=0.0, le=1.0) = 0.3  # of the 2D segment, for a line
    upper_arm_samples: tuple[pydantic.confloat(gt=0.0, lt=1.0), ...] = (
        0.15,
        0.2,
        0.25,
        0.3,
        0.35,
        0.4,
        0.45,
        0.5,
        0.55,
        0.6,
    )
    # the upper arm's line toward a hidden elbow is drawn through the samples from this fraction
    # on (the shoulder's through all): the first samples, on a deltoid's flank, lever the line
    # at the far end
    elbow_line_start: pydantic.confloat(ge=0.0, lt=1.0) = 0.2
    # fractions of the 2D segment wrist → elbow where the forearm is sampled (its line, drawn
    # from the wrist's side, also tells a hidden elbow's depth)
    forearm_samples: tuple[pydantic.confloat(gt=0.0, lt=1.0), ...] = (
        0.25,
        0.3,
        0.35,
        0.4,
        0.45,
        0.5,
        0.55,
        0.6,
        0.65,
    )
    # "rules": the per-frame lifting above with its recording-level corrections; "arm-model":
    # one model of each arm fitted to the whole recording by robust least squares
    # (:mod:`perception.arm_model`); the settings above that it does not use are ignored
    estimator: Literal["rules", "arm-model"] = "rules"
    # arm-model: a frame is valid when its three keypoints were detected and at least this
    # fraction of its depth samples is explained by the model (within 3 σ)
    min_inlier_fraction: pydantic.confloat(ge=0.0, le=1.0) = 0.5

    @pydantic.field_validator("surface_offset", "segment_radius")
    @classmethod
    def _every_part(cls, value: dict[str, float], info) -> dict[str, float]:
        expected = set(SURFACE_OFFSET if info.field_name == "surface_offset" else SEGMENT_RADIUS)
        if set(value) != expected:
            raise ValueError(f"needs exactly the keys {sorted(expected)}, got {sorted(value)}")
        return value


@dataclass
class SubjectQuality:
    frames: int = 0
    detected: int = 0
    valid: int = 0
    filled: int = 0
    model_filled: int = 0
    longest_gap: int = 0
    occluded_elbows: int = 0
    wrists_on_plane: int = 0  # placed on the saw's plane (depth missing or in front of it)
    elbows_from_bones: int = 0  # moved to where the bone lengths put them
    limb_radii: dict[str, float] | None = None  # measured [m], None: the settings' were used
    limb_radii_spread: dict[str, float] | None = None  # robust std of the per-frame radii [m]
    given_radii: dict[str, float] | None = None  # from subjects.yaml, replacing measured ones
    unmeasured_radii: list[str] = field(default_factory=list)  # not measurable (see line())
    segment_lengths: dict[str, tuple[float, float]] | None = None  # [m] (median, robust std)
    height: float | None = None  # [m] given in subjects.yaml
    shoulder_depth: tuple[float, float] | None = None  # [m] joint behind surface (mode, std)
    length_priors: dict[str, tuple[float, float]] | None = None  # [m] from the height
    # the arm model's fitted constants [m] (value, std) and mean per-frame inlier fraction
    model_constants: dict[str, tuple[float, float]] | None = None
    model_confidence: float | None = None

    def _fused(self) -> dict[str, tuple[float, float]] | None:
        if self.segment_lengths is None or self.length_priors is None:
            return None
        return {k: fuse(self.segment_lengths[k], self.length_priors[k]) for k in self.length_priors}

    def bone_lengths(self) -> dict[str, tuple[float, float]] | None:
        """The lengths the arm model keeps [m] (value, std): measured, fused with the height's
        priors when a height is given."""
        return self._fused() or self.segment_lengths

    def body_estimates(self) -> dict:
        """What the extraction estimated of this subject's body (the tracks file's ``S_body``):
        limb radii and segment lengths [m], each with its robust standard deviation."""
        body: dict = {"body_model": "measured" if self.limb_radii is not None else "configured"}
        if self.given_radii:
            body["given_in_subjects_yaml"] = sorted(self.given_radii)
        if self.unmeasured_radii:
            body["not_measurable"] = sorted(self.unmeasured_radii)
        if self.limb_radii is not None:
            spread = self.limb_radii_spread or {}
            body["limb_radius_m"] = {
                k: [v, spread.get(k, float("nan"))] for k, v in self.limb_radii.items()
            }
        if self.segment_lengths is not None:
            body["segment_length_m"] = {k: list(v) for k, v in self.segment_lengths.items()}
            body["implied_height_m"] = implied_height(self.segment_lengths)
        if self.shoulder_depth is not None:
            body["shoulder_depth_m"] = list(self.shoulder_depth)
        if self.height is not None and self._fused() is not None:
            body["height_m"] = self.height
            body["segment_length_prior_m"] = {k: list(v) for k, v in self.length_priors.items()}
            body["segment_length_used_m"] = {k: list(v) for k, v in self._fused().items()}
        if self.model_constants is not None:
            body["arm_model_m"] = {k: list(v) for k, v in self.model_constants.items()}
            body["arm_model_inlier_fraction"] = self.model_confidence
        return body

    def prior_conflicts(self) -> list[str]:
        """Segments whose measured length is more than 3 standard deviations from the height's
        prior (a wrong height in subjects.yaml, or a failing extraction)."""
        if self.segment_lengths is None or self.length_priors is None:
            return []
        return [
            k
            for k, prior in self.length_priors.items()
            if disagreement(self.segment_lengths[k], prior) > 3.0
        ]

    def line(self, name: str) -> str:
        f = max(self.frames, 1)
        given = (
            f" ({', '.join(sorted(self.given_radii))} from subjects.yaml)"
            if self.given_radii
            else ""
        )
        if self.limb_radii is not None:
            for site in sorted(self.unmeasured_radii):
                stand_in = (
                    f"the forearm's / {FOREARM_TO_UPPER_ARM}"
                    if site == "upper_arm"
                    else "the other site's"
                )
                given += f" ({site} not measurable: {stand_in})"
        spread = self.limb_radii_spread or {}
        body = (
            "configured body"
            if self.limb_radii is None
            else "measured limb radii "
            + ", ".join(
                f"{k} {100 * v:.1f} ± {100 * spread.get(k, np.nan):.1f} cm"
                for k, v in self.limb_radii.items()
            )
            + given
        )
        if self.segment_lengths:
            body += "; segments " + ", ".join(
                f"{k} {100 * m:.1f} ± {100 * sd:.1f} cm"
                for k, (m, sd) in self.segment_lengths.items()
            )
            body += f" (as a body height: {implied_height(self.segment_lengths):.2f} m)"
        if self.shoulder_depth is not None:
            m, sd = self.shoulder_depth
            body += f"; shoulder joint {100 * m:.1f} ± {100 * sd:.1f} cm behind its surface"
        if self.model_constants is not None:
            body += "; arm model " + ", ".join(
                f"{k} {100 * m:.1f} ± {100 * sd:.1f} cm"
                for k, (m, sd) in self.model_constants.items()
            )
            body += f", {100 * (self.model_confidence or 0):.0f} % of the depth samples explained"
        if self.height is not None and self._fused() is not None:
            body += (
                f"; height {self.height:.2f} m from subjects.yaml: priors "
                + ", ".join(
                    f"{k} {100 * m:.1f} ± {100 * sd:.1f} cm"
                    for k, (m, sd) in self.length_priors.items()
                )
                + ", used "
                + ", ".join(
                    f"{k} {100 * m:.1f} ± {100 * sd:.1f} cm" for k, (m, sd) in self._fused().items()
                )
            )
            conflicts = self.prior_conflicts()
            if conflicts:
                body += (
                    f" — WARNING: measured {', '.join(conflicts)} more than 3 σ from "
                    f"the height's prior (is the height right?)"
                )
        return (
            f"subject {name}: {self.valid}/{self.frames} frames valid ({100 * self.valid / f:.1f} %), "
            f"detected in {self.detected}, {self.filled} filled by interpolation, "
            f"{self.model_filled} by the arm model, "
            f"longest gap {self.longest_gap} frames, {self.occluded_elbows} elbows occluded "
            f"(placed on the upper arm's line), {self.wrists_on_plane} wrists placed on "
            f"the saw's plane, {self.elbows_from_bones} elbows moved by the bone lengths; "
            f"{body}"
        )


@dataclass
class ExtractionReport:
    subjects: dict[str, SubjectQuality]
    dropped_frames: int = 0
    frame: str = "W"
    seeding: str | None = None  # how the subjects were seeded without subjects.yaml

    def summary(self) -> str:
        lines = [] if self.seeding is None else [self.seeding]
        lines += [q.line(n) for n, q in self.subjects.items()]
        lines.append(f"{self.dropped_frames} colour frames dropped (no depth within tolerance)")
        if self.frame == "estimated":
            lines.append(
                "no camera pose: the task frame was estimated from the saw line "
                "(y from A's wrists to B's, z the image's up)"
            )
        elif self.frame != "W":
            lines.append("no camera pose: keypoints are in the camera's optical frame, not W")
        return "\n".join(lines)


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
    shoulder. The assignment minimises the summed distance over all subjects jointly."""

    def __init__(self, seeds: dict[str, SubjectSeed], max_jump: float):
        self.seeds = seeds
        self.filters = {n: [JointFilter() for _ in range(3)] for n in seeds}
        self.seeded = {n: np.array(seed.seed_pixel, dtype=float) for n, seed in seeds.items()}
        self.max_jump = max_jump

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
            for k, joint in enumerate(self.filters[n]):
                seen = out[n] is not None and np.isfinite(out[n][k, 0])
                joint.step(out[n][k, :2].astype(float) if seen else None)
        return out


def _assignments(n_subjects: int, n_people: int):
    """Every injective map subject → person index or None."""
    import itertools

    slots = [*range(n_people), *([None] * n_subjects)]
    seen = set()
    for perm in itertools.permutations(slots, n_subjects):
        if perm not in seen:
            seen.add(perm)
            yield perm


def task_frame_from_saw_line(wrist_a: np.ndarray, wrist_b: np.ndarray) -> CameraPose:
    """Optical frame → estimated task frame from the mean wrists (optical frame, (3,) each)."""
    y = wrist_b - wrist_a
    if np.linalg.norm(y) < 0.2:
        raise PerceptionError("the two subjects' wrists are too close to define the saw line")
    y = y / np.linalg.norm(y)
    up = np.array([0.0, -1.0, 0.0])  # image up, in the optical frame
    z = up - (up @ y) * y
    z /= np.linalg.norm(z)
    x = np.cross(y, z)
    R = np.column_stack([x, y, z])  # task axes in the optical frame
    origin = 0.5 * (wrist_a + wrist_b)
    return CameraPose(R.T, -R.T @ origin)


@njit(cache=True)
def window_depths(depth: np.ndarray, us: np.ndarray, vs: np.ndarray, window: int) -> np.ndarray:
    """Median of the valid depths [m] in the (2w+1)² window at each pixel (us[i], vs[i]) [px]
    (compiled): (N,), NaN where the window has none.

    A pixel outside the image or NaN gives NaN; a window is clipped at the image border; only
    finite, positive depths count.
    """
    h, w = depth.shape
    out = np.full(us.shape[0], np.nan)
    values = np.empty((2 * window + 1) ** 2)
    for n in range(us.shape[0]):
        if not (np.isfinite(us[n]) and np.isfinite(vs[n])):
            continue
        iu, iv = int(np.rint(us[n])), int(np.rint(vs[n]))
        if not (0 <= iu < w and 0 <= iv < h):
            continue
        count = 0
        for r in range(max(iv - window, 0), min(iv + window + 1, h)):
            for c in range(max(iu - window, 0), min(iu + window + 1, w)):
                z = depth[r, c]
                if np.isfinite(z) and z > 0.0:
                    values[count] = z
                    count += 1
        if count:
            out[n] = np.median(values[:count])
    return out


def lift_arm(
    arm: np.ndarray, depth: np.ndarray, intr: Intrinsics, settings: ExtractionSettings
) -> tuple[np.ndarray, bool]:
    """(3, 3) u, v, c of shoulder, elbow, wrist → ((3, 3) optical-frame points [m] (NaN rows
    invalid), whether the elbow was found occluded and moved back to its upper arm's line)."""
    points, reading, _, _ = lift_from_depths(arm, *arm_depths(arm, depth, settings), intr, settings)
    return points, bool(np.linalg.norm(points[1]) > reading)


def arm_depths(
    arm: np.ndarray, depth: np.ndarray, settings: ExtractionSettings
) -> tuple[np.ndarray, np.ndarray]:
    """What lifting an arm reads from the depth image: the window depth at each keypoint (3,)
    and the 3×3 depth at each upper-arm sample (``upper_arm_samples``, from the shoulder) then at
    each forearm sample (``forearm_samples``, from the wrist) [m]."""
    z = window_depths(depth, arm[:, 0], arm[:, 1], settings.window)
    out = []
    for (a, b), fractions in (
        ((0, 1), settings.upper_arm_samples),
        ((2, 1), settings.forearm_samples),
    ):
        f = np.asarray(fractions, dtype=float)
        (u0, v0), (u1, v1) = arm[a, :2], arm[b, :2]
        out.append(window_depths(depth, u0 + f * (u1 - u0), v0 + f * (v1 - v0), 1))
    return z, np.concatenate(out)


class LiftedArm(NamedTuple):
    """One frame's arm in 3D: ``points`` (3, 3) shoulder, elbow, wrist in the optical frame [m]
    (NaN rows not found); ``elbow_reading`` the elbow's distance along its ray as read, before an
    occlusion move [m]; ``wrist_on_plane`` whether the wrist was placed on its saw plane;
    ``shoulder_depth`` how far behind its visible surface the upper arm's axis put the shoulder
    joint [m] (NaN: not measured in this frame — the configured or the subject's measured
    offset was used)."""

    points: np.ndarray
    elbow_reading: float
    wrist_on_plane: bool
    shoulder_depth: float


def lift_from_depths(
    arm: np.ndarray,
    z: np.ndarray,
    samples: np.ndarray,
    intr: Intrinsics,
    settings: ExtractionSettings,
    saw_plane: SawPlane | None = None,
) -> LiftedArm:
    """:func:`lift_arm` from the depths :func:`arm_depths` read (:class:`LiftedArm`). With
    ``saw_plane`` (the subject's wrist plane, :func:`saw_planes`) a wrist whose depth is
    missing, or puts it more than ``occlusion_margin`` in front of that plane, is placed on
    the plane."""
    n_upper = len(settings.upper_arm_samples)
    upper, fore = samples[:n_upper], samples[n_upper:]
    z = z.copy()
    if np.isfinite(z).sum() >= 2:
        med = np.nanmedian(z)
        z[np.abs(z - med) > settings.outlier_depth] = np.nan
    surface = intr.deproject(arm[:, 0], arm[:, 1], z)
    rays = intr.deproject(arm[:, 0], arm[:, 1], np.ones(3))
    rays /= np.linalg.norm(rays, axis=1)[:, None]
    offset = np.array([settings.surface_offset[k] for k in ARM_KEYPOINTS])
    first = surface + offset[:, None] * rays
    on_plane = saw_plane is not None and saw_plane.holds(first[2], rays[2], settings)
    if on_plane:
        first[2] = saw_plane.depth_along(rays[2]) * rays[2]
    if settings.slant_correction and np.isfinite(first).all():
        offset = slanted_surface_offsets(first, rays, offset, settings)
    points = surface + offset[:, None] * rays
    if on_plane:
        points[2] = first[2]
    shoulder_depth = np.nan
    if settings.shoulder_on_axis and np.isfinite(points[:2]).all():
        # the shoulder joint where the upper arm's axis meets its ray, within the bounds of a
        # girdle behind its visible surface; else the configured offset stays
        along = distance_to_upper_arm(arm[:2, :2], points[0], rays[0], upper, intr, settings)
        behind = along - np.linalg.norm(surface[0])
        if 0.0 <= behind <= MAX_SHOULDER_DEPTH:
            points[0] = along * rays[0]
            shoulder_depth = float(behind)
    if not (settings.occlusion_check and np.isfinite(points[:2]).all()):
        return LiftedArm(points, float(np.linalg.norm(points[1])), on_plane, shoulder_depth)
    # each visible segment's line, where it meets the elbow's ray; occlusion only brings depth
    # forward, so a line drawn on an occluder is in front: the deeper credible one is the elbow
    # (both within LINES_AGREE: neither is on an occluder, their mean)
    toward = np.asarray(settings.upper_arm_samples) >= settings.elbow_line_start
    candidates = [
        distance_to_upper_arm(arm[:2, :2], points[0], rays[1], upper, intr, settings, toward)
    ]
    if np.isfinite(points[2]).all():
        candidates.append(
            distance_to_segment_line(
                arm[[2, 1], :2],
                points[2],
                rays[1],
                fore,
                settings.forearm_samples,
                settings.segment_radius["forearm"],
                intr,
                settings,
                anchored=True,
            )
        )
    reading = float(np.linalg.norm(points[1]))
    credible = [c for c in candidates if c - reading <= settings.max_occlusion_shift]
    if len(credible) == 2 and abs(credible[0] - credible[1]) <= LINES_AGREE:
        choice = 0.5 * (credible[0] + credible[1])  # two lines in agreement: √2 less noise
    else:
        choice = max(credible, default=-np.inf)
    if choice - reading > settings.occlusion_margin:
        points[1] = choice * rays[1]
    return LiftedArm(points, reading, on_plane, shoulder_depth)


#: [m] Where the upper arm's and the forearm's lines meet an elbow's ray within this of each
#: other, neither is on an occluder: the elbow is their mean, not the deeper one.
LINES_AGREE = 0.02
#: Rays more oblique than this to the saw plane's normal do not meet it well enough to place a
#: wrist (cos 60°: a 1 cm error of the plane is 2 cm along the ray).
MIN_PLANE_COSINE = 0.5
#: Fewest frames with a measurement for a recording-level estimate (a subject's saw plane, bone
#: lengths, shoulder depth).
MIN_MODEL_FRAMES = 10


@dataclass(frozen=True)
class SawPlane:
    """The plane n·p = c (optical frame, n unit, pointing away from the camera) a subject's
    wrist moves in: the saw runs in its kerf, a vertical plane through the saw line, and the
    hand holds its handle, so each wrist stays at a constant distance from that plane."""

    normal: np.ndarray
    offset: float  # [m]

    def depth_along(self, ray: np.ndarray) -> float:
        """λ [m] where the unit ray λ·r meets the plane: c / (n·r) (NaN when too oblique)."""
        cosine = float(self.normal @ ray)
        return self.offset / cosine if cosine >= MIN_PLANE_COSINE else np.nan

    def holds(self, wrist: np.ndarray, ray: np.ndarray, settings: ExtractionSettings) -> bool:
        """Whether the wrist belongs on the plane rather than at its depth reading: the reading
        is missing, or more than ``occlusion_margin`` in front of the plane (occlusion only
        brings depth forward) and less than ``max_occlusion_shift``."""
        on_plane = self.depth_along(ray)
        if not np.isfinite(on_plane):
            return False
        if not np.isfinite(wrist).all():
            return True
        shift = on_plane - float(np.linalg.norm(wrist))
        return settings.occlusion_margin < shift <= settings.max_occlusion_shift


#: How far from their median the values :func:`deepest_mode` weighs may be [m].
MODE_REACH = 0.5


def deepest_mode(values: np.ndarray, bandwidth: float) -> float:
    """The largest of the modes of ``values``' Gaussian kernel density (``bandwidth``) whose
    density is at least half the highest one, refined as the median of the values within one
    bandwidth of it: the deepest well-supported cluster — values brought forward by occluders
    scatter in front of it, noise spreads evenly about it. Values further than
    :data:`MODE_REACH` from the median are not considered (a bounded grid)."""
    values = values[np.abs(values - np.median(values)) <= MODE_REACH]
    grid = np.arange(values.min() - bandwidth, values.max() + bandwidth, bandwidth / 4)
    density = np.exp(-0.5 * ((grid[:, None] - values[None]) / bandwidth) ** 2).sum(axis=1)
    peak = (density >= np.roll(density, 1)) & (density >= np.roll(density, -1))
    peak &= density >= 0.5 * density.max()
    mode = grid[np.flatnonzero(peak)[-1]]
    return float(np.median(values[np.abs(values - mode) <= bandwidth]))


#: Kernel bandwidth [m] of the per-frame shoulder depths' density (:func:`shallowest_mode`).
SHOULDER_DEPTH_BANDWIDTH = 0.005


def shallowest_mode(values: np.ndarray, bandwidth: float) -> float:
    """:func:`deepest_mode` from the other side: the smallest well-supported mode. A shoulder's
    depth behind its surface is where the upper arm's line meets its ray; in a frame where the
    arm's far half passes behind the torso, whose surface continues the arm's line in front of
    it, that line tilts forward at the elbow and meets the shoulder's ray too deep — never too
    shallow — so the frames that see the arm whole cluster at the smallest depths."""
    return -deepest_mode(-np.asarray(values, dtype=float), bandwidth)


def saw_planes(
    wrists: dict[str, np.ndarray], up: np.ndarray, bandwidth: float = 0.01
) -> dict[str, SawPlane]:
    """Each subject's wrist plane (:class:`SawPlane`) from its wrists over the recording
    (``wrists``: (T, 3) optical-frame points, NaN where not measured, of subjects A and B):
    the normal is horizontal (``up``: the vertical in the optical frame) and across the saw
    line (the median wrist A → wrist B), the offset the deepest mode of n·w over the frames
    (:func:`deepest_mode`, ``bandwidth`` [m]). Empty without both subjects or a saw line."""
    if not {"A", "B"} <= set(wrists):
        return {}
    both = np.isfinite(wrists["A"]).all(axis=1) & np.isfinite(wrists["B"]).all(axis=1)
    if both.sum() < MIN_MODEL_FRAMES:
        return {}
    normal = np.cross(np.median(wrists["B"][both] - wrists["A"][both], axis=0), up)
    if not np.isfinite(normal).all() or np.linalg.norm(normal) < 0.2:
        return {}
    normal /= np.linalg.norm(normal)
    if normal @ np.median(wrists["A"][both] + wrists["B"][both], axis=0) < 0:
        normal = -normal
    planes = {}
    for name, w in wrists.items():
        offsets = w[np.isfinite(w).all(axis=1)] @ normal
        if len(offsets) >= MIN_MODEL_FRAMES:
            planes[name] = SawPlane(normal, deepest_mode(offsets, bandwidth))
    return planes


def _lengths(
    upper: np.ndarray, fore: np.ndarray, priors: dict[str, tuple[float, float]] | None
) -> tuple[float, float]:
    """The upper-arm and forearm lengths [m] of per-frame lengths: medians, fused with the
    height's priors (:func:`perception.anthropometry.fuse`, the robust spread as the
    measurement's) when given."""
    out = []
    for name, lengths in (("upper_arm", upper), ("forearm", fore)):
        measured = median_and_spread(lengths)
        out.append(fuse(measured, priors[name])[0] if priors else measured[0])
    return out[0], out[1]


def nearest_minimum(cost: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """Per row of ``cost`` (n, k), the index of its interior local minimum with the smallest
    ``distance`` (n, k) — 0 where it has none. A ray nearly in the plane of the circle the
    elbow can be on (both bones kept) meets it twice: the minimal correction chooses."""
    local = np.zeros(cost.shape, bool)
    local[:, 1:-1] = (cost[:, 1:-1] <= cost[:, :-2]) & (cost[:, 1:-1] < cost[:, 2:])
    return np.where(local.any(axis=1), np.argmin(np.where(local, distance, np.inf), axis=1), 0)


#: Frames of the running median of the shoulder and wrist the bones are hung from.
BONE_REFERENCE_FRAMES = 5
#: Rounds of bone-length estimation and elbow placement (:func:`elbows_from_bone_lengths`).
BONE_ITERATIONS = 3


def elbows_from_bone_lengths(
    points: np.ndarray,
    readings: np.ndarray,
    settings: ExtractionSettings,
    priors: dict[str, tuple[float, float]] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    r"""Elbows placed by the bone lengths (camera frame, ``points`` (T, 3, 3), NaN rows not
    measured; ``readings`` (T,) each elbow's distance along its ray as read, before an occlusion
    move [m]): with the subject's upper-arm and forearm lengths L_u, L_f (medians over the
    frames with all three joints, from the shoulder and wrist median-filtered over
    :data:`BONE_REFERENCE_FRAMES` frames, fused with ``priors`` — (mean, std) per segment from the
    subject's height — when given; re-estimated :data:`BONE_ITERATIONS` times from the elbows
    as placed: occluded elbows bias the first medians), each elbow goes along its ray to

    .. math:: λ^* = \arg\min_λ (|λ r − s| − L_u)^2 + (|λ r − w| − L_f)^2

    — of the local minima, the nearest to where it is (:func:`nearest_minimum`) — over λ from
    1 cm in front of its reading to ``max_occlusion_shift`` behind it (occlusion
    only brings depth forward: never in front of the reading, but back from a line that put it
    too deep), when λ* is more than ``bone_margin`` / √(Σ cos²) from where it is and the segments are
    not both across the ray (Σ cos² of their angles to it at λ* ≥ ``min_bone_conditioning``: the
    cost is flat along a ray perpendicular to them), and both lengths hold at λ* within
    ``bone_tolerance``. Returns (which elbows moved, points)."""
    points = points.copy()
    complete = np.isfinite(points).all(axis=(1, 2)) & np.isfinite(readings)
    moved = np.zeros(len(points), bool)
    if complete.sum() < MIN_MODEL_FRAMES:
        return moved, points
    from scipy.ndimage import median_filter

    # the bones hang from the shoulder and wrist as they move — slowly — over a few frames: one
    # frame's keypoint noise (2 px ≈ 0.8 cm at 2.4 m) would move an elbow by 1/cos of it
    s, w = (
        median_filter(points[complete, k], size=(BONE_REFERENCE_FRAMES, 1), mode="nearest")
        for k in (0, 2)
    )
    e = points[complete, 1]
    current = np.linalg.norm(e, axis=1)
    ray = e / current[:, None]
    reading = readings[complete]
    grid = reading[:, None] + np.arange(-0.01, settings.max_occlusion_shift + 1e-9, 0.001)
    candidate = grid[..., None] * ray[:, None]  # (n, k, 3)
    to_shoulder = np.linalg.norm(candidate - s[:, None], axis=2)
    to_wrist = np.linalg.norm(candidate - w[:, None], axis=2)
    placed, decides = e, np.zeros(len(e), bool)
    rows = np.arange(len(grid))
    for _ in range(BONE_ITERATIONS):  # the lengths of the arm as last placed
        upper, fore = _lengths(
            np.linalg.norm(placed - s, axis=1), np.linalg.norm(w - placed, axis=1), priors
        )
        best = nearest_minimum(
            (to_shoulder - upper) ** 2 + (to_wrist - fore) ** 2, np.abs(grid - current[:, None])
        )
        depth = grid[rows, best]
        elbow = depth[:, None] * ray  # the segments' slant to the ray, where the bones put it
        cosines = [
            np.abs(np.einsum("ij,ij->i", ray, d)) / np.linalg.norm(d, axis=1)
            for d in (elbow - s, elbow - w)
        ]
        conditioning = cosines[0] ** 2 + cosines[1] ** 2
        decides = conditioning >= settings.min_bone_conditioning
        decides &= np.abs(depth - current) > settings.bone_margin / np.sqrt(conditioning)
        decides &= best > 0
        residual = np.maximum(
            np.abs(to_shoulder[rows, best] - upper), np.abs(to_wrist[rows, best] - fore)
        )
        decides &= residual <= settings.bone_tolerance
        placed = np.where(decides[:, None], elbow, e)
    index = np.flatnonzero(complete)[decides]
    points[index, 1] = elbow[decides]
    moved[index] = True
    return moved, points


def in_front_of_a_depth_step(z: np.ndarray, usable: np.ndarray, step: float) -> np.ndarray:
    """The samples (along the upper arm, in order) on the near side of the largest depth step
    between neighbouring usable samples, when that step exceeds ``step`` [m]: an occluder (the
    torso in front of a drawn-back elbow, the other arm) — occlusion only brings depth forward,
    so the deeper side is the arm, whichever end of the segment it is at."""
    index = np.flatnonzero(usable)
    out = np.zeros(len(z), bool)
    if len(index) < 2:
        return out
    jumps = np.diff(z[index])
    k = int(np.argmax(np.abs(jumps)))
    if abs(jumps[k]) <= step:
        return out
    before, after = index[: k + 1], index[k + 1 :]
    out[before if np.median(z[before]) < np.median(z[after]) else after] = True
    return out


def distance_to_upper_arm(
    shoulder_elbow_px: np.ndarray,
    shoulder: np.ndarray,
    ray: np.ndarray,
    sample_depths: np.ndarray,
    intr: Intrinsics,
    settings: ExtractionSettings,
    use: np.ndarray | None = None,
) -> float:
    r"""Distance [m] along a joint's viewing ray ``ray`` (the elbow's or the shoulder's) to the
    line of the visible upper arm (−inf if too little of it is visible); ``shoulder`` is the
    first estimate of the shoulder, whose depth tells samples on the arm from others; ``use``
    which of the samples to draw it through (all by default).

    Both ends of the upper arm lie on its axis: the shoulder joint centre is where the axis
    line meets the shoulder's ray (its visible surface is the deltoid, of unknown thickness).

    An elbow drawn back behind the torso takes the torso's depth: too close to the camera,
    never too far (occlusion is one-sided). The part of the upper arm next to the shoulder
    usually stays in view: at each fraction in ``upper_arm_samples`` of the 2D segment
    shoulder → elbow, the visible surface (``sample_depths``, 3×3 medians) moved by the slanted radius
    r/sin θ along its ray is a point on the arm's axis. The line through those axis points
    alone — not through the shoulder estimate, whose own depth error would tilt it — meets
    (comes closest to) the elbow ray at the returned distance λ. It is the one-sided consensus
    of :func:`_one_sided_line`: an occluder, or a deltoid thicker than the arm, only brings
    samples forward, so a line drawn through them leaves the arm's own samples behind it, which
    costs more than leaving the occluded ones in front. Samples further than
    ``outlier_depth`` from the shoulder's depth are not on the arm and are skipped; fewer than
    three samples, or samples (those agreeing with the line) spanning less than
    ``min_upper_arm_span`` of the segment, give no line. The caller
    moves the elbow to λ when that is more than ``occlusion_margin`` behind its depth estimate
    and less than ``max_occlusion_shift`` (the margin keeps the sample noise from moving
    unoccluded elbows; the bound keeps a bad line from moving them far).
    """
    fractions = np.asarray(settings.upper_arm_samples)
    if use is not None:
        sample_depths, fractions = sample_depths[use], fractions[use]
    return distance_to_segment_line(
        shoulder_elbow_px,
        shoulder,
        ray,
        sample_depths,
        fractions,
        settings.segment_radius["upper_arm"],
        intr,
        settings,
    )


def distance_to_segment_line(
    segment_px: np.ndarray,
    reference: np.ndarray,
    ray: np.ndarray,
    sample_depths: np.ndarray,
    fractions,
    radius: float,
    intr: Intrinsics,
    settings: ExtractionSettings,
    anchored: bool = False,
) -> float:
    """:func:`distance_to_upper_arm` for any segment: ``segment_px`` its 2D ends (the samples at
    ``fractions`` from the first), ``reference`` the 3D first end (its depth gates the samples),
    ``radius`` the segment's (the forearm's line gives the elbow from the wrist's side).
    ``anchored``: ``reference`` is itself a point of the line (a wrist placed well — on its saw
    plane — is; a shoulder, whose depth is least certain, is not), so a segment visible only
    near it (its other half behind the torso) still gives a line."""
    (u0, v0), (u1, v1) = segment_px
    fractions = np.asarray(fractions, dtype=float)
    us, vs = u0 + fractions * (u1 - u0), v0 + fractions * (v1 - v0)
    z = sample_depths
    on_arm = np.abs(z - reference[2]) <= settings.outlier_depth  # not NaN, not another body
    on_arm &= ~in_front_of_a_depth_step(z, on_arm, settings.occluder_step)
    f = fractions[on_arm]
    if anchored:
        f = np.concatenate([[0.0], f])
    if on_arm.sum() < 3 or np.ptp(f) < settings.min_upper_arm_span:
        return -np.inf  # too little of the segment in view to draw its line
    surface = intr.deproject(us[on_arm], vs[on_arm], z[on_arm])  # (n, 3)
    return _axis_line_distance(
        np.ascontiguousarray(surface),
        f,
        np.asarray(reference, float),
        anchored,
        np.asarray(ray, float),
        radius,
        settings.line_trim,
        settings.min_upper_arm_span,
    )


@njit(cache=True)
def _principal_direction(points: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(centroid, unit direction) of the least-squares line through ``points[keep]``."""
    centre = np.zeros(3)
    count = 0
    for k in range(points.shape[0]):
        if keep[k]:
            centre += points[k]
            count += 1
    centre /= count
    scatter = np.zeros((3, 3))
    for k in range(points.shape[0]):
        if keep[k]:
            d = points[k] - centre
            scatter += np.outer(d, d)
    _, vectors = np.linalg.eigh(scatter)
    return centre, vectors[:, 2].copy()


@njit(cache=True)
def _along_ray_to_line(ray: np.ndarray, point: np.ndarray, direction: np.ndarray) -> float:
    """λ of the point λ·ray (unit) closest to the line point + μ·direction (unit); NaN parallel."""
    b = ray @ direction
    denom = 1.0 - b * b
    if denom < 1e-9:
        return np.nan
    return (ray @ point - b * (direction @ point)) / denom


@njit(cache=True)
def _axis_line_distance(
    surface: np.ndarray,
    f: np.ndarray,
    reference: np.ndarray,
    anchored: bool,
    ray: np.ndarray,
    radius: float,
    trim: float,
    min_span: float,
) -> float:
    """The core of :func:`distance_to_segment_line` (compiled): the visible surface samples
    ``surface`` (n, 3) moved by the slanted radius onto the segment's axis (twice: the line's own
    slant to the rays, r / sin θ capped at 3 r), with ``reference`` as the first axis point when
    ``anchored`` (``f`` then starts with its 0); the segment's line through them
    (:func:`_one_sided_line`), and where it meets ``ray`` [m]; −inf when the points that agree
    with the line span less than ``min_span`` of the segment."""
    n = surface.shape[0]
    rays = np.empty((n, 3))
    for k in range(n):
        rays[k] = surface[k] / np.sqrt(surface[k] @ surface[k])
    first = 1 if anchored else 0
    axis = np.empty((n + first, 3))
    if anchored:
        axis[0] = reference
    for k in range(n):
        axis[first + k] = surface[k] + radius * rays[k]
    every = np.ones(n + first, np.bool_)
    for _ in range(2):
        _, direction = _principal_direction(axis, every)
        for k in range(n):
            cosine = rays[k] @ direction
            sin = np.sqrt(max(1.0 - cosine * cosine, 1e-12))
            axis[first + k] = surface[k] + min(radius / sin, 3.0 * radius) * rays[k]
    centre, direction, keep = _one_sided_line(axis, f, trim, anchored)
    lo, hi = np.inf, -np.inf
    for k in range(n + first):
        if keep[k]:
            lo, hi = min(lo, f[k]), max(hi, f[k])
    if keep.sum() < 2 or hi - lo < min_span:
        return -np.inf
    value = _along_ray_to_line(ray, centre, direction)
    return value if np.isfinite(value) else -np.inf


#: Cost (in units of σ = ``line_trim`` / 2) of an axis point in front of a candidate line —
#: capped low: occluders and thicker tissue bring depth forward by any amount — and behind it:
#: capped higher, as nothing visible lies behind the limb's surface but a stray pixel.
FRONT_CAP, BEHIND_CAP = 2.0, 4.0
#: Least distance (fraction of the segment) between the two samples a candidate line is drawn
#: through — nearer ones tilt it with their noise (less 1e-9: 0.35 − 0.2 is 0.15 in floating point).
MIN_PAIR_SPAN = 0.15 - 1e-9


@njit(cache=True)
def _one_sided_line(
    axis: np.ndarray, f: np.ndarray, trim: float, anchored: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""A segment's line through its axis points (n, 3) at fractions ``f`` of the segment:
    (centre, unit direction, which points agree with it).

    Each point's residual e along its own ray (+: behind the line) is scored with the
    one-sided cost ρ(e) = min((e/σ)², c²), σ = ``trim``/2, c = :data:`FRONT_CAP` in front and
    :data:`BEHIND_CAP` behind: an occluder (a torso the arm passes behind, the other arm) or a
    deltoid over the arm's first samples only brings points forward, by any amount, so a line
    drawn on them leaves the arm's own points *behind* it, which costs more. Of the lines
    through every pair of points ≥ 15 % of the segment apart (through the anchor, row 0, and
    each point when ``anchored``), the least total cost wins; the least-squares line through the
    points within ``trim`` of it (the anchor always among them) is returned."""
    n = axis.shape[0]
    distance = np.empty(n)
    unit = np.empty((n, 3))
    for k in range(n):
        distance[k] = np.sqrt(axis[k] @ axis[k])
        unit[k] = axis[k] / distance[k]
    sigma = 0.5 * trim
    best, best_i, best_j = np.inf, -1, -1
    for i in range(n):
        if anchored and i > 0:
            break
        for j in range(i + 1, n):
            if f[j] - f[i] < MIN_PAIR_SPAN:
                continue
            d = axis[j] - axis[i]
            d /= np.sqrt(d @ d)
            cost = 0.0
            for k in range(n):
                e = (distance[k] - _along_ray_to_line(unit[k], axis[i], d)) / sigma
                cap = BEHIND_CAP if e > 0 else FRONT_CAP
                cost += min(e * e, cap * cap) if np.isfinite(e) else cap * cap
            if cost < best:
                best, best_i, best_j = cost, i, j
    keep = np.zeros(n, np.bool_)
    if best_i < 0:
        return axis[0].copy(), np.zeros(3), keep
    d = axis[best_j] - axis[best_i]
    d /= np.sqrt(d @ d)
    for k in range(n):
        keep[k] = abs(distance[k] - _along_ray_to_line(unit[k], axis[best_i], d)) <= trim
    if anchored:
        keep[0] = True
    keep[best_i] = keep[best_j] = True
    centre, direction = _principal_direction(axis, keep)
    return centre, direction, keep


def slanted_surface_offsets(
    points: np.ndarray, rays: np.ndarray, base: np.ndarray, settings: ExtractionSettings
) -> np.ndarray:
    r"""Distance along each viewing ray from the visible surface to the joint centre [m].

    A limb segment of radius r that runs from the joint *toward* the camera, at an angle θ to
    the viewing ray, hides the joint behind its own side: the ray meets the cylinder
    :math:`r / \sin θ` before the joint, not r. Each joint's offset is the largest of its end
    offset (``base``) and that of every adjacent segment pointing toward the camera (capped at
    3 r, for segments nearly along the ray).
    """
    radii = {
        (0, 1): settings.segment_radius["upper_arm"],
        (1, 2): settings.segment_radius["forearm"],
    }
    offset = base.copy()
    for (i, j), r in radii.items():
        for k, n in ((i, j), (j, i)):
            d = points[n] - points[k]
            d /= np.linalg.norm(d)
            if d @ rays[k] < 0:  # the segment leaves the joint toward the camera
                sin = np.sqrt(max(1.0 - float(d @ rays[k]) ** 2, 1e-12))
                offset[k] = max(offset[k], min(r / sin, 3 * r))
    return offset


def fill_gaps(
    points: np.ndarray, valid: np.ndarray, max_gap: int
) -> tuple[np.ndarray, np.ndarray, int]:
    """Interpolate runs of ≤ max_gap invalid frames between valid ones; returns (points, valid, filled)."""
    points, valid = points.copy(), valid.copy()
    idx = np.flatnonzero(valid)
    filled = 0
    for a, b in itertools.pairwise(idx):
        gap = b - a - 1
        if 0 < gap <= max_gap:
            w = (np.arange(a + 1, b) - a) / (b - a)
            points[a + 1 : b] = (
                points[a][None] * (1 - w)[:, None, None] + points[b][None] * w[:, None, None]
            )
            valid[a + 1 : b] = True
            filled += gap
    return points, valid, filled


def median_and_spread(values: np.ndarray) -> tuple[float, float]:
    """(median, robust standard deviation = 1.4826 × the median absolute deviation) of
    ``values``; (NaN, NaN) when there are none."""
    if len(values) == 0:
        return np.nan, np.nan
    median = float(np.median(values))
    return median, float(1.4826 * np.median(np.abs(values - median)))


def segment_lengths(points: np.ndarray, valid: np.ndarray) -> dict[str, tuple[float, float]]:
    """Upper-arm and forearm lengths [m] over the valid frames: (median, robust std)
    (:func:`median_and_spread`)."""
    return {
        name: median_and_spread(np.linalg.norm(points[valid, j] - points[valid, i], axis=1))
        for name, (i, j) in (("upper_arm", (0, 1)), ("forearm", (1, 2)))
    }


def fill_gaps_with_bones(
    points: np.ndarray,
    valid: np.ndarray,
    min_gap: int,
    max_gap: int,
    lengths: tuple[float, float],
    max_correction: float,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Fill runs of ``min_gap``–``max_gap`` invalid frames between valid ones with the arm
    model: the shoulder interpolated linearly; the elbow at the upper-arm length L_u from it and
    the wrist at the forearm length L_f from the elbow, each along its linearly interpolated
    direction (a chain that keeps its bones). A gap is refused — left invalid — when a filled
    joint ends more than ``max_correction`` [m] from the straight interpolation, or when the
    gap's end frames disagree with the lengths by more than it. Returns (points, valid, filled)."""
    points, valid = points.copy(), valid.copy()
    upper, fore = lengths
    if not (np.isfinite(upper) and np.isfinite(fore)):
        return points, valid, 0
    filled = 0
    for a, b in itertools.pairwise(np.flatnonzero(valid)):
        gap = b - a - 1
        if not min_gap <= gap <= max_gap:
            continue
        ends = points[[a, b]]
        bones = np.linalg.norm(np.diff(ends, axis=1), axis=2)  # (2, 2) of the end frames
        if np.any(np.abs(bones - [upper, fore]) > max_correction):
            continue
        w = ((np.arange(a + 1, b) - a) / (b - a))[:, None, None]
        line = ends[0][None] * (1 - w) + ends[1][None] * w  # (gap, 3, 3)
        chain = line.copy()
        for joint, length in ((1, upper), (2, fore)):
            direction = line[:, joint] - line[:, joint - 1]
            direction /= np.linalg.norm(direction, axis=1, keepdims=True)
            chain[:, joint] = chain[:, joint - 1] + length * direction
        if np.max(np.linalg.norm(chain - line, axis=2)) > max_correction:
            continue
        points[a + 1 : b] = chain
        valid[a + 1 : b] = True
        filled += gap
    return points, valid, filled


#: Longest smoothing window [frames] considered (a 2 Hz cutoff needs 31 at 60 Hz).
MAX_SMOOTHING_WINDOW = 61


def smoothing_window(cutoff: float, frame_rate: float) -> int:
    """The longest odd window (frames, ≥ 5) of a quadratic Savitzky–Golay filter whose 3 dB
    cutoff — measured on its frequency response — is still at least ``cutoff`` [Hz] at
    ``frame_rate`` [Hz]; 0 (no smoothing) when even 5 frames would cut lower or ``cutoff`` is 0.
    At 20 Hz, 2 Hz is 9 frames (its cutoff 2.4 Hz); at 30 Hz, 15."""
    from scipy.signal import freqz, savgol_coeffs

    best = 0
    if cutoff <= 0.0 or not np.isfinite(frame_rate):
        return best
    for window in range(5, MAX_SMOOTHING_WINDOW + 1, 2):
        w, h = freqz(savgol_coeffs(window, 2), worN=2048)
        below = np.flatnonzero(np.abs(h) < 2**-0.5)
        if not len(below) or w[below[0]] / (2 * np.pi) * frame_rate < cutoff:
            break
        best = window
    return best


#: A keypoint this far [px] from its track's local fit is not the track's (a detector's outlier,
#: a momentary mix-up): left out of the fit (a wrist at 1 m/s moves ≈ 12 px per frame at 2.5 m
#: and 20 Hz, which the quadratic follows).
MAX_KEYPOINT_RESIDUAL_PX = 8.0
#: Fewest keypoints of a window to fit its quadratic through.
MIN_KEYPOINT_FIT = 5


@njit(cache=True)
def smoothed_keypoints(window: np.ndarray) -> np.ndarray:
    """The centre frame of ``window`` (2h + 1, 3, 3) — one subject's arms u, v, c over
    consecutive frames, NaN rows where a keypoint was not detected — with each keypoint's u, v
    replaced by its quadratic least-squares fit over the window evaluated at the centre (the
    Savitzky–Golay filter, here tolerant of gaps), refitted once without the samples more than
    :data:`MAX_KEYPOINT_RESIDUAL_PX` off the first fit. A keypoint missing at the centre stays
    missing; one with fewer than :data:`MIN_KEYPOINT_FIT` samples, or none on one side of the
    centre, keeps its detection (compiled: it runs for every subject in every frame)."""
    n = window.shape[0]
    half = n // 2
    out = window[half].copy()
    for j in range(window.shape[1]):
        if not (np.isfinite(out[j, 0]) and np.isfinite(out[j, 1])):
            continue
        keep = np.empty(n, np.bool_)
        for w in range(n):
            keep[w] = np.isfinite(window[w, j, 0]) and np.isfinite(window[w, j, 1])
        for _ in range(2):
            normal, right = np.zeros((3, 3)), np.zeros((3, 2))
            count, before, after = 0, False, False
            for w in range(n):
                if keep[w]:
                    m = float(w - half)
                    count += 1
                    before |= m < 0
                    after |= m > 0
                    basis = np.array([1.0, m, m * m])
                    normal += np.outer(basis, basis)
                    right[:, 0] += basis * window[w, j, 0]
                    right[:, 1] += basis * window[w, j, 1]
            if count < MIN_KEYPOINT_FIT or not (before and after):
                break
            coef = np.linalg.solve(normal, right)
            out[j, 0], out[j, 1] = coef[0, 0], coef[0, 1]
            changed = False
            for w in range(n):
                if keep[w]:
                    m = float(w - half)
                    du = window[w, j, 0] - (coef[0, 0] + coef[1, 0] * m + coef[2, 0] * m * m)
                    dv = window[w, j, 1] - (coef[0, 1] + coef[1, 1] * m + coef[2, 1] * m * m)
                    if np.sqrt(du * du + dv * dv) > MAX_KEYPOINT_RESIDUAL_PX:
                        keep[w] = False
                        changed = True
            if not changed:
                break
    return out


def smooth_runs(points: np.ndarray, valid: np.ndarray, window: int) -> np.ndarray:
    """Savitzky–Golay (order 2) along time over each run of valid frames at least ``window`` long."""
    from scipy.signal import savgol_filter

    out = points.copy()
    if window < 3:
        return out
    edges = np.flatnonzero(np.diff(np.concatenate([[0], valid.astype(int), [0]])))
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        if stop - start >= window:
            out[start:stop] = savgol_filter(points[start:stop], window, 2, axis=0)
    return out


def longest_run(mask: np.ndarray) -> int:
    best = run = 0
    for m in mask:
        run = run + 1 if m else 0
        best = max(best, run)
    return best


@njit(cache=True)
def limb_width_px(
    depth: np.ndarray, u: float, v: float, nu: float, nv: float, jump: float, max_px: int
) -> float:
    """Width [px] of the depth silhouette through (u, v) along the unit direction (nu, nv):
    pixels are walked both ways until the depth jumps by more than ``jump`` [m] from the last
    valid pixel (an edge); single holes are stepped over. NaN when a hole wider than
    :data:`MAX_MISSING_PX` pixels or the image border comes before an edge, or when the two
    sides differ by more than :data:`MAX_SIDE_RATIO` (the silhouette merges with a surface
    beside the limb on one side: a torso, a saw)."""
    h, w = depth.shape
    iu, iv = int(np.rint(u)), int(np.rint(v))
    if not (0 <= iu < w and 0 <= iv < h) or not np.isfinite(depth[iv, iu]):
        return np.nan
    sides = np.zeros(2)
    for side in range(2):
        sign = -1.0 if side == 0 else 1.0
        last = depth[iv, iu]
        found = False
        missing = 0
        for k in range(1, max_px):
            x, y = int(np.rint(u + sign * k * nu)), int(np.rint(v + sign * k * nv))
            if not (0 <= x < w and 0 <= y < h):
                return np.nan
            d = depth[y, x]
            if not np.isfinite(d):
                missing += 1
                if missing > MAX_MISSING_PX:
                    return np.nan
                continue
            missing = 0
            if abs(d - last) > jump:
                # an edge persists: the next pixel is beyond the jump too, on the same side
                # (a single pixel's noise, σ ≈ 1.4 cm at 3 m for a 1.5 mm·Z² sensor, is not)
                x2, y2 = (
                    int(np.rint(u + sign * (k + 1) * nu)),
                    int(np.rint(v + sign * (k + 1) * nv)),
                )
                beyond = True
                if 0 <= x2 < w and 0 <= y2 < h and np.isfinite(depth[y2, x2]):
                    beyond = (depth[y2, x2] - last) * (d - last) > 0 and abs(
                        depth[y2, x2] - last
                    ) > jump
                if beyond:
                    sides[side] = k - 0.5
                    found = True
                    break
                continue
            last = d
        if not found:
            return np.nan
    if max(sides[0], sides[1]) > MAX_SIDE_RATIO * min(sides[0], sides[1]):
        return np.nan
    return sides[0] + sides[1]


#: Where each limb's width is measured: (from keypoint, to keypoint, fraction along it).
_WIDTH_SITES = {"forearm": (1, 2, 0.5), "hand": (1, 2, 1.0)}
#: Fractions of the 2D segment shoulder → elbow where the upper arm's width is measured (past
#: the deltoid; the median of those measurable in a frame is its radius there).
UPPER_ARM_WIDTH_FRACTIONS = (0.4, 0.5, 0.6, 0.7)
#: Holes (no depth) up to this many pixels wide are stepped over when measuring a width.
MAX_MISSING_PX = 3
#: A width whose two halves (either side of the 2D axis) differ more than this is not used.
MAX_SIDE_RATIO = 1.5
#: A depth step above this between neighbouring pixels is a silhouette edge [m].
EDGE_JUMP = 0.025
#: Fewest width measurements for a subject's measured body; with fewer the settings are used.
MIN_WIDTHS = 8
#: Radii an adult limb can have [m] (forearm and hand: about 2–6 cm).
PLAUSIBLE_RADIUS = (0.015, 0.08)
#: Most a site's per-frame radii may spread (robust std over median) to be one limb's width
#: (measured: 1–7 % where the silhouette is the limb's, 19–44 % where it is not).
MAX_RADIUS_SPREAD = 0.15
#: Deepest a shoulder joint is taken behind its visible surface [m] (a broad deltoid and girdle).
MAX_SHOULDER_DEPTH = 0.12
#: Mid-forearm radius over mid-upper-arm radius of an adult: mid-forearm girth ≈ 25–26 cm
#: against a relaxed upper-arm girth of ≈ 31–33 cm (ANSUR II anthropometric survey means).
FOREARM_TO_UPPER_ARM = 0.8


def limb_radii(arm: np.ndarray, depth: np.ndarray, intr: Intrinsics) -> dict[str, float]:
    """Each limb's radius [m] from its silhouette in this frame (NaN where not measurable):
    a cylinder of radius r at distance Z spans 2 r f / Z pixels across its axis. The upper
    arm's is the median of its sites (:data:`UPPER_ARM_WIDTH_FRACTIONS`) that are measurable —
    where it is seen against a background, not merged with the torso beside it."""
    out = {
        name: float(_site_radii(arm, depth, intr, i, j, (f,))[0])
        for name, (i, j, f) in _WIDTH_SITES.items()
    }
    upper = _site_radii(arm, depth, intr, 0, 1, UPPER_ARM_WIDTH_FRACTIONS)
    upper = upper[np.isfinite(upper)]
    out["upper_arm"] = float(np.median(upper)) if len(upper) else np.nan
    return out


def _site_radii(
    arm: np.ndarray,
    depth: np.ndarray,
    intr: Intrinsics,
    i: int,
    j: int,
    fractions: tuple[float, ...],
) -> np.ndarray:
    """The limb's radius [m] across the 2D segment keypoint i → j at each of ``fractions`` (NaN:
    not measurable in this frame, :func:`limb_width_px`)."""
    (u0, v0), (u1, v1) = arm[i, :2], arm[j, :2]
    du, dv = u1 - u0, v1 - v0
    norm = np.hypot(du, dv)
    out = np.full(len(fractions), np.nan)
    if not (np.isfinite(norm) and norm > 4.0):
        return out
    f = np.asarray(fractions, dtype=float)
    us, vs = u0 + f * du, v0 + f * dv
    zs = window_depths(depth, us, vs, 1)
    for k, (u, v, z) in enumerate(zip(us, vs, zs, strict=True)):
        width = limb_width_px(depth, u, v, -dv / norm, du / norm, EDGE_JUMP, 120)
        if np.isfinite(width) and np.isfinite(z):
            out[k] = 0.5 * width * z / intr.fx
    return out


def site_radii(widths: list[dict[str, float]], name: str) -> np.ndarray:
    """One site's per-frame radii [m] that can be a limb's (finite, within
    :data:`PLAUSIBLE_RADIUS`: wider is a silhouette merged with what is behind, narrower one cut
    by an occluder)."""
    values = np.array([w[name] for w in widths], dtype=float)
    low, high = PLAUSIBLE_RADIUS
    return values[np.isfinite(values) & (values >= low) & (values <= high)]


def measured_radius(values: np.ndarray) -> float | None:
    """The median of a site's radii [m], or None when it is not measurable: fewer than
    :data:`MIN_WIDTHS` of them, or spread (robust std) more than :data:`MAX_RADIUS_SPREAD` of
    their median — not one limb's width (a camera seeing the limb end-on, merged silhouettes)."""
    if len(values) < MIN_WIDTHS:
        return None
    median, spread = median_and_spread(values)
    return median if spread <= MAX_RADIUS_SPREAD * median else None


def measured_settings(
    settings: ExtractionSettings,
    widths: list[dict[str, float]],
    given: dict[str, float] | None = None,
) -> tuple[ExtractionSettings, dict[str, float] | None, list[str]]:
    """``settings`` with one subject's surface offsets and segment radii from the medians of its
    per-frame limb radii (elbow: the thicker of upper arm and forearm, wrist: of forearm and
    hand; the shoulder keeps its setting: its surface is the deltoid, not measurable here), the
    radii, and the sites not measurable (:func:`measured_radius`), which take the other site's
    radius; with neither measurable nor given, ``settings`` itself and None.

    The upper arm hangs beside the torso, whose depth is often within an edge step of it, so
    its silhouette merges with the torso's or is cut short by it: measured where enough frames
    see it against a background (the same test as every site's), else the forearm's /
    :data:`FOREARM_TO_UPPER_ARM` (adult mid-forearm girth is ≈ 0.8 of the mid-upper arm's;
    then ``upper_arm`` is among the sites not measurable). Radii in ``given`` (the subject's
    ``subjects.yaml`` ``body``) replace the measured ones."""
    given = given or {}
    measured = {
        name: given.get(name, measured_radius(site_radii(widths, name))) for name in _WIDTH_SITES
    }
    unmeasured = [name for name, radius in measured.items() if radius is None]
    if len(unmeasured) == len(_WIDTH_SITES):
        return settings, None, unmeasured
    # one site not measurable: the distal arm's other site stands in for it, the nearest
    # thickness of the same subject (the configured one is an average adult's)
    known = next(radius for radius in measured.values() if radius is not None)
    radii = {name: known if radius is None else radius for name, radius in measured.items()}
    upper = given.get("upper_arm", measured_radius(site_radii(widths, "upper_arm")))
    if upper is None:  # merged with the torso in (nearly) every frame: the girth ratio
        upper = radii["forearm"] / FOREARM_TO_UPPER_ARM
        unmeasured.append("upper_arm")
    radii["upper_arm"] = upper
    offsets = dict(settings.surface_offset)
    offsets["elbow"] = max(radii["upper_arm"], radii["forearm"])
    offsets["wrist"] = max(radii["forearm"], radii["hand"])
    return (
        settings.model_copy(
            update={
                "surface_offset": offsets,
                "segment_radius": {"upper_arm": radii["upper_arm"], "forearm": radii["forearm"]},
            }
        ),
        radii,
        unmeasured,
    )


def limb_radius_spread(widths: list[dict[str, float]], unmeasured: list[str]) -> dict[str, float]:
    """Robust standard deviation (:func:`median_and_spread`) [m] of one subject's per-frame limb
    radii, per site (the upper arm's scaled from the forearm's when its radius is: ``upper_arm``
    in ``unmeasured``, :func:`measured_settings`)."""
    spread = {
        name: median_and_spread(site_radii(widths, name))[1]
        for name in (*_WIDTH_SITES, "upper_arm")
    }
    if "upper_arm" in unmeasured:
        spread["upper_arm"] = spread["forearm"] / FOREARM_TO_UPPER_ARM
    return spread


#: Frames whose timestamps tell the frame rate (the keypoint smoothing's window) before any is
#: read.
RATE_FRAMES = 5


def frame_rate(times: list[float] | np.ndarray) -> float:
    """Frames per second [Hz] from timestamps [s]: 1 / median interval (NaN if unknown)."""
    intervals = np.diff(np.asarray(times, dtype=float))
    if not len(intervals) or not np.median(intervals) > 0:
        return np.nan
    return float(1.0 / np.median(intervals))


def _keypoint_half_window(times: list[float], settings: ExtractionSettings) -> int:
    """Half the keypoint-smoothing window [frames] (0: none) at the rate ``times`` show."""
    if not settings.keypoint_smoothing:
        return 0
    return smoothing_window(settings.smoothing_cutoff, frame_rate(times)) // 2


def extract_tracks(
    frames: Iterable,
    n_frames: int,
    intr: Intrinsics,
    camera_pose: CameraPose | None,
    seeds: dict[str, SubjectSeed],
    detect: Callable[[object, dict[str, np.ndarray]], list[dict[str, np.ndarray]]],
    settings: ExtractionSettings | None = None,
    progress: bool = True,
    source: str = "",
) -> tuple[KeypointTracks, ExtractionReport]:
    """Run the pipeline of this module over ``frames`` (objects with ``t``, ``depth``;
    ``detect(frame, regions)`` gives each frame's people as ``{"right": (3, 3), "left": (3, 3)}``
    u, v, c, given where each subject was last seen)."""
    settings = settings if settings is not None else ExtractionSettings()
    tracker = IdentityTracker(seeds, settings.max_jump)
    times: list[float] = []
    pts = {n: [] for n in seeds}
    quality = {n: SubjectQuality() for n in seeds}
    arms = {n: [] for n in seeds}  # per frame: the 2D arm (3, 3) as detected, NaN if not
    readings: dict[str, list] = {n: [] for n in seeds}  # per frame: (arm, depths) or None
    widths: dict[str, list] = {n: [] for n in seeds}
    unread: dict[int, np.ndarray] = {}  # depth images not read yet (a delay line of half a window)
    half = None  # half the keypoint-smoothing window, once the frame rate is known
    models = (
        {n: ArmRecording((intr.fx, intr.fy, intr.cx, intr.cy)) for n in seeds}
        if settings.estimator == "arm-model"
        else {}
    )

    def read(k: int) -> None:
        """Read frame k's depth at each subject's (smoothed) keypoints."""
        depth = unread.pop(k)
        for name in seeds:
            if not np.isfinite(arms[name][k][:, :2]).any():
                readings[name].append(None)
                if models:
                    models[name].add(arms[name][k], depth)
                continue
            arm = arms[name][k]
            if half:
                lo, hi = max(k - half, 0), min(k + half + 1, len(arms[name]))
                window = np.full((2 * half + 1, 3, 3), np.nan)
                window[lo - k + half : hi - k + half] = arms[name][lo:hi]
                arm = smoothed_keypoints(window)
            if models:  # the model's 2D terms take the detections, its depth samples the smoothed
                models[name].add(arms[name][k], depth, sample_at=arm)
                readings[name].append((arm,))
            else:
                readings[name].append((arm, *arm_depths(arm, depth, settings)))
            if settings.body_model == "measured":
                widths[name].append(limb_radii(arm, depth, intr))

    for frame in tqdm(frames, total=n_frames, desc="extract", unit="frame", disable=not progress):
        times.append(frame.t)
        assigned = tracker.assign(detect(frame, dict(tracker.last)))
        for name, arm in assigned.items():
            quality[name].frames += 1
            quality[name].detected += arm is not None
            arms[name].append(np.full((3, 3), np.nan) if arm is None else arm)
        unread[len(times) - 1] = frame.depth
        if half is None and len(times) >= RATE_FRAMES:
            half = _keypoint_half_window(times, settings)
        while half is not None and unread and min(unread) + half < len(times):
            read(min(unread))
    half = _keypoint_half_window(times, settings) if half is None else half
    while unread:
        read(min(unread))
    body, used = {}, {}
    for name, seed in seeds.items():
        quality[name].height = seed.height
        if seed.height is not None:
            quality[name].length_priors = segment_length_priors(seed.height)
    for name in seeds:  # this subject's measured (or configured) body
        used[name], body[name], quality[name].unmeasured_radii = (
            measured_settings(settings, widths[name], seeds[name].body)
            if settings.body_model == "measured" or seeds[name].body
            else (settings, None, [])
        )
    if models:
        if not times:
            raise PerceptionError("the recording has no usable frames")
        measured = _fit_arm_models(models, body, widths, quality, times, settings)
        return _tracks(
            times, measured, intr, camera_pose, seeds, quality, settings, source, smooth=False
        )
    # a first lift of every frame measures each subject's shoulder depth behind its surface (the
    # shallowest well-supported mode of where the upper arm's axis put it, :func:`shallowest_mode`)
    # and wrist plane; the second places every shoulder that depth behind its surface — one
    # frame's axis is noisier than the recording's
    quick = {n: used[n].model_copy(update={"occlusion_check": False}) for n in seeds}
    first = {
        n: [None if r is None else lift_from_depths(*r, intr, quick[n]) for r in readings[n]]
        for n in seeds
    }
    for name in seeds:
        depths = np.array([f.shoulder_depth for f in first[name] if f is not None])
        depths = depths[np.isfinite(depths)]
        if len(depths) >= MIN_MODEL_FRAMES:
            quality[name].shoulder_depth = (
                shallowest_mode(depths, SHOULDER_DEPTH_BANDWIDTH),
                median_and_spread(depths)[1],
            )
            offsets = {**used[name].surface_offset, "shoulder": quality[name].shoulder_depth[0]}
            used[name] = used[name].model_copy(
                update={"surface_offset": offsets, "shoulder_on_axis": False}
            )
    planes = {}
    if settings.saw_plane:
        up = np.array([0.0, -1.0, 0.0]) if camera_pose is None else camera_pose.rotation[2]
        planes = saw_planes(
            {
                n: np.array([np.full(3, np.nan) if f is None else f.points[2] for f in first[n]])
                for n in seeds
            },
            up,
        )
    for name in seeds:  # lift every frame
        elbow_readings = []
        for reading in readings[name]:
            if reading is None:
                pts[name].append(np.full((3, 3), np.nan))
                elbow_readings.append(np.nan)
                continue
            points, elbow, on_plane, _ = lift_from_depths(
                *reading, intr, used[name], planes.get(name)
            )
            pts[name].append(points)
            elbow_readings.append(elbow)
            quality[name].occluded_elbows += bool(np.linalg.norm(points[1]) > elbow)
            quality[name].wrists_on_plane += on_plane
        if settings.bone_check:
            moved, pts[name] = elbows_from_bone_lengths(
                np.array(pts[name]), np.array(elbow_readings), settings, quality[name].length_priors
            )
            quality[name].elbows_from_bones = int(moved.sum())
        quality[name].limb_radii = body[name]
        quality[name].given_radii = seeds[name].body
        if body[name] is not None:
            quality[name].limb_radii_spread = limb_radius_spread(
                widths[name], quality[name].unmeasured_radii
            )
    if not times:
        raise PerceptionError("the recording has no usable frames")
    return _tracks(
        times,
        {n: np.array(pts[n]) for n in seeds},
        intr,
        camera_pose,
        seeds,
        quality,
        settings,
        source,
    )


def _fit_arm_models(
    models: dict[str, ArmRecording],
    body: dict,
    widths: dict,
    quality: dict,
    times: list[float],
    settings: ExtractionSettings,
) -> dict[str, np.ndarray]:
    """Each subject's arm model fitted to the recording: its joints (T, 3, 3) in the optical
    frame, NaN in the frames it does not hold valid (keypoints missing, or fewer than
    ``min_inlier_fraction`` of the depth samples explained). The radii measured from the
    limbs' silhouettes, where they were, and the height's segment priors, where one was
    given, replace the adult priors."""
    dt = 1.0 / frame_rate(np.array(times))
    out = {}
    for name, recording in models.items():
        q, radii = quality[name], body[name]
        prior = dict(recording.settings.radius_prior)
        if radii is not None:
            q.limb_radii = radii
            q.limb_radii_spread = limb_radius_spread(widths[name], q.unmeasured_radii)
            for part, key in (("upper_arm", "upper_arm_radius"), ("forearm", "forearm_radius")):
                if part not in q.unmeasured_radii:
                    prior[key] = (radii[part], prior[key][1])
        try:
            fit = recording.fit(dt, q.length_priors, prior)
        except ValueError as exc:  # no depth under any of its keypoints
            raise PerceptionError(
                f"subject {name}: {exc}; the arm model has nothing to fit"
            ) from None
        q.model_constants = fit.constants
        q.model_confidence = float(np.nanmean(fit.inlier_fraction))
        kp = np.array(recording.keypoints)
        keep = np.isfinite(kp[:, :, :2]).all(axis=(1, 2)) & (
            np.nan_to_num(fit.inlier_fraction) >= settings.min_inlier_fraction
        )
        joints = fit.joints.copy()
        joints[~keep] = np.nan
        out[name] = joints
    return out


def _tracks(
    times: list[float],
    points: dict[str, np.ndarray],
    intr: Intrinsics,
    camera_pose: CameraPose | None,
    seeds: dict[str, SubjectSeed],
    quality: dict,
    settings: ExtractionSettings,
    source: str,
    smooth: bool = True,
) -> tuple[KeypointTracks, ExtractionReport]:
    """Each subject's lifted joints (T, 3, 3, optical frame, NaN where not measured) → the
    tracks in W: gaps filled (interpolation, the arm model's bones), runs smoothed (``smooth``),
    invalid frames zeroed, and the report."""
    t = np.array(times)
    frame_name = "W"
    if camera_pose is None and {"A", "B"} <= set(seeds):
        wrists = [np.nanmean(points[n][:, 2], axis=0) for n in ("A", "B")]
        camera_pose = task_frame_from_saw_line(*wrists)
        frame_name = "estimated"
    elif camera_pose is None:
        frame_name = "optical"
    window = smoothing_window(settings.smoothing_cutoff, frame_rate(t))
    subjects = {}
    for name, seed in seeds.items():
        p = points[name]  # (T, 3, 3) optical frame
        if camera_pose is not None:
            p = camera_pose.to_world(p.reshape(-1, 3)).reshape(p.shape)
        measured = np.isfinite(p).all(axis=(1, 2))
        q = quality[name]
        q.segment_lengths = segment_lengths(p, measured)
        bones = q.bone_lengths()
        p, valid, filled = fill_gaps(p, measured, settings.max_gap)
        p, valid, model_filled = fill_gaps_with_bones(
            p,
            valid,
            settings.max_gap + 1,
            settings.max_model_gap,
            (bones["upper_arm"][0], bones["forearm"][0]),
            settings.max_fill_correction,
        )
        if smooth:  # the arm model is smooth already: its acceleration term
            p = smooth_runs(p, valid, window)
        p[~valid] = 0.0  # invalid frames carry no NaN into the file (contract: valid mask)
        q.valid, q.filled, q.model_filled = int(valid.sum()), filled, model_filled
        q.longest_gap = longest_run(~valid)
        subjects[name] = SubjectTrack(
            t=t,
            shoulder=p[:, 0],
            elbow=p[:, 1],
            wrist=p[:, 2],
            valid=valid,
            side=seed.side,
            filled=valid & ~measured,
            body=q.body_estimates(),
        )
    report = ExtractionReport(quality, frame=frame_name)
    return KeypointTracks(
        subjects, source=source, intrinsics=(intr.fx, intr.fy, intr.cx, intr.cy)
    ), report
