"""``stiffcast campaign FILE``: a randomised fault campaign of episodes, on any executor.

The config's ``campaign:`` block (:class:`framework.core.config.schema.CampaignConfig`) says how many
episodes, a seed, and what to draw. Episode i draws from its own generator
``numpy.random.default_rng([seed, i])`` — so an episode's values do not depend on how many
episodes run or in which order — in this order: a variant (uniformly, if any; it sets its
``set`` values), the common ``parameters`` then the variant's (each a key path of the config
and a distribution), then the impulses; the episode's own ``seed`` (disturbance noise, dropped
ticks) is drawn too unless a parameter sets it. Every drawn config is validated like a file.

The campaign folder holds ``campaign.yaml`` (the config), one atomic run folder per episode,
``summary.json`` (every episode's drawn values, metrics, fault and crash) and ``campaign.md``:
crashes (an exception in the run), faults by kind (a plugin that raised is the fault kind
``plugin``), safety interventions, limit violations, QP-infeasible ticks and non-finite values
in the logs (every measured or commanded key).
"""

from __future__ import annotations

import copy
import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from framework.app.executor import Executor
from framework.app.report import markdown_cell
from framework.app.run_store import RunStore
from framework.app.runner import (
    Backend,
    PointJob,
    run_jobs,
    simulation_backend,
    write_json_atomic,
)
from framework.core.config.loader import LoadedConfig, apply_override, validate
from framework.core.config.schema import (
    CampaignConfig,
    DistributionConfig,
    ImpulseDistributionConfig,
)
from framework.core.errors import ConfigError

#: ``metrics.json`` counters of what reached the joints (all zero in a healthy campaign), and
#: the ticks on which a controller reported its QP infeasible.
VIOLATIONS = (
    "torque_limit_violations",
    "torque_rate_violations",
    "joint_limit_violations",
    "qp_infeasible_ticks",
)


def draw(distribution: DistributionConfig, rng: np.random.Generator) -> Any:
    """One value of ``distribution`` (schema docstring), as plain YAML-able Python."""
    if distribution.choice is not None:
        return copy.deepcopy(distribution.choice[int(rng.integers(len(distribution.choice)))])
    if distribution.uniform is not None:
        low, high = (np.asarray(v, dtype=float) for v in distribution.uniform)
        return np.asarray(rng.uniform(low, high)).tolist()  # a float, or a list
    if distribution.loguniform is not None:
        low, high = distribution.loguniform
        return float(math.exp(rng.uniform(math.log(low), math.log(high))))
    normal = distribution.normal
    for _ in range(1000):
        value = float(rng.normal(normal.mean, normal.std))
        if normal.low <= value <= normal.high:
            return value
    return float(min(max(normal.mean, normal.low), normal.high))


def draw_impulses(spec: ImpulseDistributionConfig, rng: np.random.Generator) -> list[dict]:
    """``spec.count`` impulses, each at a uniform time, duration and magnitude, in a uniformly
    random direction."""
    impulses = []
    for _ in range(int(rng.integers(spec.count[0], spec.count[1] + 1))):
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        magnitude = rng.uniform(*spec.magnitude)
        impulses.append(
            {
                "time": float(rng.uniform(*spec.time)),
                "duration": float(rng.uniform(*spec.duration)),
                "force": (magnitude * direction).tolist(),
            }
        )
    return impulses


@dataclass(frozen=True)
class CampaignEpisode:
    """One drawn episode of a campaign: its index, variant, drawn values (key path → value)
    and the validated config they make."""

    index: int
    variant: str | None
    drawn: dict[str, Any]  # key.path → value
    loaded: LoadedConfig


