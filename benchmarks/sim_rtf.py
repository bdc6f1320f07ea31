"""Real-time factor of full two-arm sawing episodes, and of bare PyBullet stepping of the same world.

Two episodes run physics and both controllers at 1 kHz, shortened to 3 strokes: E2a
(``configs/e2_constant_y.yaml``, constant stiffness) and E2b (``configs/e2_learned_y.yaml``,
the learned ``gmr-cds`` stiffness, GMR at 100 Hz and its filter every tick). The bare run
steps the identical world with zero torques for the same simulated time. Each figure is the
best of ``REPEATS`` runs (this VM's speed varies up to 2× between runs; the best run is the
one least disturbed). The ratios to bare stepping (measured in the same run) hold across
hosts; the RTFs do not. Prints the figures, then one JSON line; ``rtf`` is E2a's.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from framework.core.config import load_config
from sim.episode import simulate
from sim.setup import build_scene
from sim.world import ROBOT_NAMES, SawingWorld

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
SHORT = ["task.strokes=3", "duration=10.0"]
REPEATS = 3


def bare_rtf(loaded, seconds: float) -> float:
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


def episode_rtf(config: str) -> float:
    loaded = load_config(CONFIGS / config, SHORT)
    simulate(loaded)  # first run: loads (or compiles) the Numba kernels
    return max(simulate(loaded)[1]["real_time_factor"] for _ in range(REPEATS))


def main() -> None:
    rtf = episode_rtf("e2_constant_y.yaml")
    rtf_learned = episode_rtf("e2_learned_y.yaml")
    rtf_soft = episode_rtf("paper_e2_constant.yaml")
    loaded = load_config(CONFIGS / "e2_constant_y.yaml", SHORT)
    bare = max(bare_rtf(loaded, 5.0) for _ in range(REPEATS))
    tick = 1e6 * loaded.config.world.time_step
    figures = {
        "rtf": rtf,
        "rtf_learned": rtf_learned,
        "bare_rtf": bare,
        "ratio_to_bare": rtf / bare,
        "ratio_learned_to_bare": rtf_learned / bare,
        "us_per_tick": tick / rtf,
        "us_per_tick_learned": tick / rtf_learned,
        "bare_us_per_tick": tick / bare,
        "rtf_soft_hands": rtf_soft,
        "ratio_soft_hands_to_bare": rtf_soft / bare,
        "us_per_tick_soft_hands": tick / rtf_soft,
    }
    print(
        f"E2a episode (constant K; physics + 2 controllers + FSM + log): RTF {rtf:.2f} "
        f"({figures['us_per_tick']:.0f} µs per 1 ms tick)"
    )
    print(
        f"E2b episode (learned K, GMR at 100 Hz):                      RTF {rtf_learned:.2f} "
        f"({figures['us_per_tick_learned']:.0f} µs per tick)"
    )
    print(
        f"E2a under the paper's set-up (soft hands, goal offsets):      RTF {rtf_soft:.2f} "
        f"({figures['us_per_tick_soft_hands']:.0f} µs per tick)"
    )
    print(
        f"bare PyBullet stepping of the same world:                    RTF {bare:.2f} "
        f"({figures['bare_us_per_tick']:.0f} µs per tick)"
    )
    print(
        f"ratio to bare: E2a {figures['ratio_to_bare']:.2f}, E2b "
        f"{figures['ratio_learned_to_bare']:.2f}, E2a soft hands "
        f"{figures['ratio_soft_hands_to_bare']:.2f}"
    )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
