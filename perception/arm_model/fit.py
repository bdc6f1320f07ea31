"""One subject's arm over a recording, frame by frame, and its fit: from the start found along
the rays (:mod:`.start`), the solve, the fitted constants and per-frame confidence."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from framework.core.keypoint_tracks import KEYPOINTS
from perception.arm_model.problem import ArmProblem
from perception.arm_model.samples import (
    DepthSamples,
    around_shoulder,
    sample_depths,
    surface_lift,
)
from perception.arm_model.scales import keypoint_noise, motion_acceleration_sigma
from perception.arm_model.settings import CONSTANTS, ArmFitSettings
from perception.arm_model.solver import constant_std, solve_irls
from perception.arm_model.start import search_along_rays
from perception.arm_model.surface import shape_radii
from perception.arm_model.torso import Torso, arm_depth, fit_torso, torso_depth


@dataclass(frozen=True)
class ArmFit:
    """The fitted arm of one subject.

    Attributes:
        joints: (T, 3, 3) shoulder, elbow, wrist [m] in the optical frame (NaN: no frame data).
        constants: name → (value, std) [m] (:data:`CONSTANTS`).
        inlier_fraction: (T,) fraction of the frame's depth samples within
            ``inlier_sigmas`` σ_z of the model (NaN: no samples).
        samples: (T,) depth samples per frame.
        cost: final cost; ``iterations``: function evaluations.
        pixel_sigma: σ_px [px] the keypoints were weighed with (:attr:`ArmProblem.pixel_sigma`).
        taper: (τ_u, τ_f) the limbs' radii at their distal joints over the fitted ones
            (``ArmFitSettings.taper``).
        occluded: whether the subject's torso was an occluder in the fit (``torso``).
    """

    joints: np.ndarray
    constants: dict[str, tuple[float, float]]
    inlier_fraction: np.ndarray
    samples: np.ndarray
    cost: float
    iterations: int
    pixel_sigma: float
    taper: tuple[float, float] = (1.0, 1.0)
    occluded: bool = False

    @property
    def radii(self) -> np.ndarray:
        """The fitted arm's shapes' radii (5,) [m] (:func:`~perception.arm_model.surface.
        shape_radii`: r_u, r_f, the shoulder depth ρ_s, τ_u r_u, τ_f r_f), as
        :func:`~perception.arm_model.torso.arm_depth` takes them."""
        names = ("upper_arm_radius", "forearm_radius", "shoulder_depth")
        return shape_radii([self.constants[n][0] for n in names], self.taper)


class ArmRecording:
    """One subject's arm over a recording, frame by frame, for :meth:`fit`: the detected 2D
    keypoints, a first lift and the depth samples (the depth images themselves are not kept).

    Args:
        intr: (fx, fy, cx, cy) [px].
        settings: noise and prior scales.
    """

    def __init__(
        self, intr: tuple[float, float, float, float], settings: ArmFitSettings | None = None
    ):
        self.intr = intr
        self.settings = settings or ArmFitSettings()
        prior = {**self.settings.length_prior, **self.settings.radius_prior}
        self._c0 = np.array([prior[n][0] for n in CONSTANTS])
        self.keypoints: list[np.ndarray] = []
        self.lifts: list[np.ndarray] = []
        self._samples: list[DepthSamples] = []
        self._around: list[tuple[np.ndarray, np.ndarray]] = []  # per frame: rays, readings

    def add(
        self, keypoints: np.ndarray, depth: np.ndarray, sample_at: np.ndarray | None = None
    ) -> None:
        """Frame ``len(self)``: ``keypoints`` (3, 3) u, v, c as detected (NaN: missing), its
        depth image [m] (NaN: no reading), and where to sample it (``sample_at``, e.g. the
        keypoints smoothed over time; default the detections)."""
        c0 = self._c0
        at = np.asarray(keypoints if sample_at is None else sample_at, float)
        self.keypoints.append(np.asarray(keypoints, float))
        lift = surface_lift(at, depth, self.intr, np.array([c0[4], c0[2], c0[3]]))
        self.lifts.append(lift)
        z = lift[:, 2]
        radius_px = np.array(
            [
                [
                    self.intr[0] * c0[2] / np.nanmean(z[:2]) if np.isfinite(z[:2]).any() else 4.0,
                    self.intr[0] * c0[3] / np.nanmean(z[1:]) if np.isfinite(z[1:]).any() else 3.0,
                ]
            ]
        )
        one = sample_depths(at[None], [depth], *self.intr, self.settings, radius_px)
        self._samples.append(one)
        self._around.append(around_shoulder(at[0, :2], lift[0, 2], depth, self.intr))

    def __len__(self) -> int:
        return len(self.keypoints)

    @property
    def fittable(self) -> bool:
        """Whether every joint has a depth reading in some frame (:meth:`fit` needs it)."""
        return bool(np.isfinite(np.array(self.lifts).reshape(-1, 3, 3)).any(axis=0).all())

    def joint_readings(self) -> dict[str, tuple[int, int]]:
        """For each joint (shoulder, elbow, wrist): the frames in which it had a keypoint, and
        those in which its keypoint also had a depth reading (what :attr:`fittable` needs)."""
        keypoints = np.array(self.keypoints).reshape(-1, 3, 3)
        lifts = np.array(self.lifts).reshape(-1, 3, 3)
        seen = np.isfinite(keypoints[:, :, :2]).all(axis=-1).sum(axis=0)
        read = np.isfinite(lifts).all(axis=-1).sum(axis=0)
        return {joint: (int(seen[j]), int(read[j])) for j, joint in enumerate(KEYPOINTS)}

    def torso(self, fit: ArmFit, up: np.ndarray, frames: int = 120) -> Torso:
        """The subject's torso (:func:`fit_torso`) given its arm ``fit``, from the depth samples
        of at most ``frames`` frames spread over the recording; ``up`` the vertical in the
        optical frame."""
        chosen = np.unique(np.linspace(0, len(self) - 1, min(frames, len(self))).astype(int))
        rays, frame, depth = [], [], []
        for k, t in enumerate(chosen):
            s = self._samples[t]
            around_ray, around_depth = self._around[t]
            rays += [s.ray, around_ray]
            depth += [s.depth, around_depth]
            frame.append(np.full(len(s.depth) + len(around_depth), k))
        ray, depth, frame = np.concatenate(rays), np.concatenate(depth), np.concatenate(frame)
        sigma = self.settings.depth_sigma(depth)
        upper_arm = fit.constants["upper_arm"][0]
        return fit_torso(ray, frame, depth, sigma, fit.joints[chosen], fit.radii, upper_arm, up)

    def fit(
        self,
        dt: float,
        length_prior: dict[str, tuple[float, float]] | None = None,
        radius_prior: dict[str, tuple[float, float]] | None = None,
        plane: tuple[np.ndarray, float] | None = None,
        start: ArmFit | None = None,
        torso: Torso | None = None,
        others: tuple[tuple[ArmFit, Torso], ...] = (),
        held: tuple[str, ...] | None = None,
        taper: tuple[float, float] | None = None,
        keypoint_error: float | None = None,
    ) -> ArmFit:
        """Fit the arm model (module docstring) to every frame added; ``dt`` the frame period
        [s], ``length_prior`` segment-length priors (value, std) [m] replacing the adult
        defaults (from a given body height), ``radius_prior`` the radii and shoulder depth
        (e.g. measured from the silhouettes) replacing the settings', ``plane`` (n, c) the
        plane n·p = c the wrist moves in (:class:`ArmProblem`); ``start`` a fit of the same
        frames to start from — from its joints and its constants, and again with the lengths
        from their priors (a forearm hidden behind the torso, pulled onto it in a fit without
        the torso, was shortened), the fit of lower cost kept; only the wrist is searched for
        again along its ray, as the plane or the torso may move it to its other root;
        ``torso``, with
        ``start``, the subject's torso (:meth:`torso`) placed at the start's shoulders, an
        occluder in front of the arm's shapes wherever it is nearer; ``others``, with
        ``start``, the other subjects' fits of the same frames and their torsos: occluders too
        (one person in front of the other, :func:`occluder_depth`); ``held`` the constants held
        at their prior instead of the settings' (e.g. the radii measured from the silhouettes);
        ``taper`` the limbs' (τ_u, τ_f) instead of the settings' (e.g. measured likewise);
        ``keypoint_error`` σ_px [px] of the keypoints measured elsewhere (their offsets from
        the limbs' silhouettes, :func:`~perception.arm_model.scales.
        silhouette_keypoint_noise`): unless the settings give σ_px, the keypoints are weighed
        by the larger of it and their jitter's (:func:`keypoint_noise`)."""
        keypoints = np.array(self.keypoints).reshape(-1, 3, 3)
        settings = self.settings if held is None else replace(self.settings, held=held)
        if keypoint_error is not None and settings.pixel_sigma is None:
            sigma = max(keypoint_noise(keypoints), keypoint_error)
            settings = replace(settings, pixel_sigma=sigma)
        if taper is not None:
            settings = replace(settings, taper=tuple(float(t) for t in taper))
        if start is not None:
            sigma = motion_acceleration_sigma(start.joints, dt, settings)
            settings = replace(settings, acceleration_sigma=sigma)
        prior = {
            **(length_prior or settings.length_prior),
            **(radius_prior or settings.radius_prior),
        }
        c0 = np.array([prior[n][0] for n in CONSTANTS])
        J0 = np.array(self.lifts).reshape(-1, 3, 3)
        T = len(J0)
        if not self.fittable:
            raise ValueError("no frame has a keypoint with a depth reading")
        for j in range(3):
            for k in range(3):
                ok = np.isfinite(J0[:, j, k])
                J0[:, j, k] = np.interp(np.arange(T), np.flatnonzero(ok), J0[ok, j, k])
        samples = DepthSamples.concatenate(self._samples, list(range(len(self._samples))))
        occluder = None if start is None else occluder_depth(samples, start, torso, others)
        problem = ArmProblem(keypoints, samples, self.intr, dt, settings, prior, plane, occluder)
        result = _best_solution(problem, J0, c0, start)
        J, c = problem.unpack(result.x)
        rz = result.fun[: problem.n_depth]
        inlier = np.abs(rz) < settings.inlier_sigmas
        counts = np.bincount(samples.frame, minlength=T)
        fraction = np.bincount(samples.frame, weights=inlier, minlength=T) / np.maximum(counts, 1)
        fraction[counts == 0] = np.nan
        std = constant_std(result, [n in settings.held for n in CONSTANTS])
        constants = {n: (float(c[i]), float(std[i])) for i, n in enumerate(CONSTANTS)}
        return ArmFit(
            J.copy(),
            constants,
            fraction,
            counts,
            float(result.cost),
            int(result.nfev),
            problem.pixel_sigma,
            settings.taper,
            torso is not None,
        )


def _best_solution(problem: ArmProblem, J0: np.ndarray, c0: np.ndarray, start: ArmFit | None):
    """:func:`solve_irls` from the start found along the rays (:func:`search_along_rays`)
    from the first lifts ``J0`` and the priors ``c0``; with ``start``, from its joints (the
    wrist searched again) and from its constants; from a start fitted without the torso also
    from the length priors again with its shoulder depth (a forearm hidden behind the torso
    may have been shortened, pulled onto it), the solution of lower cost. (From a start
    fitted with the torso — the plane's refit — the priors' start won by more than 0.1 % of
    the cost in 1 of the 90 subjects of drawn seeds 1–45; left out, no joint's median moved
    by more than 0.05 cm there, nor at the printed digit on the covering views, the drawn
    Kinect v1 and the real Kinect recordings, and the fits of a 60 s recording took ≈ 10 %
    less time.)"""
    settings = problem.settings
    if start is None:
        starts = [(search_along_rays(problem, J0, c0), c0)]
    else:
        fitted = np.array([start.constants[n][0] for n in CONSTANTS])
        fitted = np.where([n in settings.held for n in CONSTANTS], c0, fitted)
        lengths_again = np.where([n == "shoulder_depth" for n in CONSTANTS], fitted, c0)
        starts = [
            (search_along_rays(problem, start.joints, c, 1, (2,), follow=True), c)
            for c in ((fitted,) if start.occluded else (fitted, lengths_again))
        ]
    lower, upper = _bounds(problem.T, c0, settings.held)
    tolerance = settings.joint_step_tolerance
    solutions = [
        solve_irls(problem, problem.pack(J, c), lower, upper, step_tol=tolerance) for J, c in starts
    ]
    return min(solutions, key=lambda solution: solution.cost)


def occluder_depth(
    samples: DepthSamples,
    start: ArmFit,
    torso: Torso | None,
    others: tuple[tuple[ArmFit, Torso], ...],
) -> np.ndarray:
    """z [m] per sample where its ray enters something the arm's parameters do not move
    (inf: nothing): the subject's own ``torso`` at ``start``'s shoulders, and each other
    subject's fitted arm and torso (``others``, :func:`~perception.arm_model.torso.arm_depth`):
    a reading of the person in front is theirs, and no longer pulls this arm onto them."""
    ray, frame = samples.ray, samples.frame
    z = np.full(len(samples.depth), np.inf)
    if torso is not None:
        z = np.minimum(z, torso_depth(torso, ray, frame, start.joints[:, 0]))
    for fit, body in others:
        z = np.minimum(z, arm_depth(fit.joints, fit.radii, ray, frame))
        z = np.minimum(z, torso_depth(body, ray, frame, fit.joints[:, 0]))
    return z


def _bounds(T: int, c0: np.ndarray, held: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) of the parameters (9T joint coordinates — the shoulder's as the front of
    its sphere, :class:`ArmProblem` — then :data:`CONSTANTS`) [m]: every joint in front of the
    camera, the constants within an adult's range, the ``held``
    ones fixed at their value in ``c0``."""
    lower = np.full(9 * T + len(CONSTANTS), -np.inf)
    lower[2 : 9 * T : 3] = 0.1
    lower[9 * T :] = [0.1, 0.1, 0.01, 0.01, c0[CONSTANTS.index("upper_arm_radius")]]
    upper = np.full(len(lower), np.inf)
    upper[9 * T :] = [0.6, 0.5, 0.12, 0.1, 0.2]
    for i, name in enumerate(CONSTANTS):
        if name in held:
            lower[9 * T + i] = upper[9 * T + i] = c0[i]
    return lower, upper


def fit_arm(
    keypoints: np.ndarray,
    depths,
    intr: tuple[float, float, float, float],
    dt: float,
    settings: ArmFitSettings | None = None,
    length_prior: dict[str, tuple[float, float]] | None = None,
) -> ArmFit:
    """:class:`ArmRecording` of ``keypoints`` (T, 3, 3) and ``depths`` (T images), fitted."""
    recording = ArmRecording(intr, settings)
    for kp, depth in zip(keypoints, depths, strict=True):
        recording.add(kp, depth)
    return recording.fit(dt, length_prior)
