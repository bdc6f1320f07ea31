"""The ``stiffcast`` console script, through subprocess, as a user runs it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
SCRIPT = Path(sys.executable).parent / "stiffcast"


def stiffcast(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    cmd = [str(SCRIPT)] if SCRIPT.exists() else [sys.executable, "-m", "framework"]
    return subprocess.run([*cmd, *args], cwd=cwd, capture_output=True, text=True, timeout=600)


def test_validate_bundled_configs():
    for name in ("e1_stiffness_z.yaml", "e2_constant_y.yaml", "demo.yaml"):
        out = stiffcast("validate", f"configs/{name}")
        assert out.returncode == 0, out.stderr
        assert "valid" in out.stdout
    assert "sweep of 6 runs" in stiffcast("validate", "configs/e1_stiffness_z.yaml").stdout


def test_validate_misspelt_key_names_it_and_exits_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    text = (
        (REPO / "configs" / "demo.yaml")
        .read_text()
        .replace("task: {strokes: 3}", "task: {strokez: 3}")
    )
    bad.write_text(
        text.replace("extends: e2_constant_y.yaml", f"extends: {REPO}/configs/e2_constant_y.yaml")
    )
    out = stiffcast("validate", str(bad))
    assert out.returncode == 2
    assert "task.strokez" in out.stderr and "unknown key" in out.stderr
    assert str(bad) in out.stderr
    assert "Traceback" not in out.stderr


def test_bad_override_and_missing_file_exit_2(tmp_path):
    out = stiffcast("validate", "configs/demo.yaml", "--set", "world.wood.friction=-1")
    assert out.returncode == 2 and "world.wood.friction" in out.stderr
    out = stiffcast("validate", str(tmp_path / "none.yaml"))
    assert out.returncode == 2 and "file not found" in out.stderr


def test_list_plugins_shows_origin():
    out = stiffcast("list", "plugins")
    assert out.returncode == 0
    assert "constant" in out.stdout and "built-in framework.stiffness.constant" in out.stdout
    assert "qp-impedance" in out.stdout and "impedance" in out.stdout


@pytest.mark.slow
def test_run_then_report(tmp_path):
    """A run too short to saw its strokes ran (its folder is written) and ended in a fault:
    exit 1, one line saying so."""
    out = stiffcast(
        "run", "configs/demo.yaml", "--set", "duration=2.5", "--root", str(tmp_path), "-q"
    )
    assert out.returncode == 1, out.stderr
    errors = [ln for ln in out.stderr.splitlines() if ln.startswith("stiffcast: error")]
    assert len(errors) == 1 and "ended in a fault (task)" in errors[0]
    assert "duration too short" in errors[0]
    (run,) = list(tmp_path.iterdir())
    assert {p.name for p in run.iterdir()} == {
        "config.resolved.yaml",
        "log.npz",
        "metrics.json",
        "figures",
    }
    assert len(list((run / "figures").glob("*.png"))) == 3
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["torque_limit_violations"] == 0 and metrics["fault_kind"] == "task"
    md = tmp_path / "table.md"
    out = stiffcast("report", str(run), "--markdown", str(md))
    assert out.returncode == 0 and run.name in out.stdout
    assert md.read_text().startswith("| run |")
    out = stiffcast("report", str(tmp_path / "nothing"))
    assert out.returncode == 2 and "nothing does not exist" in out.stderr
    (tmp_path / "empty").mkdir()
    out = stiffcast("report", str(tmp_path / "empty"))
    assert out.returncode == 2 and "neither metrics.json" in out.stderr


def test_stability_command():
    out = stiffcast("stability", "configs/e2_constant_y.yaml", "--samples", "3")
    assert out.returncode == 0, out.stderr
    assert "Λ_yy" in out.stdout and out.stdout.count("yes") == 3


def test_synth_demo_draws_bodies_that_taper_and_flat_forearms(tmp_path):
    """``--drawn --tapered --flat``: a recording of drawn people (their bodies, stance and the
    camera from the seed), their limbs narrowing and their forearms flat; it says so, and its
    depth is not the round bodies' of the same draw."""
    from perception.recording import RecordingFolder

    depths = {}
    for name, shape in (("round", []), ("shaped", ["--tapered", "--flat"])):
        folder = tmp_path / name
        args = ["--drawn", *shape, "--seed", "3", "--duration", "0.3", "-q", "-o", str(folder)]
        out = stiffcast("synth-demo", *args)
        assert out.returncode == 0, out.stderr
        assert (folder / "ground_truth.npz").is_file()
        depths[name] = next(iter(RecordingFolder(folder).frames(color=False))).depth
    assert "drawn bodies, tapered, flat forearms" in out.stdout
    changed = ~np.isclose(depths["round"], depths["shaped"], equal_nan=True)
    assert 0 < changed.mean() < 0.2  # the limbs, not the scene
