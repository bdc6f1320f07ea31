"""Instructions a 1 kHz tick executes, counted by valgrind's callgrind: a figure that repeats
from host to host and run to run where µs do not (this VM's speed drifts up to 2× within
minutes; `sim_rtf.py` measures the time).

The script runs itself under ``valgrind --tool=callgrind --instr-atstart=no``: the episode is
built and run uninstrumented (≈ 5× slower than native, not 50×) up to tick ``START`` (E2b's
saw phase), then ``callgrind_control -i on`` counts ``TICKS`` ticks, and
``callgrind_annotate`` splits them: PyBullet's ``stepSimulation`` (the physics floor), the
other PyBullet calls (reading the world, applying the torques), Numba's dispatched kernels,
Pinocchio, and the rest (the interpreter, NumPy). The figure is instructions per tick and the
share that is not the physics step; each part also as a ratio to the physics step's count.
About 4 minutes. Without valgrind the script says so and exits 0. Prints the figures, then
one JSON line.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
CONFIG = "e2_learned_y.yaml"
SHORT = ["task.strokes=3", "duration=10.0"]
START = 6000  # the saw phase
TICKS = 200
#: callgrind_annotate's inclusive rows of the physics step and of Numba's dispatcher
STEP = "pybullet.c:pybullet_stepSimulation "
NUMBA = "_dispatcher.cpp:Dispatcher_call("
CHILD = "STIFFCAST_TICK_INSTRUCTIONS_CHILD"


def run_ticks() -> None:
    """In the child under callgrind: the episode up to ``START``, then ``TICKS`` counted."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from framework.core.config import load_config
    from sim.episode import Episode

    episode = Episode(load_config(CONFIGS / CONFIG, SHORT))
    for k in range(episode.start(), START):
        episode.tick(k)
    pid = str(os.getpid())
    subprocess.run(["callgrind_control", "-i", "on", pid], check=True, capture_output=True)
    for k in range(START, START + TICKS):
        episode.tick(k)
    subprocess.run(["callgrind_control", "-i", "off", pid], check=True, capture_output=True)
    episode.close()


def inclusive(annotated: str) -> dict[str, int]:
    """Each part's inclusive instruction count from ``callgrind_annotate --inclusive=yes``."""
    rows = []
    for line in annotated.splitlines():
        match = re.match(r"\s*([\d,]+) \(\s*[\d.]+%\)\s+(.*)", line)
        if match:
            rows.append((int(match.group(1).replace(",", "")), match.group(2)))
    step = sum(n for n, name in rows if STEP in name)
    pybullet = sum(n for n, name in rows if re.search(r"pybullet\.c:pybullet_\w+ ", name))
    numba = sum(n for n, name in rows if NUMBA in name)
    # the boost.python callers: one row per bound function, their callees below them
    pinocchio = sum(
        n
        for n, name in rows
        if name.startswith("???:boost::python::objects::caller_py_function_impl")
        and "pinocchio" in name
    )
    return {
        "physics step": step,
        "other PyBullet calls": pybullet - step,
        "Numba kernels": numba,
        "Pinocchio": pinocchio,
    }


def main() -> None:
    if os.environ.get(CHILD):
        run_ticks()
        return
    if shutil.which("valgrind") is None or shutil.which("callgrind_annotate") is None:
        print("valgrind (callgrind) not found: instructions not counted")
        print(json.dumps({"skipped": "no valgrind"}))
        return
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "callgrind.out"
        result = subprocess.run(
            [
                "valgrind",
                "--tool=callgrind",
                "--instr-atstart=no",
                f"--callgrind-out-file={out}",
                sys.executable,
                __file__,
            ],
            env={**os.environ, CHILD: "1"},
            capture_output=True,
            text=True,
        )
        if result.returncode != 0:
            raise SystemExit(f"the counted run failed:\n{result.stderr[-2000:]}")
        total = int(re.search(r"Collected : (\d+)", result.stderr).group(1))
        annotated = subprocess.run(
            ["callgrind_annotate", "--inclusive=yes", "--threshold=100", str(out)],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    parts = inclusive(annotated)
    parts["the rest (interpreter, NumPy)"] = total - sum(parts.values())
    step = parts["physics step"]
    figures = {
        "instructions_per_tick": total / TICKS,
        "share_not_physics": 1.0 - step / total,
        "parts_per_tick": {name: n / TICKS for name, n in parts.items()},
        "parts_over_physics": {name: n / step for name, n in parts.items()},
    }
    print(
        f"{CONFIG}, ticks {START}–{START + TICKS}: {total / TICKS / 1e6:.3f} million "
        f"instructions a tick, {100 * figures['share_not_physics']:.1f} % not the physics step"
    )
    for name, n in parts.items():
        print(f"  {name:30s} {n / TICKS / 1e3:8.1f} k a tick  ({n / step:.3f} of the step)")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
