from __future__ import annotations

import json

import numpy as np
import pytest

from framework.app.run_store import RunStore
from framework.app.runner import run_experiment, run_sweep
from framework.core.config import load_config
from framework.core.errors import RunError
from framework.core.metrics_keys import check_metrics


def fake_metrics(value: float) -> dict:
    axes = {"x": value, "y": value, "z": value}
    robot = {"max_abs_error_m": axes, "rms_error_m": axes, "max_abs_force_n": axes}
    return {
        "stable": True,
        "max_tilt_deg": 1.0,
        "strokes": 2,
        "role_switches": 1,
        "leader_fraction_A": 0.5,
        "cut_depth_m": 0.0,
        "real_time_factor": 2.0,
        "torque_limit_violations": 0,
        "torque_rate_violations": 0,
        "qp_infeasible_ticks": 0,
        "robots": {"A": robot, "B": robot},
    }


def backend(loaded, run_dir, progress):
    """A stand-in for the simulator: writes what a backend must and measures nothing real."""
    np.savez(run_dir / "log.npz", t=np.arange(3.0))
    return fake_metrics(loaded.config.task.desired_force_z)


def failing_backend(loaded, run_dir, progress):
    np.savez(run_dir / "log.npz", t=np.arange(3.0))
    (run_dir / "figures" / "half.png").write_bytes(b"\x89PNG")
    raise RuntimeError("simulated crash mid-run")


def test_run_writes_complete_folder(config_file, tmp_path):
    result = run_experiment(
        load_config(config_file), backend, progress=False, root=tmp_path / "runs"
    )
    names = {p.name for p in result.path.iterdir()}
    assert names == {"config.resolved.yaml", "log.npz", "metrics.json", "figures"}
    assert result.path.name.startswith("unit-")
    assert json.loads((result.path / "metrics.json").read_text())["stable"] is True


def test_exception_mid_run_leaves_nothing(config_file, tmp_path):
    root = tmp_path / "runs"
    with pytest.raises(RuntimeError, match="simulated crash"):
        run_experiment(load_config(config_file), failing_backend, progress=False, root=root)
    assert list(root.iterdir()) == []


def test_incomplete_metrics_rejected_and_discarded(config_file, tmp_path):
    def bad(loaded, run_dir, progress):
        np.savez(run_dir / "log.npz", t=np.arange(3.0))
        m = fake_metrics(0.0)
        del m["robots"]["B"]["rms_error_m"]["z"], m["stable"]
        return m

    root = tmp_path / "runs"
    with pytest.raises(RunError, match=r"stable.*robots\.B\.rms_error_m\.z"):
        run_experiment(load_config(config_file), bad, progress=False, root=root)
    assert list(root.iterdir()) == []


def test_rerun_never_overwrites(config_file, tmp_path):
    loaded = load_config(config_file)
    paths = {run_experiment(loaded, backend, False, tmp_path).path for _ in range(3)}
    assert len(paths) == 3


def test_store_names_are_unique_within_a_second(tmp_path):
    store = RunStore(tmp_path)
    made = []
    for _ in range(2):
        with store.new_run("x"):
            pass
        made.append(store.last_run)
    assert made[0] != made[1] and all(p.is_dir() for p in made)


def test_sweep_summary_and_failed_points(config_file, tmp_path):
    config_file.write_text(
        config_file.read_text() + "sweep:\n  - {task.desired_force_z: [-4, -8]}\n"
    )
    loaded = load_config(config_file)
    result = run_sweep(loaded, backend, progress=False, root=tmp_path / "ok", sweep_figures=None)
    summary = json.loads((result.path / "summary.json").read_text())
    assert [e["parameters"] for e in summary["runs"]] == [
        {"task.desired_force_z": -4},
        {"task.desired_force_z": -8},
    ]
    for entry in summary["runs"]:
        assert (result.path / entry["folder"] / "metrics.json").is_file()
        assert (
            entry["metrics"]["robots"]["A"]["max_abs_error_m"]["z"]
            == entry["parameters"]["task.desired_force_z"]
        )

    calls = []

    def second_fails(loaded, run_dir, progress):
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("boom")
        return backend(loaded, run_dir, progress)

    # a failing point leaves no folder of its own, is listed, and the sweep goes on
    result = run_sweep(
        loaded, second_fails, progress=False, root=tmp_path / "bad", sweep_figures=None
    )
    summary = json.loads((result.path / "summary.json").read_text())
    assert summary["failed"] == [1]
    first, second = summary["runs"]
    assert (result.path / first["folder"] / "metrics.json").is_file()
    assert second["folder"] is None and second["error"] == "RuntimeError: boom"
    assert "metrics" not in second
    assert len([p for p in result.path.iterdir() if p.is_dir()]) == 1


def test_check_metrics_passes_complete():
    assert check_metrics(fake_metrics(1.0))["strokes"] == 2
