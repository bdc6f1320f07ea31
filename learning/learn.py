"""One subject's keypoint tracks → a saved GMR stiffness model (what ``stiffcast learn`` does)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from framework.keypoint_tracks import load_tracks
from learning.cds import CDSParameters
from learning.demonstrations import TrainingSet, training_set
from learning.gmr import FitReport, fit_gmm
from learning.model_file import StiffnessModel, file_hash, save_model
from learning.spd import Representation, decode


@dataclass(frozen=True)
class LearnReport:
    fit: FitReport
    reproduction_rmse: float  # RMS of K_gmr − K_demo over the training inputs [N/m], all entries
    reproduction_rmse_yy: float  # the same for K_yy alone [N/m]
    samples: int
    strokes: int


def learn_subject(
    tracks_path: str | Path,
    subject: str,
    output: str | Path,
    params: CDSParameters = CDSParameters(),  # noqa: B008
    representation: Representation = "cholesky",
    components: int | range = range(2, 11),
    seed: int = 0,
    progress=None,
) -> tuple[StiffnessModel, LearnReport, TrainingSet]:
    """Learn and save the model of ``subject``; returns it with a report and its training set."""
    tracks = load_tracks(tracks_path)
    data, _ = training_set(tracks, subject, params, representation)
    gmm, fit = fit_gmm(data.data, components, seed=seed, progress=progress)
    model = StiffnessModel(
        gmm=gmm,
        input_dims=np.array([0, 1]),
        output_dims=np.arange(2, 8),
        representation=representation,
        alpha1=params.alpha1,
        alpha2=params.alpha2,
        acc=params.acc,
        subject=subject,
        source_hash=file_hash(tracks_path),
        input_min=np.percentile(data.inputs, 2, axis=0),
        input_max=np.percentile(data.inputs, 98, axis=0),
        mean_stiffness=data.stiffness.mean(axis=0),
    )
    K = decode(model.gmr().predict(data.inputs), representation)
    err = K - data.stiffness
    report = LearnReport(
        fit=fit,
        reproduction_rmse=float(np.sqrt(np.mean(err**2))),
        reproduction_rmse_yy=float(np.sqrt(np.mean(err[:, 1, 1] ** 2))),
        samples=len(data.inputs),
        strokes=len(data.strokes),
    )
    save_model(model, output)
    return model, report, data
