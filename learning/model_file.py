"""The GMR model file (docs/DESIGN.md): one ``.npz`` read with ``allow_pickle=False``.

Arrays: ``priors (K,)``, ``means (K, D)``, ``covariances (K, D, D)``, ``input_dims``,
``output_dims``, ``representation`` ("cholesky" | "spd"), and metadata: ``alpha1``, ``alpha2``,
``acc`` (the CDS parameters the demonstrations were computed with), ``subject``,
``source_hash`` (SHA-256 of the keypoint-tracks file), ``input_min``/``input_max`` (the 2nd and
98th percentiles of the training inputs [m]), ``inputs`` (which wrist coordinates the inputs
are, e.g. ``["y", "z"]``; files without it are ``["y", "z"]``) and ``mean_stiffness`` (mean of
the demonstrated K over the training set, (3, 3) [N/m]) used by the CMS scaling.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from framework.core.npz_io import (
    DataFileError,
    read_npz,
    real_array,
    string_list,
    string_value,
    write_npz,
)
from learning.demonstrations import INPUT_SETS
from learning.errors import LearningError, ModelFileError
from learning.gmr import GMR, GaussianMixtureModel
from learning.spd import REPRESENTATIONS

STIFFNESS_VECTOR_DIM = 6


@dataclass(frozen=True)
class StiffnessModel:
    """A learned GMR model of CDS stiffness and what it was learned from."""

    gmm: GaussianMixtureModel
    input_dims: np.ndarray
    output_dims: np.ndarray
    representation: str
    alpha1: float
    alpha2: float
    acc: float
    subject: str
    source_hash: str
    input_min: np.ndarray
    input_max: np.ndarray
    mean_stiffness: np.ndarray
    inputs: tuple[str, ...] = ("y", "z")

    def gmr(self) -> GMR:
        """The regression, with the demonstrated input box (far-field rule, input floor)."""
        return GMR(
            self.gmm, self.input_dims, self.output_dims, input_box=(self.input_min, self.input_max)
        )


def file_hash(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def save_model(model: StiffnessModel, path: str | Path) -> Path:
    """Write atomically (temp file + rename): a failed save leaves no half-written file."""
    arrays = {
        "priors": model.gmm.priors,
        "means": model.gmm.means,
        "covariances": model.gmm.covariances,
        "input_dims": np.asarray(model.input_dims, dtype=np.int64),
        "output_dims": np.asarray(model.output_dims, dtype=np.int64),
        "representation": np.array(model.representation),
        "alpha1": np.array(model.alpha1),
        "alpha2": np.array(model.alpha2),
        "acc": np.array(model.acc),
        "subject": np.array(model.subject),
        "source_hash": np.array(model.source_hash),
        "input_min": np.asarray(model.input_min, dtype=float),
        "input_max": np.asarray(model.input_max, dtype=float),
        "mean_stiffness": np.asarray(model.mean_stiffness, dtype=float),
        "inputs": np.array(list(model.inputs)),
    }
    return write_npz(path, arrays, compressed=False)


_REQUIRED = (
    "priors",
    "means",
    "covariances",
    "input_dims",
    "output_dims",
    "representation",
    "alpha1",
    "alpha2",
    "acc",
    "subject",
    "source_hash",
    "input_min",
    "input_max",
    "mean_stiffness",
)


def load_model(path: str | Path) -> StiffnessModel:
    """Read and validate a model file.

    Raises:
        ModelFileError: missing file, not an npz, pickled (object) arrays, missing keys, wrong
            shapes or values — the message names the file and the problem.
    """
    path = Path(path)
    try:
        arrays = read_npz(path)
    except DataFileError as exc:
        raise ModelFileError(str(exc)) from None
    missing = [k for k in _REQUIRED if k not in arrays]
    if missing:
        raise ModelFileError(f"{path}: not a stiffcast model file, missing {', '.join(missing)}")
    error = ModelFileError
    input_dims = real_array(arrays, "input_dims", path, error, ndim=1, integer=True)
    output_dims = real_array(
        arrays, "output_dims", path, error, shape=(STIFFNESS_VECTOR_DIM,), integer=True
    )
    scalars = _cds_parameters(arrays, path)
    n_in = len(input_dims)
    input_min = real_array(arrays, "input_min", path, error, shape=(n_in,))
    input_max = real_array(arrays, "input_max", path, error, shape=(n_in,))
    if np.any(input_max < input_min):
        raise ModelFileError(f"{path}: 'input_max' must not be below 'input_min'")
    mean_stiffness = _mean_stiffness(arrays, path)
    representation = string_value(arrays, "representation", path, error)
    if representation not in REPRESENTATIONS:
        raise ModelFileError(
            f"{path}: representation {representation!r} is not one of {REPRESENTATIONS}"
        )
    inputs = _input_names(arrays, path, n_in)
    try:
        gmm = GaussianMixtureModel(
            real_array(arrays, "priors", path, error, ndim=1),
            real_array(arrays, "means", path, error, ndim=2),
            real_array(arrays, "covariances", path, error, ndim=3),
        )
        model = StiffnessModel(
            gmm=gmm,
            input_dims=input_dims,
            output_dims=output_dims,
            representation=representation,
            alpha1=scalars["alpha1"],
            alpha2=scalars["alpha2"],
            acc=scalars["acc"],
            subject=string_value(arrays, "subject", path, error),
            source_hash=string_value(arrays, "source_hash", path, error),
            input_min=input_min,
            input_max=input_max,
            mean_stiffness=mean_stiffness,
            inputs=inputs,
        )
        model.gmr()  # dims consistent with D
    except LearningError as exc:
        raise ModelFileError(f"{path}: {exc}") from None
    return model


def _mean_stiffness(arrays: dict[str, np.ndarray], path: Path) -> np.ndarray:
    """``mean_stiffness`` (3, 3) [N/m], symmetric positive definite (the CMS scaling divides
    by it)."""
    k = real_array(arrays, "mean_stiffness", path, ModelFileError, shape=(3, 3))
    asymmetric = np.abs(k - k.T).max() > 1e-6 * max(1.0, np.abs(k).max())
    if asymmetric or np.linalg.eigvalsh(0.5 * (k + k.T))[0] <= 0:
        raise ModelFileError(
            f"{path}: 'mean_stiffness' must be symmetric positive definite "
            f"(the CMS scaling divides by it)"
        )
    return k


def _input_names(arrays: dict[str, np.ndarray], path: Path, n_in: int) -> tuple[str, ...]:
    """The model's input names, one of :data:`INPUT_SETS`, one per input dimension (files
    written before they were stored: ("y", "z"))."""
    if "inputs" not in arrays:
        inputs: tuple[str, ...] = ("y", "z")
    else:
        inputs = tuple(string_list(arrays, "inputs", path, ModelFileError))
    if inputs not in INPUT_SETS.values() or len(inputs) != n_in:
        raise ModelFileError(
            f"{path}: inputs {list(inputs)} must be one of {list(INPUT_SETS)} "
            f"with one name per input dimension ({n_in})"
        )
    return inputs


def _cds_parameters(arrays: dict[str, np.ndarray], path: Path) -> dict[str, float]:
    """The CDS parameters ``alpha1``, ``alpha2`` [-] and ``acc`` [N/m] the model was learned
    with, each positive."""
    scalars = {
        k: float(real_array(arrays, k, path, ModelFileError, ndim=0))
        for k in ("alpha1", "alpha2", "acc")
    }
    for key, value in scalars.items():
        if value <= 0:
            raise ModelFileError(f"{path}: '{key}' must be positive, got {value}")
    return scalars
