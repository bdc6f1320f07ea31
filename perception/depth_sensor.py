"""What a real depth camera does to the depth of a scene, for drawn recordings.

A structured-light or active-stereo camera measures disparity d = f·b / Z (f the focal length
[px], b the baseline [m]) and reports Z = f·b / d. Four of its effects matter to an arm a few
pixels wide:

* **noise growing with depth squared**: σ_Z = k·Z² [m] (a disparity error of constant σ_d
  becomes σ_Z = Z² σ_d / (f b));
* **quantisation**: d is resolved to ``subpixel`` px, so Z comes in steps of Z² · subpixel /
  (f b) (Kinect v1 at 3 m: ≈ 3 cm);
* **silhouette edges**: a pixel whose window straddles a depth step of more than
  ``edge_step`` is dropped (``edge_loss``) or reports a mix of the two surfaces — a *flying
  pixel* between them (``edge_mix``);
* **range**: nothing nearer than ``min_range`` or beyond ``max_range``.

Holes where the infrared is absorbed or the pattern is not seen (dark clothes, hair) are drawn
by the recording (``hole_fraction``, ``hole_blob_px``).

The two presets are typical values, not calibrations: ``kinect-v1`` — k = 1.4·10⁻³ /m
(Khoshelham & Elberink 2012), 7.5 cm baseline, 1/8 px disparity, 0.5–4.5 m; ``realsense-d4xx`` —
k ≈ 1·10⁻³ /m, 5 cm baseline, 0.08 px, 0.3–6 m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DepthSensor:
    """The measurement model of one depth camera (module docstring); SI units."""

    noise_per_m2: float  # k of σ_Z = k Z² [1/m]
    baseline: float  # b [m]
    subpixel: float  # disparity resolution [px]
    edge_step: float = 0.05  # [m] a depth step this large makes a silhouette edge
    edge_loss: float = 0.5  # probability an edge pixel has no depth
    edge_mix: float = 0.3  # probability an edge pixel is a flying pixel (a mix)
    min_range: float = 0.5  # [m]
    max_range: float = 4.5  # [m]

    def quantisation_step(self, depth: np.ndarray, fx: float) -> np.ndarray:
        """The depth step [m] between two consecutive disparities at ``depth`` [m]."""
        return depth**2 * self.subpixel / (fx * self.baseline)

    def measure(self, depth: np.ndarray, fx: float, rng: np.random.Generator) -> np.ndarray:
        """The depth image [m] this sensor reports of the true ``depth`` [m] (NaN: no reading)."""
        z = depth + self.noise_per_m2 * depth**2 * rng.normal(size=depth.shape)
        disparity = fx * self.baseline / np.maximum(z, 1e-3)
        z = (
            fx
            * self.baseline
            / np.maximum(np.round(disparity / self.subpixel) * self.subpixel, self.subpixel)
        )
        padded = np.pad(np.nan_to_num(depth, nan=self.max_range + 1.0), 1, mode="edge")
        around = np.stack(
            [
                padded[1:-1, :-2],
                padded[1:-1, 2:],
                padded[:-2, 1:-1],
                padded[2:, 1:-1],
                padded[1:-1, 1:-1],
            ]
        )
        front, back = around.min(axis=0), around.max(axis=0)
        edge = back - front > self.edge_step
        draw = rng.random(depth.shape)
        lost = edge & (draw < self.edge_loss)
        mixed = edge & ~lost & (draw < self.edge_loss + self.edge_mix)
        z = np.where(mixed, front + rng.random(depth.shape) * (back - front), z)
        z[lost | (depth < self.min_range) | (depth > self.max_range) | ~np.isfinite(depth)] = np.nan
        return z


SENSORS = {
    "kinect-v1": DepthSensor(noise_per_m2=1.4e-3, baseline=0.075, subpixel=1 / 8),
    "realsense-d4xx": DepthSensor(
        noise_per_m2=1.0e-3, baseline=0.05, subpixel=0.08, min_range=0.3, max_range=6.0
    ),
}
