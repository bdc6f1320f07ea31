"""Render the synthetic sawing motion into a recording folder with ground truth.

The scene (W frame): two people of :mod:`perception.synthetic_motion` — torso, head, the sawing
arm as capsules — the saw between their hands, a back wall; seen by a 640×480 RGB-D camera at
the side of the saw, looking across it (image right = +y: subject A on the left). Subject B
saws with the left hand so that both sawing arms face the camera. Outputs:

* depth images: ray–capsule intersection per pixel (exact for the spheres, the limb surface for
  the cylinders), sensor noise σ = ``depth_noise``·Z² [m], ``hole_fraction`` of pixels dropped to
  0 (no depth) at random, as a real sensor's holes;
* colour images: flat colours per body part (A blue, B red, skin, saw grey) with a depth
  shading, or with ``shaded``: whole people (both arms, legs, neck, a head with hair, eyes,
  nose and mouth; skin, shirt and trouser colours) under Lambert shading in front of a
  textured wall — what a person detector needs (MediaPipe finds no one in the flat images);
* OpenPose BODY_25 JSON: the true joints projected, with ``keypoint_noise_px`` pixel noise,
  a detector's persistent error of ``keypoint_bias_px`` (:class:`DetectorBias`), ``dropout``
  probability per keypoint (written as 0, 0, 0) and the people in random order;
* ``ground_truth.npz``: the true keypoints (the keypoint-tracks contract), ``subjects.yaml``:
  each subject's arm side and image position at the first frame (the seed of the tracker).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from tqdm import tqdm

from framework.core.keypoint_tracks import KeypointTracks, SubjectTrack, save_tracks
from perception.camera import TYPICAL_INTRINSICS, CameraPose, Intrinsics
from perception.depth_sensor import SENSORS
from perception.openpose import BODY25_ARM, person_json
from perception.recording import RecordingWriter
from perception.synthetic_motion import SawingMotionSpec, SubjectSpec, synthesize_sawing

#: Radii of the rendered segments [m] (upper arm, forearm, hand) of the default body; the
#: extractor does not assume them (it measures each subject's limbs in the depth images).
DRAWN_LIMB_RADIUS = {"upper_arm": 0.05, "forearm": 0.04, "hand": 0.045}

Radius = float | tuple[float, float]
"""A drawn part's radius [m]: one (a capsule), or its radii at the segment's two ends (a
round cone: the convex hull of the two end spheres, a limb that tapers)."""


def _radii(r: Radius) -> tuple[float, float]:
    """(radius at a, radius at b) [m] of a part's :data:`Radius`."""
    return (r, r) if isinstance(r, float | int) else (float(r[0]), float(r[1]))


@dataclass(frozen=True)
class BodyShape:
    """What a rendered body looks like around its joint centres [m]: limb radii, the shoulder's
    depth behind its visible surface (a sphere of that radius, the deltoid; 0 = the upper arm's
    own end), the torso radius and how far the torso's axis is from the sawing shoulder."""

    upper_arm: float = DRAWN_LIMB_RADIUS["upper_arm"]
    forearm: float = DRAWN_LIMB_RADIUS["forearm"]
    hand: float = DRAWN_LIMB_RADIUS["hand"]
    shoulder: float = 0.0
    torso: float = 0.16
    torso_axis: float = 0.18  # [m] across (x), behind the shoulder
    #: the limbs' radii at their distal ends [m] (None: as at the proximal end, a capsule):
    #: a real upper arm narrows toward the elbow, a forearm toward the wrist (round cones)
    upper_arm_at_elbow: float | None = None
    forearm_at_wrist: float | None = None
    #: the forearm's cross-section, its width over its thickness (1: round): drawn as three
    #: limbs of the thickness side by side, the width across it in the vertical plane through
    #: it (a hand on a saw's handle, thumb up: radius and ulna one above the other)
    forearm_flatness: float = 1.0

    @property
    def upper_arm_radii(self) -> Radius:
        """The upper arm's radius, or its radii at the shoulder and the elbow [m]."""
        end = self.upper_arm_at_elbow
        return self.upper_arm if end is None else (self.upper_arm, end)

    @property
    def forearm_radii(self) -> Radius:
        """The forearm's radius, or its radii at the elbow and the wrist [m]."""
        end = self.forearm_at_wrist
        return self.forearm if end is None else (self.forearm, end)


