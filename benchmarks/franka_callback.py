"""Time of the Franka backend's control callback, measured in a replay of a whole E2b episode.

On real arms, libfranka gives a tick 1 ms: the state arrives, the command must be back before
the next. Here the arms replay a PyBullet E2b episode (``configs/paper_e2_learned.yaml``,
sensing the saw with the hands, logged every tick; :mod:`sim.franka_replay`) and the callback
is timed as the robot sees it: from the moment arm A's state was handed over (``readOnce``
returned) to the moment the last command was written (``writeOnce`` of arm B) — sensing both
arms, the saw estimate, the FSM, both stiffness sources and controllers, the safety layer, the
checks and the log row. Reported: median, p99 and max [µs], beside two calibrations of the
same run: Pinocchio's ``computeAllTerms`` (:mod:`benchmarks.calibration`) and the wall time of
one tick of the simulated episode that was recorded (physics included, its real-time factor's
inverse); #27 asks p99 ≤ 300 µs.
Prints the figures, then one JSON line.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from calibration import compute_all_terms_us

from controllers.robot_model import base_placement
from framework.core.config import load_config
from sim.episode import Episode, simulate
from sim.franka_replay import ReplayedFranka

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
RECORDED = ["logging.rate_hz=1000", "backend.saw_sensing=hands"]
ROBOTS = "backend.robots={A: {ip: replay-A}, B: {ip: replay-B}}"


def callback_times_us() -> tuple[np.ndarray, float]:
    """(per tick, arm A's state handed over → arm B's command written [µs]; the recorded
    simulation's wall time per tick [µs])."""
    recorded = load_config(CONFIGS / "paper_e2_learned.yaml", RECORDED)
    simulate(recorded)  # loads (or compiles) the kernels
    log, metrics = simulate(recorded)
    simulated_tick = recorded.config.world.time_step / metrics["real_time_factor"] * 1e6
    # the run on the arms logs at the config's rate (100 Hz), as a real run would
    loaded = load_config(CONFIGS / "paper_e2_learned.yaml", ["backend.kind=franka", ROBOTS])
    arms = {}
    for name in "AB":
        robot = getattr(loaded.config.robots, name)
        rotation = base_placement(robot.base_position, robot.base_yaw_deg).rotation
        arms[f"replay-{name}"] = ReplayedFranka(log, name, rotation)
    episode = Episode(loaded, connect=arms.__getitem__)
    try:
        episode.run()
    finally:
        episode.close()
    read = np.array(arms["replay-A"].read_at)
    written = np.array(arms["replay-B"].written_at)
    ticks = min(len(read), len(written)) - 1  # the last write is the final zero command
    return (written[:ticks] - read[:ticks]) * 1e6, simulated_tick


def main() -> None:
    calibration = compute_all_terms_us()
    times, simulated_tick = callback_times_us()
    times = times[10:]  # the first ticks load the kernels
    median, p99, worst = np.median(times), np.percentile(times, 99), times.max()
    print(
        f"computeAllTerms: {calibration:.2f} µs; a simulated E2b tick (physics included): "
        f"{simulated_tick:.0f} µs (calibrations)"
    )
    print(
        f"Franka callback over {len(times)} ticks of E2b: median {median:.0f} µs "
        f"({median / calibration:.1f}×), p99 {p99:.0f} µs ({p99 / calibration:.1f}×), "
        f"max {worst:.0f} µs; median {median / simulated_tick:.2f} of a simulated tick"
    )
    print(
        json.dumps(
            {
                "compute_all_terms_us": calibration,
                "simulated_tick_us": simulated_tick,
                "callback_median_us": median,
                "callback_p99_us": p99,
                "callback_max_us": worst,
                "ticks": len(times),
            }
        )
    )


if __name__ == "__main__":
    main()
