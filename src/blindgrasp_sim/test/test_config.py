"""config/sim.yaml and config/can_hand.yaml are the parameter tables' defaults (launch files: blindgrasp_bringup)."""

from __future__ import annotations

from pathlib import Path

import yaml
from blindgrasp_bringup.parameters import defaults

from blindgrasp_sim.can_hand import CAN_PARAMETERS, SIM_ONLY
from blindgrasp_sim.node import STARTUP_ONLY, check_parameter
from blindgrasp_sim.parameters import PARAMS, WORLD_PARAMETERS

PKG = Path(__file__).resolve().parents[1]


def _values(file: str, node: str) -> dict:
    return yaml.safe_load((PKG / "config" / file).read_text())[node]["ros__parameters"]


def _same(a: object, b: object) -> bool:
    return type(a) is type(b) and a == b


def test_sim_yaml_is_every_parameter_at_its_default_with_its_type():
    values = _values("sim.yaml", "blindgrasp_sim")
    assert set(values) == set(PARAMS)
    different = {
        name: (values[name], default) for name, default in defaults(PARAMS).items() if not _same(values[name], default)
    }
    assert not different, different
    assert not [text for name, value in values.items() if (text := check_parameter(name, value))]


def test_can_hand_yaml_sets_only_declared_parameters_at_their_defaults():
    values = _values("can_hand.yaml", "blindgrasp_can_hand")
    declared = {name: p.default for name, p in PARAMS.items() if name not in SIM_ONLY} | defaults(CAN_PARAMETERS)
    assert set(values) <= set(declared), set(values) - set(declared)
    different = {name: (value, declared[name]) for name, value in values.items() if not _same(value, declared[name])}
    assert not different, different


def test_the_world_parameters_are_the_start_up_only_ones():
    assert set(STARTUP_ONLY) == set(WORLD_PARAMETERS)
    assert set(SIM_ONLY) <= set(PARAMS)
