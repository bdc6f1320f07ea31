"""The Franka backend, verified without robots: a replay of a simulated episode's robot states
commands the simulator's torques; every fault ends both arms' control within one tick."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

pylibfranka = pytest.importorskip("pylibfranka")

from controllers.robot_model import PandaModel, base_placement  # noqa: E402
from framework.core.config import load_config  # noqa: E402
from framework.core.errors import StiffcastError  # noqa: E402
from sim.episode import Episode, simulate  # noqa: E402
from sim.franka_replay import ReplayedFranka  # noqa: E402
from tests.sim.short_episodes import assert_limits_respected  # noqa: E402

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
EVERY_TICK = ["logging.rate_hz=1000", "backend.saw_sensing=hands"]
ROBOTS = "backend.robots={A: {ip: replay-A}, B: {ip: replay-B}}"


def _franka(name: str, overrides: list[str]):
    return load_config(CONFIGS / name, [*overrides, "backend.kind=franka", ROBOTS])


def _replayed_arms(log, loaded, clock_starts=(0.0, 0.0)) -> dict[str, ReplayedFranka]:
    arms = {}
    for name, start in zip("AB", clock_starts, strict=True):
        robot = getattr(loaded.config.robots, name)
        rotation = base_placement(robot.base_position, robot.base_yaw_deg).rotation
        arms[f"replay-{name}"] = ReplayedFranka(log, name, rotation, clock_start=start)
    return arms


def _run(loaded, arms):
    episode = Episode(loaded, connect=arms.__getitem__)
    try:
        return episode.run()
    finally:
        episode.close()


@pytest.fixture(scope="module")
def simulated_e2b():
    """A whole E2b episode in PyBullet, sensing the saw with the hands, logged every tick."""
    overrides = EVERY_TICK
    return overrides, simulate(load_config(CONFIGS / "paper_e2_learned.yaml", overrides))


@pytest.mark.slow
def test_a_replay_commands_the_simulators_torques_tick_by_tick(simulated_e2b):
    overrides, (log, metrics) = simulated_e2b
    assert metrics["stable"] and metrics["completed"], metrics["fault"]
    assert_limits_respected(metrics)
    loaded = _franka("paper_e2_learned.yaml", overrides)
    # the two robots' clocks start at different times: the backend aligns them
    arms = _replayed_arms(log, loaded, clock_starts=(1234.5, 17.25))
    replay_log, replay_metrics = _run(loaded, arms)
    ticks = len(log["A_tau"])
    for name in "AB":
        arm = arms[f"replay-{name}"]
        sent = np.array(arm.commands)
        assert len(sent) == ticks + 1  # every tick, then the final zero
        assert arm.finished and arm.stopped
        np.testing.assert_array_equal(sent[-1], 0.0)
        robot = getattr(loaded.config.robots, name)
        model = PandaModel.load(base_placement(robot.base_position, robot.base_yaw_deg))
        gravity = np.array(
            [pin.computeGeneralizedGravity(model.model, model.data, q) for q in log[f"{name}_q"]]
        )
        np.testing.assert_allclose(sent[:-1] + gravity, log[f"{name}_tau"], rtol=0, atol=1e-9)
    # what the framework measures of the run on the arms is what it measured in simulation
    for name in "AB":
        key = f"{name}_reactive_force"
        np.testing.assert_allclose(replay_log[key], log[key], rtol=0, atol=1e-6)
    assert replay_metrics["leaders"] == metrics["leaders"]
    assert replay_metrics["backend"]["stopped"] is None  # still in control when measured
    assert replay_metrics["backend"]["rate_clips"] == 0


# -- faults: each ends both arms' control within one tick ----------------------------------


class _FaultyFranka(ReplayedFranka):
    """A replayed arm that, at row ``at``, shows ``fault`` when read: "error" (libfranka
    reports a reflex), "late" (4 ms since the last state), "lost" (the connection drops),
    "interrupt" (Ctrl-C arrives while waiting for it)."""

    def __init__(self, *args, fault: str, at: int, **kwargs):
        super().__init__(*args, **kwargs)
        self.fault, self.at = fault, at

    def readOnce(self):
        tick = self._row + 1
        if tick == self.at and self.fault == "lost":
            raise pylibfranka.NetworkException("libfranka: UDP receive: Timeout")
        if tick == self.at and self.fault == "interrupt":
            self.fault = "interrupted"  # once
            raise KeyboardInterrupt
        state, period = super().readOnce()
        if tick == self.at and self.fault == "error":
            state.robot_mode = pylibfranka.RobotMode.Reflex
        if tick == self.at and self.fault == "late":
            period = type(period)(0.004)
        return state, period


@pytest.fixture(scope="module")
def short_log():
    """3 s of E2b in PyBullet (through the contact), sensed with the hands, every tick."""
    log, _ = simulate(load_config(CONFIGS / "paper_e2_learned.yaml", [*EVERY_TICK, "duration=3.0"]))
    return log


def _arms_with_fault(log, loaded, faulty: str, fault: str, at: int):
    arms = _replayed_arms(log, loaded)
    robot = arms[f"replay-{faulty}"]
    arms[f"replay-{faulty}"] = _FaultyFranka(log, faulty, robot.base_rotation, fault=fault, at=at)
    return arms


def _assert_both_stopped_at(arms, tick: int):
    """Every arm's commands: the controller's up to ``tick`` − 1, then zero torque with
    motion_finished as the command of ``tick`` (or none, for an arm whose connection is
    lost), and Robot.stop called."""
    for name, arm in arms.items():
        assert arm.stopped, name
        sent = arm.commands
        if getattr(arm, "fault", None) == "lost":
            assert len(sent) == tick and not arm.finished, name
            continue
        assert len(sent) == tick + 1 and arm.finished, (name, len(sent))
        np.testing.assert_array_equal(sent[-1], 0.0)
        assert np.abs(sent[-2]).max() > 0.0  # it was under control until then


@pytest.mark.parametrize(
    ("faulty", "fault", "message"),
    [
        ("A", "error", "robot A: in mode Reflex"),
        ("B", "late", "robot B: late tick, 4.0 ms"),
        ("B", "lost", "robot B: NetworkException"),
    ],
)
def test_a_fault_of_either_arm_stops_both_within_one_tick(short_log, faulty, fault, message):
    loaded = _franka("paper_e2_learned.yaml", [*EVERY_TICK, "duration=3.0"])
    at = 2400  # sawing
    arms = _arms_with_fault(short_log, loaded, faulty, fault, at)
    _, metrics = _run(loaded, arms)
    assert metrics["fault_kind"] == "robot" and message in metrics["fault"]
    assert metrics["backend"]["stopped"] == metrics["fault"]
    _assert_both_stopped_at(arms, at)


def test_ctrl_c_stops_both_arms_within_one_tick(short_log):
    loaded = _franka("paper_e2_learned.yaml", [*EVERY_TICK, "duration=3.0"])
    arms = _arms_with_fault(short_log, loaded, "A", "interrupt", 1500)
    episode = Episode(loaded, connect=arms.__getitem__)
    with pytest.raises(KeyboardInterrupt):
        try:
            episode.run()
        finally:
            episode.close()
    assert episode.world.stopped == "interrupted (Ctrl-C)"
    _assert_both_stopped_at(arms, 1500)  # A is read again for its last command


def test_a_non_finite_torque_from_a_plugin_stops_both_arms_within_one_tick(short_log):
    loaded = _franka("paper_e2_learned.yaml", [*EVERY_TICK, "duration=3.0"])
    arms = _replayed_arms(short_log, loaded)
    episode = Episode(loaded, connect=arms.__getitem__)
    at = 2200
    controller = episode.arms[1].controller
    compute = controller.compute
    controller.compute = lambda state, ref, K: (
        np.full(7, np.nan) if state.t >= at * episode.dt - 1e-9 else compute(state, ref, K)
    )
    try:
        _, metrics = episode.run()
    finally:
        episode.close()
    assert metrics["fault_kind"] == "plugin" and "non-finite torque" in metrics["fault"]
    _assert_both_stopped_at(arms, at)


def test_clocks_that_drift_apart_stop_both_arms(short_log):
    loaded = _franka("paper_e2_learned.yaml", [*EVERY_TICK, "duration=3.0"])
    arms = _replayed_arms(short_log, loaded)
    arms["replay-B"].period = 0.00105  # B's clock runs 5 % fast: 3 ms apart after 60 ticks
    _, metrics = _run(loaded, arms)
    assert metrics["fault_kind"] == "robot" and "clocks differ" in metrics["fault"]
    assert all(arm.finished and arm.stopped for arm in arms.values())


# -- start-up --------------------------------------------------------------------------------


def test_an_arm_away_from_the_start_pose_is_refused_before_torque_control(short_log):
    loaded = _franka("paper_e2_learned.yaml", [*EVERY_TICK, "duration=3.0"])
    arms = _replayed_arms(short_log, loaded)
    log = dict(short_log)
    log["B_q"] = short_log["B_q"].copy()
    log["B_q"][:, 3] += 0.2
    arms["replay-B"].log = log
    with pytest.raises(StiffcastError, match=r"robot B is not at the start pose: joint 4"):
        Episode(loaded, connect=arms.__getitem__)
    assert all(arm.stopped and not arm.commands for arm in arms.values())


def test_an_unreachable_robot_is_an_error_naming_its_address():
    """The real bindings, on the loopback address where no robot listens."""
    loaded = load_config(
        CONFIGS / "paper_e2_learned.yaml",
        ["backend.kind=franka", "backend.robots={A: {ip: 127.0.0.1}, B: {ip: 127.0.0.1}}"],
    )
    with pytest.raises(StiffcastError, match=r"backend.robots.A.ip 127.0.0.1: NetworkException"):
        Episode(loaded)


def test_without_pylibfranka_the_error_names_the_extra(monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "pylibfranka", None)
    loaded = _franka("paper_e2_learned.yaml", [])
    with pytest.raises(StiffcastError, match=r"pip install 'stiffcast\[franka\]'"):
        Episode(loaded)


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("disturbances.joint_position_noise=0.001", "disturbances.joint_position_noise"),
        ("disturbances.impulses=[{time: 1.0, force: [0, 5, 0]}]", "disturbances.impulses"),
        ("world.gravity=[0, 0, -9.0]", "world.gravity"),
    ],
)
def test_what_only_a_simulation_can_do_is_refused_on_real_robots(override, key):
    with pytest.raises(StiffcastError, match=key.replace(".", r"\.")):
        _franka("paper_e2_learned.yaml", [override])


def test_the_franka_backend_runs_at_libfrankas_rate():
    with pytest.raises(StiffcastError, match=r"world.time_step: libfranka controls at 1 kHz"):
        Episode(
            _franka("paper_e2_learned.yaml", ["world.time_step=0.002"]), connect=lambda ip: None
        )
