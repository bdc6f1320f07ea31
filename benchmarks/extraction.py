"""Extraction frames/s at 640×480 with each 2D backend, on a synthetic recording (3 s, 60 frames).

``openpose`` reads the recording's OpenPose JSON (2D detection itself is not timed: OpenPose
runs elsewhere); ``mediapipe`` runs BlazePose in one region per person per frame. The figures
cover the whole extraction: reading PNGs, 2D, identities, depth lifting, filtering. Prints the
figures, then one JSON line.
"""

from __future__ import annotations

import dataclasses
import json
import tempfile
import time
from pathlib import Path

from perception.pipeline import extract_recording
from perception.synthetic_recording import RenderSpec, write_synthetic_recording


def main() -> None:
    base = RenderSpec()
    spec = dataclasses.replace(base, motion=dataclasses.replace(base.motion, duration=3.0))
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "recording"
        write_synthetic_recording(folder, spec, progress=False)
        figures = {}
        for backend in ("openpose", "mediapipe"):
            start = time.perf_counter()
            _, report = extract_recording(folder, backend, progress=False)
            elapsed = time.perf_counter() - start
            frames = report.subjects["A"].frames
            figures[f"fps_{backend}"] = frames / elapsed
            detected = sum(q.detected for q in report.subjects.values()) / (2 * frames)
            figures[f"detection_rate_{backend}"] = detected
            print(f"{backend:9s}: {frames / elapsed:6.1f} frames/s at 640×480, "
                  f"people found in {100 * detected:.0f} % of (frame, subject)")  # fmt: skip
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
