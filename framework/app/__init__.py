"""The application layer: CLI, commands, runner, run store, report, demo — the only code that
wires framework's core, ``controllers``, ``learning``, ``perception`` and ``sim`` together."""
