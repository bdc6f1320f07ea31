"""Real-time factor of full two-arm sawing episodes, as a ratio to bare PyBullet stepping of the
same world, the two interleaved every ``CHUNK`` ticks.

Three episodes run physics and both controllers at 1 kHz, shortened to 3 strokes: E2a
(``configs/e2_constant_y.yaml``, constant stiffness), E2b (``configs/e2_learned_y.yaml``, the
learned ``gmr-cds`` stiffness, GMR at 100 Hz and its filter every tick) and E2a under the
paper's set-up (soft hands). The bare run steps the identical world with zero torques (its
arms fall onto the wood), started anew every ``BARE_SECONDS`` of simulated time. This VM's
speed drifts up to 2× within a second, so the episode and the bare world take turns:
``CHUNK`` ticks of the episode, then ``CHUNK`` bare steps, each timed, and the episode's
ratio is its real-time factor over the bare world's in the same turns (the bare steps' total
time over the episode's) — a drift slower than a chunk (≈ 0.03 s) cancels. Each episode runs ``ROUNDS`` times; the figure is the median of
the rounds (their range beside it).

Also measured: the share of each episode's wall time spent in PyBullet's ``stepSimulation``
(the physics floor inside the episode itself: its arms held, fewer contacts than bare
stepping, where the arms fall onto the wood). Prints the figures, then one JSON line.
"""

from __future__ import annotations

import gc
import json
import statistics
import time
from pathlib import Path

import numpy as np

from framework.core.config import load_config
from sim.episode import Episode
from sim.setup import build_scene
from sim.world import ROBOT_NAMES, SawingWorld

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
SHORT = ["task.strokes=3", "duration=10.0"]
EPISODES = {
    "E2a": "e2_constant_y.yaml",
    "E2b": "e2_learned_y.yaml",
    "soft_hands": "paper_e2_constant.yaml",
}
ROUNDS = 3
BARE_SECONDS = 5.0  # [s] simulated
CHUNK = 200  # ticks of the episode, then as many bare steps


class BareWorld:
    """``loaded``'s world stepped with zero torques, started anew every ``BARE_SECONDS``."""

    def __init__(self, loaded):
        self.config = loaded.config
        self.scene = build_scene(self.config)
        self.world: SawingWorld | None = None
        self.steps_left = 0
        self.zero = np.zeros(7)

    def steps(self, n: int) -> float:
        """Wall time [s] of ``n`` bare steps (a world rebuilt on the way is not timed)."""
        elapsed = 0.0
        while n > 0:
            if self.steps_left == 0:
                self.close()
                self.world = SawingWorld(self.config, self.scene.saw_start, self.scene.initial_q)
                self.steps_left = round(BARE_SECONDS / self.config.world.time_step)
            chunk = min(n, self.steps_left)
            world, zero = self.world, self.zero
            start = time.perf_counter()
            for _ in range(chunk):
                for name in ROBOT_NAMES:
                    world.apply_torques(name, zero)
                world.step()
            elapsed += time.perf_counter() - start
            n -= chunk
            self.steps_left -= chunk
        return elapsed

    def close(self) -> None:
        if self.world is not None:
            self.world.close()


def interleaved_episode(loaded) -> dict[str, float]:
    """One episode of ``loaded`` in turns with its bare world (module docstring): its ratio
    to bare stepping, its real-time factor and its share in ``stepSimulation``, the bare
    world's µs per step."""
    episode = Episode(loaded)
    bare = BareWorld(loaded)
    pb = episode.world._pb
    step = pb.stepSimulation
    physics = [0.0]

    def timed_step() -> None:
        start = time.perf_counter()
        step()
        physics[0] += time.perf_counter() - start

    pb.stepSimulation = timed_step
    episode_time = bare_time = 0.0
    try:
        k = first = episode.start()  # the warm-up ticks are not timed
        physics[0] = 0.0
        gc.freeze()  # as Episode.run
        while k < episode.n_ticks:
            ticks = min(CHUNK, episode.n_ticks - k)
            start = time.perf_counter()
            for _ in range(ticks):
                if not episode.tick(k):
                    raise RuntimeError(f"{loaded.config.name}: the episode stopped at tick {k}")
                k += 1
            elapsed = time.perf_counter() - start
            episode_time += elapsed
            bare_time += bare.steps(ticks)
    finally:
        gc.unfreeze()
        episode.close()
        bare.close()
    timed = episode.n_ticks - first
    return {
        "ratio": bare_time / episode_time,
        "rtf": timed * loaded.config.world.time_step / episode_time,
        "physics_share": physics[0] / episode_time,
        "bare_us": 1e6 * bare_time / timed,
    }


def main() -> None:
    loaded = {name: load_config(CONFIGS / config, SHORT) for name, config in EPISODES.items()}
    for config in loaded.values():
        Episode(config).run()  # first run: loads (or compiles) the Numba kernels
    runs = {name: [] for name in EPISODES}
    for _ in range(ROUNDS):
        for name, config in loaded.items():
            runs[name].append(interleaved_episode(config))
    tick = 1e6 * loaded["E2a"].config.world.time_step  # [µs]
    bare = [run["bare_us"] for rounds in runs.values() for run in rounds]
    figures = {
        "bare_us_per_tick": statistics.median(bare),
        "bare_us_per_tick_range": [min(bare), max(bare)],
    }
    for name, rounds in runs.items():
        ratio = [run["ratio"] for run in rounds]
        rtf = statistics.median(run["rtf"] for run in rounds)
        figures[f"rtf_{name}"] = rtf
        figures[f"us_per_tick_{name}"] = tick / rtf
        figures[f"ratio_to_bare_{name}"] = statistics.median(ratio)
        figures[f"ratio_to_bare_{name}_range"] = [min(ratio), max(ratio)]
        figures[f"physics_share_{name}"] = statistics.median(r["physics_share"] for r in rounds)
        print(
            f"{name:10s}: {figures[f'ratio_to_bare_{name}']:.2f} of bare stepping "
            f"(rounds {min(ratio):.2f}–{max(ratio):.2f}); RTF {rtf:.2f} "
            f"({figures[f'us_per_tick_{name}']:.0f} µs per 1 ms tick), "
            f"{100 * figures[f'physics_share_{name}']:.0f} % of it in stepSimulation"
        )
    print(
        "bare stepping of the same world (zero torques), interleaved: "
        f"{figures['bare_us_per_tick']:.0f} µs per step "
        "({:.0f}–{:.0f} over the runs)".format(*figures["bare_us_per_tick_range"])
    )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
