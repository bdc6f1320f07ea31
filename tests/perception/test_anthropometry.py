"""Anthropometric priors by body height and their fusion with the measured segment lengths."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from perception.anthropometry import (
    RATIO_SPREAD,
    SEGMENT_FRACTION,
    disagreement,
    fuse,
    implied_height,
    segment_length_priors,
)
from perception.errors import PerceptionError
from perception.pipeline import extract_recording


def test_priors_scale_with_height_and_invert():
    priors = segment_length_priors(1.80)
    assert priors["upper_arm"] == pytest.approx((0.186 * 1.80, RATIO_SPREAD * 0.186 * 1.80))
    assert priors["forearm"] == pytest.approx((0.146 * 1.80, RATIO_SPREAD * 0.146 * 1.80))
    assert implied_height(priors) == pytest.approx(1.80)
    assert set(priors) == set(SEGMENT_FRACTION)


def test_fusing_equal_uncertainties_averages_and_shrinks_by_root_two():
    value, sd = fuse((0.30, 0.02), (0.34, 0.02))
    assert value == pytest.approx(0.32) and sd == pytest.approx(0.02 / np.sqrt(2))
    assert fuse((np.nan, np.nan), (0.33, 0.016)) == (0.33, 0.016)  # nothing measured: the prior
    assert fuse((0.31, 0.0), (0.33, 0.016)) == (0.31, 0.0)  # an exact measurement stands


@given(st.floats(0.1, 0.5), st.floats(1e-3, 0.05), st.floats(0.1, 0.5), st.floats(1e-3, 0.05))
def test_a_fused_length_lies_between_and_is_surer_than_both(xm, sm, xp, sp):
    value, sd = fuse((xm, sm), (xp, sp))
    assert min(xm, xp) - 1e-12 <= value <= max(xm, xp) + 1e-12
    assert sd <= min(sm, sp) + 1e-12
    assert disagreement((xm, sm), (xp, sp)) == pytest.approx(abs(xm - xp) / np.hypot(sm, sp))


def _with_subjects(recording, tmp_path, change) -> tuple:
    folder, _ = recording
    copy = tmp_path / "rec"
    shutil.copytree(folder, copy)
    subjects = yaml.safe_load((copy / "subjects.yaml").read_text())
    change(subjects)
    (copy / "subjects.yaml").write_text(yaml.safe_dump(subjects))
    return copy


def test_a_given_height_sets_priors_reported_with_the_fused_lengths(recording, tmp_path):
    """The default recording's A is 1.75 m tall: its priors agree with what is measured (no
    warning) and the fused lengths lie between; a height of 1.30 m is flagged as inconsistent."""
    copy = _with_subjects(recording, tmp_path, lambda s: s["A"].update(height=1.75))
    tracks, report = extract_recording(copy, progress=False)
    q = report.subjects["A"]
    assert q.height == 1.75 and not q.prior_conflicts()
    summary = report.summary()
    assert "height 1.75 m from subjects.yaml" in summary and "WARNING" not in summary
    body = tracks.subjects["A"].body
    assert body["height_m"] == 1.75
    for name in SEGMENT_FRACTION:
        measured, prior = q.segment_lengths[name][0], q.length_priors[name][0]
        used = body["segment_length_used_m"][name][0]
        assert min(measured, prior) <= used <= max(measured, prior)
    assert "height_m" not in tracks.subjects["B"].body  # B's height was not given
    assert tracks.subjects["B"].body["implied_height_m"] == pytest.approx(1.72, rel=0.06)

    copy = _with_subjects(recording, tmp_path / "short", lambda s: s["A"].update(height=1.30))
    _, report = extract_recording(copy, progress=False)
    assert report.subjects["A"].prior_conflicts() and "WARNING" in report.summary()


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        ({"height": 3.5}, "height must be a body height"),
        ({"height": "tall"}, "height must be a body height"),
        ({"height": True}, "height must be a body height"),
        ({"heigth": 1.8}, "unknown key.*heigth"),
    ],
)
def test_a_bad_height_or_key_is_an_error_naming_the_file_and_key(
    recording, tmp_path, entry, message
):
    copy = _with_subjects(recording, tmp_path, lambda s: s["B"].update(entry))
    with pytest.raises(PerceptionError, match=message) as info:
        extract_recording(copy, progress=False)
    assert "subjects.yaml" in str(info.value) and "subject B" in str(info.value)