def draw_episode(loaded: LoadedConfig, campaign: CampaignConfig, index: int) -> CampaignEpisode:
    """Episode ``index`` of the campaign (module docstring)."""
    rng = np.random.default_rng([campaign.seed, index])
    raw = {k: v for k, v in copy.deepcopy(loaded.raw).items() if k != "campaign"}
    drawn: dict[str, Any] = {}
    variant = None
    parameters = dict(campaign.parameters)
    if campaign.variants:
        variant = campaign.variants[int(rng.integers(len(campaign.variants)))]
        for key, value in variant.set.items():
            apply_override(raw, key, copy.deepcopy(value))
        parameters.update(variant.parameters)
    for key, distribution in parameters.items():
        drawn[key] = draw(distribution, rng)
    if campaign.impulses is not None:
        drawn["disturbances.impulses"] = draw_impulses(campaign.impulses, rng)
    if "seed" not in drawn:
        drawn["seed"] = int(rng.integers(2**31))
    for key, value in drawn.items():
        apply_override(raw, key, copy.deepcopy(value))
    try:
        child = validate(raw, loaded.path)
    except ConfigError as exc:
        raise ConfigError(
            loaded.path, [(f"campaign episode {index} -> {k}", m) for k, m in exc.problems]
        ) from None
    return CampaignEpisode(index, variant.name if variant else None, drawn, child)


def support(distribution: DistributionConfig) -> list[Any]:
    """The values that bound what ``distribution`` can draw: both ends of a range (a normal
    without bounds: mean ± 5 std), every choice."""
    if distribution.choice is not None:
        return copy.deepcopy(distribution.choice)
    if distribution.uniform is not None:
        return [np.asarray(v, dtype=float).tolist() for v in distribution.uniform]
    if distribution.loguniform is not None:
        return [float(v) for v in distribution.loguniform]
    n = distribution.normal
    return [float(max(n.low, n.mean - 5 * n.std)), float(min(n.high, n.mean + 5 * n.std))]


def check_campaign(loaded: LoadedConfig) -> list[CampaignEpisode]:
    """Every check of a campaign before it runs (``validate`` runs this too): each parameter at
    each end of its range, in each variant, validated like a file; then every episode drawn
    and validated. Raises :class:`ConfigError` naming the parameter and the value."""
    campaign = loaded.config.campaign
    if campaign is None:
        raise ConfigError(loaded.path, [("campaign", "this experiment has no campaign block")])
    base = {k: v for k, v in copy.deepcopy(loaded.raw).items() if k != "campaign"}
    for variant in campaign.variants or [None]:
        raw = copy.deepcopy(base)
        for key, value in (variant.set if variant else {}).items():
            apply_override(raw, key, copy.deepcopy(value))
        where = f"campaign.variants.{variant.name}" if variant else "campaign"
        try:
            validate(raw, loaded.path)
        except ConfigError as exc:
            raise ConfigError(
                loaded.path, [(f"{where}.set -> {k}", m) for k, m in exc.problems]
            ) from None
        parameters = {**campaign.parameters, **(variant.parameters if variant else {})}
        for key, distribution in parameters.items():
            for value in support(distribution):
                trial = copy.deepcopy(raw)
                apply_override(trial, key, copy.deepcopy(value))
                try:
                    validate(trial, loaded.path)
                except ConfigError as exc:
                    raise ConfigError(
                        loaded.path,
                        [
                            (f"{where}.parameters.{key} (can draw {value!r}) -> {k}", m)
                            for k, m in exc.problems
                        ],
                    ) from None
    return [draw_episode(loaded, campaign, i) for i in range(campaign.episodes)]


@dataclass(frozen=True)
class CampaignResult:
    path: Path
    summary: dict[str, Any]
    report: str

    @property
    def crashes(self) -> int:
        return sum(e["crash"] is not None for e in self.summary["episodes"])

    @property
    def faults(self) -> int:
        """Episodes that ran and ended in a fault (a crash is counted by :attr:`crashes`)."""
        return sum(
            e["crash"] is None and (e["metrics"] or {}).get("fault") is not None
            for e in self.summary["episodes"]
        )

    @property
    def episodes(self) -> int:
        return len(self.summary["episodes"])


