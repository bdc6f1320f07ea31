"""``stiffcast replay``: an episode rendered from its log — the frames it promises, the robots
where the log puts them, the stiffness ellipsoid's axes, clear errors and no half-written file."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

av = pytest.importorskip("av")

from framework.app.cli import main  # noqa: E402
from framework.core.errors import StiffcastError  # noqa: E402
from sim.replay_video import (  # noqa: E402
    ReplayCamera,
    ReplaySettings,
    _camera_matrices,
    _Projector,
    _render_row,
    ellipsoid_sections,
    render_replay,
)

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
SMALL = ReplayCamera(width=320, height=240)


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    """A 3 s run of E2b (approach and contact), written by ``stiffcast run``."""
    root = tmp_path_factory.mktemp("runs")
    code = main(["run", "e2_learned_y", "--set", "duration=3.0", "--root", str(root), "-q"])
    assert code == 1  # too short to finish its strokes: a fault, but a complete run folder
    (folder,) = root.iterdir()
    return folder


def _frames(path: Path) -> list[np.ndarray]:
    with av.open(str(path)) as container:
        return [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]


def test_the_video_has_a_frame_per_period_at_the_asked_speed(run, tmp_path):
    out = tmp_path / "replay.mp4"
    n = render_replay(run, out, SMALL, ReplaySettings(fps=10, speed=2.0))
    frames = _frames(out)
    assert n == len(frames) == math.floor(2.99 / 0.2) + 1  # 0 … 2.99 s every 0.2 s
    assert frames[0].shape == (240, 320, 3)
    assert not list(tmp_path.glob(".*.tmp"))
    # the arms move during the approach: the first and last frames differ where they are
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).max() > 100


def test_each_hand_is_rendered_where_the_log_puts_it(run):
    """The overlay's projection and the renderer's camera agree: the logged TCP of each hand
    projects onto a pixel of the rendered robot, not the white background."""
    from framework.core.config import load_config
    from sim.setup import build_scene
    from sim.world import SawingWorld

    with np.load(run / "log.npz") as data:
        log = {k: data[k] for k in data.files}
    config = load_config(run / "config.resolved.yaml", []).config
    scene = build_scene(config)
    world = SawingWorld(config, scene.saw_start, scene.initial_q)
    try:
        view, projection = _camera_matrices(config, SMALL)
        project = _Projector(view, projection, SMALL.width, SMALL.height)
        for row in (0, len(log["t"]) // 2, len(log["t"]) - 1):
            image = _render_row(world, log, row, view, projection, SMALL)
            for name in "AB":
                u, v = np.round(project(log[f"{name}_position"][row])[0]).astype(int)
                patch = image[v - 2 : v + 3, u - 2 : u + 3]
                assert patch.size and patch.min() < 200, (name, row)  # not background
    finally:
        world.close()


@pytest.mark.parametrize("seed", range(5))
def test_the_stiffness_ellipsoid_has_semi_axes_root_k(seed):
    rng = np.random.default_rng(seed)
    vectors, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    k = rng.uniform(10.0, 3000.0, 3)
    K = (vectors * k) @ vectors.T
    scale = 0.004
    centre = rng.normal(size=3)
    curves = ellipsoid_sections(centre, K, scale)
    radii = np.concatenate([np.linalg.norm(c - centre, axis=1) for c in curves])
    np.testing.assert_allclose(radii.max(), math.sqrt(k.max()) * scale, rtol=1e-3)
    np.testing.assert_allclose(radii.min(), math.sqrt(k.min()) * scale, rtol=1e-3)


def test_a_folder_without_a_log_is_an_error_naming_it(tmp_path):
    (tmp_path / "config.resolved.yaml").write_text("name: x\n")
    with pytest.raises(StiffcastError, match=r"log.npz: missing"):
        render_replay(tmp_path, tmp_path / "out.mp4")
    assert not (tmp_path / "out.mp4").exists()


def test_a_corrupt_log_is_an_error_and_writes_nothing(run, tmp_path):
    broken = tmp_path / "run"
    broken.mkdir()
    (broken / "config.resolved.yaml").write_bytes((run / "config.resolved.yaml").read_bytes())
    (broken / "log.npz").write_bytes(b"not a zip file")
    code = main(["replay", str(broken), "-o", str(tmp_path / "out.mp4"), "-q"])
    assert code == 2
    assert not any(p.suffix == ".mp4" or p.name.endswith(".tmp") for p in tmp_path.iterdir())


def test_run_with_video_writes_it_beside_the_figures(tmp_path):
    code = main(
        ["run", "e2_learned_y", "--set", "duration=1.0", "--root", str(tmp_path), "--video", "-q"]
    )
    assert code == 1  # 1 s: approach only
    (folder,) = tmp_path.iterdir()
    frames = _frames(folder / "figures" / "replay.mp4")
    assert len(frames) == 30 and frames[0].shape == (480, 640, 3)
