"""The arm model's constants of the person and its noise and prior scales."""

from __future__ import annotations

from dataclasses import dataclass, field

#: Constants of the person, in the order of the parameter vector's tail.
CONSTANTS = ("upper_arm", "forearm", "upper_arm_radius", "forearm_radius", "shoulder_depth")


@dataclass(frozen=True)
class ArmFitSettings:
    """Noise and prior scales of the arm model (SI units)."""

    pixel_sigma: float = 2.0  # σ_px [px]: the detector's keypoint noise
    depth_sigma_near: float = 0.005  # σ_z = near + per_m2 · z² [m]
    depth_sigma_per_m2: float = 0.003  # [1/m]
    # σ_L [m]: bones are rigid; their joint centres' distance varies only as the girdle
    # carries the shoulder's centre (shrugs, ~1 cm). Measured: 1.5 cm let drawn wrists hidden
    # behind their forearm take the near root (p95 up to 16 cm; 1 cm: ≤ 9.3 cm) and real
    # Kinect forearms vary 1.6× the Kinect skeleton's own spread (1 cm: ≤ 1.5×); 5 mm gave
    # the same on the Kinect, a little better on drawn bodies whose bones are exactly rigid
    bone_sigma: float = 0.01
    acceleration_sigma: float = 15.0  # σ_a [m/s²]
    along: tuple[float, ...] = (0.15, 0.25, 0.35, 0.45, 0.55, 0.65, 0.75, 0.85)  # sample fractions
    across_radii: tuple[float, ...] = (-0.6, 0.0, 0.6)  # sample offsets across, in radii
    shoulder_samples_px: float = 2.0  # half-size of the shoulder's sample square [px]
    # the limb's surroundings are read at these radii from its axis, either side, the
    # nearest to the limb that has a reading (the silhouette contrast: :func:`silhouette_weight`)
    context_radii: tuple[float, ...] = (2.0, 3.0, 4.0, 6.0)
    # the weight of a reading continuous with its surroundings (:func:`silhouette_weight`).
    # Measured: 0 keeps the drawn sawing's limbs hidden behind their own torso off it
    # (seeds 1–5: wrist p95 1.9–7 cm, 3–24 at 0.25) but takes the depth from a real Kinect's
    # arms hanging beside the chest (wrists 4–9 cm, 2.2–5.6 at 0.1)
    continuous_weight: float = 0.1
    inlier_sigmas: float = 3.0  # a sample the model explains is within this many σ_z
    # [m] the fit has converged when a step moves no joint coordinate by more than this.
    # Measured on real Kinect recordings: 0.2 mm stops within 1 mm of the fit run to a
    # 1e-10 relative cost change, in a third of its iterations; 1 mm left shoulders 2–3 mm
    # short of it (a slow slide along the rays)
    joint_step_tolerance: float = 0.0002
    # constants held at their prior's value instead of estimated (see radius_prior)
    held: tuple[str, ...] = ("upper_arm_radius", "forearm_radius", "shoulder_depth")
    length_prior: dict[str, tuple[float, float]] = field(
        default_factory=lambda: {"upper_arm": (0.31, 0.05), "forearm": (0.255, 0.045)}
    )
    # The radii and the shoulder's depth are nearly unobservable in the depth itself: a ray
    # meets the surface at axis − r, so r trades against the axis's depth, and a limb a few
    # pixels wide on a sensor that smooths over ~9 px (Kinect v1 at 3 m) shows no curvature
    # across it. Left free (σ 1.5 cm) they drifted to the 1 cm bound on every real Kinect
    # recording, the joints 3 cm too shallow, and a 3 mm prior did not hold them either (the
    # thousands of samples' small misfits outweigh it); so they are held (``held``) at what
    # was measured (the limbs' silhouette widths, :mod:`perception.extraction`) or at an
    # adult's values.
    radius_prior: dict[str, tuple[float, float]] = field(
        default_factory=lambda: {
            "upper_arm_radius": (0.045, 0.003),
            "forearm_radius": (0.037, 0.003),
            "shoulder_depth": (0.06, 0.005),
        }
    )
