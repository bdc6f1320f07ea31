"""Learned stiffness that transfers from demonstrations the project did not make.

Demonstrations come from the tests' own arm model (``tests/learning/arm_generator.py``), clean
and with 1, 3 and 5 mm of keypoint noise; models in both representations are plugged into the
shipped E2b config with only their paths changed. Checked before any simulation (the transfer
check: phase of K_yy along the robot path against the clean model's, also with the hand 1 cm
above or below its plan) and in E2b episodes (the leader alternates).
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from framework.app.transfer_check import stiffness_along_plan, summary_lines, warnings
from framework.core.config import load_config
from framework.core.keypoint_tracks import save_tracks
from learning.learn import learn_subject
from sim.episode import simulate
from sim.metrics import DOMINANCE_MARGIN, alternation_fraction
from tests.learning.arm_generator import sawing_demonstration

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
NOISE = (0.0, 0.001, 0.003, 0.005)  # [m]
REPRESENTATIONS = ("cholesky", "spd")

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    """{(noise, representation): (model A, model B)} learned from one drawn demonstration."""
    folder = tmp_path_factory.mktemp("transfer")
    out = {}
    for noise in NOISE:
        tracks = folder / f"tracks_{noise}.npz"
        save_tracks(sawing_demonstration(seed=11, noise=noise), tracks)
        for rep in REPRESENTATIONS:
            paths = []
            for subject in ("A", "B"):
                path = folder / f"model_{subject}_{noise}_{rep}.npz"
                learn_subject(tracks, subject, path, representation=rep, seed=0, inputs=("y", "z"))
                paths.append(path)
            out[noise, rep] = tuple(paths)
    return out


def e2b(models, *overrides):
    a, b = models
    return load_config(
        CONFIGS / "e2_learned_y.yaml",
        [f"stiffness.A.params.model={a}", f"stiffness.B.params.model={b}", *overrides],
    )


@pytest.mark.parametrize("rep", REPRESENTATIONS)
def test_every_model_gives_the_clean_phase_along_the_robot_path(learned, rep):
    clean = stiffness_along_plan(e2b(learned[0.0, rep]))
    for noise in NOISE:
        for dz in (-0.01, 0.0, 0.01):  # the hand 1 cm below, on, above its planned height
            profiles = stiffness_along_plan(e2b(learned[noise, rep]), offset=(0.0, 0.0, dz))
            for r in ("A", "B"):
                k, k0 = profiles.stiffness[r][:, 1, 1], clean.stiffness[r][:, 1, 1]
                assert np.ptp(k) > 100.0, (noise, dz, r)  # the profile varies ...
                assert np.corrcoef(k, k0)[0, 1] >= 0.9, (noise, dz, r)  # ... in the clean phase
                assert profiles.inside[r] >= 0.9 if dz == 0.0 else True
            assert profiles.phase_correlation() < -0.5  # A stiff when B is soft
            leaders = profiles.predicted_leaders(DOMINANCE_MARGIN)
            assert alternation_fraction(leaders) >= 0.8, (noise, dz, leaders)
        assert not warnings(stiffness_along_plan(e2b(learned[noise, rep])))


@pytest.mark.parametrize("rep", REPRESENTATIONS)
def test_e2b_alternates_the_leader_with_every_model(learned, rep):
    for noise in NOISE:
        _, m = simulate(e2b(learned[noise, rep], "task.strokes=4", "duration=12.0"))
        assert m["stable"] and m["completed"], (noise, m["fault"])
        assert m["torque_limit_violations"] == 0 and m["torque_rate_violations"] == 0
        assert max(m["robots"][r]["max_abs_error_m"]["z"] for r in "AB") <= 0.01
        leaders = m["leaders"]
        pairs = list(itertools.pairwise(leaders))
        alternating = sum(a != b and "-" not in (a, b) for a, b in pairs)
        assert alternating >= 0.8 * len(pairs), (noise, rep, leaders)
        assert m["puller_led_fraction"] >= 0.75, (noise, rep, leaders)


def test_the_map_follows_the_planned_path_when_the_set_up_changes(learned):
    """A longer stroke, a longer saw, the robots moved: the derived map still puts the whole
    path inside the demonstrated data (hand-written ranges would not)."""
    for overrides in (
        ["task.stroke_length=0.3"],
        [
            "world.saw.length=1.2",
            "robots.A.base_position=[0.0, -1.15, 0.0]",
            "robots.B.base_position=[0.0, 1.15, 0.0]",
        ],
        ["robots.A.base_position=[0.1, -1.05, 0.0]"],
    ):
        profiles = stiffness_along_plan(e2b(learned[0.0, "cholesky"], *overrides))
        # all of it but the odd sample at a range's edge (EM's last digits differ by machine:
        # 99.75 % was measured on one where this one gives 100 %)
        assert all(profiles.inside[r] >= 0.98 for r in "AB"), (overrides, profiles.inside)
        leaders = profiles.predicted_leaders(DOMINANCE_MARGIN)
        assert alternation_fraction(leaders) == 1.0, (overrides, leaders)
        assert any("input map" in line for line in summary_lines(profiles))