def run_campaign(
    loaded: LoadedConfig,
    backend: Backend = simulation_backend,
    progress: bool = True,
    root: Path | None = None,
    executor: Executor | None = None,
) -> CampaignResult:
    """Draw and run every episode; write ``summary.json`` and ``campaign.md``."""
    episodes = check_campaign(loaded)
    name = loaded.config.name
    store = RunStore(root if root is not None else loaded.config.outputs.root)
    folder = store.new_folder(name)
    (folder / "campaign.yaml").write_text(
        yaml.safe_dump(loaded.raw, sort_keys=False), encoding="utf-8"
    )
    jobs = [PointJob(e.index, f"{name}-{e.index:03d}", e.loaded, folder, backend) for e in episodes]
    results = run_jobs(jobs, executor, progress, f"campaign {name}")
    entries = [_entry(e, results[e.index], folder) for e in episodes]
    summary = {
        "name": name,
        "config": str(loaded.path),
        "seed": loaded.config.campaign.seed,
        "episodes": entries,
    }
    write_json_atomic(folder / "summary.json", summary)
    report = campaign_report(summary)
    (folder / "campaign.md").write_text(report, encoding="utf-8")
    return CampaignResult(folder, summary, report)


def _entry(episode: CampaignEpisode, result: dict[str, Any], folder: Path) -> dict[str, Any]:
    metrics = result.get("metrics")
    crash = result.get("error")
    nonfinite = None
    if result["folder"] is not None:
        from sim.episode_log import nonfinite_values

        with np.load(folder / result["folder"] / "log.npz") as log:
            nonfinite = nonfinite_values({k: log[k] for k in log.files})
    return {
        "index": episode.index,
        "variant": episode.variant,
        "drawn": episode.drawn,
        "folder": result["folder"],
        "metrics": metrics,
        "crash": crash,
        "nonfinite_log_values": nonfinite,
    }


def campaign_report(summary: dict[str, Any]) -> str:
    """The markdown tables of ``campaign.md``."""
    entries = summary["episodes"]
    ran = [e for e in entries if e["metrics"] is not None]
    crashes = [e for e in entries if e["crash"] is not None]
    faults = Counter(e["metrics"].get("fault_kind") or "none" for e in ran)
    completed = sum(bool(e["metrics"].get("completed")) for e in ran)
    lines = [
        f"# Campaign {summary['name']} (seed {summary['seed']}, {len(entries)} episodes)",
        "",
        "| outcome | episodes |",
        "|---|---|",
        f"| completed (every stroke, no fault) | {completed} |",
        f"| crashed (an exception in the run) | {len(crashes)} |",
    ]
    lines += [f"| fault: {kind} | {count} |" for kind, count in sorted(faults.items())]
    lines += ["", "| what reached the joints / the logs | total |", "|---|---|"]
    for key in VIOLATIONS:
        lines.append(f"| {key} | {sum(e['metrics'].get(key, 0) for e in ran)} |")
    lines.append(f"| non-finite log values | {sum(e['nonfinite_log_values'] or 0 for e in ran)} |")
    safety = Counter()
    for e in ran:
        safety.update({k: v for k, v in e["metrics"].get("safety", {}).items() if k != "robots"})
    lines += ["", "| safety layer | ticks (episodes) |", "|---|---|"]
    for key in sorted(safety):
        touched = sum(e["metrics"].get("safety", {}).get(key, 0) > 0 for e in ran)
        lines.append(f"| {key} | {safety[key]} ({touched}) |")
    reasons = Counter(_reason(e["metrics"]["fault"]) for e in ran if e["metrics"].get("fault"))
    if reasons:
        lines += ["", "| fault | episodes |", "|---|---|"]
        lines += [f"| {markdown_cell(reason)} | {n} |" for reason, n in reasons.most_common()]
    if crashes:
        lines += ["", "| crashed episode | variant | message |", "|---|---|---|"]
        lines += [
            f"| {e['index']} | {e['variant']} | {markdown_cell(e['crash'])} |" for e in crashes
        ]
    return "\n".join(lines) + "\n"


def _reason(fault: str) -> str:
    """A fault message without its numbers, to group episodes by cause."""
    return " ".join(w for w in fault.replace(":", " :").split() if not any(c.isdigit() for c in w))
