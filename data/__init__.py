"""The bundled demonstration and models, shipped in the wheel as ``framework.bundled.data``
(found with importlib.resources: :mod:`framework.bundled`)."""
