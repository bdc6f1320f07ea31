"""Read, merge, override and validate experiment files.

``extends:`` (a path or a list of paths, relative to the file) names base files merged first,
in order; the file's own keys are merged on top. The merge is deliberately small: mappings
merge key by key, anything else (scalars, lists) is replaced whole. ``--set key.path=value``
overrides apply after the merge; values are parsed as YAML (``1e-3``, ``[0, 800, 800]``).

A plugin's ``params`` belong to the plugin they were written for: where a file or an override
switches a plugin (``controller.plugin``, ``stiffness.A.plugin`` to another name), the params
merged so far are dropped and the new plugin starts from its own defaults plus whatever params
the same file or later overrides give it. ``params: null`` is the same as ``params: {}``.
"""

from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import pydantic
import yaml

from framework.core.config.schema import ExperimentConfig
from framework.core.errors import ConfigError, PluginError, UnknownPluginError
from framework.core.input_limits import InputLimitError, parse_yaml, regular_file, short

Raw = dict[str, Any]
#: Longest chain of ``extends:`` files.
MAX_EXTENDS = 32


@dataclass(frozen=True)
class LoadedConfig:
    """A validated experiment and where it came from.

    Attributes:
        config: The validated experiment.
        raw: The merged, overridden mapping that validated (what ``config.resolved.yaml`` holds).
        path: The experiment file.
        plugin_params: Validated plugin parameters by key path ("controller", "stiffness.A", …).
    """

    config: ExperimentConfig
    raw: Raw
    path: Path
    plugin_params: dict[str, pydantic.BaseModel] = field(default_factory=dict)

    @property
    def config_dir(self) -> Path:
        return self.path.parent


def read_yaml(path: Path) -> Raw:
    """One YAML mapping from ``path`` (``yaml.safe_load``), or a :class:`ConfigError`."""
    try:
        text = regular_file(path, "config").read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(
            path,
            [("", "file not found (or name a bundled experiment: `stiffcast configs` lists them)")],
        ) from None
    except (OSError, UnicodeDecodeError, InputLimitError) as exc:
        raise ConfigError(path, [("", f"cannot read: {exc}")]) from None
    try:
        data = parse_yaml(text, path)
    except yaml.YAMLError as exc:
        raise ConfigError(path, [("", f"not valid YAML: {short(str(exc))}")]) from None
    except InputLimitError as exc:
        raise ConfigError(path, [("", str(exc))]) from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(
            path, [("", f"expected a mapping at top level, got {type(data).__name__}")]
        )
    return data


#: Key paths of the plugin specs (``plugin`` + ``params``) of an experiment.
PLUGIN_SPECS = ("controller", "stiffness.A", "stiffness.B")


def _switches_plugin(base: Any, top: Any) -> bool:
    """True when the plugin spec ``top`` names another plugin than ``base``."""
    return (
        isinstance(base, dict)
        and isinstance(top, dict)
        and "plugin" in top
        and top["plugin"] != base.get("plugin")
    )


def merge(base: Raw, top: Raw, _prefix: str = "") -> Raw:
    """Deep merge: mappings key by key, everything else replaced by ``top``'s value; a plugin
    spec that switches plugin drops the params merged before it (module docstring)."""
    out = copy.deepcopy(base)
    for key, value in top.items():
        key_path = f"{_prefix}{key}"
        if key_path in PLUGIN_SPECS and _switches_plugin(out.get(key), value):
            out[key] = copy.deepcopy(value)
        elif isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value, f"{key_path}.")
        else:
            out[key] = copy.deepcopy(value)
    return out


def _origins(raw: Raw, path: Path, prefix: str = "") -> dict[str, Path]:
    out = {}
    for key, value in raw.items():
        key_path = f"{prefix}{key}"
        out[key_path] = path
        if isinstance(value, dict):
            out.update(_origins(value, path, key_path + "."))
    return out


def resolve_extends(path: Path, _chain: tuple[Path, ...] = ()) -> tuple[Raw, dict[str, Path]]:
    """The file's mapping with its ``extends:`` bases merged in, and each key's origin file."""
    path = path.resolve()
    if path in _chain:
        cycle = " -> ".join(p.name for p in (*_chain, path))
        raise ConfigError(_chain[0], [("extends", f"cycle: {cycle}")])
    if len(_chain) >= MAX_EXTENDS:
        raise ConfigError(
            _chain[0], [("extends", f"a chain of more than {MAX_EXTENDS} files (at {path})")]
        )
    data = read_yaml(path)
    bases = data.pop("extends", [])
    if isinstance(bases, str):
        bases = [bases]
    if not isinstance(bases, list) or not all(isinstance(b, str) for b in bases):
        raise ConfigError(path, [("extends", "expected a file path or a list of file paths")])
    merged: Raw = {}
    origins: dict[str, Path] = {}
    for base in bases:
        base_path = path.parent / base
        if not base_path.is_file():
            raise ConfigError(path, [("extends", f"base file not found: {base_path}")])
        base_raw, base_origins = resolve_extends(base_path, (*_chain, path))
        merged = merge(merged, base_raw)
        origins.update(base_origins)
    origins.update(_origins(data, path))
    return merge(merged, data), origins


