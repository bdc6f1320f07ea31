"""``stiffcast transfer-check CONFIG``: each robot's stiffness along its planned path, before
any simulation.

Each robot's stiffness source is built as the episode builds it (with the planned path in its
:class:`~framework.core.stiffness_source.SourceContext`) and queried along that path at the control
rate with the planned timing — so a filtered source (``gmr-cds``) moves as it will on the
robot. From the two profiles: the fraction of each path inside the demonstrated data (sources
that can tell, :meth:`~framework.core.stiffness_source.StiffnessSource.inside_data`), the phase relation of the robots' K_yy (correlation over the
saw phase), and the leader each stroke should have if stiffness alone decides. Both hands
hold one rigid saw, so they see the same tracking error and share the force in proportion to
their K_yy; the error is largest in the first half of a stroke, where the saw breaks away
from static friction and accelerates — so the predicted leader is the robot whose mean K_yy
over the first half of the stroke exceeds the other's by the metrics' dominance margin (10 %).
(Over a whole stroke the mean K_yy of two mirror-image profiles is the same.) ``stiffcast stability``
evaluates its poles on the same profiles.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from framework.core.config.loader import LoadedConfig
from framework.core.registry import STIFFNESS_SOURCES
from framework.core.stiffness_source import SourceContext

ROBOTS = ("A", "B")
#: Below this fraction of the path inside the demonstrated data, ``validate`` warns.
MIN_INSIDE_FRACTION = 0.9


@dataclass(frozen=True)
class StiffnessProfiles:
    """Both robots' stiffness along the planned saw phase.

    Attributes:
        t: Time from the start of the saw phase [s] (N,).
        stroke: Stroke index (N,).
        saw_y: Planned saw centre along y [m] (N,).
        positions: Each robot's queried TCP positions (N, 3) [m].
        stiffness: Each robot's stiffness as its source returns it, in time order (N, 3, 3) [N/m].
        inside: Each robot's fraction of the path inside the demonstrated data (``None``: the
            source cannot tell).
        input_map: Each robot's source's account of its input map (``None``: not a learned source).
        plugins: Each robot's stiffness plugin name.
    """

    t: np.ndarray
    stroke: np.ndarray
    saw_y: np.ndarray
    positions: dict[str, np.ndarray]
    stiffness: dict[str, np.ndarray]
    inside: dict[str, float | None]
    input_map: dict[str, str | None]
    plugins: dict[str, str]

    def stroke_means(self, axis: int = 1, part: float = 0.5) -> np.ndarray:
        """Mean K along ``axis`` over the first ``part`` of each stroke, per stroke and robot
        (strokes, 2) [N/m]."""
        rows = []
        for s in np.unique(self.stroke):
            index = np.flatnonzero(self.stroke == s)
            index = index[: max(1, round(part * len(index)))]
            rows.append([self.stiffness[r][index, axis, axis].mean() for r in ROBOTS])
        return np.array(rows)

    def predicted_leaders(self, margin: float) -> list[str]:
        """Per stroke "A", "B", or "-" when neither mean K_yy over the stroke's first half
        exceeds the other's by ``margin`` (module docstring)."""
        leaders = []
        for ka, kb in self.stroke_means():
            leaders.append(
                "A" if ka > (1 + margin) * kb else "B" if kb > (1 + margin) * ka else "-"
            )
        return leaders

    def phase_correlation(self) -> float | None:
        """Correlation of K_yy of A and B over the path (None when either is constant)."""
        ka, kb = (self.stiffness[r][:, 1, 1] for r in ROBOTS)
        if np.ptp(ka) < 1e-9 or np.ptp(kb) < 1e-9:
            return None
        return float(np.corrcoef(ka, kb)[0, 1])


