"""The GMR model file (DESIGN.md): one ``.npz`` read with ``allow_pickle=False``.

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

from framework.npz_io import DataFileError, read_npz, write_npz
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
        return GMR(self.gmm, self.input_dims, self.output_dims,
                   input_box=(self.input_min, self.input_max))  # fmt: skip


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


_REQUIRED = ("priors", "means", "covariances", "input_dims", "output_dims", "representation",
             "alpha1", "alpha2", "acc", "subject", "source_hash", "input_min", "input_max",
             "mean_stiffness")  # fmt: skip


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
    try:
        gmm = GaussianMixtureModel(
            arrays["priors"].astype(float),
            arrays["means"].astype(float),
            arrays["covariances"].astype(float),
        )
        representation = str(arrays["representation"])
        if representation not in REPRESENTATIONS:
            raise LearningError(
                f"representation {representation!r} is not one of {REPRESENTATIONS}"
            )
        input_dims, output_dims = (
            arrays["input_dims"].astype(int),
            arrays["output_dims"].astype(int),
        )
        if len(output_dims) != STIFFNESS_VECTOR_DIM:
            raise LearningError(
                f"output_dims must have {STIFFNESS_VECTOR_DIM} entries, got {len(output_dims)}"
            )
        if arrays["input_min"].shape != (len(input_dims),) or arrays["input_max"].shape != (
            len(input_dims),
        ):
            raise LearningError("input_min/input_max must have one entry per input dimension")
        if arrays["mean_stiffness"].shape != (3, 3):
            raise LearningError("mean_stiffness must be 3x3")
        inputs = (
            tuple(str(n) for n in np.atleast_1d(arrays["inputs"]))
            if "inputs" in arrays
            else ("y", "z")
        )
        if inputs not in INPUT_SETS.values() or len(inputs) != len(input_dims):
            raise LearningError(f"inputs {list(inputs)} must be one of {list(INPUT_SETS)} with one "
                                f"name per input dimension ({len(input_dims)})")  # fmt: skip
        model = StiffnessModel(
            gmm=gmm, input_dims=input_dims, output_dims=output_dims, representation=representation,
            alpha1=float(arrays["alpha1"]), alpha2=float(arrays["alpha2"]), acc=float(arrays["acc"]),
            subject=str(arrays["subject"]), source_hash=str(arrays["source_hash"]),
            input_min=arrays["input_min"].astype(float), input_max=arrays["input_max"].astype(float),
            mean_stiffness=arrays["mean_stiffness"].astype(float), inputs=inputs,
        )  # fmt: skip
        model.gmr()  # dims consistent with D
    except LearningError as exc:
        raise ModelFileError(f"{path}: {exc}") from None
    return model
