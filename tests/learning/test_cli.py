from __future__ import annotations

import numpy as np

from framework.npz_io import read_npz
from tests.framework.test_cli import stiffcast


def test_cds_learn_predict_plot(tracks_file, tmp_path):
    out = stiffcast("cds", str(tracks_file), "-o", str(tmp_path / "cds.npz"))
    assert out.returncode == 0, out.stderr
    cds = read_npz(tmp_path / "cds.npz")
    assert cds["A_K"].shape[1:] == (3, 3) and cds["B_valid"].all() and float(cds["acc"]) == 400.0

    model = tmp_path / "model_A.npz"
    out = stiffcast("learn", str(tracks_file), "--subject", "A", "-o", str(model),
                    "--representation", "spd", "--components", "5", "-q")  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "components K = 5" in out.stdout and "BIC" in out.stdout and "RMSE" in out.stdout

    queries = tmp_path / "q.npy"
    np.save(queries, np.array([[-0.5, 1.04], [-0.4, 1.05]]))
    out = stiffcast("predict", str(model), str(queries), "-o", str(tmp_path / "K.npy"))
    assert out.returncode == 0, out.stderr
    K = np.load(tmp_path / "K.npy")
    assert K.shape == (2, 3, 3) and np.all(np.linalg.eigvalsh(K) > 0)

    out = stiffcast(
        "plot-stiffness", str(model), "--tracks", str(tracks_file), "-o", str(tmp_path / "fig")
    )
    assert out.returncode == 0, out.stderr
    assert {p.name for p in (tmp_path / "fig").iterdir()} == {
        "cds_ellipses_yz.png",
        "cds_axis_profiles.png",
    }


def test_bad_inputs_exit_nonzero_with_the_file_named(tracks_file, tmp_path):
    out = stiffcast(
        "learn", str(tracks_file), "--subject", "C", "-o", str(tmp_path / "m.npz"), "-q"
    )
    assert out.returncode == 1 and "no subject 'C'" in out.stderr
    assert not (tmp_path / "m.npz").exists()
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"garbage")
    out = stiffcast("cds", str(bad), "-o", str(tmp_path / "c.npz"))
    assert out.returncode == 1 and str(bad) in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "c.npz").exists()