@dataclass(frozen=True)
class RenderSpec:
    intrinsics: Intrinsics = TYPICAL_INTRINSICS
    camera_eye: tuple[float, float, float] = (2.4, 0.0, 1.35)  # [m] in W
    camera_target: tuple[float, float, float] = (0.0, 0.0, 1.15)
    depth_noise: float = 0.0015  # σ = depth_noise·Z² [m] (without a ``sensor``)
    # a real camera's measurement model instead (:data:`perception.depth_sensor.SENSORS`):
    # noise ∝ Z², disparity quantisation, flying and missing pixels at silhouettes, range
    sensor: str | None = None
    hole_fraction: float = 0.20
    keypoint_noise_px: float = 2.0
    # [px] RMS per axis of a detector's persistent keypoint error (:class:`DetectorBias`)
    keypoint_bias_px: float = 0.0
    dropout: float = 0.03
    hole_blob_px: float = 0.0  # [px] size of the holes' blobs; 0 = independent pixels
    shaded: bool = False  # whole, Lambert-shaded people and a textured wall (module docstring)
    bodies: dict[str, BodyShape] = field(
        default_factory=lambda: {"A": BodyShape(), "B": BodyShape()}
    )
    seed: int = 0
    motion: SawingMotionSpec = field(
        default_factory=lambda: SawingMotionSpec(
            subject_b=SubjectSpec(height=1.72, shoulder=(0.18, 0.77, 1.34), swivel_deg=-25.0)
        )
    )


def _capsule_depth(rays: np.ndarray, a: np.ndarray, b: np.ndarray, r: Radius) -> np.ndarray:
    """Depth Z [m] where each ray (z = 1 in the optical frame, from the camera centre) first
    meets the capsule a–b of radius r (NaN where it misses); with two radii, the round cone
    (:func:`_round_cone_depth`).

    Exact ray–capsule intersection: the cylinder's side first (the quadratic of
    |(t d̂ − a) × (b − a)|² = r² |b − a|², accepted where the hit projects inside the
    segment), else the nearer end sphere. A segment at angle θ to the ray is entered
    r/sin θ before its axis, not r.
    """
    r, r_b = _radii(r)
    if r_b != r:
        return _round_cone_depth(rays, a, b, r, r_b)
    d = rays.reshape(-1, 3)
    norm = np.sqrt(np.einsum("ij,ij->i", d, d))
    rd = d / norm[:, None]
    ba = b - a
    baba = float(ba @ ba)
    t = np.full(len(d), np.inf)
    with np.errstate(invalid="ignore", divide="ignore"):
        if baba > 1e-12:
            bard = rd @ ba
            baoa = -float(ba @ a)  # ray origin o = 0: oa = o − a = −a
            rdoa = -(rd @ a)
            A = baba - bard**2
            B = baba * rdoa - baoa * bard
            C = baba * float(a @ a) - baoa**2 - r * r * baba
            h = B * B - A * C
            side = (-B - np.sqrt(h)) / A
            y = baoa + side * bard  # position of the hit along the axis, × |b − a|
            body = (h >= 0) & (A > 1e-12) & (y > 0) & (y < baba)
            t[body] = side[body]
        for centre in (a, b):
            oc = rd @ centre  # ray parameter closest to the sphere's centre
            hs = oc * oc - (float(centre @ centre) - r * r)
            ts = oc - np.sqrt(hs)
            hit = hs >= 0
            t[hit] = np.minimum(t[hit], ts[hit])
    depth = np.where(np.isfinite(t), t / norm, np.nan)  # Z = t · d̂_z, d_z = 1
    return depth.reshape(rays.shape[:2])


def _round_cone_depth(
    rays: np.ndarray, a: np.ndarray, b: np.ndarray, r_a: float, r_b: float
) -> np.ndarray:
    """Depth Z [m] where each ray (z = 1, from the camera centre) first meets the round cone
    of the spheres (a, r_a) and (b, r_b) (NaN where it misses): the cone tangent to both
    (the quadratic of the entry through its side, accepted between the tangent circles),
    else the nearer end sphere. With d = |b − a|² − (r_a − r_b)² > 0 (neither sphere inside
    the other); the side's quadratic is Íñigo Quílez's ray–round-cone intersection."""
    d = rays.reshape(-1, 3)
    norm = np.sqrt(np.einsum("ij,ij->i", d, d))
    rd = d / norm[:, None]
    ba, oa, ob = b - a, -a, -b  # the ray's origin is the camera centre
    rr = r_a - r_b
    m0, m1, m5, m7 = float(ba @ ba), float(ba @ oa), float(oa @ oa), float(ob @ ob)
    m2, m3, m6 = rd @ ba, rd @ oa, rd @ ob
    d2 = m0 - rr * rr
    if d2 <= 0.0:
        raise ValueError("a round cone whose one sphere lies inside the other")
    k2 = d2 - m2 * m2
    k1 = d2 * m3 - m1 * m2 + m2 * rr * r_a
    k0 = d2 * m5 - m1 * m1 + 2.0 * m1 * rr * r_a - m0 * r_a * r_a
    t = np.full(len(d), np.inf)
    with np.errstate(invalid="ignore", divide="ignore"):
        h = k1 * k1 - k0 * k2
        side = (-np.sqrt(h) - k1) / k2
        y = m1 - r_a * rr + side * m2
        body = (h >= 0) & (np.abs(k2) > 1e-12) & (y > 0) & (y < d2)
        t[body] = side[body]
        for closest, centre_squared, radius in ((m3, m5, r_a), (m6, m7, r_b)):  # the caps
            hs = closest * closest - centre_squared + radius * radius
            ts = -closest - np.sqrt(hs)
            hit = ~body & (hs >= 0)
            t[hit] = np.minimum(t[hit], ts[hit])
    depth = np.where(np.isfinite(t) & (t > 0), t / norm, np.nan)
    return depth.reshape(rays.shape[:2])


