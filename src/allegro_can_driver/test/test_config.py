from pathlib import Path

import yaml
from blindgrasp_bringup.parameters import defaults

from allegro_can_driver.node import (
    LIVE_PARAMETERS,
    PARAMETER_BOUNDS,
    PARAMETERS,
    SESSION_FIELDS,
    session_config,
    validate_parameters,
)
from allegro_can_driver.session import SESSION_BOUNDS, SessionConfig

PKG = Path(__file__).resolve().parents[1]


def test_config_yaml_sets_every_parameter_with_its_type_and_is_valid():
    values = yaml.safe_load((PKG / "config" / "driver.yaml").read_text())["allegro_can_driver"]["ros__parameters"]
    assert set(values) == set(PARAMETERS)
    for name, param in PARAMETERS.items():
        assert type(values[name]) is type(param.default), name
    validate_parameters(values)


def test_config_yaml_is_the_declared_defaults_inside_the_bounds():
    values = yaml.safe_load((PKG / "config" / "driver.yaml").read_text())["allegro_can_driver"]["ros__parameters"]
    assert values == defaults(PARAMETERS)
    validate_parameters(defaults(PARAMETERS))
    assert set(PARAMETER_BOUNDS) == set(SESSION_FIELDS)
    assert set(SESSION_FIELDS.values()) == set(SESSION_BOUNDS)
    for name, bound in PARAMETER_BOUNDS.items():
        assert bound.contains(values[name]), f"{name}: {values[name]} is not in {bound}"
        assert bound.contains(PARAMETERS[name].default), name
    # ... and the node's defaults are the session's own.
    assert session_config(values) == SessionConfig()


# The launch file is built from blindgrasp_bringup's node graph and tested there (test_graph.py).


def test_the_live_parameters_are_the_session_fields_a_running_session_takes():
    assert set(LIVE_PARAMETERS) == {"torque_scale", "max_torque", "command_timeout"}
    assert set(LIVE_PARAMETERS) <= set(SESSION_FIELDS)
