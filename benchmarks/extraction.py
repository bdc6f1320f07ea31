"""Extraction speed at 640×480 on synthetic recordings, and a whole recording → models run.

1. frames/s of the whole extraction (reading PNGs, 2D, identities, depth lifting, filtering)
   on a 10 s, 30 Hz recording (300 frames) with each 2D backend, after a warm-up run (imports,
   compiled kernels). ``openpose`` reads the recording's OpenPose JSON (2D detection itself
   runs elsewhere) and so decodes only the depth PNGs; ``mediapipe`` runs BlazePose in one
   region per person per frame on the colour images.
2. A 60 s, 30 Hz recording (1800 frames) → keypoint tracks (``openpose``; each subject's arm
   model fitted to it) → the GMR models of both subjects: the time a user waits from a
   recording to the models (the rendering of the synthetic recording itself is not counted),
   two rounds, the better one the figure.

Each speed is also given as a ratio to decoding the same recording's depth PNGs alone (one
thread, OpenCV, ``calibration.py``, measured just before and just after each timed run; the
extraction's own decoder, ``perception.depth_png``, is timed beside it), and the
recording-to-models time in units of that decode time: ratios hold across hosts. Prints the
figures, then one JSON line.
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
from perception.depth_png import read_depth_png
from perception.pipeline import extract_recording
from perception.synthetic_recording import RenderSpec, write_synthetic_recording

RATE = 30.0  # [Hz]


def render(folder: Path, seconds: float) -> Path:
    base = RenderSpec()
    motion = dataclasses.replace(base.motion, duration=seconds, rate=RATE)
    write_synthetic_recording(folder, dataclasses.replace(base, motion=motion), progress=False)
    return folder


def bracketed(run, unit_folder: Path) -> tuple[object, float, float, float]:
    """(``run()``'s result, its wall time [s], the OpenCV decode rate of ``unit_folder``'s PNGs
    [frames/s] as the mean of one measurement just before and one just after, their spread
    [%]): this host's speed drifts up to 2× within minutes, so the unit is taken beside each
    timed run, not once for all."""
    before = png_decode_fps(unit_folder, limit=300)
    start = time.perf_counter()
    result = run()
    elapsed = time.perf_counter() - start
    after = png_decode_fps(unit_folder, limit=300)
    return result, elapsed, 0.5 * (before + after), 100 * abs(after - before) / (before + after)


def main() -> None:
    figures = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        warm = render(tmp / "warm-up", 1.0)
        short = render(tmp / "ten-seconds", 10.0)
        decode = max(png_decode_fps(short / "depth") for _ in range(2))
        own = max(png_decode_fps(short / "depth", decode=read_depth_png) for _ in range(2))
        figures.update(png_decode_fps=decode, own_png_decode_fps=own)
        print(f"decoding its depth PNGs alone (OpenCV): {decode:.0f} frames/s (the unit below)")
        print(f"the same with stiffcast's decoder (perception.depth_png): {own:.0f} frames/s")
        for backend in ("openpose", "mediapipe"):
            extract_recording(warm, backend, progress=False)
            (_, report), elapsed, unit, spread = bracketed(
                lambda b=backend: extract_recording(short, b, progress=False), short / "depth"
            )
            frames = report.subjects["A"].frames
            detected = sum(q.detected for q in report.subjects.values()) / (2 * frames)
            figures[f"fps_{backend}"] = frames / elapsed
            figures[f"fps_{backend}_per_decode"] = frames / elapsed / unit
            figures[f"detection_rate_{backend}"] = detected
            print(
                f"{backend:9s}: {frames / elapsed:6.1f} frames/s at 640×480 ({frames} frames; "
                f"{frames / elapsed / unit:.2f} of the decode rate beside it, {unit:.0f} frames/s "
                f"± {spread:.0f} %), people found in {100 * detected:.0f} % of (frame, subject)"
            )

        long = render(tmp / "sixty-seconds", 60.0)

        def to_models() -> tuple[float, int]:
            start = time.perf_counter()
            tracks, report = extract_recording(long, "openpose", progress=False)
            extracted = time.perf_counter() - start
            save_tracks(tracks, tmp / "tracks.npz")
            for subject in ("A", "B"):
                learn_subject(tmp / "tracks.npz", subject, tmp / f"model_{subject}.npz")
            return extracted, report.subjects["A"].frames

        rounds = []  # (in its PNGs' decode time, total [s], extraction [s], frames)
        for _ in range(2):
            (extracted, frames), total, unit, spread = bracketed(to_models, long / "depth")
            rounds.append((total / (frames / unit), total, extracted, frames))
            print(
                f"60 s recording ({frames} frames) → tracks → models of A, B: {total:.1f} s "
                f"(extraction {extracted:.1f} s, learning {total - extracted:.1f} s; "
                f"{rounds[-1][0]:.2f}× the time its PNGs take to decode at {unit:.0f} frames/s "
                f"± {spread:.0f} % beside it)"
            )
        ratio, total, extracted, frames = min(rounds)  # the better round, all of its figures
        figures.update(
            recording_to_models_s=total,
            recording_to_models_per_decode=ratio,
            recording_to_models_per_decode_rounds=[r[0] for r in rounds],
            recording_extraction_s=extracted,
            recording_frames=frames,
        )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
