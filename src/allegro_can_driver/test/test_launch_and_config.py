import ast
from pathlib import Path

import pytest
import yaml

from allegro_can_driver.node import PARAMETER_BOUNDS, PARAMETERS, SESSION_FIELDS, session_config, validate_parameters
from allegro_can_driver.session import SESSION_BOUNDS, SessionConfig

PKG = Path(__file__).resolve().parents[1]


def test_config_yaml_sets_every_parameter_with_its_type_and_is_valid():
    values = yaml.safe_load((PKG / "config" / "driver.yaml").read_text())["allegro_can_driver"]["ros__parameters"]
    assert set(values) == set(PARAMETERS)
    for name, (default, _text) in PARAMETERS.items():
        assert type(values[name]) is type(default), name
    validate_parameters(values)


def test_config_yaml_is_the_declared_defaults_inside_the_bounds():
    values = yaml.safe_load((PKG / "config" / "driver.yaml").read_text())["allegro_can_driver"]["ros__parameters"]
    assert values == {name: default for name, (default, _text) in PARAMETERS.items()}
    validate_parameters({name: default for name, (default, _text) in PARAMETERS.items()})
    assert set(PARAMETER_BOUNDS) == set(SESSION_FIELDS)
    assert set(SESSION_FIELDS.values()) == set(SESSION_BOUNDS)
    for name, bound in PARAMETER_BOUNDS.items():
        assert bound.contains(values[name]), f"{name}: {values[name]} is not in {bound}"
        assert bound.contains(PARAMETERS[name][0]), name
    # ... and the node's defaults are the session's own.
    assert session_config(values) == SessionConfig()


def test_launch_file_is_valid_python_naming_the_installed_executable():
    source = (PKG / "launch" / "driver_launch.py").read_text()
    tree = ast.parse(source)
    functions = {node.name for node in ast.walk(tree) if isinstance(node, ast.FunctionDef)}
    assert "generate_launch_description" in functions
    assert '"executable": "driver"' in source
    assert '"driver.yaml"' in source


def test_launch_description_builds_where_launch_is_installed():
    pytest.importorskip("launch_ros", reason="launch_ros is not on the package index (it is on a lab PC)")
    import importlib.util

    spec = importlib.util.spec_from_file_location("driver_launch", PKG / "launch" / "driver_launch.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.generate_launch_description().entities