def _pixel_box(intr: Intrinsics, a: np.ndarray, b: np.ndarray, r: Radius):
    """Pixel rectangle ((u0, u1), (v0, v1)) that contains the capsule's image, or None."""
    r = max(_radii(r))
    z = min(a[2], b[2]) - r
    if z <= 0.05:
        return None
    uv = intr.project(np.stack([a, b]))
    pad = intr.fx * r / z + 2.0
    u0, v0 = np.floor(uv.min(axis=0) - pad).astype(int)
    u1, v1 = np.ceil(uv.max(axis=0) + pad).astype(int)
    u0, u1 = max(u0, 0), min(u1, intr.width)
    v0, v1 = max(v0, 0), min(v1, intr.height)
    return None if u0 >= u1 or v0 >= v1 else ((u0, u1), (v0, v1))


def _forearm_parts(e: np.ndarray, w: np.ndarray, body: BodyShape) -> list:
    """The forearm from elbow ``e`` to wrist ``w``: [(a, b, radius)], one limb, or with
    ``body.forearm_flatness`` κ > 1 three of 1/κ its radius side by side, their axes 0 and
    ±(1 − 1/κ) r across it in the vertical plane (a cross-section 2r wide and 2r/κ thick,
    about a stadium: between the axes it narrows by at most 3 % at κ = 1.5)."""
    kappa = body.forearm_flatness
    if kappa == 1.0:
        return [(e, w, body.forearm_radii)]
    axis = (w - e) / max(float(np.linalg.norm(w - e)), 1e-9)
    side = np.cross(axis, _xyz(0.0, 0.0, 1.0))
    side /= max(float(np.linalg.norm(side)), 1e-9)
    up = np.cross(side, axis)
    r_e, r_w = _radii(body.forearm_radii)
    parts = []
    for sign in (-1.0, 0.0, 1.0):
        shift_e, shift_w = sign * (1 - 1 / kappa) * r_e * up, sign * (1 - 1 / kappa) * r_w * up
        parts.append((e + shift_e, w + shift_w, (r_e / kappa, r_w / kappa)))
    return parts


def _body_capsules(
    track: SubjectTrack, i: int, body: BodyShape, whole: bool = False, facing: float = 1.0
) -> list[tuple[str, np.ndarray, np.ndarray, float]]:
    """Torso, head, upper arm, forearm and hand of one person (``body``'s sizes); ``whole``
    draws the whole person instead (:func:`_whole_person`)."""
    s, e, w = track.shoulder[i], track.elbow[i], track.wrist[i]
    centre = s - np.array([body.torso_axis, 0.0, 0.0])
    if whole:
        return _whole_person(s, e, w, centre, body, facing)
    hip = centre - np.array([0.0, 0.0, 0.55])
    head = centre + np.array([0, 0, 0.25])
    parts = [
        ("torso", centre - np.array([0, 0, 0.1]), hip, body.torso),
        ("head", head, head, 0.10),
        ("arm", s, e, body.upper_arm_radii),
        *(("arm", a, b, r) for a, b, r in _forearm_parts(e, w, body)),
        ("hand", w, w, body.hand),
    ]
    if body.shoulder > 0:
        parts.append(("arm", s, s, body.shoulder))  # the deltoid
    return parts


def _xyz(x: float, y: float, z: float) -> np.ndarray:
    """A point or direction in W [m]."""
    return np.array([x, y, z])


#: A whole person's chest (:func:`_whole_person`): its front-to-back radius in the torso's,
#: and the T-shirt sleeve's length in the upper arm's and radius in the arm's.
CHEST_DEPTH, SLEEVE_LENGTH, SLEEVE_RADIUS = 0.7, 0.45, 1.1


