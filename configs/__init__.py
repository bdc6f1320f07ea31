"""The bundled experiment configs, shipped in the wheel as ``framework.bundled.configs``
(found with importlib.resources: :mod:`framework.bundled`)."""
