from pathlib import Path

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


# The launch file is built from blindgrasp_bringup's node graph and tested there (test_graph.py).
