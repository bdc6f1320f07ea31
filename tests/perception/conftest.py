from __future__ import annotations

import dataclasses

import pytest

from perception.synthetic_recording import RenderSpec, write_synthetic_recording


@pytest.fixture(scope="session")
def recording(tmp_path_factory):
    """A 4 s synthetic recording: 20 % depth holes, 2 px keypoint noise (the issue's conditions)."""
    base = RenderSpec()
    spec = dataclasses.replace(
        base,
        hole_fraction=0.2,
        keypoint_noise_px=2.0,
        motion=dataclasses.replace(base.motion, duration=4.0),
    )
    folder = tmp_path_factory.mktemp("rec") / "recording"
    truth = write_synthetic_recording(folder, spec, progress=False)
    return folder, truth
