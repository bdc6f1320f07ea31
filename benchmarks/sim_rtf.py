"""Real-time factor of full two-arm sawing episodes, as a ratio to bare PyBullet stepping of the
same world measured right before and right after each episode.

Three episodes run physics and both controllers at 1 kHz, shortened to 3 strokes: E2a
(``configs/e2_constant_y.yaml``, constant stiffness), E2b (``configs/e2_learned_y.yaml``, the
learned ``gmr-cds`` stiffness, GMR at 100 Hz and its filter every tick) and E2a under the
paper's set-up (soft hands). The bare run steps the identical world with zero torques for
``BARE_SECONDS`` of simulated time. This VM's speed drifts up to 2× within minutes, so the
episodes and the bare runs are interleaved (bare, E2a, bare, E2b, bare, soft, bare, … for
``ROUNDS`` rounds) and each episode's ratio is its real-time factor over the mean of the two
bare runs beside it; the figure is the median over the rounds (their range beside it).

Also measured: the share of each episode's wall time spent in PyBullet's ``stepSimulation``
(the physics floor inside the episode itself: its arms held, fewer contacts than bare
stepping, where the arms fall onto the wood). Prints the figures, then one JSON line.
"""

from __future__ import annotations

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


def bare_rtf(loaded, seconds: float = BARE_SECONDS) -> float:
    """Real-time factor of stepping ``loaded``'s world with zero torques for ``seconds``."""
    cfg = loaded.config
    scene = build_scene(cfg)
    world = SawingWorld(cfg, scene.saw_start, scene.initial_q)
    try:
        n = int(seconds / cfg.world.time_step)
        zero = np.zeros(7)
        start = time.perf_counter()
        for _ in range(n):
            for name in ROBOT_NAMES:
                world.apply_torques(name, zero)
            world.step()
        return seconds / (time.perf_counter() - start)
    finally:
        world.close()


def episode_rtf(loaded) -> tuple[float, float]:
    """(real-time factor, share of the wall time in ``stepSimulation``) of one episode."""
    episode = Episode(loaded)
    pb = episode.world._pb
    step = pb.stepSimulation
    physics = [0.0]

    def timed_step() -> None:
        start = time.perf_counter()
        step()
        physics[0] += time.perf_counter() - start

    pb.stepSimulation = timed_step
    try:
        _, metrics = episode.run()
    finally:
        episode.close()
    return metrics["real_time_factor"], physics[0] / metrics["wall_time_s"]


def main() -> None:
    loaded = {name: load_config(CONFIGS / config, SHORT) for name, config in EPISODES.items()}
    for config in loaded.values():
        episode_rtf(config)  # first run: loads (or compiles) the Numba kernels
    reference = loaded["E2a"]
    rtf = {name: [] for name in EPISODES}
    ratio = {name: [] for name in EPISODES}
    physics = {name: [] for name in EPISODES}
    bare = [bare_rtf(reference)]
    for _ in range(ROUNDS):
        for name, config in loaded.items():
            episode, share = episode_rtf(config)
            bare.append(bare_rtf(reference))
            rtf[name].append(episode)
            ratio[name].append(episode / (0.5 * (bare[-2] + bare[-1])))
            physics[name].append(share)
    tick = 1e6 * reference.config.world.time_step  # [µs]
    figures = {
        "bare_rtf": statistics.median(bare),
        "bare_us_per_tick": tick / statistics.median(bare),
        "bare_us_per_tick_range": [tick / max(bare), tick / min(bare)],
    }
    for name in EPISODES:
        figures[f"rtf_{name}"] = statistics.median(rtf[name])
        figures[f"us_per_tick_{name}"] = tick / statistics.median(rtf[name])
        figures[f"ratio_to_bare_{name}"] = statistics.median(ratio[name])
        figures[f"ratio_to_bare_{name}_range"] = [min(ratio[name]), max(ratio[name])]
        figures[f"physics_share_{name}"] = statistics.median(physics[name])
        print(
            f"{name:10s}: {statistics.median(ratio[name]):.2f} of bare stepping "
            f"(rounds {min(ratio[name]):.2f}–{max(ratio[name]):.2f}); RTF "
            f"{figures[f'rtf_{name}']:.2f} ({figures[f'us_per_tick_{name}']:.0f} µs per 1 ms "
            f"tick), {100 * figures[f'physics_share_{name}']:.0f} % of it in stepSimulation"
        )
    print(
        f"bare stepping of the same world (zero torques): RTF {figures['bare_rtf']:.2f} "
        f"({figures['bare_us_per_tick']:.0f} µs per tick; "
        "{:.0f}–{:.0f} over the {} runs)".format(*figures["bare_us_per_tick_range"], len(bare))
    )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
