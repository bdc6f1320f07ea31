"""``stiffcast run`` for real robots: the dry run on every bundled config, the confirmation,
what only simulation can run, and a confirmed run on replayed arms."""

from __future__ import annotations

import io
from pathlib import Path

import pytest

from framework.app.cli import main

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
BUNDLED = sorted(p.stem for p in CONFIGS.glob("*.yaml") if not p.stem.startswith("_"))
ROBOTS = "backend.robots={A: {ip: 172.16.0.2}, B: {ip: 172.16.0.3}}"


@pytest.fixture
def no_robot(monkeypatch):
    """Any attempt to open a robot fails the test."""
    import sim.franka

    def connect(*_):
        raise AssertionError("a robot was connected")

    monkeypatch.setattr(sim.franka, "import_pylibfranka", lambda: _NoRobots(connect))


class _NoRobots:
    """pylibfranka whose Robot fails the test."""

    def __init__(self, connect):
        import pylibfranka

        self._real = pylibfranka
        self.Robot = connect

    def __getattr__(self, name):
        return getattr(self._real, name)


@pytest.mark.slow
@pytest.mark.parametrize("name", BUNDLED)
def test_the_dry_run_works_on_every_bundled_config(name, no_robot, capsys, tmp_path):
    code = main(["run", name, "--backend", "franka", "--dry-run", "--root", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "limits in force: torque 87/87/87/87/12/12/12 N·m" in out
    assert "robot A at no address" in out
    assert out.splitlines()[-1] == "dry run: nothing was connected; the sawing axis is stable"
    assert not any(tmp_path.iterdir())  # no run folder


def test_the_dry_run_names_a_robot_that_cannot_reach_its_handle(no_robot, capsys, tmp_path):
    code = main(
        [
            "run",
            "paper_e2_learned",
            "--backend",
            "franka",
            "--dry-run",
            "--set",
            "robots.B.base_position=[0.0, 2.5, 0.0]",  # the handle out of reach
            "--root",
            str(tmp_path),
        ]
    )
    assert code == 2
    assert "robots.B" in capsys.readouterr().err


def test_real_robots_need_a_confirmation(no_robot, monkeypatch, capsys, tmp_path):
    monkeypatch.setattr("sys.stdin", io.StringIO("no\n"))
    code = main(
        ["run", "paper_e2_learned", "--backend", "franka", "--set", ROBOTS, "--root", str(tmp_path)]
    )
    assert code == 2
    assert "without a confirmation" in capsys.readouterr().err  # not a terminal: refused


def test_a_declined_confirmation_starts_nothing(no_robot, monkeypatch, capsys, tmp_path):
    monkeypatch.setattr("sys.stdin", _Terminal("no\n"))
    code = main(
        ["run", "paper_e2_learned", "--backend", "franka", "--set", ROBOTS, "--root", str(tmp_path)]
    )
    captured = capsys.readouterr()
    assert code == 1 and "not started" in captured.err
    assert "move robot A (172.16.0.2) and robot B (172.16.0.3) now?" in captured.out
    assert not any(tmp_path.iterdir())


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.mark.parametrize("command", ["sweep", "campaign"])
def test_sweeps_and_campaigns_are_simulation_only(command, capsys, tmp_path):
    name = "e1_stiffness_z" if command == "sweep" else "paper_sensitivity"
    code = main([command, name, "--set", "backend.kind=franka", "--root", str(tmp_path)])
    assert code == 2
    assert "real robots run one episode at a time" in capsys.readouterr().err


def test_a_dry_run_is_for_real_robots(capsys, tmp_path):
    code = main(["run", "paper_e2_learned", "--dry-run", "--root", str(tmp_path)])
    assert code == 2
    assert "add --backend franka" in capsys.readouterr().err


def test_a_confirmed_run_on_replayed_arms_writes_a_run(monkeypatch, capsys, tmp_path):
    """``run --backend franka --yes`` end to end, the arms replaying 3 s of the same episode
    simulated (sensing the saw with the hands): the run folder, its metrics, the exit code."""
    import pylibfranka

    import sim.franka
    from controllers.robot_model import base_placement
    from framework.core.config import load_config
    from sim.episode import simulate
    from sim.franka_replay import ReplayedFranka

    short = ["duration=3.0", "logging.rate_hz=1000"]
    sim_config = load_config(
        CONFIGS / "paper_e2_learned.yaml", [*short, "backend.saw_sensing=hands"]
    )
    log, _ = simulate(sim_config)
    arms = {}
    for name, ip in (("A", "172.16.0.2"), ("B", "172.16.0.3")):
        robot = getattr(sim_config.config.robots, name)
        rotation = base_placement(robot.base_position, robot.base_yaw_deg).rotation
        arms[ip] = ReplayedFranka(log, name, rotation)

    class _Bindings:
        def Robot(self, ip, realtime):
            assert realtime == pylibfranka.RealtimeConfig.kEnforce
            return arms[ip]

        def __getattr__(self, name):
            return getattr(pylibfranka, name)

    monkeypatch.setattr(sim.franka, "import_pylibfranka", _Bindings)
    args = [
        "run",
        "paper_e2_learned",
        "--backend",
        "franka",
        "--yes",
        "-q",
        "--root",
        str(tmp_path),
    ]
    code = main([*args, *[f"--set={s}" for s in [*short, ROBOTS]]])
    captured = capsys.readouterr()
    assert code == 1 and "duration too short" in captured.err  # 3 s: no stroke completed
    (run,) = tmp_path.iterdir()
    import json

    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["backend"]["kind"] == "franka" and metrics["stable"]
    assert all(arm.finished and arm.stopped for arm in arms.values())
    assert all(len(arm.commands) == 3001 for arm in arms.values())
    assert metrics["robots"]["A"]["max_abs_error_m"]["y"] < 0.03
