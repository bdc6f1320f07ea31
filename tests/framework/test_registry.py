from __future__ import annotations

import sys
import textwrap

import numpy as np
import pytest

from framework.core.errors import PluginError, UnknownPluginError
from framework.core.registry import REGISTRIES, STIFFNESS_SOURCES
from framework.core.stiffness_source import SourceContext
from tests.plugin_distribution import write_distribution

PLUGIN_MODULE = textwrap.dedent(
    """\
    import numpy as np
    import pydantic
    from framework.core.stiffness_source import StiffnessSource

    class Params(pydantic.BaseModel):
        model_config = pydantic.ConfigDict(extra="forbid")
        k: float = 100.0

    class Isotropic(StiffnessSource):
        Params = Params
        def stiffness(self, position, t):
            return self.params.k * np.eye(3)
    """
)


def _source_plugins(
    folder, name: str, plugins: dict[str, str], module: str | None = None, text: str = ""
) -> None:
    """Install ``plugins`` (name → "module:Class") as stiffness sources of distribution
    ``name``, with ``module`` holding ``text``."""
    modules = {module: text} if module else None
    write_distribution(folder, name, {"stiffcast.stiffness_sources": plugins}, modules)


@pytest.fixture
def plugin_path(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    STIFFNESS_SOURCES.refresh()
    for mod in ("stiffcast_test_plugin", "stiffcast_broken_plugin"):
        sys.modules.pop(mod, None)


def test_builtin_constant_is_registered():
    assert "constant" in STIFFNESS_SOURCES.names()
    info = {i.name: i for i in STIFFNESS_SOURCES.infos()}["constant"]
    assert info.origin.startswith("built-in framework.stiffness.constant")


def test_unknown_name_lists_available():
    with pytest.raises(UnknownPluginError) as err:
        STIFFNESS_SOURCES.get("no-such-source")
    assert "no-such-source" in str(err.value)
    assert "constant" in str(err.value)


def test_entry_point_plugin_is_discovered_and_loaded(plugin_path):
    _source_plugins(
        plugin_path,
        "stiffcast-test-plugin",
        {"isotropic": "stiffcast_test_plugin:Isotropic"},
        "stiffcast_test_plugin",
        PLUGIN_MODULE,
    )
    STIFFNESS_SOURCES.refresh()
    assert "isotropic" in STIFFNESS_SOURCES.names()
    # listed without importing the third-party module
    assert "stiffcast_test_plugin" not in sys.modules
    info = {i.name: i for i in STIFFNESS_SOURCES.infos()}["isotropic"]
    assert "stiffcast-test-plugin 1.0" in info.origin
    cls = STIFFNESS_SOURCES.get("isotropic")
    source = cls(cls.Params(k=250.0), SourceContext("A", plugin_path, 1e-3))
    np.testing.assert_allclose(source.stiffness(np.zeros(3), 0.0), 250.0 * np.eye(3))


def test_broken_entry_point_names_the_plugin(plugin_path):
    _source_plugins(
        plugin_path,
        "stiffcast-broken-plugin",
        {"broken": "stiffcast_broken_plugin:Missing"},
        "stiffcast_broken_plugin",
        "raise ImportError('needs libfoo')\n",
    )
    STIFFNESS_SOURCES.refresh()
    assert "constant" in STIFFNESS_SOURCES.names()  # the rest still works
    with pytest.raises(PluginError, match=r"'broken'.*stiffcast-broken-plugin.*libfoo"):
        STIFFNESS_SOURCES.get("broken")


def test_entry_point_duplicating_builtin_is_rejected(plugin_path):
    _source_plugins(
        plugin_path, "stiffcast-dup-plugin", {"constant": "stiffcast_test_plugin:Isotropic"}
    )
    STIFFNESS_SOURCES.refresh()
    with pytest.raises(PluginError, match="duplicate stiffness source name 'constant'"):
        STIFFNESS_SOURCES.names()


NOT_PLUGINS = textwrap.dedent(
    """\
    import numpy as np
    from framework.core.stiffness_source import StiffnessSource

    class NoParams(StiffnessSource):
        def stiffness(self, position, t):
            return np.eye(3)
    """
)


def test_an_entry_point_that_is_not_a_plugin_is_refused_naming_it(plugin_path):
    _source_plugins(
        plugin_path,
        "stiffcast-test-plugin",
        {"no-params": "stiffcast_test_plugin:NoParams", "not-a-class": "stiffcast_test_plugin:np"},
        "stiffcast_test_plugin",
        NOT_PLUGINS,
    )
    STIFFNESS_SOURCES.refresh()
    with pytest.raises(PluginError, match=r"'no-params'.*no pydantic 'Params'"):
        STIFFNESS_SOURCES.get("no-params")
    with pytest.raises(PluginError, match=r"'not-a-class'.*not a subclass of .*StiffnessSource"):
        STIFFNESS_SOURCES.get("not-a-class")


def test_the_built_ins_are_stiffcasts_own_entry_points_and_every_plugin_class_is_one():
    """One way in: each built-in plugin is declared in pyproject.toml and listed as built-in;
    no plugin class of the project's packages is left undeclared."""
    import importlib
    import inspect
    import pkgutil
    import tomllib
    from pathlib import Path

    import controllers
    import framework.stiffness
    import learning
    import perception

    root = Path(__file__).resolve().parents[2]
    declared = tomllib.loads((root / "pyproject.toml").read_text())["project"]["entry-points"]
    found = set()
    for registry in REGISTRIES.values():
        infos = {i.name: i.origin for i in registry.infos()}
        for name, value in declared[registry.group].items():
            assert infos[name] == f"built-in {value}"
            module, _, attr = value.partition(":")
            assert registry.get(name) is getattr(importlib.import_module(module), attr)
            found.add(registry.get(name))
    classes = set()
    for package in (controllers, learning, perception, framework.stiffness):
        for info in pkgutil.iter_modules(package.__path__, package.__name__ + "."):
            module = importlib.import_module(info.name)
            for _, cls in inspect.getmembers(module, inspect.isclass):
                concrete = not inspect.isabstract(cls) and not cls.__name__.startswith("_")
                bases = tuple(r.base for r in REGISTRIES.values())
                if issubclass(cls, bases) and concrete and cls.__module__ == info.name:
                    classes.add(cls)
    assert classes == found
