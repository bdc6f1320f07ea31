"""The wheel a user installs: every package in it, and `stiffcast demo` running from it.

The wheel is built from this checkout and installed, without its dependencies, into a fresh
venv that borrows the test environment's dependencies (a ``.pth`` line: the editable install
of this checkout only answers imports the wheel cannot). The demo then runs from an unrelated folder, so it
can only find the bundled configs and data inside the installed package.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import venv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def test_every_package_is_listed_in_pyproject():
    listed = set(
        tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    mapped = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-dir"
    ]
    found = set()
    for top in ("framework", "controllers", "learning", "perception", "sim"):
        for init in (REPO / top).rglob("__init__.py"):
            found.add(".".join(init.parent.relative_to(REPO).parts))
    found |= set(mapped)
    assert found == listed


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """A venv with the built wheel of this checkout; returns its bin folder."""
    root = tmp_path_factory.mktemp("wheel")
    run = lambda *cmd: subprocess.run(cmd, check=True, capture_output=True, text=True)  # noqa: E731
    # built from a copy: setuptools leaves build/ and *.egg-info/ in the tree it builds
    source = root / "source"
    shutil.copytree(
        REPO,
        source,
        ignore=shutil.ignore_patterns(
            ".venv", ".git", "runs", "build", "*.egg-info", "__pycache__", ".*_cache"
        ),
    )
    run(
        sys.executable,
        "-m",
        "pip",
        "wheel",
        "--no-deps",
        "--no-build-isolation",
        "-q",
        "-w",
        str(root / "dist"),
        str(source),
    )
    (wheel,) = (root / "dist").glob("stiffcast-*.whl")
    env_dir = root / "venv"
    venv.create(env_dir, with_pip=False)
    site = Path(
        sysconfig.get_path("purelib", vars={"base": str(env_dir), "platbase": str(env_dir)})
    )
    # addsitedir: the dependencies' own .pth files (cmeel's Pinocchio path) are processed too;
    # this checkout's editable finder then comes after the wheel, which wins every import
    borrowed = sysconfig.get_path("purelib")
    (site / "test-dependencies.pth").write_text(f"import site; site.addsitedir({borrowed!r})\n")
    run(
        sys.executable,
        "-m",
        "pip",
        "--python",
        str(env_dir / "bin" / "python"),
        "install",
        "--no-deps",
        "-q",
        str(wheel),
    )
    return env_dir / "bin"


@pytest.mark.slow
def test_demo_runs_from_the_installed_wheel(installed, tmp_path):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    # no wall-clock limit: a loaded CI machine takes what it takes (CI's own limit applies)
    out = subprocess.run(
        [str(installed / "stiffcast"), "demo", "-o", "demo-out", "-q"],
        cwd=elsewhere,
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert str(REPO) not in out.stdout  # nothing came from the checkout
    assert "[FAIL]" not in out.stdout
    assert out.stdout.count("[ok]") == 7
    result = elsewhere / "demo-out"
    assert (result / "demo_summary.md").is_file()
    assert (result / "e2_roles_constant_vs_learned.png").is_file()
    assert {p.name for p in (result / "learned").iterdir()} >= {
        "model_A.npz",
        "model_B.npz",
        "figures",
    }
    e2b = next(result.glob("e2_learned_y-*"))
    metrics = json.loads((e2b / "metrics.json").read_text())
    assert metrics["stable"] and metrics["completed"] and metrics["puller_led_fraction"] >= 0.8


def test_bundled_experiments_by_name_and_copied_from_the_wheel(installed, tmp_path):
    """From any folder: list the bundled experiments, validate one by name, copy them (with
    the data they use) and validate the copy."""

    def stiffcast(*args):
        command = [str(installed / "stiffcast"), *args]
        return subprocess.run(command, cwd=tmp_path, capture_output=True, text=True)

    listed = stiffcast("configs")
    assert (
        listed.returncode == 0 and "e2_learned_y" in listed.stdout and "_base" not in listed.stdout
    )
    by_name = stiffcast("validate", "e2_learned_y")
    assert by_name.returncode == 0, by_name.stderr
    assert str(REPO) not in by_name.stdout
    assert stiffcast("configs", "--copy", "mine").returncode == 0
    copied = stiffcast("validate", "mine/configs/e2_learned_y.yaml")
    assert copied.returncode == 0, copied.stderr
    assert (tmp_path / "mine" / "data" / "model_A.npz").is_file()
