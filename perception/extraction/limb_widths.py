"""Limb radii measured from the limbs' widths in the depth image."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from perception.anthropometry import FOREARM_TO_UPPER_ARM
from perception.camera import Intrinsics
from perception.extraction.bones import median_and_spread
from perception.extraction.depth_sampling import window_depths


@njit(cache=True, nogil=True)
def silhouette_sides_px(
    depth: np.ndarray, u: float, v: float, nu: float, nv: float, jump: float, max_px: int
) -> tuple[float, float, bool]:
    """Distances [px] from (u, v) to the depth silhouette's edges along −(nu, nv) and
    +(nu, nv) (a unit direction), and whether both edges step back (to something deeper:
    the surface's own outline, not an occluder's in front of it): pixels are walked both
    ways until the depth jumps by more than ``jump`` [m] from the last valid pixel (an
    edge); single holes are stepped over. Both NaN when a hole wider than
    :data:`MAX_MISSING_PX` pixels, the image border or ``max_px`` comes before an edge on
    either side."""
    h, w = depth.shape
    iu, iv = int(np.rint(u)), int(np.rint(v))
    if not (0 <= iu < w and 0 <= iv < h) or not np.isfinite(depth[iv, iu]):
        return np.nan, np.nan, False
    sides = np.zeros(2)
    back = True
    for side in range(2):
        sign = -1.0 if side == 0 else 1.0
        last = depth[iv, iu]
        found = False
        missing = 0
        for k in range(1, max_px):
            x, y = int(np.rint(u + sign * k * nu)), int(np.rint(v + sign * k * nv))
            if not (0 <= x < w and 0 <= y < h):
                return np.nan, np.nan, False
            d = depth[y, x]
            if not np.isfinite(d):
                missing += 1
                if missing > MAX_MISSING_PX:
                    return np.nan, np.nan, False
                continue
            missing = 0
            if abs(d - last) > jump:
                # an edge persists: the next pixel is beyond the jump too, on the same side
                # (a single pixel's noise, σ ≈ 1.4 cm at 3 m for a 1.5 mm·Z² sensor, is not)
                x2, y2 = (
                    int(np.rint(u + sign * (k + 1) * nu)),
                    int(np.rint(v + sign * (k + 1) * nv)),
                )
                beyond = True
                if 0 <= x2 < w and 0 <= y2 < h and np.isfinite(depth[y2, x2]):
                    beyond = (depth[y2, x2] - last) * (d - last) > 0 and abs(
                        depth[y2, x2] - last
                    ) > jump
                if beyond:
                    sides[side] = k - 0.5
                    back = back and d > last
                    found = True
                    break
                continue
            last = d
        if not found:
            return np.nan, np.nan, False
    return sides[0], sides[1], back


#: Where the forearm's and the hand's widths are measured: the fraction of the 2D segment
#: elbow → wrist.
_WIDTH_SITES = {"forearm": 0.5, "hand": 1.0}


#: Fractions of the 2D segment shoulder → elbow where the upper arm's width is measured (past
#: the deltoid; the median of those measurable in a frame is its radius there).
UPPER_ARM_WIDTH_FRACTIONS = (0.4, 0.5, 0.6, 0.7)


#: Fractions of the 2D segment elbow → wrist where the forearm's width is measured for its
#: taper (clear of the elbow's bend and of the hand; the mid-forearm's site among them).
FOREARM_TAPER_FRACTIONS = (0.25, 0.375, 0.5, 0.625, 0.75)


#: The forearm's sites :func:`limb_silhouettes` measures, toward the wrist, and which of them
#: are :data:`FOREARM_TAPER_FRACTIONS`.
_FOREARM_SITES = tuple(sorted({*_WIDTH_SITES.values(), *FOREARM_TAPER_FRACTIONS}))
_FOREARM_TAPER_SITE = np.isin(_FOREARM_SITES, FOREARM_TAPER_FRACTIONS)


#: The tapers a forearm can have (its radius at the wrist over its radius at the elbow; an
#: adult's wrist girth is 0.55–0.75 of the forearm's largest): outside, not measured.
PLAUSIBLE_TAPER = (0.4, 1.25)


#: Holes (no depth) up to this many pixels wide are stepped over when measuring a width.
MAX_MISSING_PX = 3


#: A width whose two halves (either side of the 2D axis) differ more than this is not used.
MAX_SIDE_RATIO = 1.5


#: A depth step above this between neighbouring pixels is a silhouette edge [m].
EDGE_JUMP = 0.025


#: Fewest width measurements for a subject's measured body; with fewer an adult's radii are used.
MIN_WIDTHS = 8


#: Radii an adult limb can have [m] (forearm and hand: about 2–6 cm).
PLAUSIBLE_RADIUS = (0.015, 0.08)


#: Most a site's per-frame radii may spread (robust std over median) to be one limb's width
#: (measured: 1–7 % where the silhouette is the limb's, 19–44 % where it is not).
MAX_RADIUS_SPREAD = 0.15


def limb_radii(arm: np.ndarray, depth: np.ndarray, intr: Intrinsics) -> dict[str, float]:
    """Each limb's radius [m] from its silhouette in this frame (:func:`limb_silhouettes`)."""
    return limb_silhouettes(arm, depth, intr)[0]