def _whole_person(
    s: np.ndarray, e: np.ndarray, w: np.ndarray, centre: np.ndarray, body: BodyShape, facing: float
) -> list[tuple[str, np.ndarray, np.ndarray, float]]:
    """A whole person for a person detector — the sawing arm's shoulder, elbow and wrist s, e,
    w, the torso's axis at ``centre``, facing ``facing`` = ±1 along y: a chest wider across
    than deep (two capsules side by side, the arms hanging beside it, and the shoulders'
    girdle above), a T-shirt (sleeves over the upper arms' first part, skin below), hands that
    extend beyond the wrists, the neck, a head with hair, eyes, ears, nose and mouth, the other
    arm hanging and both legs. (With one round capsule for the torso, as wide from the side as from the
    front, BlazePose took the side view for a three-quarter one, the near shoulder 30 px
    ahead of the joint.)"""
    f, up = _xyz(0.0, facing, 0.0), _xyz(0.0, 0.0, 1.0)
    across = _xyz(body.torso_axis, 0.0, 0.0)  # from the torso's axis to the shoulder
    hip, head = centre - 0.55 * up, centre + 0.25 * up
    depth = CHEST_DEPTH * body.torso
    half = max(body.torso_axis - 0.8 * body.upper_arm - depth, 0.0) / body.torso_axis * across
    other = s - 2.0 * across  # the other shoulder
    elbow, wrist = other + _xyz(0, 0.05 * facing, -0.3), other + _xyz(0, 0.15 * facing, -0.55)
    parts = [
        ("torso", centre - 0.1 * up + half, hip + 0.5 * half, depth),
        ("torso", centre - 0.1 * up - half, hip - 0.5 * half, depth),
        ("torso", s - 0.3 * across - 0.02 * up, s - 1.7 * across - 0.02 * up, 0.06),  # girdle
        ("neck", centre + 0.05 * up, head - 0.08 * up, 0.055),
        ("head", head, head, 0.10),
        ("hair", head + 0.045 * (up - f), head + 0.045 * (up - f), 0.09),
        ("nose", head + 0.1 * f, head + 0.1 * f - 0.02 * up, 0.018),
        (
            "mouth",
            head + 0.09 * f - 0.045 * up - _xyz(0.02, 0, 0),
            head + 0.09 * f - 0.045 * up + _xyz(0.02, 0, 0),
            0.008,
        ),
    ]
    for a, b, hand in ((s, e, w), (other, elbow, wrist)):  # the sawing arm, the other one
        along = (hand - b) / max(float(np.linalg.norm(hand - b)), 1e-9)
        parts += [
            ("arm", a, b, body.upper_arm_radii),
            ("sleeve", a, a + SLEEVE_LENGTH * (b - a), SLEEVE_RADIUS * body.upper_arm),
            *(("arm", f, g, r) for f, g, r in _forearm_parts(b, hand, body)),
            ("hand", hand + 0.02 * along, hand + 0.06 * along, 0.85 * body.hand),
        ]
    if body.shoulder > 0:
        parts.append(("sleeve", s, s, body.shoulder))  # the deltoid
    for side in (-1.0, 1.0):
        eye = head + 0.088 * f + _xyz(0.035 * side, 0.0, 0.012)
        ear = head + _xyz(0.093 * side, -0.01 * facing, 0.0)
        joint = hip + _xyz(0.09 * side, 0.0, 0.0)
        knee = joint + _xyz(0.0, 0.05 * facing, -0.45)
        parts += [
            ("eye", eye, eye, 0.013),
            ("ear", ear, ear - 0.03 * up, 0.016),
            ("leg", joint, knee, 0.07),
            ("leg", knee, knee + _xyz(0.0, -0.02 * facing, -0.43), 0.055),
        ]
    return parts


def draw_subject(rng: np.random.Generator, end: float, motion: SawingMotionSpec) -> SubjectSpec:
    """One person of a drawn recording, standing at the ``end`` (−1: A at −y, +1: B) of the saw:
    height 1.55–1.95 m, upper arm and forearm within ±6 % of Winter's 0.186 H and 0.146 H, the
    shoulder joint at 0.777 H ± 2 % and 14–22 cm across from the saw's plane, stance along y so
    that the farthest handle (where the subject's pull starts) is at 88–96 % of the reach, the
    elbow swung 15–35° out of the vertical."""
    height = rng.uniform(1.55, 1.95)
    spec = SubjectSpec(
        height=height,
        shoulder=(0.0, 0.0, 0.0),
        upper_arm_ratio=0.186 * rng.uniform(0.94, 1.06),
        forearm_ratio=0.146 * rng.uniform(0.94, 1.06),
    )
    across, up = rng.uniform(0.14, 0.22), 0.777 * height * rng.uniform(0.98, 1.02)
    farthest = end * 0.5 * (motion.saw_length - motion.stroke_amplitude)
    reach = rng.uniform(0.88, 0.96) * (spec.upper_arm + spec.forearm)
    along = np.sqrt(max(reach**2 - across**2 - (up - motion.handle_height) ** 2, 0.01))
    return dataclasses.replace(
        spec,
        shoulder=(across, farthest + end * along, up),
        swivel_deg=-end * rng.uniform(15.0, 35.0),
    )


#: Margin [px] a drawn camera keeps between every arm keypoint and the image border.
FRAMING_MARGIN_PX = 15.0


def frames_both_arms(intr: Intrinsics, eye: np.ndarray, target: np.ndarray, truth) -> bool:
    """Whether a camera at ``eye`` looking at ``target`` keeps every keypoint of both
    subjects of ``truth`` (:class:`KeypointTracks`) :data:`FRAMING_MARGIN_PX` inside the image
    in every frame."""
    joints = np.concatenate(
        [np.concatenate([tr.shoulder, tr.elbow, tr.wrist]) for tr in truth.subjects.values()]
    )
    uv = intr.project(CameraPose.looking_at(eye, target).to_camera(joints))
    size = np.array([intr.width, intr.height])
    return bool(((uv >= FRAMING_MARGIN_PX) & (uv <= size - FRAMING_MARGIN_PX)).all())


