"""Named plugins of three kinds — stiffness sources, controllers, pose backends — found one way.

Every plugin, built-in or third-party, is an entry point of its kind's group
(``stiffcast.stiffness_sources``, ``stiffcast.controllers``, ``stiffcast.pose_backends``): the
built-ins are declared in stiffcast's own ``pyproject.toml``, a third party's in theirs
(``importlib.metadata``). Plugins are listed without being imported and loaded on first use, so
one broken plugin gives an error naming it instead of breaking the whole CLI. A name may be
declared only once.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import Any, Generic, TypeVar

import pydantic

from framework.core.controller import Controller
from framework.core.errors import PluginError, UnknownPluginError
from framework.core.pose_backend import PoseBackend
from framework.core.stiffness_source import StiffnessSource

T = TypeVar("T", bound=type)
#: The distribution whose entry points are the built-in plugins.
DISTRIBUTION = "stiffcast"


@dataclass(frozen=True)
class PluginInfo:
    """What ``stiffcast list plugins`` shows of one plugin."""

    kind: str
    name: str
    origin: str  # "built-in <module:Class>" or "entry point <value> (<distribution> <version>)"


class Registry(Generic[T]):
    """A name → plugin-class table of one kind, filled from one entry-point group.

    Args:
        kind: Human name of the kind, used in messages ("stiffness source").
        group: Entry-point group of the plugins.
        base: The class every plugin of the kind must subclass.
    """

    def __init__(self, kind: str, group: str, base: type):
        self.kind = kind
        self.group = group
        self.base = base
        self._classes: dict[str, T] = {}
        self._entry_points: dict[str, EntryPoint] = {}
        self._discovered = False

    def _check_class(self, name: str, cls: Any, origin: str) -> None:
        if not (isinstance(cls, type) and issubclass(cls, self.base)):
            base = f"{self.base.__module__}.{self.base.__qualname__}"
            raise PluginError(f"{self.kind} {name!r} from {origin} is not a subclass of {base}")
        params = getattr(cls, "Params", None)
        if not (isinstance(params, type) and issubclass(params, pydantic.BaseModel)):
            raise PluginError(f"{self.kind} {name!r} from {origin} has no pydantic 'Params' class")

    def _discover(self) -> None:
        if self._discovered:
            return
        self._discovered = True
        for ep in entry_points(group=self.group):
            known = self._entry_points.get(ep.name)
            if known is not None and known.value != ep.value:
                raise PluginError(
                    f"duplicate {self.kind} name {ep.name!r}: {_origin(known)} and {_origin(ep)}"
                )
            self._entry_points[ep.name] = ep

    def refresh(self) -> None:
        """Forget what was discovered and loaded (after the environment changed, e.g. in tests)."""
        self._classes.clear()
        self._entry_points.clear()
        self._discovered = False

    # -- lookup ---------------------------------------------------------------------------
    def names(self) -> list[str]:
        """Every registered name, built-in and discovered, sorted."""
        self._discover()
        return sorted(self._entry_points)

    def get(self, name: str) -> T:
        """The plugin class registered as ``name``.

        Raises:
            UnknownPluginError: No such name; the message lists the available names.
            PluginError: The entry point exists but cannot be imported or is not a plugin.
        """
        self._discover()
        if name in self._classes:
            return self._classes[name]
        ep = self._entry_points.get(name)
        if ep is None:
            if not self._entry_points:
                raise PluginError(
                    f"no {self.kind} plugins are installed: stiffcast declares its built-in "
                    "ones as entry points, so it must be installed (pip install -e .)"
                )
            raise UnknownPluginError(self.kind, name, self.names())
        origin = _origin(ep)
        try:
            cls = ep.load()
        except Exception as exc:  # a third-party import may raise anything
            raise PluginError(
                f"{self.kind} {name!r} from {origin} failed to load: {type(exc).__name__}: {exc}"
            ) from exc
        self._check_class(name, cls, origin)
        self._classes[name] = cls
        return cls

    def infos(self) -> list[PluginInfo]:
        """Name and origin of every plugin, without importing third-party code."""
        return [PluginInfo(self.kind, n, _origin(self._entry_points[n])) for n in self.names()]

    def validate_params(self, name: str, params: dict[str, Any]) -> pydantic.BaseModel:
        """Validate ``params`` against the plugin's own ``Params`` schema."""
        return self.get(name).Params.model_validate(params)


def _origin(ep: EntryPoint) -> str:
    """ "built-in module:Class" for stiffcast's own, else the entry point and its distribution."""
    dist = ep.dist
    if dist is not None and dist.name == DISTRIBUTION:
        return f"built-in {ep.value}"
    where = f" ({dist.name} {dist.version})" if dist is not None else ""
    return f"entry point {ep.value}{where}"


STIFFNESS_SOURCES: Registry = Registry(
    "stiffness source", "stiffcast.stiffness_sources", StiffnessSource
)
CONTROLLERS: Registry = Registry("controller", "stiffcast.controllers", Controller)
POSE_BACKENDS: Registry = Registry("pose backend", "stiffcast.pose_backends", PoseBackend)

REGISTRIES: dict[str, Registry] = {
    "stiffness_sources": STIFFNESS_SOURCES,
    "controllers": CONTROLLERS,
    "pose_backends": POSE_BACKENDS,
}
