"""What the extraction tells its user: per-subject quality and the measured body."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from perception.anthropometry import FOREARM_TO_UPPER_ARM, disagreement, fuse, implied_height

#: Why a subject has no keypoint in a frame (:attr:`SubjectQuality.missing`): the backend
#: found no one where the subject was expected in the image, it was expected outside the image,
#: or it was found with all its arm's keypoints below the backend's confidence threshold.
MISSING = ("not found", "out of the image", "low confidence")


@dataclass
class SubjectQuality:
    frames: int = 0
    detected: int = 0
    # frames without a keypoint of the subject, by why (:data:`MISSING`)
    missing: dict[str, int] = field(default_factory=lambda: dict.fromkeys(MISSING, 0))
    valid: int = 0
    model_filled: int = 0  # frames without keypoints carried by the arm model's fit
    longest_gap: int = 0
    limb_radii: dict[str, float] | None = None  # measured [m], None: an adult's were used
    limb_radii_spread: dict[str, float] | None = None  # robust std of the per-frame radii [m]
    #: each limb's radius at its distal joint over the one at its proximal joint, where its
    #: widths near either end measured it (limb_widths.forearm_taper; None: none measured)
    limb_taper: dict[str, float] | None = None
    given_radii: dict[str, float] | None = None  # from subjects.yaml, replacing measured ones
    unmeasured_radii: list[str] = field(default_factory=list)  # not measurable (see line())
    segment_lengths: dict[str, tuple[float, float]] | None = None  # [m] (median, robust std)
    height: float | None = None  # [m] given in subjects.yaml
    shoulder_depth: tuple[float, float] | None = None  # [m] joint behind surface (value, std)
    length_priors: dict[str, tuple[float, float]] | None = None  # [m] from the height
    # the arm model's fitted constants [m] (value, std) and mean per-frame inlier fraction
    model_constants: dict[str, tuple[float, float]] | None = None
    model_confidence: float | None = None
    keypoint_noise: float | None = None  # [px] σ_px the arm model weighed the keypoints with
    # [px] σ_px of the keypoints' offsets from the limbs' silhouettes (None: too few measured)
    silhouette_keypoint_noise: float | None = None
    # the arm model's torso [m]: its radius and its axis's offset from the shoulder joint
    # (optical frame, :class:`perception.arm_model.torso.Torso`)
    torso: dict[str, float | list[float]] | None = None
    # with no arm model fitted: frames in which each joint had a keypoint, and with a reading
    unfitted: dict[str, tuple[int, int]] | None = None

    def _fused(self) -> dict[str, tuple[float, float]] | None:
        if self.segment_lengths is None or self.length_priors is None:
            return None
        return {k: fuse(self.segment_lengths[k], self.length_priors[k]) for k in self.length_priors}

    def body_estimates(self) -> dict:
        """What the extraction estimated of this subject's body (the tracks file's ``S_body``):
        limb radii and segment lengths [m], each with its robust standard deviation."""
        body: dict = {"body_model": "measured" if self.limb_radii is not None else "configured"}
        if self.given_radii:
            body["given_in_subjects_yaml"] = sorted(self.given_radii)
        if self.unmeasured_radii:
            body["not_measurable"] = sorted(self.unmeasured_radii)
        if self.limb_radii is not None:
            spread = self.limb_radii_spread or {}
            body["limb_radius_m"] = {
                k: [v, spread.get(k, float("nan"))] for k, v in self.limb_radii.items()
            }
        if self.limb_taper is not None:
            body["limb_taper"] = dict(self.limb_taper)
        if self.segment_lengths is not None:
            body["segment_length_m"] = {k: list(v) for k, v in self.segment_lengths.items()}
            body["implied_height_m"] = implied_height(self.segment_lengths)
        if self.shoulder_depth is not None:
            body["shoulder_depth_m"] = list(self.shoulder_depth)
        if self.height is not None and self._fused() is not None:
            body["height_m"] = self.height
            body["segment_length_prior_m"] = {k: list(v) for k, v in self.length_priors.items()}
            body["segment_length_used_m"] = {k: list(v) for k, v in self._fused().items()}
        if self.model_constants is not None:
            body["arm_model_m"] = {k: list(v) for k, v in self.model_constants.items()}
            body["arm_model_inlier_fraction"] = self.model_confidence
            body["keypoint_noise_px"] = self.keypoint_noise
            body["silhouette_keypoint_noise_px"] = self.silhouette_keypoint_noise
        if self.torso is not None:
            body["arm_model_torso_m"] = self.torso
        return body

    def prior_conflicts(self) -> list[str]:
        """Segments whose measured length is more than 3 standard deviations from the height's
        prior (a wrong height in subjects.yaml, or a failing extraction)."""
        if self.segment_lengths is None or self.length_priors is None:
            return []
        return [
            k
            for k, prior in self.length_priors.items()
            if disagreement(self.segment_lengths[k], prior) > 3.0
        ]

    def line(self, name: str) -> str:
        """The summary's line of subject ``name``: frames, gaps, the body and its arm model."""
        f = max(self.frames, 1)
        body = self._radii_text() + self._lengths_text() + self._height_text()
        return (
            f"subject {name}: {self.valid}/{self.frames} frames valid ({100 * self.valid / f:.1f} %), "
            f"detected in {self.detected}{self._missing_text()}, {self.model_filled} filled by "
            f"the arm model, longest gap {self.longest_gap} frames; {body}"
        )

    def _missing_text(self) -> str:
        """`` (no keypoint in 7: 5 not found, 2 low confidence)``, or nothing."""
        counts = [f"{n} {why}" for why, n in self.missing.items() if n]
        if not counts:
            return ""
        return f" (no keypoint in {sum(self.missing.values())}: {', '.join(counts)})"

    def _radii_text(self) -> str:
        if self.limb_radii is None:
            return "an adult's limb radii (none measured)"
        given = (
            f" ({', '.join(sorted(self.given_radii))} from subjects.yaml)"
            if self.given_radii
            else ""
        )
        for site in sorted(self.unmeasured_radii):
            stand_in = (
                f"the {'mid-' if 'forearm' in (self.limb_taper or {}) else ''}forearm's / "
                f"{FOREARM_TO_UPPER_ARM}"
                if site == "upper_arm"
                else "the other site's"
            )
            given += f" ({site} not measurable: {stand_in})"
        spread = self.limb_radii_spread or {}
        radii = ", ".join(
            f"{k} {100 * v:.1f} ± {100 * spread.get(k, np.nan):.1f} cm"
            for k, v in self.limb_radii.items()
        )
        taper = "".join(
            f" ({limb} narrowing to {100 * t:.0f} % at its distal joint)"
            for limb, t in (self.limb_taper or {}).items()
        )
        return "measured limb radii " + radii + given + taper

    def _lengths_text(self) -> str:
        text = ""
        if (
            self.segment_lengths
            and np.isfinite([v[0] for v in self.segment_lengths.values()]).all()
        ):
            text += "; segments " + _centimetres(self.segment_lengths)
            text += f" (as a body height: {implied_height(self.segment_lengths):.2f} m)"
        elif self.segment_lengths:
            text += "; segments not measured (no frame with both joints of a segment)"
        if self.model_constants is not None:
            text += "; arm model " + _centimetres(self.model_constants)
            text += f", {100 * (self.model_confidence or 0):.0f} % of the depth samples explained"
            text += f", keypoint noise {self.keypoint_noise:.1f} px"
            if self.silhouette_keypoint_noise is not None:
                text += f" (off the limbs' silhouettes {self.silhouette_keypoint_noise:.1f} px)"
        if self.torso is not None:
            text += f"; torso radius {100 * self.torso['radius']:.1f} cm"
        if self.unfitted is not None:
            never = [joint for joint, (_, read) in self.unfitted.items() if read == 0]
            seen = ", ".join(f"{j} {k} / {r}" for j, (k, r) in self.unfitted.items())
            text += (
                f"; NO ARM MODEL: its {' and '.join(never)} never had a keypoint with a depth "
                f"reading (frames with a keypoint / with its reading: {seen}) — is its arm's "
                "side right, and does the detector find that arm? (subjects.yaml's side; a "
                "detector may label a side view's arms the other way, or put them elsewhere)"
            )
        return text

    def _height_text(self) -> str:
        fused = self._fused() if self.height is not None else None
        if fused is None:
            return ""
        text = (
            f"; height {self.height:.2f} m from subjects.yaml: priors "
            f"{_centimetres(self.length_priors)}, used {_centimetres(fused)}"
        )
        conflicts = self.prior_conflicts()
        if conflicts:
            text += (
                f" — WARNING: measured {', '.join(conflicts)} more than 3 σ from "
                f"the height's prior (is the height right?)"
            )
        return text


@dataclass
class ExtractionReport:
    subjects: dict[str, SubjectQuality]
    dropped_frames: int = 0
    frame: str = "W"
    seeding: str | None = None  # how the subjects were seeded without subjects.yaml

    def summary(self) -> str:
        lines = [] if self.seeding is None else [self.seeding]
        lines += [q.line(n) for n, q in self.subjects.items()]
        lines.append(f"{self.dropped_frames} colour frames dropped (no depth within tolerance)")
        if self.frame == "estimated":
            lines.append(
                "no camera pose: the task frame was estimated from the saw line "
                "(y from A's wrists to B's, z the image's up)"
            )
        elif self.frame != "W":
            lines.append("no camera pose: keypoints are in the camera's optical frame, not W")
        return "\n".join(lines)


def _centimetres(values: dict[str, tuple[float, float]]) -> str:
    """``{name: (value, sd)}`` [m] as "name 32.6 ± 0.6 cm, …"."""
    return ", ".join(f"{k} {100 * m:.1f} ± {100 * sd:.1f} cm" for k, (m, sd) in values.items())
