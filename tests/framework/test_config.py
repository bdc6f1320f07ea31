from __future__ import annotations

import pytest

from framework.core.config import expand_sweep, load_config
from framework.core.errors import ConfigError


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def problems(path, overrides=()):
    with pytest.raises(ConfigError) as err:
        load_config(path, overrides)
    assert err.value.exit_code == 2
    assert str(path.name) in str(err.value) or err.value.path is None
    return dict(err.value.problems)


def test_valid_file_loads_with_defaults(config_file):
    loaded = load_config(config_file)
    cfg = loaded.config
    assert cfg.name == "unit"
    assert cfg.world.time_step == 0.001
    assert cfg.robots.B.base_yaw_deg == 180.0
    assert loaded.plugin_params["stiffness.A"].as_matrix()[1, 1] == 800.0
    assert loaded.plugin_params["controller"].gain == 1.0


def test_misspelt_key_is_named(config_file):
    config_file.write_text(config_file.read_text() + "task: {strokez: 3}\n")
    found = problems(config_file)
    assert "unknown key" in found["task.strokez"]


@pytest.mark.parametrize(
    ("line", "key", "message"),
    [
        ("duration: -1.0", "duration", "greater than 0"),
        ("duration: soon", "duration", "valid number"),
        ("world: {wood: {friction: -0.1}}", "world.wood.friction", "greater than or equal to 0"),
        ("world: {time_step: 0.5}", "world.time_step", "less than or equal to 0.01"),
        ("task: {strokes: 0}", "task.strokes", "greater than 0"),
        ("schema_version: 7", "schema_version", "1"),
        ("name: 'bad name/'", "name", "pattern"),
    ],
)
def test_out_of_range_and_wrong_type(config_file, line, key, message):
    config_file.write_text(config_file.read_text() + line + "\n")
    found = problems(config_file)
    assert message in found[key]


def test_missing_required_key(tmp_path, zero_torque_controller):
    path = write(tmp_path, "bad.yaml", "name: x\nduration: 1.0\n")
    found = problems(path)
    assert found["robots"] == "required key is missing"


def test_plugin_params_validated_by_plugin_schema(config_file):
    text = config_file.read_text().replace(
        "A: {plugin: constant, params: {diagonal: [0.0, 800.0, 800.0]}}",
        "A: {plugin: constant, params: {diagonal: [0.0, -800.0, 800.0]}}",
    )
    config_file.write_text(text)
    found = problems(config_file)
    assert "greater than or equal to 0" in found["stiffness.A.params.diagonal.1"]


def test_unknown_plugin_lists_available(config_file):
    config_file.write_text(
        config_file.read_text().replace("plugin: test-zero-torque", "plugin: pid")
    )
    found = problems(config_file)
    assert "unknown controller 'pid'" in found["controller.plugin"]
    assert "test-zero-torque" in found["controller.plugin"]


def test_kerf_narrower_than_blade(config_file):
    config_file.write_text(config_file.read_text() + "world: {wood: {kerf_width: 0.001}}\n")
    found = problems(config_file)
    assert "kerf_width" in next(iter(found.values()))


def test_not_yaml_and_not_mapping_and_missing(tmp_path):
    assert "not valid YAML" in problems(write(tmp_path, "a.yaml", "a: [1, 2\n"))[""]
    assert "mapping" in problems(write(tmp_path, "b.yaml", "- 1\n- 2\n"))[""]
    assert problems(tmp_path / "nope.yaml")[""].startswith("file not found")


def test_extends_merges_and_names_base_file(tmp_path, config_file):
    write(tmp_path, "child.yaml", "extends: unit.yaml\nname: child\ntask: {strokes: 3}\n")
    loaded = load_config(tmp_path / "child.yaml")
    assert loaded.config.name == "child"
    assert loaded.config.task.strokes == 3
    assert loaded.config.robots.A.base_position == (0.0, -0.9, 0.0)  # from the base
    # a bad key in the base is reported with the base file named
    config_file.write_text(config_file.read_text() + "colour: red\n")
    with pytest.raises(ConfigError) as err:
        load_config(tmp_path / "child.yaml")
    assert "colour" in dict(err.value.problems)
    assert "unit.yaml" in dict(err.value.problems)["colour"]


def test_extends_cycle_and_missing_base(tmp_path):
    write(tmp_path, "a.yaml", "extends: b.yaml\n")
    write(tmp_path, "b.yaml", "extends: a.yaml\n")
    assert "cycle" in problems(tmp_path / "a.yaml")["extends"]
    write(tmp_path, "c.yaml", "extends: gone.yaml\n")
    assert "not found" in problems(tmp_path / "c.yaml")["extends"]


