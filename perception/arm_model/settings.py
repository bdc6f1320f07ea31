"""The arm model's constants of the person and its noise and prior scales."""

from __future__ import annotations

from dataclasses import dataclass, field

from perception.anthropometry import FOREARM_TO_UPPER_ARM, RATIO_SPREAD, SEGMENT_FRACTION

#: Constants of the person, in the order of the parameter vector's tail.
CONSTANTS = ("upper_arm", "forearm", "upper_arm_radius", "forearm_radius", "shoulder_depth")


@dataclass(frozen=True)
class ArmFitSettings:
    """Noise and prior scales of the arm model (SI units)."""

    # σ_px [px]: the detector's keypoint noise at confidence 1; None: measured from the
    # keypoints' jitter (:func:`perception.arm_model.scales.keypoint_noise`)
    pixel_sigma: float | None = None
    depth_sigma_near: float = 0.005  # σ_z = near + per_m2 · z² [m]
    depth_sigma_per_m2: float = 0.003  # [1/m]
    # σ_L [m]: bones are rigid; their joint centres' distance varies only as the girdle
    # carries the shoulder's centre (shrugs, ~1 cm). Measured: 1.5 cm let drawn wrists hidden
    # behind their forearm take the near root (p95 up to 16 cm; 1 cm: ≤ 9.3 cm) and real
    # Kinect forearms vary 1.6× the Kinect skeleton's own spread (1 cm: ≤ 1.5×); 5 mm gave
    # the same on the Kinect, a little better on drawn bodies whose bones are exactly rigid
    bone_sigma: float = 0.01
    # σ_a [m/s²] of the first fit; a refit's follows the motion of the fit it starts from,
    # ``acceleration_factor`` × the RMS of its joints' accelerations, at most this
    # (:func:`perception.arm_model.scales.motion_acceleration_sigma`)
    acceleration_sigma: float = 15.0
    acceleration_factor: float = 2.0
    # σ_plane [m]: how far a wrist on a saw strays from the plane it moves in (the kerf's,
    # :func:`perception.extraction.saw_plane.saw_planes`), where the extraction gives one
    plane_sigma: float = 0.01
    # σ_v [m/s]: how fast a joint is expected to move from frame to frame in the search for
    # the fit's start (:func:`perception.arm_model.start.smoothest_path`; a fast arm: 2 m/s)
    # (measured: 1, 2 and 4 m/s the same to 0.3 cm on the drawn and real recordings; each
    # frame on its own, a real Kinect push's start jumped between the forearm's two roots
    # and left one frame's forearm 8 cm long, its length sd 2.2 cm against the Kinect's 1.4)
    search_speed_sigma: float = 2.0
    along: tuple[float, ...] = (0.15, 0.25, 0.35, 0.45, 0.55, 0.65, 0.75, 0.85)  # sample fractions
    across_radii: tuple[float, ...] = (-0.6, 0.0, 0.6)  # sample offsets across, in radii
    shoulder_samples_px: float = 2.0  # half-size of the shoulder's sample square [px]
    # the limb's surroundings (:func:`perception.arm_model.samples.surroundings`): walking
    # out across the limb from a sample either side, the first reading more than
    # ``edge_step`` radii behind the sample's is past the edge of the surface it is on (a
    # limb's silhouette steps back by at least its radius); a surface wider than
    # ``limb_width`` radii between its edges is not a limb (2 diameters: a hand, a sleeve;
    # a torso is 6–9). Measured on the
    # drawn sawing (seeds 1–5), median elbow error: edge_step 0.5 up to 2.6 cm (1.0: ≤ 1.3);
    # limb_width 6 lets torsos count as limbs (up to 2.7 cm), 3 is as 4 on the drawn bodies
    # but takes a real Kinect wrist (a raised hand wider than 3 forearm radii) from 4.6 to
    # 6.4 cm; the other Kinect recordings move by ≤ 0.6 cm across all of these
    edge_step: float = 1.0
    limb_width: float = 4.0
    # the weight of a reading continuous with its surroundings (:func:`silhouette_weight`).
    # Measured (drawn sawing seeds 1–5; the 12 real Kinect recordings, median per recording):
    # 0.1 — drawn elbows 0.5–1.3 cm median, p95 ≤ 2.6, wrists p95 1.8–7.4, Kinect wrists
    # 2.3–5.9 cm; 0 — drawn elbows 0.7–1.5 but wrists p95 up to 16 cm, Kinect wrists up to
    # 8.7 (arms hanging beside the chest lose their depth); 0.25 — drawn elbows up to 2.3 cm
    # (torso readings pull them), Kinect wrists 2.3–5.9
    continuous_weight: float = 0.1
    inlier_sigmas: float = 3.0  # a sample the model explains is within this many σ_z
    # [m] the fit has converged when a step moves no joint coordinate by more than this.
    # Measured on real Kinect recordings: 0.2 mm stops within 1 mm of the fit run to a
    # 1e-10 relative cost change, in a third of its iterations; 1 mm left shoulders 2–3 mm
    # short of it (a slow slide along the rays)
    joint_step_tolerance: float = 0.0002
    # constants held at their prior's value instead of estimated (none: see radius_prior)
    held: tuple[str, ...] = ()
    length_prior: dict[str, tuple[float, float]] = field(
        default_factory=lambda: {"upper_arm": (0.31, 0.05), "forearm": (0.255, 0.045)}
    )
    # (q̄, σ_q/q̄): the forearm is about q̄ = 0.146 / 0.186 of the upper arm (Winter's table,
    # perception.anthropometry), an individual's ratio within twice either segment's own
    # spread about its fraction (RATIO_SPREAD): the Kinect skeleton's joints give 0.84–0.96
    # on the twelve real recordings (its joints are not Winter's), which 5 % would fight.
    # Where the forearm is never seen — a near person's arm behind their own back, the
    # camera along the saw — only this says how long it is (drawn, the camera 80° off the
    # saw's normal, the near person's wrist: without it 3.7 and 5.0 cm median; with it 1.2
    # and 1.8 cm)
    length_ratio_prior: tuple[float, float] = (
        SEGMENT_FRACTION["forearm"] / SEGMENT_FRACTION["upper_arm"],
        2.0 * RATIO_SPREAD,
    )
    # (ḡ, σ_g/ḡ): the forearm's radius is about ḡ of the upper arm's (adult girths), an
    # individual's ratio within 10 % (assumed; the drawn bodies' 0.7–0.9). With every radius
    # estimated, 5 % made one real Kinect wrist 2.1 cm worse than the naive lift, 6 % and
    # 20 % MediaPipe's side-view wrists 5.8 / 5.2 cm: the data hardly fix the ratio
    radius_ratio_prior: tuple[float, float] = (FOREARM_TO_UPPER_ARM, 0.1)
    # The radii are constants like the others: estimated, σ 5 mm about an adult's, with
    # ``radius_ratio_prior`` between them; the extraction holds those its silhouette widths
    # measured (:func:`perception.extraction.arm_models._radius_prior`). A ray meets a limb
    # at its axis − r, so a radius wrong by δ puts the joints δ off in depth: held at an
    # adult's where no width is measurable (a person seen from behind, 320×240 with
    # backgrounds out of range) drawn joints were 1–2 cm too near or too deep (upper arms
    # 3–6 cm). Estimated there and where the upper arm is only the forearm's over the girth
    # ratio (session 22): drawn seeds 1–45 81 → 84 of 90 within 1 / 3 cm (held out 54 → 56
    # of 60); drawn Kinect v1 at 320×240, 15 Hz 10 → 16 of 36; one person covering the
    # other (drawn seeds 1–12, 24 subjects) 0 → 5 within, the worst shoulder / elbow 7.3 /
    # 15.3 → 1.4 / 3.5 cm median; the twelve real Kinect recordings 2.74 / 2.85 / 3.66 →
    # 2.73 / 2.73 / 3.79 cm (their upper arms come out 2–4 cm thin: the sensor blurs the
    # cross-section into the torso beside it). Without the ratio prior the Kinect's upper
    # arms reached 1.8 cm and one wrist was 1.1 cm worse than the naive lift.
    radius_prior: dict[str, tuple[float, float]] = field(
        default_factory=lambda: {
            "upper_arm_radius": (0.045, 0.005),
            "forearm_radius": (0.037, 0.005),
            "shoulder_depth": (0.06, 0.015),
        }
    )
    # (τ_u, τ_f): each limb's radius at its distal joint over its radius at the proximal one
    # (the radii above): a person's forearm narrows to ≈ 0.6 at the wrist. Not estimated: the
    # extraction measures the forearm's from its widths along it where it can
    # (:func:`perception.extraction.limb_widths.forearm_taper`), 1 (a capsule) elsewhere
    taper: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        if self.pixel_sigma is not None and not (
            isinstance(self.pixel_sigma, int | float)
            and not isinstance(self.pixel_sigma, bool)
            and 0.0 < self.pixel_sigma < float("inf")
        ):
            raise ValueError(
                f"ArmFitSettings.pixel_sigma must be None (measured) or a positive number of "
                f"pixels, got {self.pixel_sigma!r}"
            )

    def depth_sigma(self, depth):
        """σ_z = near + per_m2 · z² [m] of readings at ``depth`` [m] (structured-light and stereo
        sensors' error grows with depth squared)."""
        return self.depth_sigma_near + self.depth_sigma_per_m2 * depth**2
