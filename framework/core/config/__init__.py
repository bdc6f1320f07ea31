"""Experiment files: schema, loading (``extends``, ``--set``), sweeps."""

from framework.core.config.loader import (
    LoadedConfig,
    SweepPoint,
    expand_sweep,
    load_config,
    merge,
    parse_override,
    set_path,
)
from framework.core.config.schema import SCHEMA_VERSION, ExperimentConfig

__all__ = [
    "SCHEMA_VERSION",
    "ExperimentConfig",
    "LoadedConfig",
    "SweepPoint",
    "expand_sweep",
    "load_config",
    "merge",
    "parse_override",
    "set_path",
]