def _draw_framing_camera(
    rng: np.random.Generator,
    target: np.ndarray,
    truth: KeypointTracks,
    intr: Intrinsics,
    tries: int = 200,
) -> np.ndarray:
    """A camera eye [m] in W looking at ``target``: 1.5–3 m away, 0.8–1.6 m high, turned ±30°
    about the vertical — redrawn until every keypoint of both subjects stays
    :data:`FRAMING_MARGIN_PX` inside the image in every frame, as a recordist frames the two
    people (a close camera sees both only when turned so that the saw is foreshortened)."""
    for _ in range(tries):
        distance, height = rng.uniform(1.5, 3.0), rng.uniform(0.8, 1.6)
        yaw = np.deg2rad(rng.uniform(-30.0, 30.0))
        eye = target + np.array([distance * np.cos(yaw), distance * np.sin(yaw), height - 1.1])
        if frames_both_arms(intr, eye, target, truth):
            return eye
    raise ValueError(f"no camera in {tries} draws sees both subjects' arms")


def draw_render_spec(
    seed: int,
    duration: float = 4.0,
    hole_fraction: float = 0.2,
    tapered: bool = False,
    flat: bool = False,
) -> RenderSpec:
    """A recording none of whose sizes the extractor knows: per subject, the body and stance of
    :func:`draw_subject`, limb radii (upper arm 3–6 cm, forearm 70–90 % of it, hand about the
    forearm), the shoulder joint 4–8 cm behind the visible shoulder (the girdle), torso radius
    13–19 cm with its axis 0–4 cm further across than its radius; the camera 1.5–3 m from the
    saw at 0.8–1.6 m height, turned ±30° about the vertical; holes in blobs of 4–12 px.

    ``tapered``: limbs that narrow as a person's do — the upper arm to 75–95 % of its radius
    at the elbow, the forearm to 55–75 % at the wrist (adult wrist to forearm girths) — drawn
    from a generator of their own, so that the rest of the recording is the untapered one's.
    ``flat``: forearms 1.25–1.5 times as wide as they are thick (``BodyShape.forearm_flatness``;
    an adult's mid-forearm is about 1.3), likewise from a generator of their own."""
    rng = np.random.default_rng(seed)
    taper = np.random.default_rng([seed, 1]).uniform((0.75, 0.55), (0.95, 0.75), size=(2, 2))
    flatness = np.random.default_rng([seed, 2]).uniform(1.25, 1.5, size=2)
    base = RenderSpec()
    motion = dataclasses.replace(base.motion, duration=duration, seed=seed)
    motion = dataclasses.replace(
        motion, subject_a=draw_subject(rng, -1.0, motion), subject_b=draw_subject(rng, 1.0, motion)
    )
    bodies = {}
    for (upper_taper, forearm_taper), kappa, name in zip(taper, flatness, ("A", "B"), strict=True):
        upper = rng.uniform(0.03, 0.06)
        forearm = upper * rng.uniform(0.7, 0.9)
        torso = rng.uniform(0.13, 0.19)
        bodies[name] = BodyShape(
            upper,
            forearm,
            forearm * rng.uniform(0.95, 1.2),
            max(upper, rng.uniform(0.04, 0.08)),
            torso,
            torso + rng.uniform(0.0, 0.04),
            float(upper * upper_taper) if tapered else None,
            float(forearm * forearm_taper) if tapered else None,
            float(kappa) if flat else 1.0,
        )
    target = np.array([0.0, 0.0, 1.1])
    eye = _draw_framing_camera(rng, target, synthesize_sawing(motion), base.intrinsics)
    return dataclasses.replace(
        base,
        camera_eye=tuple(eye),
        camera_target=tuple(target),
        hole_fraction=hole_fraction,
        hole_blob_px=rng.uniform(4.0, 12.0),
        bodies=bodies,
        seed=seed,
        motion=motion,
    )


def hole_mask(
    shape: tuple[int, int], fraction: float, blob_px: float, rng: np.random.Generator
) -> np.ndarray:
    """Pixels without depth: ``fraction`` of the image, independent pixels (``blob_px`` 0) or
    blobs (a Gaussian-smoothed random field of scale ``blob_px`` [px], thresholded)."""
    if fraction <= 0:
        return np.zeros(shape, dtype=bool)
    field_ = rng.random(shape)
    if blob_px <= 0:
        return field_ < fraction
    import cv2

    field_ = cv2.GaussianBlur(field_, (0, 0), blob_px)
    return field_ < np.quantile(field_, fraction)


