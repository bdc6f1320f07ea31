r"""The ``gmr-cds`` stiffness source: a learned CDS profile, scaled into the robot's range.

Each update (every ``update_period`` seconds):

1. **Input map.** The robot's TCP position p in W gives the model input u = scale ⊙ p_inputs +
   offset, the subject's wrist coordinates (the model's ``inputs``: (y, z) or y) in the
   demonstration's task frame. ``input_map: auto`` (the default) derives it from the robot's
   planned path (``SourceContext.planned_path``) and the model's input box
   (``input_min``/``input_max``): an axis along which the planned path moves more than
   ``AUTO_RANGE_MIN`` (the stroke, y) maps the path's range onto the demonstrated range; an
   axis it hardly moves along (z) maps the path's mean onto the centre of the demonstrated
   range. Without a planned path the map is the identity. An explicit map gives, per axis, a
   robot range, a centre, or a scale and offset (:class:`AxisMapParams`).
2. **GMR.** K_h = decode(GMR(u)) — the reproduction of the human CDS [N/m, at the demonstration's
   A_cc].
3. **CMS scaling.** K = c K_h with c chosen so that the demonstrated mean of K_h along
   ``cms.reference_axis`` becomes ``cms.target_mean`` (800 N/m by default: the paper's constant
   value); then clipped to [``cms.k_min``, ``cms.k_max``] (eigenvalues for a full matrix).
4. **Axis selection.** Axes in ``transfer`` take the learned diagonal entries; the others the
   ``fixed`` values (the paper: transfer y, x = 0, z = 800 N/m). With all three axes
   transferred the full learned matrix is used.

Every tick the output follows the target through a first-order filter (time constant
``filter_time_constant``) whose *increases* are rate limited to ``max_increase_rate`` [N/m/s]
(on the eigenvalues of the step): stiffness increases are what can destabilise a
variable-impedance loop; decreases pass unlimited.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

import numpy as np
import pydantic
from numba import njit
from pydantic import NonNegativeFloat, PositiveFloat

from framework.core.config.loader import ConfigPath
from framework.core.stiffness_source import SourceContext, StiffnessSource
from learning.errors import LearningError
from learning.model_file import load_model
from learning.spd import decode

AXIS = {"x": 0, "y": 1, "z": 2}
Axis = Literal["x", "y", "z"]


class CMSParams(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    reference_axis: Axis = "y"
    target_mean: PositiveFloat = 800.0  # [N/m]
    k_min: NonNegativeFloat = 50.0  # [N/m]
    k_max: PositiveFloat = 3000.0  # [N/m]


class AxisMapParams(pydantic.BaseModel):
    """One axis of the map robot TCP → demonstration wrist; give at most one of the forms.

    * ``robot_range: [lo, hi]`` — affine map of that robot range onto the model's
      ``input_min..input_max`` on this axis (the stroke of the robot onto the human's);
    * ``robot_centre: c`` — shift only: c maps onto the centre of the model's range;
    * ``scale``, ``offset`` — u = scale·p + offset explicitly (default: identity).
    """

    model_config = pydantic.ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    robot_range: tuple[float, float] | None = None  # [m]
    robot_centre: float | None = None  # [m]
    scale: float = 1.0
    offset: float = 0.0  # [m]

    @pydantic.model_validator(mode="after")
    def _one_form(self) -> AxisMapParams:
        if self.robot_range is not None and self.robot_centre is not None:
            raise ValueError("give robot_range or robot_centre, not both")
        if self.robot_range is not None and not self.robot_range[1] > self.robot_range[0]:
            raise ValueError("robot_range must be [lo, hi] with hi > lo")
        return self

    def affine(self, model_lo: float, model_hi: float) -> tuple[float, float]:
        """(scale, offset) of u = scale·p + offset."""
        if self.robot_range is not None:
            lo, hi = self.robot_range
            scale = (model_hi - model_lo) / (hi - lo)
            return scale, model_lo - scale * lo
        if self.robot_centre is not None:
            return 1.0, 0.5 * (model_lo + model_hi) - self.robot_centre
        return self.scale, self.offset


class InputMapParams(pydantic.BaseModel):
    """Robot TCP (y, z) in W → demonstration wrist (y, z), axis by axis."""

    model_config = pydantic.ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    y: AxisMapParams = AxisMapParams()
    z: AxisMapParams = AxisMapParams()


#: An axis along which the planned path moves less than this [m] is mapped by its centre.
AUTO_RANGE_MIN = 0.01


class GmrCdsParams(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    model: ConfigPath  # the model file; relative to the config file that names it
    transfer: list[Axis] = ["y"]
    fixed: dict[Axis, NonNegativeFloat] = {"x": 0.0, "z": 800.0}  # [N/m]
    cms: CMSParams = CMSParams()
    input_map: Literal["auto"] | InputMapParams = "auto"
    far_field: Literal["prior", "extrapolate"] = "prior"
    update_period: NonNegativeFloat = 0.01  # [s] between GMR evaluations; 0 = every tick
    filter_time_constant: NonNegativeFloat = 0.05  # [s]; 0 = no filter
    max_increase_rate: PositiveFloat = 5000.0  # [N/m/s]

    @pydantic.model_validator(mode="after")
    def _axes_complete(self) -> GmrCdsParams:
        missing = [a for a in "xyz" if a not in self.transfer and a not in self.fixed]
        if missing:
            raise ValueError(f"axes {missing} are neither in 'transfer' nor in 'fixed'")
        if self.cms.k_min >= self.cms.k_max:
            raise ValueError("cms.k_min must be below cms.k_max")
        return self


class GmrCdsStiffness(StiffnessSource):
    """Learned CDS stiffness (module docstring); ``model`` is loaded at construction."""

    Params = GmrCdsParams
    params: GmrCdsParams

    def __init__(self, params: GmrCdsParams, context: SourceContext):
        super().__init__(params, context)
        path = Path(params.model)
        self.model = load_model(path if path.is_absolute() else context.config_dir / path)
        self.gmr = self.model.gmr()
        ref = AXIS[params.cms.reference_axis]
        self.cms_gain = params.cms.target_mean / float(self.model.mean_stiffness[ref, ref])
        self.input_axes = np.array([AXIS[name] for name in self.model.inputs])
        self.input_map = self._input_map(params.input_map, context.planned_path)
        maps = [
            self.input_map[name].affine(lo, hi)
            for name, lo, hi in zip(
                self.model.inputs, self.model.input_min, self.model.input_max, strict=True
            )
        ]
        self.input_scale = np.array([m[0] for m in maps])
        self.input_offset = np.array([m[1] for m in maps])
        self._far_field_prior = params.far_field == "prior"
        self._transfer_all = set(params.transfer) == set(AXIS)
        self._transferred = np.array([axis in params.transfer for axis in AXIS])
        self._fixed = np.array([params.fixed.get(axis, 0.0) for axis in AXIS], dtype=float)
        # read every tick: plain attributes, not the (slower) pydantic model's
        self._update_period = params.update_period
        self._filter_time_constant = params.filter_time_constant
        self._max_increase_rate = params.max_increase_rate
        self.reset()

    def _input_map(self, given, planned: np.ndarray | None) -> dict[str, AxisMapParams]:
        """The per-axis map of step 1 (module docstring)."""
        if given != "auto":
            return {name: getattr(given, name) for name in self.model.inputs}
        if planned is None:
            return {name: AxisMapParams() for name in self.model.inputs}
        out = {}
        for name in self.model.inputs:
            values = np.asarray(planned, dtype=float)[:, AXIS[name]]
            lo, hi = float(values.min()), float(values.max())
            out[name] = (
                AxisMapParams(robot_range=(lo, hi))
                if hi - lo > AUTO_RANGE_MIN
                else AxisMapParams(robot_centre=float(values.mean()))
            )
        return out

    def describe_input_map(self) -> str:
        """One line per input: robot TCP coordinate → demonstrated wrist coordinate."""
        lines = []
        for name, scale, offset, lo, hi in zip(
            self.model.inputs,
            self.input_scale,
            self.input_offset,
            self.model.input_min,
            self.model.input_max,
            strict=True,
        ):
            spec = self.input_map[name]
            how = (
                "robot range [{:.3f}, {:.3f}] m".format(*spec.robot_range)
                if spec.robot_range is not None
                else f"robot centre {spec.robot_centre:.3f} m"
                if spec.robot_centre is not None
                else "explicit scale/offset"
            )
            lines.append(
                f"{name}: wrist = {scale:.4g}·tcp {offset:+.4f} m ({how} → demonstrated "
                f"[{lo:.3f}, {hi:.3f}] m)"
            )
        return "; ".join(lines)

    def reset(self) -> None:
        self._target: np.ndarray | None = None
        self._output: np.ndarray | None = None
        self._last_update = -np.inf
        self._last_t: float | None = None

    def model_input(self, position: np.ndarray) -> np.ndarray:
        """u = scale ⊙ p_inputs + offset (I,) [m]."""
        return (
            self.input_scale * np.asarray(position, dtype=float)[self.input_axes]
            + self.input_offset
        )

    def inside_data(self, position: np.ndarray) -> bool:
        """Whether the TCP ``position`` maps inside the demonstrated input box."""
        return bool(self.gmr.box_distance(self.model_input(position)[None])[0] == 0.0)

    def target(self, position: np.ndarray) -> np.ndarray:
        """Steps 1–4 of the module docstring, without the filter: K (3, 3) [N/m]."""
        u = self.model_input(position)[None]
        if not math.isfinite(u.sum()):
            raise LearningError(f"the TCP position {position} is not finite")
        vec = self.gmr.mean(u, self._far_field_prior)[0]
        cms = self.params.cms
        if self.model.representation == "cholesky" and not self._transfer_all:
            return cholesky_diagonal_target(
                vec, self.cms_gain, self._transferred, self._fixed, cms.k_min, cms.k_max
            )
        K = self.cms_gain * decode(vec, self.model.representation)
        if self._transfer_all:
            w, V = np.linalg.eigh(0.5 * (K + K.T))
            return (V * np.clip(w, cms.k_min, cms.k_max)) @ V.T
        # K's diagonal is its symmetric part's: no symmetrisation needed
        learned = np.clip(np.diagonal(K), cms.k_min, cms.k_max)
        return np.diag(np.where(self._transferred, learned, self._fixed))

    def stiffness(self, position: np.ndarray, t: float) -> np.ndarray:
        if self._target is None or t - self._last_update >= self._update_period:
            self._target = self.target(position)
            self._last_update = t
        if self._output is None:
            self._output = self._target.copy()
            self._last_t = t
            return self._output
        dt = max(t - self._last_t, 0.0)
        self._last_t = t
        tau = self._filter_time_constant
        alpha = 1.0 if tau == 0 else min(1.0, dt / tau)
        output = np.empty((3, 3))  # a new array each tick: the caller may keep the last
        filter_step(self._output, self._target, alpha, self._max_increase_rate * dt, output)
        self._output = output
        return output


@njit(cache=True)
def cholesky_diagonal_target(vec, gain, transferred, fixed, k_min, k_max):
    """Steps 3–4 for a Cholesky-vector GMR output and a partial transfer, in one call: the
    diagonal K (3, 3) [N/m] with K_ii = clip(c Σ_k L_ik², k_min, k_max) on the transferred
    axes (K_h = L Lᵀ, ``vec`` = [l11, l21, l22, l31, l32, l33]) and ``fixed`` on the others."""
    learned = (
        vec[0] * vec[0],
        vec[1] * vec[1] + vec[2] * vec[2],
        vec[3] * vec[3] + vec[4] * vec[4] + vec[5] * vec[5],
    )
    out = np.zeros((3, 3))
    for i in range(3):
        out[i, i] = min(max(gain * learned[i], k_min), k_max) if transferred[i] else fixed[i]
    return out


@njit(cache=True)
def filter_step(
    output: np.ndarray, target: np.ndarray, alpha: float, limit: float, out: np.ndarray
) -> None:
    """K + min(α (K_target − K), limit) on the eigenvalues of the step (3, 3) [N/m], into
    ``out`` (passed in: an array a compiled call returns costs more to box than the call).

    Increases are capped at ``limit`` [N/m], decreases pass. For a diagonal step the
    eigenvalues are its diagonal (no decomposition; compiled: it runs every tick).
    """
    step = alpha * (target - output)
    diagonal = True
    for i in range(3):
        for j in range(3):
            if i != j and step[i, j] != 0.0:
                diagonal = False
    if diagonal:
        out[:] = output
        for i in range(3):
            out[i, i] += min(step[i, i], limit)
        return
    w, V = np.linalg.eigh(0.5 * (step + step.T))
    out[:] = output + (V * np.minimum(w, limit)) @ V.T
