from __future__ import annotations

import zipfile

import numpy as np
import pytest

from learning.errors import ModelFileError
from learning.model_file import load_model, save_model
from learning.spd import decode


def test_reproduces_the_demonstrations(models):
    for (subject, rep), (_, model, report, data) in models.items():
        assert report.reproduction_rmse_yy < 10.0, (subject, rep)  # N/m, on K_yy ~ 300–800
        assert report.strokes >= 8
        K = decode(model.gmr().predict(data.inputs), rep)
        assert np.all(np.linalg.eigvalsh(K)[:, 0] > 0)


def test_extrapolation_spd_stays_spd_and_bounded_where_cholesky_does_not(models):
    """Far outside the demonstrated wrist positions, the paper's Cholesky GMR extrapolates L
    linearly (K grows without bound and can lose rank); the log-Euclidean GMR with the
    far-field rule stays SPD and within the demonstrated eigenvalue range."""
    _, chol, _, data = models["A", "cholesky"]
    _, spd, _, _ = models["A", "spd"]
    queries = np.array([[-3.0, 1.0], [2.0, 1.0], [-0.5, 4.0], [-0.5, -2.0]])
    K_chol = decode(chol.gmr().predict(queries), "cholesky")
    K_spd = decode(spd.gmr().predict(queries, far_field="prior"), "spd")
    lam_demo = np.linalg.eigvalsh(data.stiffness)
    lam_spd = np.linalg.eigvalsh(K_spd)
    assert np.all(lam_spd[:, 0] > 0)
    assert np.all(lam_spd >= 0.5 * lam_demo.min()) and np.all(lam_spd <= 2.0 * lam_demo.max())
    lam_chol = np.linalg.eigvalsh(K_chol)
    ratio = lam_chol[:, -1] / lam_chol[:, 0]
    assert lam_chol.max() > 10 * lam_demo.max() or ratio.max() > 1e3  # unbounded or ill-conditioned


def test_model_file_round_trip(models, tmp_path):
    path, model, _, _ = models["B", "spd"]
    loaded = load_model(path)
    for field in ("priors", "means", "covariances"):
        np.testing.assert_array_equal(getattr(loaded.gmm, field), getattr(model.gmm, field))
    assert loaded.representation == "spd" and loaded.subject == "B"
    assert loaded.alpha1 == model.alpha1 and len(loaded.source_hash) == 64
    save_model(loaded, tmp_path / "again.npz")
    np.testing.assert_array_equal(load_model(tmp_path / "again.npz").input_min, model.input_min)


def _rewrite(src, dst, **changes):
    with np.load(src, allow_pickle=False) as d:
        arrays = {k: d[k] for k in d.files}
    arrays.update(changes)
    np.savez(dst, **arrays)
    return dst


def test_tampered_pickled_and_corrupt_files_are_refused(models, tmp_path):
    path = models["A", "cholesky"][0]
    cases = {
        "pickled": ({"subject": np.array([{"evil": 1}], dtype=object)}, "pickled"),
        "shape": ({"means": np.zeros((3, 8))}, "shapes do not match"),
        "priors": ({"priors": np.full(6, 0.5)}, "sum to 1"),
        "rep": ({"representation": np.array("euler")}, "representation"),
        "dims": ({"output_dims": np.arange(2, 7)}, "'output_dims' must be 6"),
        "0-d input_dims": ({"input_dims": np.array(0)}, "'input_dims' must be 1-dimensional"),
        "float input_dims": (
            {"input_dims": np.array([0.0, 1.7])},
            "'input_dims' must hold integers",
        ),
        "vector alpha1": ({"alpha1": np.array([1.0, 2.0])}, "'alpha1' must be 0-dimensional"),
        "string alpha1": ({"alpha1": np.array("two")}, "'alpha1' must hold real numbers"),
        "zero mean K": (
            {"mean_stiffness": np.zeros((3, 3))},
            "'mean_stiffness' must be symmetric positive definite",
        ),
        "NaN mean K": ({"mean_stiffness": np.full((3, 3), np.nan)}, "'mean_stiffness' holds NaN"),
    }
    for name, (change, message) in cases.items():
        bad = _rewrite(path, tmp_path / f"{name}.npz", **change)
        with pytest.raises(ModelFileError, match=message) as err:
            load_model(bad)
        assert str(bad) in str(err.value)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ModelFileError, match="not a readable"):
        load_model(tmp_path / "junk.npz")
    with zipfile.ZipFile(tmp_path / "empty.npz", "w"):
        pass
    with pytest.raises(ModelFileError, match="missing"):
        load_model(tmp_path / "empty.npz")
    with pytest.raises(ModelFileError, match="not found"):
        load_model(tmp_path / "none.npz")


def test_the_data_chooses_the_inputs_by_their_spread():
    """y, z where both vary; y alone where z spans under a quarter of y (and the reason)."""
    from learning.learn import choose_inputs

    rng = np.random.default_rng(0)
    y = rng.uniform(-0.65, -0.35, 400)
    assert choose_inputs(np.column_stack([y, 1.0 + rng.uniform(-0.1, 0.1, 400)]))[0] == ("y", "z")
    inputs, why = choose_inputs(np.column_stack([y, 1.0 + rng.uniform(-0.01, 0.01, 400)]))
    assert inputs == ("y",) and "z spans 1.9 cm" in why and "y,z forces" in why
