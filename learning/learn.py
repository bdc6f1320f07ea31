"""One subject's keypoint tracks → a saved GMR stiffness model (what ``stiffcast learn`` does)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from framework.core.keypoint_tracks import load_tracks
from learning.cds import CDSParameters
from learning.demonstrations import TrainingSet, training_set
from learning.gmr import FitReport, fit_gmm
from learning.model_file import StiffnessModel, file_hash, save_model
from learning.spd import Representation, decode

#: An input whose demonstrated range is below this fraction of the largest input's range is
#: reported as degenerate (a clean sawing wrist varies 2–3 cm in z against ≈ 20 cm in y).
DEGENERATE_INPUT_FRACTION = 0.25


@dataclass(frozen=True)
class InputSpread:
    """Demonstrated range of one input: 2nd–98th percentile span [m]."""

    name: str
    low: float
    high: float

    @property
    def span(self) -> float:
        return self.high - self.low


@dataclass(frozen=True)
class LearnReport:
    fit: FitReport
    reproduction_rmse: float  # RMS of K_gmr − K_demo over the training inputs [N/m], all entries
    reproduction_rmse_yy: float  # the same for K_yy alone [N/m]
    samples: int
    strokes: int
    spreads: tuple[InputSpread, ...] = ()
    inputs_note: str = ""  # why the data chose the inputs ("" when they were given)

    def degenerate_inputs(self) -> list[InputSpread]:
        """Inputs spanning less than :data:`DEGENERATE_INPUT_FRACTION` of the widest one."""
        widest = max((s.span for s in self.spreads), default=0.0)
        return [s for s in self.spreads if s.span < DEGENERATE_INPUT_FRACTION * widest]


def choose_inputs(wrist_yz: np.ndarray) -> tuple[tuple[str, ...], str]:
    """The paper's inputs (y, z) unless z spans less than :data:`DEGENERATE_INPUT_FRACTION` of
    y's range (2nd–98th percentile) in the demonstration — then y alone, since a model of an
    input that hardly varies extrapolates on it wherever the robot's z differs; with the
    reason, in words."""
    low, high = np.percentile(wrist_yz, [2, 98], axis=0)
    span_y, span_z = high - low
    if span_z < DEGENERATE_INPUT_FRACTION * span_y:
        return ("y",), (
            f"inputs y (the demonstration's wrist z spans {100 * span_z:.1f} cm, less "
            f"than {100 * DEGENERATE_INPUT_FRACTION:.0f} % of its y's "
            f"{100 * span_y:.1f} cm; --inputs y,z forces the paper's)"
        )
    return ("y", "z"), (
        f"inputs y, z (the paper's: z spans {100 * span_z:.1f} cm, y {100 * span_y:.1f} cm)"
    )


def learn_subject(
    tracks_path: str | Path,
    subject: str,
    output: str | Path,
    params: CDSParameters = CDSParameters(),  # noqa: B008
    representation: Representation = "cholesky",
    components: int | range = range(2, 11),
    seed: int = 0,
    progress=None,
    inputs: tuple[str, ...] | None = None,
) -> tuple[StiffnessModel, LearnReport, TrainingSet]:
    """Learn and save the model of ``subject`` on the wrist coordinates ``inputs``; returns it
    with a report (fit, reproduction error, the spread of every input, why these inputs) and
    its training set. ``inputs=None`` lets the data choose (:func:`choose_inputs`)."""
    tracks = load_tracks(tracks_path)
    note = ""
    data = None
    if inputs is None:
        data, _ = training_set(tracks, subject, params, representation, inputs=("y", "z"))
        inputs, note = choose_inputs(data.inputs)
    if data is None or data.input_names != tuple(inputs):
        data, _ = training_set(tracks, subject, params, representation, inputs=inputs)
    gmm, fit = fit_gmm(data.data, components, seed=seed, progress=progress)
    model = StiffnessModel(
        gmm=gmm,
        input_dims=np.arange(len(inputs)),
        output_dims=np.arange(len(inputs), len(inputs) + 6),
        representation=representation,
        alpha1=params.alpha1,
        alpha2=params.alpha2,
        acc=params.acc,
        subject=subject,
        source_hash=file_hash(tracks_path),
        input_min=np.percentile(data.inputs, 2, axis=0),
        input_max=np.percentile(data.inputs, 98, axis=0),
        mean_stiffness=data.stiffness.mean(axis=0),
        inputs=tuple(inputs),
    )
    K = decode(model.gmr().predict(data.inputs), representation)
    err = K - data.stiffness
    spreads = tuple(
        InputSpread(name, float(lo), float(hi))
        for name, lo, hi in zip(inputs, model.input_min, model.input_max, strict=True)
    )
    report = LearnReport(
        fit=fit,
        reproduction_rmse=float(np.sqrt(np.mean(err**2))),
        reproduction_rmse_yy=float(np.sqrt(np.mean(err[:, 1, 1] ** 2))),
        samples=len(data.inputs),
        strokes=len(data.strokes),
        spreads=spreads,
        inputs_note=note,
    )
    save_model(model, output)
    return model, report, data
