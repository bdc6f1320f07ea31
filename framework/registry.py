"""Named plugins of two kinds — stiffness sources and controllers — in one small mechanism.

Built-ins register with a decorator::

    @STIFFNESS_SOURCES.register("constant")
    class ConstantStiffness(StiffnessSource): ...

Third-party plugins are discovered from the entry-point groups ``stiffcast.stiffness_sources``
and ``stiffcast.controllers`` (``importlib.metadata``); they are listed without being imported
and loaded on first use, so one broken plugin gives an error naming it instead of breaking the
whole CLI. A name may be registered only once.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import Any, Generic, TypeVar

import pydantic

from framework.errors import PluginError, UnknownPluginError

T = TypeVar("T", bound=type)


@dataclass(frozen=True)
class PluginInfo:
    """What ``stiffcast list plugins`` shows of one plugin."""

    kind: str
    name: str
    origin: str  # "built-in <module>" or "entry point <value> (<distribution> <version>)"


class Registry(Generic[T]):
    """A name → plugin-class table of one kind.

    Args:
        kind: Human name of the kind, used in messages ("stiffness source").
        group: Entry-point group of third-party plugins.
        base: ``"module:Class"`` every plugin must subclass (resolved lazily).
        builtin_modules: Modules whose import registers the built-in plugins.
    """

    def __init__(self, kind: str, group: str, base: str, builtin_modules: tuple[str, ...]):
        self.kind = kind
        self.group = group
        self._base_path = base
        self._builtin_modules = builtin_modules
        self._classes: dict[str, T] = {}
        self._origins: dict[str, str] = {}
        self._entry_points: dict[str, EntryPoint] = {}
        self._discovered = False
        self._builtins_loaded = False

    # -- registration ---------------------------------------------------------------------
    def register(self, name: str) -> Callable[[T], T]:
        """Class decorator registering a built-in plugin under ``name``."""

        def decorator(cls: T) -> T:
            self._add(name, cls, f"built-in {cls.__module__}")
            return cls

        return decorator

    def _add(self, name: str, cls: T, origin: str) -> None:
        if name in self._classes and self._classes[name] is not cls:
            raise PluginError(
                f"duplicate {self.kind} name {name!r}: {self._origins[name]} and {origin}"
            )
        self._check_class(name, cls, origin)
        self._classes[name] = cls
        self._origins[name] = origin

    def _check_class(self, name: str, cls: Any, origin: str) -> None:
        base = _resolve(self._base_path)
        if not (isinstance(cls, type) and issubclass(cls, base)):
            raise PluginError(
                f"{self.kind} {name!r} from {origin} is not a subclass of {self._base_path}"
            )
        params = getattr(cls, "Params", None)
        if not (isinstance(params, type) and issubclass(params, pydantic.BaseModel)):
            raise PluginError(f"{self.kind} {name!r} from {origin} has no pydantic 'Params' class")

    # -- discovery ------------------------------------------------------------------------
    def _load_builtins(self) -> None:
        if not self._builtins_loaded:
            self._builtins_loaded = True
            for module in self._builtin_modules:
                importlib.import_module(module)

    def _discover(self) -> None:
        self._load_builtins()
        if self._discovered:
            return
        self._discovered = True
        for ep in entry_points(group=self.group):
            origin = _entry_point_origin(ep)
            if ep.name in self._classes or ep.name in self._entry_points:
                first = self._origins.get(ep.name) or _entry_point_origin(
                    self._entry_points[ep.name]
                )
                raise PluginError(f"duplicate {self.kind} name {ep.name!r}: {first} and {origin}")
            self._entry_points[ep.name] = ep

    def refresh(self) -> None:
        """Forget discovered entry points (after the environment changed, e.g. in tests)."""
        for name in list(self._entry_points):
            self._classes.pop(name, None)
            self._origins.pop(name, None)
        self._entry_points.clear()
        self._discovered = False

    # -- lookup ---------------------------------------------------------------------------
    def names(self) -> list[str]:
        """Every registered name, built-in and discovered, sorted."""
        self._discover()
        return sorted(set(self._classes) | set(self._entry_points))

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
            raise UnknownPluginError(self.kind, name, self.names())
        origin = _entry_point_origin(ep)
        try:
            cls = ep.load()
        except Exception as exc:  # a third-party import may raise anything
            raise PluginError(
                f"{self.kind} {name!r} from {origin} failed to load: {type(exc).__name__}: {exc}"
            ) from exc
        self._add(name, cls, origin)
        return cls

    def infos(self) -> list[PluginInfo]:
        """Name and origin of every plugin, without importing third-party code."""
        self._discover()
        out = []
        for name in self.names():
            if name in self._origins:
                origin = self._origins[name]
            else:
                origin = _entry_point_origin(self._entry_points[name])
            out.append(PluginInfo(self.kind, name, origin))
        return out

    def validate_params(self, name: str, params: dict[str, Any]) -> pydantic.BaseModel:
        """Validate ``params`` against the plugin's own ``Params`` schema."""
        return self.get(name).Params.model_validate(params)


def _resolve(path: str) -> Any:
    module, _, attr = path.partition(":")
    return getattr(importlib.import_module(module), attr)


def _entry_point_origin(ep: EntryPoint) -> str:
    dist = ep.dist
    where = f" ({dist.name} {dist.version})" if dist is not None else ""
    return f"entry point {ep.value}{where}"


STIFFNESS_SOURCES: Registry = Registry(
    kind="stiffness source",
    group="stiffcast.stiffness_sources",
    base="framework.stiffness.base:StiffnessSource",
    builtin_modules=("framework.stiffness.constant", "learning.stiffness_source"),
)

CONTROLLERS: Registry = Registry(
    kind="controller",
    group="stiffcast.controllers",
    base="controllers.base:Controller",
    builtin_modules=("controllers.cartesian_impedance",),
)

POSE_BACKENDS: Registry = Registry(
    kind="pose backend",
    group="stiffcast.pose_backends",
    base="perception.pose_backends:PoseBackend",
    builtin_modules=("perception.pose_backends",),
)

REGISTRIES: dict[str, Registry] = {
    "stiffness_sources": STIFFNESS_SOURCES,
    "controllers": CONTROLLERS,
    "pose_backends": POSE_BACKENDS,
}
