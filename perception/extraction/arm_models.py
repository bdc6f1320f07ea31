"""Step 2b with ``estimator=arm-model``: each subject's arm model fitted to the recording,
then its torso fitted beside it, and the arm fitted again with the torso in front of what it
hides (and, with both subjects on one saw, their wrists in the saw's plane)."""

from __future__ import annotations

import numpy as np

from perception.arm_model import ArmFit, ArmRecording
from perception.extraction.report import SubjectQuality
from perception.extraction.saw_plane import saw_planes
from perception.extraction.settings import ExtractionSettings
from perception.extraction.smoothing import frame_rate


def fit_arm_models(
    models: dict[str, ArmRecording],
    body: dict,
    quality: dict[str, SubjectQuality],
    times: list[float],
    settings: ExtractionSettings,
    up: np.ndarray,
) -> dict[str, np.ndarray]:
    """Each subject's arm model fitted to the recording: its joints (T, 3, 3) in the optical
    frame, NaN in the frames it does not hold valid (keypoints missing, or fewer than
    ``min_inlier_fraction`` of the depth samples explained). The radii measured from the
    limbs' silhouettes (an upper arm merged with the torso: the forearm's by the girth ratio,
    :func:`measured_settings`) and the height's segment priors, where one was given, replace
    the adult priors.

    From the first fit, each subject's torso (:meth:`ArmRecording.torso`: a vertical capsule
    beside its shoulder, ``up`` the vertical in the optical frame) is fitted to the readings
    around the shoulder and along the arm, and each arm is fitted again with it as an
    occluder: the torso's readings in front of an elbow hidden behind it are the torso's, and
    no longer pull the elbow onto it. With ``saw_plane`` and both subjects A and B, the two
    hold one saw, which runs in its kerf: each subject's wrist plane is found from the first
    fits' wrists (:func:`saw_planes`: normal horizontal and across the saw line, the offset
    the deepest mode, as an occluder only brings a wrist forward), and the second fit holds
    the wrist to it (σ ``plane_sigma``): a wrist hidden behind its own torso or forearm,
    where the depth says nothing of it, takes the root on its saw."""
    dt = 1.0 / frame_rate(np.array(times))
    priors = {name: _radius_prior(recording, body[name]) for name, recording in models.items()}
    fits = {
        name: fit
        for name, recording in models.items()
        if (fit := _fit(recording, dt, quality[name], priors[name])) is not None
    }
    planes = (
        saw_planes({name: fit.joints[:, 2] for name, fit in fits.items()}, up)
        if settings.saw_plane
        else {}
    )
    for name, first in fits.items():
        torso = models[name].torso(first, up)
        plane = planes.get(name)
        plane = None if plane is None else (plane.normal, plane.offset)
        fits[name] = _fit(models[name], dt, quality[name], priors[name], plane, first, torso)
        quality[name].torso = {"radius": torso.radius, "axis_offset": torso.offset.tolist()}
    return {
        name: _valid_joints(fits.get(name), models[name], quality[name], settings)
        for name in models
    }


def _valid_joints(
    fit: ArmFit | None, recording: ArmRecording, quality: SubjectQuality, settings
) -> np.ndarray:
    """The fitted joints (T, 3, 3), NaN in the frames not valid: keypoints missing, or fewer
    than ``min_inlier_fraction`` of the depth samples explained; every frame without a fit
    (no keypoint with a depth reading in the whole recording: nothing to fit)."""
    if fit is None:
        return np.full((len(recording), 3, 3), np.nan)
    quality.model_constants = fit.constants
    quality.model_confidence = float(np.nanmean(fit.inlier_fraction))
    kp = np.array(recording.keypoints)
    keep = np.isfinite(kp[:, :, :2]).all(axis=(1, 2)) & (
        np.nan_to_num(fit.inlier_fraction) >= settings.min_inlier_fraction
    )
    joints = fit.joints.copy()
    joints[~keep] = np.nan
    return joints


def _radius_prior(recording: ArmRecording, radii: dict | None) -> dict[str, tuple[float, float]]:
    """The subject's radius priors: the silhouette-measured ``radii`` where there are any."""
    prior = dict(recording.settings.radius_prior)
    if radii is not None:
        for part, key in (("upper_arm", "upper_arm_radius"), ("forearm", "forearm_radius")):
            prior[key] = (radii[part], prior[key][1])
    return prior


def _fit(recording, dt, subject_quality, prior, plane=None, start=None, torso=None):
    """:meth:`ArmRecording.fit` with the subject's priors; None when one of its joints has a
    depth reading in no frame (nothing to fit: every frame of the subject is invalid)."""
    if not recording.fittable:
        return None
    return recording.fit(dt, subject_quality.length_priors, prior, plane, start, torso)
