from __future__ import annotations

import sys
import textwrap

import numpy as np
import pydantic
import pytest

from framework.errors import PluginError, UnknownPluginError
from framework.registry import STIFFNESS_SOURCES, Registry
from framework.stiffness.base import SourceContext, StiffnessSource

PLUGIN_MODULE = textwrap.dedent(
    """\
    import numpy as np
    import pydantic
    from framework.stiffness.base import StiffnessSource

    class Params(pydantic.BaseModel):
        model_config = pydantic.ConfigDict(extra="forbid")
        k: float = 100.0

    class Isotropic(StiffnessSource):
        Params = Params
        def stiffness(self, position, t):
            return self.params.k * np.eye(3)
    """
)


def _make_distribution(tmp_path, name, entry_points_txt, module_name=None, module_text=None):
    dist = tmp_path / f"{name}-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(entry_points_txt)
    if module_name:
        (tmp_path / f"{module_name}.py").write_text(module_text)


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
    _make_distribution(
        plugin_path,
        "stiffcast-test-plugin",
        "[stiffcast.stiffness_sources]\nisotropic = stiffcast_test_plugin:Isotropic\n",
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
    _make_distribution(
        plugin_path,
        "stiffcast-broken-plugin",
        "[stiffcast.stiffness_sources]\nbroken = stiffcast_broken_plugin:Missing\n",
        "stiffcast_broken_plugin",
        "raise ImportError('needs libfoo')\n",
    )
    STIFFNESS_SOURCES.refresh()
    assert "constant" in STIFFNESS_SOURCES.names()  # the rest still works
    with pytest.raises(PluginError, match=r"'broken'.*stiffcast-broken-plugin.*libfoo"):
        STIFFNESS_SOURCES.get("broken")


def test_entry_point_duplicating_builtin_is_rejected(plugin_path):
    _make_distribution(
        plugin_path,
        "stiffcast-dup-plugin",
        "[stiffcast.stiffness_sources]\nconstant = stiffcast_test_plugin:Isotropic\n",
    )
    STIFFNESS_SOURCES.refresh()
    with pytest.raises(PluginError, match="duplicate stiffness source name 'constant'"):
        STIFFNESS_SOURCES.names()


def _fresh_registry() -> Registry:
    return Registry(
        "stiffness source", "stiffcast.none", "framework.stiffness.base:StiffnessSource", ()
    )


def test_decorator_rejects_duplicates_and_non_plugins():
    registry = _fresh_registry()

    class P(pydantic.BaseModel):
        pass

    @registry.register("one")
    class One(StiffnessSource):
        Params = P

        def stiffness(self, position, t):
            return np.eye(3)

    assert registry.get("one") is One

    with pytest.raises(PluginError, match="duplicate"):

        @registry.register("one")
        class Other(One):
            pass

    with pytest.raises(PluginError, match="not a subclass"):
        registry.register("two")(dict)

    class NoParams(StiffnessSource):
        def stiffness(self, position, t):
            return np.eye(3)

    with pytest.raises(PluginError, match="Params"):
        registry.register("three")(NoParams)
