"""From node parameters to a validated controller configuration (no ROS needed)."""

from __future__ import annotations

import numpy as np
import pytest

from blindgrasp_controller.law.gains import PAPER_HARDWARE, PAPER_SIMULATION
from blindgrasp_controller.params import (
    PARAMS,
    config_from,
    defaults,
    gains_from,
    model_from,
    normalized_startup_mode,
)


def values(**changes):
    out = defaults()
    out.update(changes)
    return out


def test_defaults_build_the_papers_hardware_controller():
    config = config_from(defaults())
    np.testing.assert_allclose(config.gains.kp, PAPER_HARDWARE.kp)
    assert config.fingers == ("index", "middle", "thumb")
    assert config.nominal_object_mass == pytest.approx(0.1)
    np.testing.assert_allclose(config.torque_limit, 0.65)
    # The ring finger (joints 8..11) is parked; the used fingers get no joint PD.
    np.testing.assert_allclose(config.park_position[8:12], [0.0, 1.2, 1.2, 1.0])
    np.testing.assert_allclose(config.park_kp[[0, 4, 12]], 0.0)
    assert all(param.description for param in PARAMS.values())


def test_gain_profiles_custom_epsilon_and_per_axis_scaling():
    np.testing.assert_allclose(gains_from(values(gain_profile="paper_simulation")).kd, PAPER_SIMULATION.kd)
    custom = gains_from(values(gain_profile="custom", kp=[1.0, 2, 3, 4, 5, 6]))
    np.testing.assert_allclose(custom.kp, [1, 2, 3, 4, 5, 6])
    eps = gains_from(values(gain_profile="custom_epsilon", epsilon=0.08))
    np.testing.assert_allclose(eps.kd, [1.0 * (2.5 + 12.5)] * 3 + [0.01 * (2.5 + 12.5)] * 3)
    scaled = gains_from(values(gain_profile="paper_simulation", kd_scale=[0.1] * 6))
    np.testing.assert_allclose(scaled.kd, PAPER_SIMULATION.kd * 0.1)
    np.testing.assert_allclose(scaled.kp, PAPER_SIMULATION.kp)


def test_unused_fingers_and_torque_limits():
    config = config_from(values(fingers=["index", "middle", "thumb", "ring"]))
    np.testing.assert_allclose(config.park_kp, 0.0)
    limits = [0.5] * 16
    np.testing.assert_allclose(config_from(values(torque_limits=limits)).torque_limit, 0.5)
    with pytest.raises(ValueError, match="torque_limits"):
        config_from(values(torque_limits=[0.5] * 3))


def test_model_overrides():
    model = model_from(values(model_tip_points=[0.0, 0.0, 0.005] * 4))
    np.testing.assert_allclose(model.tip_points[:, 2], 0.005)
    assert model_from(defaults()).tip_points.sum() == 0.0
    with pytest.raises(ValueError, match="model_link_masses"):
        model_from(values(model_link_masses=[0.1] * 7))


@pytest.mark.parametrize(
    ("name", "value", "text"),
    [
        ("gain_profile", "pd", "gain_profile"),
        ("controller", "pid", "controller"),
        ("startup_mode", "RUN", "startup_mode"),
        ("executor", "multi_threaded", "executor"),
        ("kp", [1.0] * 5, "kp"),
        ("gravity", [0.0, float("nan"), -9.81], "gravity"),
        ("joint_state_timeout", 0.0, "joint_state_timeout"),
        ("torque_limit", -0.1, "torque_limit"),
        ("fingers", ["index", "pinky", "thumb"], "fingers"),
        ("park_kp", [0.3] * 3, "park_kp"),
        ("nominal_object_mass", -1.0, "nominal_object_mass"),
        # Limits that must not be switched off: bounded by what the V4 takes.
        ("torque_limit", 1e9, r"torque_limit must be in \(0, 0.7\]"),
        ("torque_limit", 0.71, "maximum motor torque"),
        ("torque_limits", [0.65] * 15 + [5.0], "torque_limits must be in"),
        ("joint_state_timeout", 1e9, "switches the guard off"),
        ("clock_wall_timeout", 1e9, "clock_wall_timeout"),
        ("watchdog_period", 5.0, "watchdog_period"),
        ("marker_period", -0.1, "marker_period must be 0"),
        ("marker_period", float("nan"), "marker_period must be 0"),
        # Gain sets not in use (the default profile is paper_hardware) are validated too.
        ("ki", [0.5] * 5 + [float("nan")], "ki contains NaN"),
        ("kd", [-1.0] * 6, "kd must be >= 0"),
        ("m_bar", [0.0] * 6, "m_bar must be > 0"),
        ("epsilon", float("nan"), "epsilon"),
        ("startup_mode", True, "startup_mode"),
        ("posture_file", "/nonexistent/postures.yaml", "cannot read posture file"),
        ("posture_speed", 0.0, "posture_speed"),
        ("posture_kd", -0.1, "posture_kp and posture_kd"),
        ("mode_torque_rate", float("inf"), "mode_torque_rate"),
    ],
)
def test_bad_parameters_are_refused_with_the_reason(name, value, text):
    kwargs = {name: value}
    with pytest.raises(ValueError, match=text):
        config_from(values(**kwargs))


def test_a_nan_gain_of_an_unused_profile_is_refused():
    assert defaults()["gain_profile"] == "paper_hardware"
    with pytest.raises(ValueError, match="kp contains NaN"):
        config_from(values(kp=[float("nan")] * 6))


@pytest.mark.parametrize(("given", "mode"), [(False, "OFF"), ("OFF", "OFF"), ("off", "OFF"), ("Hold", "HOLD")])
def test_startup_mode_survives_ros_yaml(given, mode):
    """`-p startup_mode:=OFF` reaches the node as the bool false (YAML 1.1); any case is taken."""
    config_from(values(startup_mode=given))
    assert normalized_startup_mode(given) == mode


def test_the_largest_accepted_limits_are_the_v4s():
    config = config_from(values(torque_limit=0.7, joint_state_timeout=0.5, clock_wall_timeout=60.0))
    np.testing.assert_allclose(config.torque_limit, 0.7)
