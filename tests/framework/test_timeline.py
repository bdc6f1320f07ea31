"""``stiffcast view``: a run and a recording on one Rerun timeline, read back with Rerun's own
``rrd`` tool; the stiffness ellipsoid against K; clear errors and no half-written file."""

from __future__ import annotations

import dataclasses
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rerun")

from framework.app.cli import main
from framework.app.timeline import stiffness_ellipsoid, write_timeline
from framework.core.errors import StiffcastError
from framework.core.keypoint_tracks import save_tracks

RERUN = Path(sys.executable).with_name("rerun")
CHUNK = re.compile(r"with (\d+) rows .* - (/\S+) - data columns: \[([^\]]*)\]")


def _rows_per_entity(rrd: Path) -> dict[str, int]:
    """Rows logged per entity path, as ``rerun rrd print`` reads the file back."""
    assert RERUN.is_file() or shutil.which("rerun")
    verify = subprocess.run([str(RERUN), "rrd", "verify", str(rrd)], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr
    out = subprocess.run(
        [str(RERUN), "rrd", "print", str(rrd)], capture_output=True, text=True, check=True
    ).stdout
    rows: dict[str, int] = {}
    for count, path, _ in CHUNK.findall(out):
        rows[path] = rows.get(path, 0) + int(count)
    return rows


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("runs")
    main(["run", "e2_learned_y", "--set", "duration=2.0", "--root", str(root), "-q"])
    (folder,) = root.iterdir()
    return folder


def test_a_run_logs_every_row_of_robots_saw_forces_and_stiffness(run, tmp_path):
    out = tmp_path / "run.rrd"
    assert main(["view", str(run), "-o", str(out)]) == 0
    with np.load(run / "log.npz") as log:
        rows = len(log["t"])
    logged = _rows_per_entity(out)
    for robot in "AB":
        for part in ("links", "tcp", "desired", "force", "stiffness"):
            assert logged[f"/world/robot_{robot}/{part}"] == rows, (robot, part)
        assert logged[f"/plots/K_yy/{robot}"] == rows
    assert logged["/world/saw"] == rows and logged["/world/wood"] == 1
    assert not list(tmp_path.glob(".*.tmp"))


def test_a_recording_logs_its_depth_the_subjects_and_their_cds(tmp_path):
    from perception.synthetic_recording import RenderSpec, write_synthetic_recording

    base = RenderSpec()
    spec = dataclasses.replace(base, motion=dataclasses.replace(base.motion, duration=0.5))
    truth = write_synthetic_recording(tmp_path / "rec", spec, progress=False)
    tracks = save_tracks(truth, tmp_path / "tracks.npz")
    out = tmp_path / "rec.rrd"
    steps = write_timeline(tmp_path / "rec", out, tracks)
    frames = len(truth.subjects["A"].t)
    assert steps == frames
    logged = _rows_per_entity(out)
    assert logged["/world/depth"] == frames
    for name in "AB":
        valid = int(truth.subjects[name].valid.sum())
        assert logged[f"/world/person_{name}/joints"] == valid
        assert logged[f"/world/person_{name}/cds"] == valid


@pytest.mark.parametrize("seed", range(5))
def test_the_ellipsoid_is_k_s_eigenframe_scaled_by_root_k(seed):
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    vectors, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    k = rng.uniform(10.0, 3000.0, 3)
    K = (vectors * k) @ vectors.T
    half, quaternion = stiffness_ellipsoid(K, 0.004)
    R = Rotation.from_quat(quaternion).as_matrix()
    # the ellipsoid R diag(half) R^T: its principal axes and lengths are K's √λ · scale
    shape = R @ np.diag(half**2) @ R.T
    np.testing.assert_allclose(shape, K * 0.004**2, rtol=1e-9, atol=1e-12)
    assert math.isclose(np.linalg.det(R), 1.0, rel_tol=1e-9)


def test_a_folder_that_is_neither_is_an_error_and_writes_nothing(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["view", str(tmp_path / "empty"), "-o", str(tmp_path / "x.rrd")]) == 2
    assert "neither a run folder" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty"]


def test_without_rerun_the_error_names_the_extra(monkeypatch, run, tmp_path):
    monkeypatch.setitem(sys.modules, "rerun", None)
    with pytest.raises(StiffcastError, match=r"pip install 'stiffcast\[view\]'"):
        write_timeline(run, tmp_path / "x.rrd")
