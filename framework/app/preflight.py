"""The checks every experiment command runs before any work — ``validate`` runs exactly these.

``run``, ``sweep`` and ``campaign`` call :func:`preflight` on the loaded config before they
create an output folder, so what ``validate`` passes they accept, and what they refuse
``validate`` refuses: the schema and every plugin's params (at load), each point of a sweep
block, every value a campaign block can draw and each of its episodes, and each robot's
stiffness source built and queried along its planned path (model files, the initial pose's
inverse kinematics, the transfer check's warnings).
"""

from __future__ import annotations

from dataclasses import dataclass

from framework.core.compile_notice import compile_notice
from framework.core.config.loader import LoadedConfig, expand_sweep


@dataclass(frozen=True)
class Preflight:
    """What the checks found: sweep points and campaign episodes (0 without the block) and
    the transfer check's warnings."""

    sweep_points: int
    campaign_episodes: int
    warnings: list[str]


def preflight(loaded: LoadedConfig) -> Preflight:
    """Run every check (module docstring); raises the first error (a ``StiffcastError``)."""
    from framework.app.campaign import check_campaign
    from framework.app.transfer_check import stiffness_along_plan, warnings

    points = len(expand_sweep(loaded)) if loaded.config.sweep else 0
    episodes = len(check_campaign(loaded)) if loaded.config.campaign else 0
    with compile_notice():  # the sources' first queries compile the GMR on a fresh install
        profiles = stiffness_along_plan(loaded)
    return Preflight(points, episodes, warnings(profiles))
