"""stiffcast's framework: plugin registry, experiment config, runner, run store and CLI."""

__version__ = "0.1.0"
