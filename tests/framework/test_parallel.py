"""Sweeps and campaigns on every executor: same results as serial, resume, crashes reported."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from framework.app.campaign import draw_episode, run_campaign
from framework.app.executor import PoolExecutor, RayExecutor, SerialExecutor, make_executor
from framework.app.runner import run_sweep
from framework.core.config import load_config
from framework.core.errors import StiffcastError
from tests.framework.test_run_store import backend as fake_backend

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
TIMING = ("real_time_factor", "wall_time_s")


def short_sweep(tmp_path: Path, forces=(-4.0, -8.0)) -> Path:
    path = tmp_path / "small_sweep.yaml"
    path.write_text(
        f"extends: {CONFIGS / 'e2_constant_y.yaml'}\nname: small_sweep\nduration: 3.0\n"
        f"outputs: {{figures: false}}\nsweep:\n  - {{task.desired_force_z: {list(forces)}}}\n"
    )
    return path


def without_timing(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if k not in TIMING}


def summary_metrics(result) -> list[dict]:
    return [without_timing(e["metrics"]) for e in result.metrics["runs"]]


@pytest.mark.slow
def test_a_process_pool_gives_the_serial_results(tmp_path):
    loaded = load_config(short_sweep(tmp_path))
    serial = run_sweep(loaded, progress=False, root=tmp_path / "serial", executor=SerialExecutor())
    pooled = run_sweep(loaded, progress=False, root=tmp_path / "pool", executor=PoolExecutor(2))
    assert summary_metrics(serial) == summary_metrics(pooled)
    assert [e["parameters"] for e in pooled.metrics["runs"]] == [
        {"task.desired_force_z": -4.0},
        {"task.desired_force_z": -8.0},
    ]
    assert all(
        e["metrics"]["completed"] or "duration" in e["metrics"]["fault"]
        for e in pooled.metrics["runs"]
    )
    saved = json.loads((pooled.path / "summary.json").read_text())
    assert [without_timing(e["metrics"]) for e in saved["runs"]] == summary_metrics(serial)


CALLS: list[float] = []


def counting_backend(loaded, run_dir, progress):
    CALLS.append(loaded.config.task.desired_force_z)
    return fake_backend(loaded, run_dir, progress)


def test_resume_runs_only_the_points_without_a_finished_folder(tmp_path, config_file):
    config_file.write_text(
        config_file.read_text() + "sweep:\n  - {task.desired_force_z: [-4, -8, -10]}\n"
    )
    loaded = load_config(config_file)
    CALLS.clear()
    first = run_sweep(loaded, counting_backend, progress=False, root=tmp_path, sweep_figures=None)
    assert CALLS == [-4, -8, -10]
    # an interrupted sweep: point 1's folder never finished, no summary yet
    second_point = next(first.path.glob("unit-01-*"))
    for f in second_point.iterdir():
        f.unlink() if f.is_file() else [g.unlink() for g in f.iterdir()] or f.rmdir()
    second_point.rmdir()
    (first.path / "summary.json").unlink()
    CALLS.clear()
    resumed = run_sweep(
        loaded, counting_backend, progress=False, sweep_figures=None, resume=first.path
    )
    assert CALLS == [-8]
    assert resumed.path == first.path
    assert [
        e["metrics"]["robots"]["A"]["max_abs_error_m"]["z"] for e in resumed.metrics["runs"]
    ] == [-4, -8, -10]
    # a point whose metrics.json was cut short (a full disk, a kill mid-write) is not done
    third = next(first.path.glob("unit-02-*"))
    (third / "metrics.json").write_text('{"stable": tr')
    (first.path / "summary.json").unlink()
    CALLS.clear()
    again = run_sweep(
        loaded, counting_backend, progress=False, sweep_figures=None, resume=first.path
    )
    assert CALLS == [-10]
    assert again.metrics["failed"] == []
    # a folder of another config is refused
    other = load_config(config_file, ["seed=5"])
    with pytest.raises(StiffcastError, match="another config"):
        run_sweep(other, counting_backend, progress=False, sweep_figures=None, resume=first.path)


@pytest.mark.slow
def test_a_local_ray_cluster_gives_the_serial_results(tmp_path):
    pytest.importorskip("ray")
    loaded = load_config(short_sweep(tmp_path))
    serial = run_sweep(loaded, progress=False, root=tmp_path / "serial", executor=SerialExecutor())
    on_ray = run_sweep(
        loaded, progress=False, root=tmp_path / "ray", executor=RayExecutor(workers=2)
    )
    assert summary_metrics(serial) == summary_metrics(on_ray)


def test_executor_arguments_are_checked():
    assert isinstance(make_executor("pool", 1), SerialExecutor)
    assert isinstance(make_executor("pool", 2), PoolExecutor)
    with pytest.raises(StiffcastError, match="at least 1"):
        make_executor("pool", 0)
    with pytest.raises(StiffcastError, match="--address is for --executor ray"):
        make_executor("pool", 2, "127.0.0.1:6379")


def campaign_file(tmp_path: Path, episodes: int = 4, seed: int = 3) -> Path:
    path = tmp_path / "small_campaign.yaml"
    text = (
        (CONFIGS / "campaign_faults.yaml")
        .read_text()
        .replace("extends: e2_constant_y.yaml", f"extends: {CONFIGS / 'e2_constant_y.yaml'}")
    )
    text = text.replace("../data/", f"{CONFIGS.parent / 'data'}/")
    text = text.replace("episodes: 200", f"episodes: {episodes}").replace(
        "seed: 0", f"seed: {seed}"
    )
    path.write_text(text)
    return path


def test_episodes_draw_what_the_block_says_reproducibly(tmp_path):
    loaded = load_config(campaign_file(tmp_path, episodes=40))
    campaign = loaded.config.campaign
    episodes = [draw_episode(loaded, campaign, i) for i in range(40)]
    assert {e.variant for e in episodes} == {"constant", "learned"}
    for e in episodes:
        d, cfg = e.drawn, e.loaded.config
        assert 0.0 <= d["disturbances.joint_position_noise"] <= 1e-3
        assert 0.0 <= d["disturbances.dropped_tick_probability"] <= 0.05
        assert -0.2 <= cfg.disturbances.payload_mass_error <= 0.2
        assert 0 <= len(cfg.disturbances.impulses) <= 3
        for impulse in cfg.disturbances.impulses:
            assert 0.5 <= impulse.time <= 13.0 and 0.005 <= impulse.duration <= 0.05
            assert np.linalg.norm(impulse.force) <= 50.0 + 1e-9
        if e.variant == "constant":
            k = np.array(cfg.stiffness.A.params["diagonal"])
            assert k[0] == 0.0 and np.all((0.0 <= k) & (k <= 3000.0))
        else:
            assert cfg.stiffness.A.plugin == "gmr-cds" and "stiffness.A.params.diagonal" not in d
    again = [draw_episode(loaded, campaign, i) for i in (7, 3)]  # any order, same draws
    assert again[0].drawn == episodes[7].drawn and again[1].drawn == episodes[3].drawn
    other = load_config(campaign_file(tmp_path, episodes=40, seed=4))
    assert draw_episode(other, other.config.campaign, 7).drawn != episodes[7].drawn


def crashing_backend(loaded, run_dir, progress):
    if loaded.config.seed == CRASHING_SEED[0]:
        raise RuntimeError("deliberate crash")
    return fake_backend(loaded, run_dir, progress)


CRASHING_SEED = [None]


def test_a_campaign_reports_a_crashing_episode(tmp_path):
    loaded = load_config(campaign_file(tmp_path))
    CRASHING_SEED[0] = draw_episode(loaded, loaded.config.campaign, 2).loaded.config.seed
    result = run_campaign(
        loaded, crashing_backend, progress=False, root=tmp_path / "runs", executor=SerialExecutor()
    )
    assert result.crashes == 1 and result.episodes == 4
    crashed = result.summary["episodes"][2]
    assert crashed["crash"] == "RuntimeError: deliberate crash" and crashed["folder"] is None
    assert "| crashed (an exception in the run) | 1 |" in result.report
    assert "deliberate crash" in (result.path / "campaign.md").read_text()
    assert json.loads((result.path / "summary.json").read_text())["episodes"][2]["crash"]


@pytest.mark.slow
def test_a_short_real_campaign_on_two_workers(tmp_path):
    path = campaign_file(tmp_path, episodes=4)
    path.write_text(path.read_text().replace("duration: 14.0", "duration: 4.0"))
    result = run_campaign(
        load_config(path), progress=False, root=tmp_path / "runs", executor=make_executor("pool", 2)
    )
    assert result.crashes == 0
    for e in result.summary["episodes"]:
        m = e["metrics"]
        assert m["torque_limit_violations"] == 0 and m["torque_rate_violations"] == 0
        assert m["joint_limit_violations"] == 0 and e["nonfinite_log_values"] == 0