def limb_silhouettes(
    arm: np.ndarray, depth: np.ndarray, intr: Intrinsics
) -> tuple[dict[str, float], np.ndarray, np.ndarray]:
    """The arm's limbs as their silhouettes show them in this frame, from one walk to their
    edges across each segment's sites (:func:`segment_sites`):

    * each limb's radius [m] (NaN where not measurable): the upper arm's the median of its
      sites (:data:`UPPER_ARM_WIDTH_FRACTIONS`) that are measurable — where it is seen
      against a background, not merged with the torso beside it —; the forearm's and the
      hand's at their sites, the forearm's at each of :data:`FOREARM_TAPER_FRACTIONS` too
      (:func:`taper_site`, for :func:`forearm_taper`);
    * at each of :data:`OFFSET_SITES`, the keypoints' offset from the limb's axis [px] (NaN
      where not measurable) and the depth there [m]."""
    radii, offsets, z = segment_sites(arm, depth, intr.fx, 1, 2, _FOREARM_SITES)
    along = dict(zip(_FOREARM_SITES, radii, strict=True))
    out = {name: float(along[f]) for name, f in _WIDTH_SITES.items()}
    upper, offsets_u, z_u = segment_sites(arm, depth, intr.fx, 0, 1, UPPER_ARM_WIDTH_FRACTIONS)
    upper = upper[np.isfinite(upper)]
    out["upper_arm"] = float(np.median(upper)) if len(upper) else np.nan
    out.update({taper_site(f): float(along[f]) for f in FOREARM_TAPER_FRACTIONS})
    taper = _FOREARM_TAPER_SITE
    return out, np.concatenate([offsets_u, offsets[taper]]), np.concatenate([z_u, z[taper]])


def taper_site(fraction: float) -> str:
    """The per-frame radii's key of the forearm's width at ``fraction`` toward the wrist."""
    return f"forearm_at_{fraction:g}"


