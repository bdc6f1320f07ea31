"""Step 2 of the extraction: each subject's arm model fitted to the recording, then its torso
fitted beside it, and the arm fitted again with the torso in front of what it
hides (and, with both subjects on one saw, a third time with their wrists in the saw's
plane)."""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np

from perception.arm_model import ArmFit, ArmFitSettings, ArmRecording
from perception.arm_model.scales import silhouette_keypoint_noise
from perception.extraction.limb_widths import OFFSET_SITES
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
    offsets: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each subject's arm model fitted to the recording: its joints (T, 3, 3) in the optical
    frame, NaN in the frames it does not hold valid, and the frames the model filled (T,)
    (:func:`_valid_joints`). The radii measured from the limbs' silhouettes replace the
    adult priors and are held, the others estimated with the arm (:func:`_radius_prior`);
    the height's segment priors, where one was given, replace the adult lengths.

    From the first fit, each subject's torso (:meth:`ArmRecording.torso`: a vertical capsule
    beside its shoulder, ``up`` the vertical in the optical frame) is fitted to the readings
    around the shoulder and along the arm, and each arm is fitted again with it as an
    occluder: the torso's readings in front of an elbow hidden behind it are the torso's, and
    no longer pull the elbow onto it; the other subjects' first fits and torsos are occluders
    too (one person covering the other: drawn views along the saw, the covered person valid
    in 0.81–0.83 → 0.99–1.00 of the frames). With ``saw_plane`` and both subjects A and B, the two
    hold one saw, which runs in its kerf: each subject's wrist plane is found from these
    fits' wrists (:func:`saw_planes`: normal horizontal and across the saw line, the offset
    their median), and a third fit holds the wrist to it (σ ``plane_sigma``): a wrist hidden
    behind its own torso or forearm, where the depth says nothing of it, takes the root on
    its saw. (The plane from the first fits' wrists, before the torso, was off by the
    torso's pull on them: drawn seed 41's A, a forearm pointing away behind its own torso,
    3.7 cm, its wrists 3.9 cm median; from the torso's fits 1.6 cm — drawn seeds 1–45,
    wrists above 1 cm median 11 → 4 of 90. Their deepest mode, as for wrists read per
    frame, took the deepest wrists of MediaPipe's misplaced keypoints on the shaded renders:
    A's wrists 5.8 cm median, the median 4.7.)"""
    dt = 1.0 / frame_rate(np.array(times))
    radii = {
        name: _radius_prior(
            recording, body[name], quality[name].unmeasured_radii, quality[name].limb_taper
        )
        for name, recording in models.items()
    }
    with ThreadPoolExecutor(max_workers=FIT_WORKERS) as pool:
        each = functools.partial(_side_by_side, pool)
        fits = each(lambda name: _fit(models[name], dt, quality[name], radii[name]), models)
        fits = {name: fit for name, fit in fits.items() if fit is not None}
        torsos = each(lambda name: models[name].torso(fits[name], up), fits)
        first = dict(fits)
        for name, fit in first.items():
            if offsets is not None and name in offsets:
                noise = silhouette_noise(fit, *offsets[name], dt, models[name].settings)
                quality[name].silhouette_keypoint_noise = noise
        error = {name: quality[name].silhouette_keypoint_noise for name in first}

        def with_torso(name: str) -> ArmFit:
            args = (dt, quality[name], radii[name], None, first[name], torsos[name])
            return _fit(models[name], *args, _others(first, torsos, name), error[name])

        fits = each(with_torso, first)
        for name, torso in torsos.items():
            quality[name].torso = {"radius": torso.radius, "axis_offset": torso.offset.tolist()}
        planes = (
            saw_planes({name: fit.joints[:, 2] for name, fit in fits.items()}, up)
            if settings.saw_plane
            else {}
        )
        second = dict(fits)

        def on_plane(name: str) -> ArmFit:
            p = planes[name]
            args = (dt, quality[name], radii[name], (p.normal, p.offset), second[name])
            others = _others(second, torsos, name)
            return _fit(models[name], *args, torsos[name], others, error[name])

        fits.update(each(on_plane, planes))
    return {
        name: _valid_joints(fits.get(name), models[name], quality[name], settings)
        for name in models
    }


def _valid_joints(
    fit: ArmFit | None, recording: ArmRecording, quality: SubjectQuality, settings
) -> tuple[np.ndarray, np.ndarray]:
    """The fitted joints (T, 3, 3), NaN in the frames not valid, and which valid frames the
    model filled (T,). A frame is measured when its keypoints were detected and at least
    ``min_inlier_fraction`` of its depth samples are explained; a run of at most
    ``max_model_gap`` frames without keypoints between measured frames is filled by the fit
    itself — its smooth motion and constant bones carry the joints through — and marked;
    longer runs, and unexplained frames, are invalid. Every frame is invalid without a fit (no
    keypoint with a depth reading in the whole recording: nothing to fit)."""
    T = len(recording)
    if fit is None:
        if T:
            quality.unfitted = recording.joint_readings()
        return np.full((T, 3, 3), np.nan), np.zeros(T, bool)
    quality.model_constants = fit.constants
    quality.model_confidence = float(np.nanmean(fit.inlier_fraction))
    quality.keypoint_noise = fit.pixel_sigma
    quality.shoulder_depth = fit.constants["shoulder_depth"]
    detected = np.isfinite(np.array(recording.keypoints)[:, :, :2]).all(axis=(1, 2))
    explained = np.nan_to_num(fit.inlier_fraction) >= settings.min_inlier_fraction
    measured = detected & explained
    filled = np.zeros(T, bool)
    idx = np.flatnonzero(measured)
    for a, b in itertools.pairwise(idx):
        if 1 < b - a <= settings.max_model_gap + 1 and not detected[a + 1 : b].any():
            filled[a + 1 : b] = True
    joints = fit.joints.copy()
    joints[~(measured | filled)] = np.nan
    return joints, filled


#: Threads fitting the subjects side by side (the fits' compiled kernels release the GIL).
FIT_WORKERS = 2


def _side_by_side(pool: ThreadPoolExecutor, f: Callable, names) -> dict:
    """{name: f(name)}, the names' calls side by side on ``pool`` (each subject's fit
    independent of the others' in one stage; results as one after the other), each thread's
    parallel kernels given its share of the cores."""
    names = list(names)
    share = max(1, numba.config.NUMBA_NUM_THREADS // max(1, min(len(names), FIT_WORKERS)))

    def run(name):
        numba.set_num_threads(share)
        return f(name)

    futures = {name: pool.submit(run, name) for name in names}
    return {name: future.result() for name, future in futures.items()}


def _others(fits: dict[str, ArmFit], torsos: dict, name: str) -> tuple:
    """The other subjects' fits and torsos, occluders of subject ``name``'s arm."""
    return tuple((fits[o], torsos[o]) for o in fits if o != name)


def _radius_prior(
    recording: ArmRecording, radii: dict | None, unmeasured: list[str], taper: dict | None
) -> tuple[dict[str, tuple[float, float]], tuple[str, ...], tuple[float, float] | None]:
    """The subject's radius priors, the constants held and the limbs' taper (None: the
    settings'; the forearm's where its widths measured it). Where the silhouettes gave a width
    (``radii``, :func:`~perception.extraction.limb_widths.measured_radii`), the radii are
    those: the forearm's held where it was measured at its own site — a width is the better
    evidence (within 1–3 % at 640×480; the depth's curvature across a limb moves a wrong
    radius 44–99 % of the way at 3 m, through a 5 cm disparity step) — and estimated about
    its hand's (± :data:`HAND_STAND_IN_SIGMA`) where only the hand's was; the upper arm's held
    where it was measured and estimated where it is only the forearm's over the girth ratio
    (in ``unmeasured``); where none was measured, both an adult's, estimated. (A measured
    forearm estimated too, σ 5 mm, MediaPipe's misplaced keypoints on the shaded side view
    pulled A's from 4.3 cm to 4.9, the drawn 4.0, and its wrists 5.0 → 5.2 cm median.)"""
    prior = dict(recording.settings.radius_prior)
    if radii is None:
        return prior, recording.settings.held, None
    for part, key in (("upper_arm", "upper_arm_radius"), ("forearm", "forearm_radius")):
        prior[key] = (radii[part], prior[key][1])
    held = {"upper_arm_radius"} if "upper_arm" not in unmeasured else set()
    if "forearm" in unmeasured:  # only its hand's width: estimated about it
        prior["forearm_radius"] = (radii["forearm"], HAND_STAND_IN_SIGMA)
    else:
        held.add("forearm_radius")
    # only the forearm's taper is measured (limb_widths.forearm_taper): the upper arm a capsule
    tapers = None if taper is None else (1.0, taper["forearm"])
    return prior, tuple(sorted({*recording.settings.held, *held})), tapers


#: σ [m] of the forearm's radius about its hand's where only the hand's width was measured.
#: Held at the hand's (until session 23), drawn forearms came out up to 0.7 cm thick (drawn
#: hands 0.95–1.2 × the forearm) and their wrists 1–1.5 cm off; estimated about it, drawn
#: seeds 1–45 84 → 86 of 90 within 1 / 3 cm at σ 2.5, 3.5 and 5 mm alike, while MediaPipe's
#: misplaced keypoints on the shaded side view pulled A's forearm from its hand's 4.3 cm
#: further from the drawn 4.0 the larger σ (its wrists 4.8 → 4.9 / 5.0 / 5.2 cm median).
HAND_STAND_IN_SIGMA = 0.0025


def _fit(
    recording,
    dt,
    subject_quality,
    radii,
    plane=None,
    start=None,
    torso=None,
    others=(),
    keypoint_error=None,
):
    """:meth:`ArmRecording.fit` with the subject's length priors, ``radii`` — its radius
    priors and the constants held (:func:`_radius_prior`) — and ``keypoint_error`` (σ_px
    of its keypoints off its limbs' silhouettes, :func:`silhouette_noise`); None when one
    of its joints has a depth reading in no frame (nothing to fit: every frame of the
    subject is invalid)."""
    if not recording.fittable:
        return None
    radius_prior, held, taper = radii
    return recording.fit(
        dt,
        subject_quality.length_priors,
        radius_prior,
        plane,
        start,
        torso,
        others,
        held,
        taper,
        keypoint_error,
    )


#: [s] how long a keypoint error must last to be the detector's (:func:`silhouette_noise`).
PERSISTENT_SECONDS = 0.5


def silhouette_noise(
    fit: ArmFit, offsets: np.ndarray, depths: np.ndarray, dt: float, settings: ArmFitSettings
) -> float | None:
    """σ_px [px] of the subject's keypoints off its limbs' silhouettes
    (:func:`~perception.arm_model.scales.silhouette_keypoint_noise` over
    :data:`PERSISTENT_SECONDS`), from the offsets [px] and depths [m] (T, k) at the
    :data:`~perception.extraction.limb_widths.OFFSET_SITES` of the sites whose depth the
    subject's first ``fit`` explains: within ``inlier_sigmas`` σ_z of its limb's front
    there (the axis' depth between the fitted joints, less the limb's radius at the site).
    A site read on the person in front, or on something behind, is not this limb's outline
    (drawn views along the saw: the covered person's keypoint lines crossing the near
    person's arms put its σ_px at 11 px)."""
    offsets = np.asarray(offsets, dtype=float).reshape(-1, len(OFFSET_SITES))
    depths = np.asarray(depths, dtype=float).reshape(offsets.shape)
    first, second, s = (np.array(column) for column in zip(*OFFSET_SITES, strict=True))
    z = fit.joints[..., 2]
    axis = (1.0 - s) * z[:, first] + s * z[:, second]  # (T, k)
    r_u, r_f, _, r_u_end, r_f_end = fit.radii
    radius = np.where(first == 0, r_u + s * (r_u_end - r_u), r_f + s * (r_f_end - r_f))
    front = axis - radius
    explained = np.abs(depths - front) <= settings.inlier_sigmas * settings.depth_sigma(depths)
    window = 2 * max(1, round(0.5 * PERSISTENT_SECONDS / dt)) + 1
    return silhouette_keypoint_noise(np.where(explained, offsets, np.nan), window)
