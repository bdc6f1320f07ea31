"""The one-way layers of docs/DESIGN.md hold, and `make lint` would catch a violation."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
LINT_IMPORTS = Path(sys.executable).parent / "lint-imports"
PACKAGES = ("framework", "controllers", "learning", "perception", "sim")

pytestmark = pytest.mark.skipif(not LINT_IMPORTS.exists(), reason="import-linter not installed")


def lint(tree: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(LINT_IMPORTS), "--no-cache"], cwd=tree, capture_output=True, text=True, timeout=300
    )


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    for name in PACKAGES:
        shutil.copytree(REPO / name, tmp_path / name, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(REPO / "pyproject.toml", tmp_path)
    return tmp_path


@pytest.mark.parametrize(
    ("module", "line", "contract"),
    [
        ("framework/core/errors.py", "import sim.world", "framework's core imports none"),
        ("controllers/trajectory.py", "import learning.gmr", "independent of each other"),
        ("learning/cds.py", "from sim import episode", "neither sim nor framework.app"),
        ("controllers/so3.py", "import pybullet", "only sim touches PyBullet"),
        ("sim/metrics.py", "from framework.app import report", "sim does not import"),
    ],
)
def test_a_deliberate_violation_breaks_its_contract(tree, module, line, contract):
    assert lint(tree).returncode == 0  # the copy as it is keeps every contract
    with (tree / module).open("a") as f:
        f.write(f"\n{line}  # deliberate layer violation\n")
    out = lint(tree)
    assert out.returncode != 0
    broken = [ln for ln in out.stdout.splitlines() if ln.rstrip().endswith("BROKEN")]
    assert any(contract in ln for ln in broken), out.stdout
