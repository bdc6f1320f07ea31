from __future__ import annotations

import itertools

import numpy as np
import pytest

from framework.core.keypoint_tracks import KeypointTracks, SubjectTrack, load_tracks
from learning.cds import CDSParameters
from learning.demonstrations import segment_strokes, training_set
from learning.errors import LearningError
from perception.synthetic_motion import SawingMotionSpec, saw_stroke_profile


def test_strokes_match_the_synthetic_profile():
    spec = SawingMotionSpec(duration=12.0, seed=5)
    t = np.arange(0, spec.duration, 1 / spec.rate)
    y, _ = saw_stroke_profile(spec, t, np.random.default_rng(spec.seed))
    strokes = segment_strokes(t, y)
    true_ends = np.flatnonzero(np.diff(np.sign(np.diff(y))) != 0) + 1
    assert abs(len(strokes) - (len(true_ends) + 1)) <= 1
    dirs = [s.direction for s in strokes]
    assert dirs[0] == -1  # from the +y extreme: A pulls first
    assert all(a != b for a, b in itertools.pairwise(dirs))  # alternating


def test_training_set_shapes_and_resampling(tracks_file):
    tracks = load_tracks(tracks_file)
    ts, _series = training_set(tracks, "A", CDSParameters(), "cholesky", samples_per_stroke=40)
    n = 40 * len(ts.strokes)
    assert (
        ts.inputs.shape == (n, 2) and ts.outputs.shape == (n, 6) and ts.stiffness.shape == (n, 3, 3)
    )
    assert np.all(np.linalg.eigvalsh(ts.stiffness)[:, 0] > 0)
    np.testing.assert_array_equal(np.unique(ts.stroke_index), np.arange(len(ts.strokes)))
    assert ts.phase.min() == 0.0 and ts.phase.max() == 1.0
    # subject A's K_yy is larger with the arm extended (saw at +y, wrist near the far end)
    far = ts.inputs[:, 0] > np.percentile(ts.inputs[:, 0], 90)
    near = ts.inputs[:, 0] < np.percentile(ts.inputs[:, 0], 10)
    assert ts.stiffness[far, 1, 1].mean() > 1.2 * ts.stiffness[near, 1, 1].mean()


def _track(n, valid_fraction=1.0, moving=True):
    t = np.arange(n) / 20.0
    y = 0.1 * np.sin(2 * np.pi * 0.3 * t) if moving else np.zeros(n)
    w = np.stack([np.zeros(n), y - 0.5, np.full(n, 1.0)], axis=-1)
    s = np.tile([0.18, -0.78, 1.36], (n, 1))
    e = (s + w) / 2 + np.array([0.0, 0.0, -0.15])
    valid = np.arange(n) < int(valid_fraction * n)
    return KeypointTracks({"A": SubjectTrack(t, s, e, w, valid)})


@pytest.mark.parametrize(
    ("tracks", "message"),
    [
        (_track(10), "only 10 frames"),
        (_track(200, valid_fraction=0.3), "30 % of frames valid"),
        (_track(200, moving=False), "stroke"),
    ],
)
def test_bad_demonstrations_are_rejected_with_a_reason(tracks, message):
    with pytest.raises(LearningError, match=message):
        training_set(tracks, "A", CDSParameters())
