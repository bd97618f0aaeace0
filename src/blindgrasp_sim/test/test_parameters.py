"""The node's parameter values -> PhysicsSettings and start-up scenario (pure mapping)."""

from __future__ import annotations

import pytest

from blindgrasp_sim.parameters import DEFAULT_JOINT_ARMATURE, physics_settings, start_scenario
from blindgrasp_sim.physics import PhysicsSettings, get_scenario


def test_world_parameters_map_to_physics_settings_and_missing_ones_keep_the_node_defaults():
    default = physics_settings({})
    assert default.joint_armature == (DEFAULT_JOINT_ARMATURE,)  # the node's default, not bare links
    assert default.viscous_friction == PhysicsSettings().viscous_friction
    settings = physics_settings(
        {"physics_step": 0.0005, "gravity": [0.0, -9.81, 0.0], "joint_armature": [0.02], "coulomb_friction": 0.03,
         "scenario": "cube"}  # not a world parameter: ignored
    )  # fmt: skip
    assert settings.substeps == 6
    assert settings.gravity == (0.0, -9.81, 0.0)
    assert settings.joint_armature == (0.02,)
    assert settings.coulomb_friction == 0.03
    with pytest.raises(ValueError, match="physics_step"):
        physics_settings({"physics_step": 0.002})


def test_start_scenario_overrides_only_what_is_set():
    cube = get_scenario("cube")
    assert start_scenario({"scenario": "cube", "mass": 0.0, "friction": -1.0, "hold_time": -1.0}) == cube
    changed = start_scenario(
        {"scenario": "cube", "mass": 0.3, "friction": 2.0, "hold_time": 0.0, "object_size": [0.05],
         "com_offset": [0.0, 0.01, 0.0]}
    )  # fmt: skip
    assert changed.object.mass == 0.3
    assert changed.object.friction == 2.0
    assert changed.hold_time == 0.0  # 0 is a value: release at once
    assert changed.object.size == (0.05,)
    assert changed.object.com_offset == (0.0, 0.01, 0.0)
    assert start_scenario({}).name == "sphere"
    with pytest.raises(ValueError, match="unknown scenario"):
        start_scenario({"scenario": "teapot"})