def parse_override(text: str) -> tuple[str, Any]:
    """``"task.strokes=4"`` → ``("task.strokes", 4)``; the value is parsed as YAML."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise ConfigError(None, [(text, "override must look like key.path=value")])
    try:
        return key.strip(), parse_yaml(value, f"--set {key.strip()}")
    except yaml.YAMLError as exc:
        raise ConfigError(None, [(key, f"value is not valid YAML: {short(str(exc))}")]) from None
    except InputLimitError as exc:
        raise ConfigError(None, [(key, str(exc))]) from None


def set_path(raw: Raw, key_path: str, value: Any) -> None:
    """Set ``raw[a][b]…= value`` for ``key_path = "a.b…"``; integer parts index lists."""
    parts = key_path.split(".")
    node: Any = raw
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            try:
                index = int(part)
                node[index]
            except (ValueError, IndexError):
                raise ConfigError(
                    None,
                    [(".".join(parts[: i + 1]), f"not a valid index into a list of {len(node)}")],
                ) from None
            if last:
                node[index] = value
            else:
                node = node[index]
        elif isinstance(node, dict):
            if last:
                node[part] = value
            elif part not in node and parts[i + 1].isdigit():
                raise ConfigError(
                    None,
                    [
                        (
                            ".".join(parts[: i + 1]),
                            "is not in the file, so it has no index to set; "
                            "set the whole list instead",
                        )
                    ],
                )
            else:
                node = node.setdefault(part, {})
        else:
            raise ConfigError(None, [(".".join(parts[:i]), "is a value, not a mapping or list")])


def _format_loc(loc: tuple[Any, ...]) -> str:
    return ".".join(str(p) for p in loc)


def validation_problems(exc: pydantic.ValidationError, prefix: str = "") -> list[tuple[str, str]]:
    """``(key_path, message)`` for every error of ``exc``, key paths under ``prefix``."""
    out = []
    for err in exc.errors():
        loc = _format_loc(err["loc"])
        key = f"{prefix}.{loc}" if prefix and loc else (prefix or loc)
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown key (not part of the schema; check its spelling)"
        elif err["type"] == "missing":
            msg = "required key is missing"
        elif "input" in err and err["type"] not in ("value_error", "assertion_error"):
            msg = f"{msg} (got {err['input']!r})"
        out.append((key, msg))
    return out


def validated(model: type[pydantic.BaseModel], values: dict, prefix: str, what: str):
    """``model(**values)``, or a :class:`ConfigError` (exit code 2) naming each bad key as
    ``prefix.key`` — for parameters given on the command line."""
    try:
        return model(**values)
    except pydantic.ValidationError as exc:
        raise ConfigError(None, validation_problems(exc, prefix), what=what) from None


def _annotate(problems: list[tuple[str, str]], origins: dict[str, Path], top: Path):
    """Say which base file set a key, where it is not the top file."""
    out = []
    for key, msg in problems:
        parts = key.split(".")
        for n in range(len(parts), 0, -1):
            origin = origins.get(".".join(parts[:n]))
            if origin is not None:
                if origin != top:
                    msg = f"{msg} [set in {origin}]"
                break
        out.append((key, msg))
    return out


class RelativeToConfig:
    """Marks a plugin parameter as a file path: a relative value is resolved against the
    folder of the config file that set it (across ``extends:``; ``--set`` values against the
    current folder). Use as ``ConfigPath`` (``Annotated[str, RelativeToConfig()]``)."""


ConfigPath = Annotated[str, RelativeToConfig()]


def _resolve_paths(
    params: pydantic.BaseModel, key: str, origins: dict[str, Path], top: Path
) -> pydantic.BaseModel:
    """``params`` with its :data:`ConfigPath` fields made absolute (see :class:`RelativeToConfig`)."""
    updates = {}
    for name, info in type(params).model_fields.items():
        value = getattr(params, name)
        if not any(isinstance(m, RelativeToConfig) for m in info.metadata) or value is None:
            continue
        if Path(value).is_absolute():
            continue
        origin = origins.get(f"{key}.params.{name}", top)
        folder = Path.cwd() if origin == Path("<--set>") else Path(origin).parent
        updates[name] = str((folder / value).resolve())
    return params.model_copy(update=updates) if updates else params


def validate_plugins(
    config: ExperimentConfig, origins: dict[str, Path] | None = None, top: Path | None = None
) -> tuple[dict[str, pydantic.BaseModel], list]:
    """Validate every plugin's params with its own schema; returns (params, problems).

    File-path parameters (:data:`ConfigPath`) come back absolute, resolved against the file
    that set them (``origins``: key path → file; ``top``: the experiment file)."""
    from framework.core.registry import CONTROLLERS, STIFFNESS_SOURCES

    specs = [("controller", CONTROLLERS, config.controller)]
    specs += [(f"stiffness.{r}", STIFFNESS_SOURCES, getattr(config.stiffness, r)) for r in "AB"]
    params: dict[str, pydantic.BaseModel] = {}
    problems: list[tuple[str, str]] = []
    for key, registry, spec in specs:
        try:
            params[key] = registry.validate_params(spec.plugin, spec.params)
            if top is not None:
                params[key] = _resolve_paths(params[key], key, origins or {}, top)
        except UnknownPluginError as exc:
            problems.append((f"{key}.plugin", str(exc)))
        except PluginError as exc:
            problems.append((f"{key}.plugin", str(exc)))
        except pydantic.ValidationError as exc:
            problems += validation_problems(exc, f"{key}.params")
    return params, problems


def validate(raw: Raw, path: Path, origins: dict[str, Path] | None = None) -> LoadedConfig:
    """Validate a merged mapping: schema first, then each plugin's parameters."""
    origins = origins or {}
    try:
        config = ExperimentConfig.model_validate(raw)
    except pydantic.ValidationError as exc:
        raise ConfigError(path, _annotate(validation_problems(exc), origins, path)) from None
    params, problems = validate_plugins(config, origins, path)
    if problems:
        raise ConfigError(path, _annotate(problems, origins, path))
    return LoadedConfig(config=config, raw=raw, path=path, plugin_params=params)