COLOURS = {
    "A": {
        "torso": (190, 90, 40),
        "arm": (200, 110, 60),
        "head": (150, 170, 220),
        "hand": (150, 170, 220),
    },
    "B": {
        "torso": (40, 60, 190),
        "arm": (60, 80, 210),
        "head": (140, 160, 210),
        "hand": (140, 160, 210),
    },
}
_SKIN, _HAIR, _TROUSERS = (120, 160, 215), (30, 35, 45), (70, 60, 50)  # BGR albedos
#: BGR albedo of each part of a shaded person (``RenderSpec.shaded``): the shirt is the person's.
SHADED_COLOURS = {
    name: {
        "torso": shirt,
        "sleeve": tuple(min(255, 1.1 * c) for c in shirt),
        "arm": _SKIN,
        "hand": _SKIN,
        "head": _SKIN,
        "neck": _SKIN,
        "nose": tuple(0.95 * c for c in _SKIN),
        "ear": tuple(0.95 * c for c in _SKIN),
        "hair": _HAIR,
        "eye": (40, 30, 30),
        "mouth": (60, 60, 140),
        "leg": _TROUSERS,
    }
    for name, shirt in (("A", (170, 90, 40)), ("B", (40, 60, 170)))
}
#: Direction of the light in W (from the camera's side, above) and its ambient share.
LIGHT = np.array([0.4, -0.3, 0.85]) / np.linalg.norm([0.4, -0.3, 0.85])
AMBIENT, DIFFUSE = 0.35, 0.75


def _lambert(
    rays: np.ndarray, depth: np.ndarray, a: np.ndarray, b: np.ndarray, light: np.ndarray
) -> np.ndarray:
    """AMBIENT + DIFFUSE·max(0, n·l) of capsule a–b (camera frame) at the pixels ``rays`` hit at
    ``depth``: n from the axis's closest point to the hit point."""
    points = rays * depth[:, None]
    axis = b - a
    length = float(axis @ axis)
    along = (
        np.clip((points - a) @ axis / length, 0.0, 1.0) if length > 1e-12 else np.zeros(len(points))
    )
    normal = points - (a + along[:, None] * axis)
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    return AMBIENT + DIFFUSE * np.clip(normal @ light, 0.0, 1.0)


def _textured_wall(shape: tuple[int, int], seed: int) -> np.ndarray:
    """The shaded recordings' wall: a plaster-like BGR image (smoothed noise from its own
    generator, seeded by ``seed``, so that the flat recordings' draws stay as they were)."""
    import cv2

    texture = cv2.GaussianBlur(np.random.default_rng([seed, 1]).random(shape), (0, 0), 6.0)
    texture = (texture - texture.min()) / max(float(np.ptp(texture)), 1e-12)
    return np.array([150.0, 160.0, 160.0]) * (0.75 + 0.5 * texture[..., None])


class DetectorBias:
    """A pose detector's persistent error [px]: what one that smooths its keypoints over
    frames gets wrong for seconds at a time (MediaPipe's side-view shoulders sit ≈ 10 px
    ahead of the joint). Per subject, keypoint and image axis, a constant plus a slow swing
    (period 2–6 s), each half the variance: RMS ``rms`` [px] per axis. Drawn from its own
    generator (``seed``): a recording without it draws what it drew before."""

    def __init__(self, names: tuple[str, ...], rms: float, seed: int):
        rng = np.random.default_rng([seed, 0xB1A5])
        self.rms = rms
        self.drawn = {
            name: (
                rng.normal(size=(3, 2)),
                rng.uniform(2.0, 6.0, (3, 2)),
                rng.uniform(0.0, 2.0 * np.pi, (3, 2)),
            )
            for name in names
        }

    def at(self, name: str, t: float) -> np.ndarray:
        """The offsets [px] (3, 2) of ``name``'s shoulder, elbow and wrist keypoints at ``t`` [s]:
        rms √½ (c + √2 sin(2π t / T + φ))."""
        constant, period, phase = self.drawn[name]
        swing = np.sqrt(2.0) * np.sin(2.0 * np.pi * t / period + phase)
        return self.rms * np.sqrt(0.5) * (constant + swing)


def openpose_people(
    tracks: KeypointTracks,
    i: int,
    intr: Intrinsics,
    pose: CameraPose,
    rng: np.random.Generator,
    noise_px: float,
    dropout: float,
    bias: DetectorBias | None = None,
) -> dict:
    people = []
    for name in tracks.subjects:
        tr = tracks.subjects[name]
        arm = np.full((3, 3), np.nan)
        off = np.zeros((3, 2)) if bias is None else bias.at(name, float(tr.t[i]))
        for row, kp in enumerate(BODY25_ARM[tr.side]):
            uv = intr.project(pose.to_camera(getattr(tr, kp)[i])) + off[row]
            if rng.random() < dropout:
                continue
            uv = uv + noise_px * rng.normal(size=2)
            arm[row] = (uv[0], uv[1], rng.uniform(0.6, 0.95))
        people.append(person_json({tr.side: arm}, decimals=3))
    rng.shuffle(people)  # detection order carries no identity
    return {"version": 1.3, "people": people}


