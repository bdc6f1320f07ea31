from __future__ import annotations

import pytest

from framework.core.keypoint_tracks import save_tracks
from perception.synthetic_motion import SawingMotionSpec, synthesize_sawing


@pytest.fixture(scope="session")
def tracks_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("tracks") / "tracks.npz"
    save_tracks(synthesize_sawing(SawingMotionSpec(duration=16.0, seed=3)), path)
    return path


@pytest.fixture(scope="session")
def models(tracks_file, tmp_path_factory):
    """Learned models of A and B, in both representations (K fixed for speed)."""
    from learning.learn import learn_subject

    folder = tmp_path_factory.mktemp("models")
    out = {}
    for rep in ("cholesky", "spd"):
        for subject in ("A", "B"):
            path = folder / f"{subject}_{rep}.npz"
            model, report, data = learn_subject(
                tracks_file,
                subject,
                path,
                representation=rep,
                components=6,
                seed=0,
                inputs=("y", "z"),
            )
            out[subject, rep] = (path, model, report, data)
    return out
