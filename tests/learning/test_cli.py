from __future__ import annotations

import numpy as np

from framework.core.npz_io import read_npz
from tests.framework.test_cli import stiffcast


def test_cds_learn_predict_plot(tracks_file, tmp_path):
    out = stiffcast("cds", str(tracks_file), "-o", str(tmp_path / "cds.npz"))
    assert out.returncode == 0, out.stderr
    cds = read_npz(tmp_path / "cds.npz")
    assert cds["A_K"].shape[1:] == (3, 3) and cds["B_valid"].all() and float(cds["acc"]) == 400.0

    model = tmp_path / "model_A.npz"
    out = stiffcast(
        "learn",
        str(tracks_file),
        "--subject",
        "A",
        "-o",
        str(model),
        "--representation",
        "spd",
        "--components",
        "5",
        "--inputs",
        "y,z",
        "-q",
    )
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
    assert out.returncode == 2 and "no subject 'C'" in out.stderr
    assert not (tmp_path / "m.npz").exists()
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"garbage")
    out = stiffcast("cds", str(bad), "-o", str(tmp_path / "c.npz"))
    assert out.returncode == 2 and str(bad) in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "c.npz").exists()


def test_learn_reports_input_spreads_and_learns_on_y_alone(tracks_file, tmp_path):
    # a sawing wrist hardly moves in z: by default the learner takes y alone and says why ...
    out = stiffcast(
        "learn",
        str(tracks_file),
        "--subject",
        "B",
        "-o",
        str(tmp_path / "auto.npz"),
        "--components",
        "4",
        "-q",
    )
    assert out.returncode == 0, out.stderr
    assert "inputs y (the demonstration's wrist z spans" in out.stdout
    assert "warning" not in out.stderr
    assert [str(n) for n in np.atleast_1d(read_npz(tmp_path / "auto.npz")["inputs"])] == ["y"]
    # ... and forced to the paper's y, z, it warns
    out = stiffcast(
        "learn",
        str(tracks_file),
        "--subject",
        "B",
        "-o",
        str(tmp_path / "yz.npz"),
        "--components",
        "4",
        "--inputs",
        "y,z",
        "-q",
    )
    assert out.returncode == 0, out.stderr
    assert "inputs (2nd–98th percentile): y " in out.stdout and ", z " in out.stdout
    assert "warning: input z spans only" in out.stderr and "--inputs y" in out.stderr
    model = tmp_path / "y.npz"
    out = stiffcast(
        "learn",
        str(tracks_file),
        "--subject",
        "B",
        "-o",
        str(model),
        "--components",
        "4",
        "--inputs",
        "y",
        "-q",
    )
    assert out.returncode == 0, out.stderr
    assert "warning" not in out.stderr
    assert [str(n) for n in np.atleast_1d(read_npz(model)["inputs"])] == ["y"]
    queries = tmp_path / "q.npy"
    np.save(queries, np.array([[0.45], [0.55]]))
    out = stiffcast("predict", str(model), str(queries), "-o", str(tmp_path / "K.npy"))
    assert out.returncode == 0, out.stderr
    assert np.load(tmp_path / "K.npy").shape == (2, 3, 3)


def test_transfer_check_and_stability_follow_the_learned_profile(tmp_path):
    out = stiffcast("transfer-check", "configs/e2_learned_y.yaml", "-o", str(tmp_path))
    assert out.returncode == 0, out.stderr
    assert "input map: y: wrist =" in out.stdout
    assert "path inside the demonstrated data 100 %" in out.stdout
    assert "opposite phase" in out.stdout and "the pulling robot leads 6/6 strokes" in out.stdout
    assert (tmp_path / "transfer_check.png").is_file()
    out = stiffcast("stability", "configs/e2_learned_y.yaml", "--samples", "5")
    assert out.returncode == 0, out.stderr
    rows = [line.split() for line in out.stdout.splitlines() if line.strip().endswith("yes")]
    k_a = np.array([float(r[1]) for r in rows])
    k_b = np.array([float(r[2]) for r in rows])
    assert len(rows) == 5
    # along the first stroke A (pulling) softens from its extended-arm peak while B stiffens
    assert k_a[0] - k_a[-1] > 200.0 and k_b[-1] - k_b[0] > 200.0