def draw_capsules(
    objects: list,
    intr: Intrinsics,
    pose: CameraPose,
    rays: np.ndarray,
    depth: np.ndarray,
    colour: np.ndarray,
    light: np.ndarray | None,
) -> None:
    """Z-buffer ``objects`` — (BGR albedo, a, b, radius) capsules in W [m] — into ``depth`` [m]
    and ``colour`` (in place); shading: Lambert toward ``light`` (camera frame), or with None
    the flat recordings' depth cue 1.25 − 0.1·Z."""
    for colour_bgr, a, b, r in objects:
        ac, bc = pose.to_camera(a), pose.to_camera(b)
        box = _pixel_box(intr, ac, bc, r)
        if box is None:
            continue
        (u0, u1), (v0, v1) = box
        d = _capsule_depth(rays[v0:v1, u0:u1], ac, bc, r)
        view_depth, view_colour = depth[v0:v1, u0:u1], colour[v0:v1, u0:u1]
        closer = np.isfinite(d) & (d < view_depth)
        view_depth[closer] = d[closer]
        shade = (
            _lambert(rays[v0:v1, u0:u1][closer], d[closer], ac, bc, light)
            if light is not None
            else 1.25 - 0.1 * d[closer]
        )
        view_colour[closer] = np.asarray(colour_bgr, float) * shade[:, None]


#: The shaded recordings' occlusion contour (:func:`occlusion_shading`): a pixel with a surface
#: more than OCCLUSION_STEP [m] nearer within OCCLUSION_PX pixels takes OCCLUSION_SHADE of its
#: light.
OCCLUSION_STEP, OCCLUSION_PX, OCCLUSION_SHADE = 0.02, 3, 0.55


def occlusion_shading(colour: np.ndarray, depth: np.ndarray) -> None:
    """Darken (in place) the pixels just behind a nearer surface's outline: the contour and
    contact shadow a limb in front of a torso (or a person before a wall) has in a real
    image, where Lambert shading alone draws an arm in front of its own same-coloured shirt
    as one flat surface. (Without it BlazePose saw the shaded side view's sawing arms in
    45–47 % of the frames, A's wrists 4.9 cm median; with it 57–68 %, 3.7 cm.)"""
    import cv2

    finite = np.where(np.isfinite(depth), depth, 1e3).astype(np.float32)
    size = 2 * OCCLUSION_PX + 1
    nearest = cv2.erode(finite, np.ones((size, size), np.uint8))
    colour[finite - nearest > OCCLUSION_STEP] *= OCCLUSION_SHADE


def covered_fractions(spec: RenderSpec, every: int = 10) -> dict[str, float]:
    """How much of each subject the other hides in ``spec``'s recording: per subject, the
    mean over every ``every``-th frame of the fraction of its silhouette (its body's
    capsules drawn alone) behind the other subject's."""
    tracks = synthesize_sawing(spec.motion)
    intr = spec.intrinsics
    pose = CameraPose.looking_at(np.array(spec.camera_eye), np.array(spec.camera_target))
    rays = intr.rays()
    names = list(tracks.subjects)
    fractions = {name: [] for name in names}
    for i in range(0, len(tracks.subjects[names[0]].t), every):
        depth = {}
        for name, tr in tracks.subjects.items():
            facing = 1.0 if name == "A" else -1.0
            objects = [
                ((0, 0, 0), a, b, r)
                for _, a, b, r in _body_capsules(tr, i, spec.bodies[name], False, facing)
            ]
            depth[name] = np.full((intr.height, intr.width), np.inf)
            colour = np.zeros((intr.height, intr.width, 3))
            draw_capsules(objects, intr, pose, rays, depth[name], colour, None)
        for name, other in zip(names, names[::-1], strict=True):
            seen = np.isfinite(depth[name])
            behind = seen & (depth[other] < depth[name])
            fractions[name].append(behind.sum() / max(int(seen.sum()), 1))
    return {name: float(np.mean(f)) for name, f in fractions.items()}


def turned_camera(spec: RenderSpec, yaw_deg: float) -> RenderSpec:
    """``spec`` with its camera turned by ``yaw_deg`` about the vertical through its target
    (same distance and height)."""
    eye, target = np.array(spec.camera_eye), np.array(spec.camera_target)
    c, s = np.cos(np.deg2rad(yaw_deg)), np.sin(np.deg2rad(yaw_deg))
    d = eye - target
    turned = target + np.array([c * d[0] - s * d[1], s * d[0] + c * d[1], d[2]])
    return dataclasses.replace(spec, camera_eye=tuple(float(x) for x in turned))


