"""Anthropometric priors on a subject's arm by body height H, and their fusion with what the
recording measures.

Segment lengths as fractions of body height are those of Drillis & Contini (1966, *Body segment
parameters*, Rep. 1166-03, New York University School of Engineering and Science), as drawn in
Winter, *Biomechanics and Motor Control of Human Movement* (4th ed., 2009), Fig. 4.1: upper arm
(shoulder joint → elbow) 0.186 H, forearm (elbow → wrist) 0.146 H. An individual's ratio
differs from the table's; :data:`RATIO_SPREAD` (5 % of the length, ≈ 1.6 cm on a 1.75 m
adult's upper arm) is our assumption of that spread between adults, of the order of the
coefficients of variation of arm lengths in anthropometric surveys — not a published value.
"""

from __future__ import annotations

import numpy as np

#: Segment length / body height (Drillis & Contini 1966, Winter 2009 Fig. 4.1).
SEGMENT_FRACTION = {"upper_arm": 0.186, "forearm": 0.146}
#: Relative standard deviation of an adult's segment length about the table's (assumed).
RATIO_SPREAD = 0.05
#: Mid-forearm radius over mid-upper-arm radius of an adult: mid-forearm girth ≈ 25–26 cm
#: against a relaxed upper-arm girth of ≈ 31–33 cm (ANSUR II anthropometric survey means).
FOREARM_TO_UPPER_ARM = 0.8
#: Heights [m] a subjects.yaml ``height`` may give.
HEIGHT_RANGE = (1.0, 2.3)


def segment_length_priors(height: float) -> dict[str, tuple[float, float]]:
    """(mean, standard deviation) [m] of each arm segment's length for body height ``height`` [m]."""
    return {name: (f * height, RATIO_SPREAD * f * height) for name, f in SEGMENT_FRACTION.items()}


def fuse(measured: tuple[float, float], prior: tuple[float, float]) -> tuple[float, float]:
    """Inverse-variance combination of a measured length and its prior, each (value, std) [m]:
    x = (x_m/σ_m² + x_p/σ_p²) / (1/σ_m² + 1/σ_p²), σ = (1/σ_m² + 1/σ_p²)^(-1/2). A measurement
    without a finite positive spread is taken as it is; a missing one leaves the prior."""
    (xm, sm), (xp, sp) = measured, prior
    if not np.isfinite(xm):
        return prior
    if not (np.isfinite(sm) and sm > 0):
        return measured
    wm, wp = 1.0 / sm**2, 1.0 / sp**2
    return (wm * xm + wp * xp) / (wm + wp), (wm + wp) ** -0.5


def implied_height(lengths: dict[str, tuple[float, float]]) -> float:
    """The body height [m] whose table lengths (:data:`SEGMENT_FRACTION`) sum to the measured
    upper arm + forearm — a plausibility check of the extraction, not a measurement of height."""
    total = sum(lengths[name][0] for name in SEGMENT_FRACTION)
    return float(total / sum(SEGMENT_FRACTION.values()))


def disagreement(measured: tuple[float, float], prior: tuple[float, float]) -> float:
    """|x_m − x_p| / √(σ_m² + σ_p²): how many standard deviations apart measurement and prior are."""
    (xm, sm), (xp, sp) = measured, prior
    sm = sm if np.isfinite(sm) else 0.0
    return float(abs(xm - xp) / np.hypot(sm, sp))
