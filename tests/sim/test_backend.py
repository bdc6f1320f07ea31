"""The episode runs on the robot-backend interface: one read and one write of the world per
tick, nothing else."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

from framework.core.config import load_config
from sim.episode import Episode

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


class _CountingBackend:
    """The PyBullet world behind a proxy that counts what the episode asks of it (the
    :class:`sim.backend.RobotBackend` members, and anything else by name)."""

    def __init__(self, world):
        self._world = world
        self.dt = world.dt
        self.stop_on_fault = world.stop_on_fault
        self.calls: Counter[str] = Counter()

    @property
    def cut_depth(self) -> float:
        return self._world.cut_depth

    def sense(self, detail: bool):
        self.calls["sense"] += 1
        return self._world.sense(detail)

    def apply(self, torques, saw_forces) -> None:
        self.calls["apply"] += 1
        assert set(torques) == {"A", "B"} and all(t.shape == (7,) for t in torques.values())
        self._world.apply(torques, saw_forces)

    def close(self) -> None:
        self._world.close()

    def __getattr__(self, name: str):  # anything the interface does not name
        self.calls[f"other: {name}"] += 1
        return getattr(self._world, name)


def test_each_tick_reads_the_world_once_and_writes_it_once():
    loaded = load_config(
        CONFIGS / "paper_e2_constant.yaml",
        ["duration=3.0", "disturbances.impulses=[{time: 2.0, duration: 0.05, force: [0, 5, 0]}]"],
    )
    episode = Episode(loaded)
    backend = _CountingBackend(episode.world)
    episode.world = backend
    try:
        warm = episode.start()
        backend.calls.clear()
        for k in range(warm, 2500):  # through the contact and an impulse, logged ticks too
            episode.tick(k)
    finally:
        episode.close()
    ticks = 2500 - warm
    assert backend.calls == Counter(sense=ticks, apply=ticks)
    assert np.isfinite(episode.log.arrays()["A_tau"]).all()