def render_people_image(
    arms: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    facings: list[float],
    spec: RenderSpec = RenderSpec(),
    seed: int = 0,
) -> np.ndarray:
    """A shaded BGR image of whole people standing with their sawing arm at (shoulder, elbow,
    wrist) [m] in W, each facing ±y, seen by ``spec``'s camera (e.g. ``stiffcast detect``'s
    test with three people)."""
    intr = spec.intrinsics
    pose = CameraPose.looking_at(np.array(spec.camera_eye), np.array(spec.camera_target))
    rays = intr.rays()
    colour = _textured_wall((intr.height, intr.width), seed)
    depth = np.full((intr.height, intr.width), np.inf)
    palettes = list(SHADED_COLOURS.values())
    objects = []
    for k, ((s, e, w), facing) in enumerate(zip(arms, facings, strict=True)):
        track = SubjectTrack(
            t=np.zeros(1), shoulder=s[None], elbow=e[None], wrist=w[None], valid=np.ones(1, bool)
        )
        for part, a, b, r in _body_capsules(track, 0, BodyShape(), True, facing):
            objects.append((palettes[k % len(palettes)][part], a, b, r))
    draw_capsules(objects, intr, pose, rays, depth, colour, pose.rotation.T @ LIGHT)
    occlusion_shading(colour, depth)
    return np.clip(colour, 0, 255).astype(np.uint8)


def write_synthetic_recording(
    folder: str | Path, spec: RenderSpec = RenderSpec(), progress: bool = True
) -> KeypointTracks:
    """Render ``spec`` into ``folder`` (a new recording folder); returns the ground truth."""
    folder = Path(folder)
    rng = np.random.default_rng(spec.seed)
    tracks = synthesize_sawing(spec.motion)
    tracks = KeypointTracks(
        {"A": tracks.subjects["A"], "B": dataclasses.replace(tracks.subjects["B"], side="left")},
        source=f"synthetic recording (seed {spec.seed})",
        intrinsics=(spec.intrinsics.fx, spec.intrinsics.fy, spec.intrinsics.cx, spec.intrinsics.cy),
    )
    intr = spec.intrinsics
    pose = CameraPose.looking_at(np.array(spec.camera_eye), np.array(spec.camera_target))
    rays = intr.rays()
    wall_x = -1.8  # the back wall (x = const plane) behind both people
    world_dirs = rays @ pose.rotation.T
    wall = (wall_x - pose.translation[0]) / np.where(
        np.abs(world_dirs[..., 0]) > 1e-9, world_dirs[..., 0], 1e-9
    )
    wall = np.where(wall > 0, wall, 8.0)  # optical-axis depth of the wall, per pixel (z = 1 rays)
    background = np.empty((intr.height, intr.width, 3))
    background[:] = (170, 170, 165)
    if spec.shaded:
        background = _textured_wall((intr.height, intr.width), spec.seed)
    light = pose.rotation.T @ LIGHT  # in the camera frame
    bias = (
        DetectorBias(tuple(tracks.subjects), spec.keypoint_bias_px, spec.seed)
        if spec.keypoint_bias_px
        else None
    )
    with RecordingWriter(folder, intr, pose).open() as writer:
        n = len(tracks.subjects["A"].t)
        for i in tqdm(range(n), desc="render", unit="frame", disable=not progress):
            depth = wall.copy()
            colour = background.copy()
            objects = []
            for name, tr in tracks.subjects.items():
                palette = SHADED_COLOURS[name] if spec.shaded else COLOURS[name]
                facing = 1.0 if name == "A" else -1.0  # the people face each other along y
                for part, a, b, r in _body_capsules(tr, i, spec.bodies[name], spec.shaded, facing):
                    objects.append((palette[part], a, b, r))
            ha, hb = tracks.subjects["A"].wrist[i], tracks.subjects["B"].wrist[i]
            objects.append(((120, 120, 120), ha, hb, 0.012))  # the saw's back
            draw_capsules(objects, intr, pose, rays, depth, colour, light if spec.shaded else None)
            if spec.shaded:
                occlusion_shading(colour, depth)
            if spec.sensor is None:
                noisy = depth + spec.depth_noise * depth**2 * rng.normal(size=depth.shape)
            else:
                noisy = SENSORS[spec.sensor].measure(depth, intr.fx, rng)
            noisy[hole_mask(depth.shape, spec.hole_fraction, spec.hole_blob_px, rng)] = np.nan
            t = float(tracks.subjects["A"].t[i])
            people = openpose_people(
                tracks, i, intr, pose, rng, spec.keypoint_noise_px, spec.dropout, bias
            )
            writer.add(np.clip(colour, 0, 255).astype(np.uint8), noisy, t, t, people)
        seeds = {}
        for name, tr in tracks.subjects.items():
            u, v = intr.project(pose.to_camera(tr.shoulder[0]))
            seeds[name] = {"side": tr.side, "seed_pixel": [round(float(u), 1), round(float(v), 1)]}
        writer.add_file("subjects.yaml", yaml.safe_dump(seeds))
        save_tracks(tracks, writer.staging / "ground_truth.npz")
    return tracks
