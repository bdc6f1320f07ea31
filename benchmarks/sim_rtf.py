"""Real-time factor of a full two-arm sawing episode, and of bare PyBullet stepping of the same world.

The episode runs physics and both controllers at 1 kHz (``configs/e2_constant_y.yaml``, shortened
to 3 strokes); the bare run steps the identical world with zero torques for the same simulated
time. Prints both figures, their ratio, then one JSON line.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from framework.config import load_config
from sim.episode import simulate
from sim.setup import build_scene
from sim.world import ROBOT_NAMES, SawingWorld

CONFIG = Path(__file__).resolve().parent.parent / "configs" / "e2_constant_y.yaml"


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


def main() -> None:
    loaded = load_config(CONFIG, ["task.strokes=3", "duration=10.0"])
    _, metrics = simulate(loaded)
    bare = bare_rtf(loaded, 5.0)
    rtf = metrics["real_time_factor"]
    figures = {"rtf": rtf, "bare_rtf": bare, "ratio_to_bare": rtf / bare,
               "us_per_tick": 1e6 * loaded.config.world.time_step / rtf,
               "bare_us_per_tick": 1e6 * loaded.config.world.time_step / bare}  # fmt: skip
    print(f"full episode (physics + 2 controllers + FSM + log): RTF {rtf:.2f} "
          f"({figures['us_per_tick']:.0f} µs per 1 ms tick)")  # fmt: skip
    print(f"bare PyBullet stepping of the same world:          RTF {bare:.2f} "
          f"({figures['bare_us_per_tick']:.0f} µs per tick)")  # fmt: skip
    print(f"ratio full / bare: {figures['ratio_to_bare']:.2f}")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