def segment_sites(
    arm: np.ndarray, depth: np.ndarray, fx: float, i: int, j: int, fractions: tuple[float, ...]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """At each of ``fractions`` s of the 2D segment keypoint i → j, from the silhouette's edges
    a and b px either side of it (:func:`silhouette_sides_px`) and the depth z there (a 3×3
    window's median) [m]:

    * the limb's radius [m]: a cylinder whose front is at z spans w = 2 f r / (z + r)
      pixels — its outline is grazed at its axis' depth —, so r = z h / (1 − h),
      h = (a + b) / 2f (r = z h, the front's depth for the axis', came out r / (z + r)
      short: 2 % for an arm at 2.4 m, drawn forearms 0.06–0.1 cm thin; a 5.1 cm forearm
      before a wall measured 4.7 cm); NaN where not measurable or where the two sides
      differ by more than :data:`MAX_SIDE_RATIO` (the silhouette merges with a surface
      beside the limb on one side: a torso, a saw);
    * how far [px] the segment passes from the limb's axis — the middle of its silhouette,
      (b − a)/2 — divided by √((1 − s)² + s²): a point s of the way between two keypoints
      each off by independent errors of σ px is off by σ √((1 − s)² + s²) across the
      segment; NaN where the silhouette is no limb's own outline: an edge steps forward (an
      occluder's, a person in front) or its radius is outside :data:`PLAUSIBLE_RADIUS`
      (merged with a torso);
    * z.

    All NaN where the segment is shorter than 4 px."""
    (u0, v0), (u1, v1) = arm[i, :2], arm[j, :2]
    du, dv = u1 - u0, v1 - v0
    norm = np.hypot(du, dv)
    if not (np.isfinite(norm) and norm > 4.0):
        nothing = np.full(len(fractions), np.nan)
        return nothing, nothing.copy(), nothing.copy()
    f = np.asarray(fractions, dtype=float)
    share = np.sqrt((1.0 - f) ** 2 + f**2)
    return _segment_sites(depth, u0 + f * du, v0 + f * dv, -dv / norm, du / norm, fx, share)


@njit(cache=True, nogil=True)
def _segment_sites(
    depth: np.ndarray,
    us: np.ndarray,
    vs: np.ndarray,
    nu: float,
    nv: float,
    fx: float,
    share: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`segment_sites` at the sites (us, vs) across (nu, nv)."""
    z = window_depths(depth, us, vs, 1)
    radius = np.full(len(us), np.nan)
    offset = np.full(len(us), np.nan)
    low, high = PLAUSIBLE_RADIUS
    for k in range(len(us)):
        a, b, back = silhouette_sides_px(depth, us[k], vs[k], nu, nv, EDGE_JUMP, 120)
        if not (np.isfinite(a) and np.isfinite(z[k])):
            continue
        h = 0.5 * (a + b) / fx
        r = z[k] * h / (1.0 - h)
        if max(a, b) <= MAX_SIDE_RATIO * min(a, b):
            radius[k] = r
        if back and low <= r <= high:
            offset[k] = 0.5 * (b - a) / share[k]
    return radius, offset, z


#: Where :func:`limb_silhouettes` measures the keypoints' offsets from the limbs' axes, in
#: its order: (first joint, second joint, fraction of the 2D segment between them).
OFFSET_SITES = (
    *((0, 1, f) for f in UPPER_ARM_WIDTH_FRACTIONS),
    *((1, 2, f) for f in FOREARM_TAPER_FRACTIONS),
)


#: Every site whose width :func:`limb_radii` measures.
_ALL_SITES = ("upper_arm", *_WIDTH_SITES, *(taper_site(f) for f in FOREARM_TAPER_FRACTIONS))


def plausible_site_radii(widths: list[dict[str, float]], name: str) -> np.ndarray:
    """One site's per-frame radii [m] that can be a limb's (finite, within
    :data:`PLAUSIBLE_RADIUS`: wider is a silhouette merged with what is behind, narrower one cut
    by an occluder). A frame without the site measured reads as not measured; a site this
    module does not measure is an error."""
    if name not in _ALL_SITES:
        raise ValueError(f"unknown width site {name!r} (the sites: {', '.join(_ALL_SITES)})")
    values = np.array([w.get(name, np.nan) for w in widths], dtype=float)
    low, high = PLAUSIBLE_RADIUS
    return values[np.isfinite(values) & (values >= low) & (values <= high)]


def measured_radius(values: np.ndarray) -> float | None:
    """The median of a site's radii [m], or None when it is not measurable: fewer than
    :data:`MIN_WIDTHS` of them, or spread (robust std) more than :data:`MAX_RADIUS_SPREAD` of
    their median — not one limb's width (a camera seeing the limb end-on, merged silhouettes)."""
    if len(values) < MIN_WIDTHS:
        return None
    median, spread = median_and_spread(values)
    return median if spread <= MAX_RADIUS_SPREAD * median else None


class MeasuredRadii(NamedTuple):
    """One subject's limbs as their silhouettes measured them (:func:`measured_radii`)."""

    #: ``upper_arm``, ``forearm`` (at the elbow where it tapers), ``hand`` [m]; None: none
    radii: dict[str, float] | None
    #: the sites not measurable, which took another's radius (or the girth ratio's)
    unmeasured: list[str]
    #: τ_f, the forearm's radius at the wrist over that at the elbow; None: not measured
    forearm_taper: float | None = None


def measured_radii(
    widths: list[dict[str, float]], given: dict[str, float] | None = None
) -> MeasuredRadii:
    """One subject's limb radii [m] (``upper_arm``, ``forearm``, ``hand``), the medians of its
    per-frame radii, and the sites not measurable (:func:`measured_radius`), which take the
    other site's radius; no radii with neither forearm nor hand measurable nor given.
    Where the forearm's taper τ is measurable (:func:`forearm_taper`), ``forearm`` is its
    radius at the elbow (the mid-forearm's is r (1 + τ)/2).

    The upper arm hangs beside the torso, whose depth is often within an edge step of it, so
    its silhouette merges with the torso's or is cut short by it: measured where enough frames
    see it against a background (the same test as every site's), else the forearm's /
    :data:`FOREARM_TO_UPPER_ARM` (adult mid-forearm girth is ≈ 0.8 of the mid-upper arm's;
    then ``upper_arm`` is among the sites not measurable). Radii in ``given`` (the subject's
    ``subjects.yaml`` ``body``) replace the measured ones."""
    given = given or {}
    measured = {
        name: given.get(name, measured_radius(plausible_site_radii(widths, name)))
        for name in _WIDTH_SITES
    }
    unmeasured = [name for name, radius in measured.items() if radius is None]
    if len(unmeasured) == len(_WIDTH_SITES):
        return MeasuredRadii(None, unmeasured)
    # one site not measurable: the distal arm's other site stands in for it, the nearest
    # thickness of the same subject (an adult's average is further)
    known = next(radius for radius in measured.values() if radius is not None)
    radii = {name: known if radius is None else radius for name, radius in measured.items()}
    upper = given.get("upper_arm", measured_radius(plausible_site_radii(widths, "upper_arm")))
    if upper is None:  # merged with the torso in (nearly) every frame: the girth ratio
        upper = radii["forearm"] / FOREARM_TO_UPPER_ARM
        unmeasured.append("upper_arm")
    radii["upper_arm"] = upper
    taper = None if "forearm" in unmeasured or "forearm" in given else forearm_taper(widths)
    if taper is not None:  # the mid-forearm's radius is r (1 + τ)/2 of the one at the elbow
        radii["forearm"] = 2.0 * radii["forearm"] / (1.0 + taper)
    return MeasuredRadii(radii, unmeasured, taper)


def forearm_taper(widths: list[dict[str, float]]) -> float | None:
    """τ = r(1)/r(0), the forearm's radius at the wrist over that at the elbow: the line
    r(s) = r₀ + k s fitted by least squares to every frame's plausible radii at the
    :data:`FOREARM_TAPER_FRACTIONS` s (those within :data:`MAX_RADIUS_SPREAD` of their
    site's median: a width merged with what is beside the limb is not the limb's), τ =
    (r₀ + k)/r₀. None with fewer than :data:`MIN_WIDTHS` of them at each end's half of the
    sites, or τ outside :data:`PLAUSIBLE_TAPER`."""
    s, r = [], []
    for fraction in FOREARM_TAPER_FRACTIONS:
        values = plausible_site_radii(widths, taper_site(fraction))
        if len(values):
            median = np.median(values)
            values = values[np.abs(values - median) <= MAX_RADIUS_SPREAD * median]
        s += [fraction] * len(values)
        r += list(values)
    s, r = np.array(s), np.array(r)
    middle = np.median(FOREARM_TAPER_FRACTIONS)
    if min((s < middle).sum(), (s > middle).sum()) < MIN_WIDTHS:
        return None
    slope, intercept = np.polyfit(s, r, 1)
    taper = (intercept + slope) / intercept
    low, high = PLAUSIBLE_TAPER
    return float(taper) if low <= taper <= high else None


def limb_radius_spread(widths: list[dict[str, float]], unmeasured: list[str]) -> dict[str, float]:
    """Robust standard deviation (:func:`median_and_spread`) [m] of one subject's per-frame limb
    radii, per site (the upper arm's scaled from the forearm's when its radius is: ``upper_arm``
    in ``unmeasured``, :func:`measured_radii`)."""
    spread = {
        name: median_and_spread(plausible_site_radii(widths, name))[1]
        for name in (*_WIDTH_SITES, "upper_arm")
    }
    if "upper_arm" in unmeasured:
        spread["upper_arm"] = spread["forearm"] / FOREARM_TO_UPPER_ARM
    return spread
