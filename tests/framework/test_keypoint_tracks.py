"""The tracks file: NaN marks missing keypoints in frames that are not valid."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from framework.core.keypoint_tracks import KEYPOINTS, TracksFileError, load_tracks, save_tracks
from learning.cds import CDSParameters
from learning.demonstrations import training_set
from perception.synthetic_motion import SawingMotionSpec, synthesize_sawing

TRACKS = synthesize_sawing(SawingMotionSpec(duration=8.0, seed=5))


def _with_gaps(seed: int, fraction: float, fill: float):
    """TRACKS with a random ``fraction`` of each subject's frames marked invalid, their
    keypoints set to ``fill``."""
    rng = np.random.default_rng(seed)
    subjects = {}
    for name, s in TRACKS.subjects.items():
        invalid = rng.random(len(s.t)) < fraction
        points = {k: np.where(invalid[:, None], fill, getattr(s, k)) for k in KEYPOINTS}
        subjects[name] = dataclasses.replace(s, valid=s.valid & ~invalid, filled=None, **points)
    return dataclasses.replace(TRACKS, subjects=subjects)


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**16), fraction=st.floats(0.05, 0.4))
def test_nan_in_frames_that_are_not_valid_is_read_and_learned_from_as_missing(
    tmp_path_factory, seed, fraction
):
    with_nan, with_zeros = _with_gaps(seed, fraction, np.nan), _with_gaps(seed, fraction, 0.0)
    folder = tmp_path_factory.mktemp("tracks")
    loaded = load_tracks(save_tracks(with_nan, folder / "nan.npz"))
    params = CDSParameters()
    for name, s in with_nan.subjects.items():
        got = loaded.subject(name)
        np.testing.assert_array_equal(got.valid, s.valid)
        for k in KEYPOINTS:
            np.testing.assert_array_equal(getattr(got, k), getattr(s, k))  # NaN where invalid
        # what is learned does not depend on what the invalid frames hold
        from_nan, _ = training_set(loaded, name, params)
        from_zeros, _ = training_set(with_zeros, name, params)
        np.testing.assert_allclose(from_nan.data, from_zeros.data, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_a_non_finite_keypoint_in_a_valid_frame_is_refused_naming_the_key(tmp_path, value):
    arrays = dict(np.load(save_tracks(TRACKS, tmp_path / "ok.npz")))
    frame = int(np.flatnonzero(arrays["B_valid"])[3])
    arrays["B_elbow"][frame, 1] = value
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(TracksFileError, match=r"bad\.npz.*'B_elbow'.*frames marked valid"):
        load_tracks(tmp_path / "bad.npz")