def test_overrides(config_file):
    loaded = load_config(
        config_file,
        [
            "task.strokes=4",
            "robots.A.base_position.2=0.25",
            "stiffness.B.params.diagonal=[1, 2, 3]",
        ],
    )
    assert loaded.config.task.strokes == 4
    assert loaded.config.robots.A.base_position == (0.0, -0.9, 0.25)
    assert loaded.plugin_params["stiffness.B"].as_matrix()[2, 2] == 3.0
    with pytest.raises(ConfigError) as err:
        load_config(config_file, ["task.strokez=4"])
    assert "task.strokez" in dict(err.value.problems)
    with pytest.raises(ConfigError):
        load_config(config_file, ["no-equals-sign"])
    with pytest.raises(ConfigError):
        load_config(config_file, ["robots.A.base_position.9=1.0"])
    with pytest.raises(ConfigError, match="whole list"):
        load_config(config_file, ["robots.A.initial_q.3=-2.0"])


def test_sweep_expands_zip_within_axis_product_across(config_file):
    config_file.write_text(
        config_file.read_text()
        + "sweep:\n"
        + "  - {stiffness.A.params.diagonal: [[0, 800, 0], [0, 800, 800]],"
        + "     stiffness.B.params.diagonal: [[0, 800, 0], [0, 800, 800]]}\n"
        + "  - {task.desired_force_z: [-4, -8, -10]}\n"
    )
    points = expand_sweep(load_config(config_file))
    assert len(points) == 6
    combos = {
        (p.loaded.config.stiffness.A.params["diagonal"][2], p.loaded.config.task.desired_force_z)
        for p in points
    }
    assert combos == {(kz, f) for kz in (0, 800) for f in (-4, -8, -10)}
    for p in points:
        a = p.loaded.plugin_params["stiffness.A"].as_matrix()
        b = p.loaded.plugin_params["stiffness.B"].as_matrix()
        assert (a == b).all()  # zipped, not crossed
        assert p.loaded.config.sweep is None
        assert set(p.assignments) == {
            "stiffness.A.params.diagonal",
            "stiffness.B.params.diagonal",
            "task.desired_force_z",
        }


def test_sweep_errors(config_file):
    base = config_file.read_text()
    config_file.write_text(base + "sweep:\n  - {task.strokes: [1, 2], task.stroke_length: [0.1]}\n")
    with pytest.raises(ConfigError, match="equal length"):
        expand_sweep(load_config(config_file))
    config_file.write_text(base + "sweep:\n  - {task.strokes: [1, -2]}\n")
    with pytest.raises(ConfigError, match=r"task\.strokes"):
        expand_sweep(load_config(config_file))


CONFIGS = __import__("pathlib").Path(__file__).resolve().parents[2] / "configs"


def test_switching_a_plugin_through_extends_starts_from_its_defaults(tmp_path):
    """The base's qp-impedance params (limit_horizon is not an impedance key) and constant's
    diagonal do not follow a file that switches to another plugin."""
    path = write(
        tmp_path,
        "switch.yaml",
        f"extends: {CONFIGS / 'e2_constant_y.yaml'}\n"
        "controller: {plugin: impedance}\n"
        "stiffness:\n  A: {plugin: gmr-cds, params: {model: "
        + str(CONFIGS.parent / "data" / "model_A.npz")
        + "}}\n",
    )
    loaded = load_config(path)
    assert loaded.raw["controller"] == {"plugin": "impedance"}
    assert loaded.plugin_params["controller"].damping_ratio == 1.0  # impedance's default
    assert set(loaded.raw["stiffness"]["A"]["params"]) == {"model"}
    assert loaded.raw["stiffness"]["B"]["params"] == {"diagonal": [0.0, 800.0, 800.0]}  # kept


def test_switching_a_plugin_on_the_command_line_drops_its_params():
    found = problems(CONFIGS / "e2_constant_y.yaml", ["stiffness.A.plugin=gmr-cds"])
    assert "stiffness.A.params.model" in found  # gmr-cds's own required key ...
    assert not any("diagonal" in key for key in found)  # ... not constant's leftovers
    loaded = load_config(
        CONFIGS / "e2_constant_y.yaml",
        ["controller.plugin=impedance", "controller.params.damping_ratio=0.7"],
    )
    assert loaded.raw["controller"] == {"plugin": "impedance", "params": {"damping_ratio": 0.7}}
    same = load_config(CONFIGS / "e2_constant_y.yaml", ["controller.plugin=qp-impedance"])
    assert same.raw["controller"]["params"]["nullspace_stiffness"] == 5.0  # no switch: kept


@pytest.mark.parametrize("params", ["null", "{}", ""])
def test_empty_params_are_the_plugins_defaults(tmp_path, params):
    path = write(
        tmp_path,
        "empty.yaml",
        f"extends: {CONFIGS / 'e2_constant_y.yaml'}\n"
        f"controller:\n  plugin: impedance\n  params: {params}\n",
    )
    assert load_config(path).plugin_params["controller"].rotational_stiffness == 30.0
