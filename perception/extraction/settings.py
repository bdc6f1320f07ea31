"""The extraction's settings and each subject's seed (``subjects.yaml``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import pydantic
from pydantic import NonNegativeFloat, NonNegativeInt, PositiveFloat

#: Default distance joint centre → visible surface [m]: the radius of the thickest segment at
#: each joint of an adult arm (upper arm at shoulder and elbow, the hand at the wrist).
SURFACE_OFFSET = {"shoulder": 0.05, "elbow": 0.05, "wrist": 0.045}


#: Radii of the arm segments [m] (adult upper arm and forearm) the extraction assumes where it
#: measures none (``body_model``, the per-subject ``body`` of ``subjects.yaml``).
ASSUMED_SEGMENT_RADIUS = {"upper_arm": 0.05, "forearm": 0.04}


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
        default_factory=lambda: dict(ASSUMED_SEGMENT_RADIUS)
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
    # kerf), is placed on that plane (:func:`saw_planes`); with the arm model, each wrist is
    # held to that plane in the fit (:func:`perception.extraction.arm_models.fit_arm_models`)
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
    # (:mod:`perception.arm_model`; of the settings above it uses ``saw_plane``, the others
    # are ignored)
    estimator: Literal["rules", "arm-model"] = "arm-model"
    # arm-model: a frame is valid when its three keypoints were detected and at least this
    # fraction of its depth samples is explained by the model (within 3 σ)
    min_inlier_fraction: pydantic.confloat(ge=0.0, le=1.0) = 0.5

    @pydantic.field_validator("surface_offset", "segment_radius")
    @classmethod
    def _every_part(cls, value: dict[str, float], info) -> dict[str, float]:
        expected = set(
            SURFACE_OFFSET if info.field_name == "surface_offset" else ASSUMED_SEGMENT_RADIUS
        )
        if set(value) != expected:
            raise ValueError(f"needs exactly the keys {sorted(expected)}, got {sorted(value)}")
        return value


#: Deepest a shoulder joint is taken behind its visible surface [m] (a broad deltoid and girdle).
MAX_SHOULDER_DEPTH = 0.12