def load_config(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> LoadedConfig:
    """Load an experiment file: ``extends`` merge → ``--set`` overrides → validation.

    Raises:
        ConfigError: naming the file, the key path and what was expected (CLI exit code 2).
    """
    path = Path(path)
    raw, origins = resolve_extends(path)
    for text in overrides:
        key, value = parse_override(text)
        apply_override(raw, key, value)
        origins[key] = Path("<--set>")
    return validate(raw, path.resolve(), origins)


def apply_override(raw: Raw, key_path: str, value: Any) -> None:
    """:func:`set_path`, except that switching a plugin (``controller.plugin=…``, or a whole
    spec ``controller={plugin: …}``) drops the params written for the previous one."""
    spec, _, leaf = key_path.rpartition(".")
    if leaf == "plugin" and spec in PLUGIN_SPECS:
        node = get_path(raw, spec)
        if _switches_plugin(node, {"plugin": value}):
            node.pop("params", None)
    set_path(raw, key_path, value)


def get_path(raw: Raw, key_path: str) -> Any:
    """``raw[a][b]…`` for ``key_path = "a.b…"``, or None where a part is missing."""
    node: Any = raw
    for part in key_path.split("."):
        if not isinstance(node, dict):
            return None
        node = node.get(part)
    return node


@dataclass(frozen=True)
class SweepPoint:
    """One run of a sweep: the values it sets (``{"key.path": value}``) and its config."""

    index: int
    assignments: dict[str, Any]
    loaded: LoadedConfig


def expand_sweep(loaded: LoadedConfig) -> list[SweepPoint]:
    """Expand the ``sweep:`` block into validated runs (zip within an axis, product across)."""
    axes = loaded.config.sweep
    if not axes:
        raise ConfigError(loaded.path, [("sweep", "this experiment has no sweep block")])
    axis_points = []
    for i, axis in enumerate(axes):
        lengths = {k: len(v) for k, v in axis.items()}
        if not axis or len(set(lengths.values())) != 1 or 0 in lengths.values():
            raise ConfigError(
                loaded.path,
                [
                    (
                        f"sweep.{i}",
                        f"an axis needs non-empty value lists of equal length, got {lengths}",
                    )
                ],
            )
        n = next(iter(lengths.values()))
        axis_points.append([{k: v[j] for k, v in axis.items()} for j in range(n)])
    base = {k: v for k, v in loaded.raw.items() if k != "sweep"}
    points = []
    for index, combo in enumerate(itertools.product(*axis_points)):
        assignments: dict[str, Any] = {}
        for part in combo:
            assignments.update(part)
        raw = copy.deepcopy(base)
        for key, value in assignments.items():
            apply_override(raw, key, copy.deepcopy(value))
        try:
            child = validate(raw, loaded.path)
        except ConfigError as exc:
            raise ConfigError(
                loaded.path, [(f"sweep -> {k}", m) for k, m in exc.problems]
            ) from None
        points.append(SweepPoint(index, assignments, child))
    return points


def sweep_label(parameters: dict[str, Any]) -> str:
    """Short label of a sweep point: ``K_A=[0, 800, 0] F_z=-4`` style, zipped duplicates dropped."""
    parts, seen = [], set()
    for key, value in parameters.items():
        leaf = key.split(".")
        name = leaf[-1]
        if key.startswith("stiffness.") and len(leaf) > 1:
            name = f"K_{leaf[1]}"
        if key == "task.desired_force_z":
            name = "F_z"
        if isinstance(value, dict) and "plugin" in value:
            text = value["plugin"]
        elif isinstance(value, list):
            text = "[" + ", ".join(f"{v:g}" for v in value) + "]"
        else:
            text = value
        if key.startswith("stiffness.B") and ("K", str(text)) in seen:
            continue
        seen.add(("K", str(text)) if key.startswith("stiffness.") else (name, str(text)))
        parts.append(f"{name}={text}")
    return " ".join(parts)
