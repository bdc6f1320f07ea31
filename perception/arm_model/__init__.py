r"""One model of a subject's arm, fitted to the whole recording by robust least squares.

The arm is three joint centres per frame — shoulder S_t, elbow E_t, wrist W_t [m] in the
camera's optical frame — and five constants of the person: the upper-arm and forearm lengths
L_u, L_f, the limb radii r_u, r_f (each segment a cylinder about the line of its joints) and
ρ_s, how deep the shoulder's centre lies behind the surface seen at its keypoint (a sphere).
All of them are estimated together, over every frame, by minimising

.. math::

    \sum w_i\, ρ\Big(\frac{z_i − \hat z_i(θ)}{σ_z(z_i)}\Big)
    + \sum c_{tj} \Big\|\frac{π(J_{tj}) − k_{tj}}{σ_{px}}\Big\|^2
    + \sum \Big(\frac{|E_t − S_t| − L_u}{σ_L}\Big)^2 + \Big(\frac{|W_t − E_t| − L_f}{σ_L}\Big)^2
    + \sum \Big\|\frac{J_{t+1} − 2J_t + J_{t−1}}{σ_a Δt^2}\Big\|^2 + \text{priors}

* **depth** — pixels sampled along and across each segment of the detected 2D arm (and around
  the shoulder keypoint) read the depth z_i [m] the sensor measured; the model predicts ẑ_i,
  where the pixel's ray enters that segment's cylinder (the shoulder's sphere), so a limb
  slanted toward the camera, a sample off the axis and the limb's radius are all in the model.
  ρ is Cauchy's robust loss: a reading the model cannot explain — the forearm in front of its
  own wrist, a torso in front of an elbow, the other person, the background beside a thin limb
  — costs a bounded amount instead of pulling the joint (occlusion is what the residuals say,
  not a rule). σ_z grows with depth squared (structured-light and stereo sensors). For a
  reading in front of the model's surface, w_i is how likely it is of the limb at all, from
  its silhouette (:func:`silhouette_weight`): a limb stands in front of what is behind it,
  so a reading on a surface with no edge a limb's width apart (:func:`surroundings`), or
  continuous with what is past its edge, is of something wider — the torso the arm is
  hidden behind — and counts little, where Cauchy's loss alone would still pull the limb
  onto it. A reading *behind* the model's surface counts fully (w_i = 1,
  :func:`depth_weight`): the ray went on through where the model puts the limb, which no
  occluder explains — what keeps an arm hidden behind its own torso behind it.
* **2D** — each joint projects onto its detected keypoint (σ_px, weighted by the detector's
  confidence c; σ_px measured from the keypoints' jitter, :mod:`.scales`); a missing
  keypoint has no term.
* **bones** — the segment lengths are constants of the person (σ_L: how much a joint
  centre's distance to the next can change, the shoulder's carried by the girdle).
* **smooth motion** — second differences of every joint (σ_a [m/s²], Δt the frame period),
  which also carries a joint through frames where it was not seen.
* **the torso** — an arm hidden behind its own torso reads the torso in front of it; fitted
  once the arm is (:mod:`perception.arm_model.torso`: a vertical capsule beside the
  shoulder), the torso joins the union of the arm's shapes as an occluder in a second fit,
  so its readings are its own and no longer pull the hidden elbow onto it.
* **priors** — the anthropometric segment lengths (from a given height, else an adult's), and
  adult limb radii and shoulder depth, each a Gaussian.

:meth:`ArmRecording.fit` solves it by Levenberg–Marquardt on iteratively reweighted least
squares (:func:`solve_irls`) with the Jacobian assembled block by block: each frame's joints
touch only their frame's residuals and their neighbours' smoothness terms, the five constants
touch all, so the normal equations are banded in time, bordered by the constants; they are
accumulated row by row straight into that form (:func:`normal_equations`) and solved by a
banded Cholesky factorisation and the constants' Schur complement
(:func:`solve_bordered_banded`). The result holds the fitted constants with
their standard deviation (from the Gauss–Newton covariance at the solution) and, per frame,
the fraction of its depth samples the model explains (``inlier_fraction``): the frame's
confidence.
"""

from perception.arm_model.fit import ArmFit, ArmRecording, fit_arm
from perception.arm_model.geometry import (
    entry_depth,
    entry_depth_gradient,
    sphere_entry_depth,
    sphere_entry_gradient,
)
from perception.arm_model.problem import ArmProblem
from perception.arm_model.samples import (
    DepthSamples,
    sample_depths,
    silhouette_weight,
    surface_lift,
    surroundings,
)
from perception.arm_model.settings import CONSTANTS, ArmFitSettings
from perception.arm_model.solver import (
    BANDWIDTH,
    depth_weight,
    normal_equations,
    robust_cost,
    solve_banded_spd,
    solve_bordered_banded,
    solve_irls,
)
from perception.arm_model.start import RAY_SEARCH, search_along_rays
from perception.arm_model.torso import Torso, fit_torso, torso_depth

__all__ = [
    "BANDWIDTH",
    "CONSTANTS",
    "RAY_SEARCH",
    "ArmFit",
    "ArmFitSettings",
    "ArmProblem",
    "ArmRecording",
    "DepthSamples",
    "Torso",
    "depth_weight",
    "entry_depth",
    "entry_depth_gradient",
    "fit_arm",
    "fit_torso",
    "normal_equations",
    "robust_cost",
    "sample_depths",
    "search_along_rays",
    "silhouette_weight",
    "solve_banded_spd",
    "solve_bordered_banded",
    "solve_irls",
    "sphere_entry_depth",
    "sphere_entry_gradient",
    "surface_lift",
    "surroundings",
    "torso_depth",
]