def stiffness_along_plan(
    loaded: LoadedConfig, offset=(0.0, 0.0, 0.0), scene=None
) -> StiffnessProfiles:
    """Query both robots' sources along their planned paths (shifted by ``offset`` [m], e.g. to
    see what a hand riding 1 cm higher than planned would get); ``scene`` is the config's
    :func:`sim.setup.build_scene`, built here when not given."""
    from sim.setup import build_scene

    cfg = loaded.config
    scene = scene if scene is not None else build_scene(cfg)
    dt = cfg.world.time_step
    stiffness, inside, maps, positions, plugins = {}, {}, {}, {}, {}
    for name in ROBOTS:
        spec = getattr(cfg.stiffness, name)
        cls = STIFFNESS_SOURCES.get(spec.plugin)
        source = cls(
            loaded.plugin_params[f"stiffness.{name}"],
            SourceContext(name, loaded.config_dir, dt, scene.planned_paths[name]),
        )
        source.reset()
        path = scene.planned_paths[name] + np.asarray(offset, dtype=float)
        positions[name], plugins[name] = path, spec.plugin
        stiffness[name] = np.array(
            [source.stiffness(p, t) for p, t in zip(path, scene.planned_time, strict=True)]
        )
        judged = [source.inside_data(p) for p in path[::10]]
        inside[name] = None if None in judged else float(np.mean(judged))
        maps[name] = source.describe_input_map()
    saw_y = scene.planned_paths["A"][:, 1] - scene.handles["A"].translation[1]
    return StiffnessProfiles(
        scene.planned_time, scene.planned_stroke, saw_y, positions, stiffness, inside, maps, plugins
    )


def summary_lines(profiles: StiffnessProfiles) -> list[str]:
    """What ``transfer-check`` prints."""
    from sim.metrics import DOMINANCE_MARGIN, alternation_fraction

    lines = []
    for name in ROBOTS:
        k = profiles.stiffness[name][:, 1, 1]
        where = (
            ""
            if profiles.inside[name] is None
            else f"; path inside the demonstrated data {100 * profiles.inside[name]:.0f} %"
        )
        lines.append(
            f"robot {name} ({profiles.plugins[name]}): K_yy {k.min():.0f}–{k.max():.0f} N/m, "
            f"mean {k.mean():.0f}{where}"
        )
        if profiles.input_map[name]:
            lines.append(f"  input map: {profiles.input_map[name]}")
    corr = profiles.phase_correlation()
    relation = (
        "constant on at least one robot"
        if corr is None
        else f"correlation {corr:+.2f} ({'opposite phase' if corr < -0.5 else 'in phase' if corr > 0.5 else 'no clear phase relation'})"
    )
    lines.append(f"K_yy of A and B along the strokes: {relation}")
    leaders = profiles.predicted_leaders(DOMINANCE_MARGIN)
    puller = alternation_fraction(leaders)
    lines.append(
        f"predicted leaders (stiffness alone): {' '.join(leaders)} — the pulling robot "
        f"leads {round(puller * len(leaders))}/{len(leaders)} strokes"
    )
    return lines


def warnings(profiles: StiffnessProfiles) -> list[str]:
    """What ``validate`` warns about: paths that leave the demonstrated data."""
    return [
        f"robot {name}: only {100 * frac:.0f} % of the planned path maps inside the "
        f"demonstrated data of its model (see stiffcast transfer-check)"
        for name, frac in profiles.inside.items()
        if frac is not None and frac < MIN_INSIDE_FRACTION
    ]


def draw(profiles: StiffnessProfiles, path: Path, title: str) -> Path:
    """K_xx, K_yy, K_zz of both robots along the planned strokes, strokes shaded by their
    predicted leader."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sim.metrics import DOMINANCE_MARGIN

    leaders = profiles.predicted_leaders(DOMINANCE_MARGIN)
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    colours = {"A": "tab:blue", "B": "tab:orange"}
    for row, (axis, label) in enumerate(zip(range(3), ("K_xx", "K_yy", "K_zz"), strict=True)):
        ax = axes[row]
        for name in ROBOTS:
            ax.plot(
                profiles.t,
                profiles.stiffness[name][:, axis, axis],
                color=colours[name],
                label=f"robot {name}",
            )
        ax.set_ylabel(f"{label} [N/m]")
        for s, leader in zip(np.unique(profiles.stroke), leaders, strict=True):
            span = profiles.t[profiles.stroke == s]
            if leader != "-":
                ax.axvspan(span[0], span[-1], color=colours[leader], alpha=0.08)
            if row == 0:
                ax.text(
                    0.5 * (span[0] + span[-1]),
                    1.02,
                    leader,
                    transform=ax.get_xaxis_transform(),
                    ha="center",
                    color=colours.get(leader, "grey"),
                )
    axes[0].legend(loc="upper right")
    axes[-1].set_xlabel("time in the saw phase [s]")
    fig.suptitle(f"{title}: stiffness along the planned strokes (shading: predicted leader)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
