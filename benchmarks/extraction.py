"""Extraction speed at 640×480 on synthetic recordings, and a whole recording → models run.

1. frames/s of the whole extraction (reading PNGs, 2D, identities, depth lifting, filtering)
   on a 10 s, 30 Hz recording (300 frames) with each 2D backend, after a warm-up run (imports,
   compiled kernels). ``openpose`` reads the recording's OpenPose JSON (2D detection itself
   runs elsewhere) and so decodes only the depth PNGs; ``mediapipe`` runs BlazePose in one
   region per person per frame on the colour images.
2. A 60 s, 30 Hz recording (1800 frames) → keypoint tracks (``openpose``; each subject's arm
   model fitted to it) → the GMR models of both subjects: the time a user waits from a
   recording to the models (the rendering of the synthetic recording itself is not counted).

Each speed is also given as a ratio to decoding the same recording's depth PNGs alone (one
thread, measured in the same run, ``calibration.py``), and the recording-to-models time in
units of that decode time: ratios hold across hosts. Prints the figures, then one JSON line.
"""

from __future__ import annotations

import dataclasses
import json
import tempfile
import time
from pathlib import Path

from calibration import png_decode_fps

from framework.core.keypoint_tracks import save_tracks
from learning.learn import learn_subject
from perception.pipeline import extract_recording
from perception.synthetic_recording import RenderSpec, write_synthetic_recording

RATE = 30.0  # [Hz]


def render(folder: Path, seconds: float) -> Path:
    base = RenderSpec()
    motion = dataclasses.replace(base.motion, duration=seconds, rate=RATE)
    write_synthetic_recording(folder, dataclasses.replace(base, motion=motion), progress=False)
    return folder


def main() -> None:
    figures = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        warm = render(tmp / "warm-up", 1.0)
        short = render(tmp / "ten-seconds", 10.0)
        decode = max(png_decode_fps(short / "depth") for _ in range(2))
        figures["png_decode_fps"] = decode
        print(f"decoding its depth PNGs alone: {decode:.0f} frames/s (the unit below)")
        for backend in ("openpose", "mediapipe"):
            extract_recording(warm, backend, progress=False)
            start = time.perf_counter()
            _, report = extract_recording(short, backend, progress=False)
            elapsed = time.perf_counter() - start
            frames = report.subjects["A"].frames
            detected = sum(q.detected for q in report.subjects.values()) / (2 * frames)
            figures[f"fps_{backend}"] = frames / elapsed
            figures[f"fps_{backend}_per_decode"] = frames / elapsed / decode
            figures[f"detection_rate_{backend}"] = detected
            print(
                f"{backend:9s}: {frames / elapsed:6.1f} frames/s at 640×480 ({frames} frames; "
                f"{frames / elapsed / decode:.2f} of the decode rate), "
                f"people found in {100 * detected:.0f} % of (frame, subject)"
            )

        long = render(tmp / "sixty-seconds", 60.0)
        start = time.perf_counter()
        tracks, report = extract_recording(long, "openpose", progress=False)
        extracted = time.perf_counter() - start
        save_tracks(tracks, tmp / "tracks.npz")
        for subject in ("A", "B"):
            learn_subject(tmp / "tracks.npz", subject, tmp / f"model_{subject}.npz")
        total = time.perf_counter() - start
        decode_long = report.subjects["A"].frames / decode  # [s] decoding its PNGs alone
        figures.update(
            recording_to_models_s=total,
            recording_to_models_per_decode=total / decode_long,
            recording_extraction_s=extracted,
            recording_frames=report.subjects["A"].frames,
        )
        print(
            f"60 s recording ({report.subjects['A'].frames} frames) → tracks → models of A, B: "
            f"{total:.1f} s (extraction {extracted:.1f} s, learning {total - extracted:.1f} s; "
            f"{total / decode_long:.1f}× the time its PNGs take to decode)"
        )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
