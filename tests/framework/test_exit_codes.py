"""One meaning per exit code, whatever the command (``framework.core.errors.EXIT_CODES``): 0 success,
1 the work ran and an episode ended in a fault, 2 invalid input, 3 a crash.

The simulator is replaced by a stand-in (``sim.episode.run_episode``) whose episodes end as
the config's ``task.desired_force_z`` says: −4 N clean, −8 N in a fault, −10 N by raising.
"""

from __future__ import annotations

import errno
import json
from pathlib import Path

import numpy as np
import pytest

from framework.app.cli import main
from framework.core.errors import EXIT_CODES
from tests.framework.test_run_store import fake_metrics

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def stand_in(loaded, run_dir, progress=True):
    force = loaded.config.task.desired_force_z
    if force == -10.0:
        raise RuntimeError("the backend crashed")
    np.savez(run_dir / "log.npz", t=np.arange(3.0))
    metrics = fake_metrics(force)
    metrics["fault"] = None if force == -4.0 else "saw tilt 12.0 deg > 10 deg"
    metrics["fault_kind"] = None if force == -4.0 else "instability"
    return metrics


@pytest.fixture
def simulator(monkeypatch):
    import sim.episode

    monkeypatch.setattr(sim.episode, "run_episode", stand_in)
    monkeypatch.delenv("STIFFCAST_DEBUG", raising=False)


def cli(capsys, *argv: str) -> tuple[int, str]:
    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err


def run_many(capsys, command: str, config: Path, root: Path) -> tuple[int, str]:
    """``stiffcast sweep|campaign CONFIG`` serially into ``root``: (exit code, stderr)."""
    return cli(capsys, command, str(config), "--root", str(root), "--workers", "1", "-q")


def demo(force: float) -> list[str]:
    return [str(CONFIGS / "demo.yaml"), "--set", f"task.desired_force_z={force}", "-q"]


def sweep_file(tmp_path: Path, forces) -> Path:
    path = tmp_path / "sweep.yaml"
    path.write_text(
        f"extends: {CONFIGS / 'demo.yaml'}\nname: s\noutputs: {{figures: false}}\n"
        f"sweep:\n  - {{task.desired_force_z: {list(forces)}}}\n"
    )
    return path


def campaign_file(tmp_path: Path, forces) -> Path:
    path = tmp_path / "campaign.yaml"
    path.write_text(
        f"extends: {CONFIGS / 'demo.yaml'}\nname: c\noutputs: {{figures: false}}\n"
        f"campaign: {{episodes: 6, parameters: {{task.desired_force_z: "
        f"{{choice: {list(forces)}}}}}}}\n"
    )
    return path


def test_every_code_is_documented():
    assert set(EXIT_CODES) == {0, 1, 2, 3, 130}


@pytest.mark.parametrize(
    ("force", "code", "words"),
    [
        (-4.0, 0, []),
        (-8.0, 1, ["ended in a fault (instability)", "saw tilt"]),
        (-10.0, 3, ["internal error", "the backend crashed"]),
    ],
)
def test_run(simulator, tmp_path, capsys, force, code, words):
    got, err = cli(capsys, "run", *demo(force), "--root", str(tmp_path))
    assert got == code, err
    for word in words:
        assert word in err
    runs = list(tmp_path.iterdir())
    assert len(runs) == (0 if code == 3 else 1)  # a crash leaves nothing half-written


def test_run_with_invalid_input(simulator, tmp_path, capsys):
    got, err = cli(capsys, "run", *demo(-4.0), "--set", "task.strokez=3", "--root", str(tmp_path))
    assert got == 2 and "task.strokez" in err
    assert not tmp_path.exists() or not any(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("forces", "code"), [([-4.0, -4.0], 0), ([-4.0, -8.0], 1), ([-4.0, -8.0, -10.0], 3)]
)
def test_sweep(simulator, tmp_path, capsys, forces, code):
    got, err = run_many(capsys, "sweep", sweep_file(tmp_path, forces), tmp_path / "runs")
    assert got == code, err
    (folder,) = (tmp_path / "runs").iterdir()
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["failed"] == ([2] if code == 3 else [])  # crashed points only


@pytest.mark.parametrize(("forces", "code"), [([-4.0], 0), ([-4.0, -8.0], 1), ([-4.0, -10.0], 3)])
def test_campaign(simulator, tmp_path, capsys, forces, code):
    got, err = run_many(capsys, "campaign", campaign_file(tmp_path, forces), tmp_path / "runs")
    assert got == code, err


def test_validate_and_stability(capsys):
    assert cli(capsys, "validate", *demo(-4.0)[:-1])[0] == 0
    assert cli(capsys, "validate", str(CONFIGS / "nothing.yaml"))[0] == 2


def test_a_full_disk_mid_run_is_one_line_and_nothing_half_written(
    simulator, tmp_path, capsys, monkeypatch
):
    import framework.app.runner

    def full(path, data):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(framework.app.runner, "write_json", full)
    got, err = cli(capsys, "run", *demo(-4.0), "--root", str(tmp_path))
    assert got == 3
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "No space left on device" in lines[0] and "metrics.json" in lines[0]
    assert not any(tmp_path.iterdir())


def test_too_few_valid_frames_is_an_outcome_not_an_input_error(tmp_path, capsys, monkeypatch):
    """extract ran, and a subject was valid in fewer frames than asked (here in none: every
    keypoint below the threshold): exit 1, nothing written."""
    import dataclasses

    from perception.synthetic_recording import RenderSpec, write_synthetic_recording

    monkeypatch.delenv("STIFFCAST_DEBUG", raising=False)
    base = RenderSpec()
    spec = dataclasses.replace(base, motion=dataclasses.replace(base.motion, duration=0.5))
    write_synthetic_recording(tmp_path / "rec", spec, progress=False)
    out = tmp_path / "tracks.npz"
    got, err = cli(
        capsys,
        "extract",
        str(tmp_path / "rec"),
        "-o",
        str(out),
        "--min-valid",
        "1.0",
        "--param",
        "threshold=0.99",
        "-q",
    )
    assert got == 1, err
    assert "too few valid frames" in err and not out.exists()


def test_report_markdown_into_a_new_folder(simulator, tmp_path, capsys):
    assert cli(capsys, "run", *demo(-4.0), "--root", str(tmp_path / "runs"))[0] == 0
    (run,) = (tmp_path / "runs").iterdir()
    got, err = cli(capsys, "report", str(run), "--markdown", str(tmp_path / "new" / "t.md"))
    assert got == 0, err
    assert (tmp_path / "new" / "t.md").read_text().startswith("| run |")
