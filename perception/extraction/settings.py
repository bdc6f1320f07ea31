"""The extraction's settings and each subject's seed (``subjects.yaml``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import pydantic
from pydantic import NonNegativeFloat, NonNegativeInt, PositiveFloat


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

    # [frames] a run of at most this many frames without keypoints between valid ones is
    # carried by the arm model's fit (smooth motion, constant bones) and marked filled
    max_model_gap: NonNegativeInt = 12
    max_jump: PositiveFloat = 150.0  # [px] a person further than this from where it was is not it
    # each subject's 2D keypoints smoothed over time by a quadratic Savitzky–Golay filter
    # (:func:`smoothed_keypoints`) before the depth is sampled at them: a pose detector's pixel
    # noise otherwise puts the depth samples off the limb's axis, onto its edge or past it
    keypoint_smoothing: bool = True
    # [Hz] that filter's 3 dB cutoff (:func:`smoothing_window`; 2 Hz: 9 frames at 20 Hz)
    smoothing_cutoff: NonNegativeFloat = 2.0
    # "measured": each subject's limb radii from the widths of its limbs in the depth images,
    # median over the recording (:mod:`perception.extraction.limb_widths`), held in its arm
    # model; "fixed": an adult's (:class:`perception.arm_model.ArmFitSettings`)
    body_model: Literal["measured", "fixed"] = "measured"
    # with both subjects, each wrist held to the plane it moves in, parallel to the saw's kerf
    # (:func:`saw_planes`, :func:`perception.extraction.arm_models.fit_arm_models`)
    saw_plane: bool = True
    # a frame is valid when its three keypoints were detected and at least this fraction of
    # its depth samples is explained by the model (within 3 σ)
    min_inlier_fraction: pydantic.confloat(ge=0.0, le=1.0) = 0.5
