import os
from pathlib import Path

import pytest
import yaml

from blindgrasp_trials import runner
from blindgrasp_trials.cli import spec_from_args, trial_parser
from blindgrasp_trials.suites import TrialSpec, get_suite


def test_parameters_follow_the_spec() -> None:
    extra = {"kd_scale": [1, 1, 1, 0.1, 0.1, 0.1]}
    spec = TrialSpec(name="t", scenario="sphere", mass=0.2, epsilon=0.04, mass_estimate=0.1, dither=True,
                     ramp_time=3.0, hold_time=0.4, controller_params=extra)  # fmt: skip
    sim = runner.sim_parameters(spec)
    assert sim == {"scenario": "sphere", "mode": "lockstep", "start_paused": True, "lockstep_timeout": 5.0,
                   "mass": 0.2, "hold_time": 0.4}  # fmt: skip
    ctrl = runner.controller_parameters(spec)
    assert ctrl["gain_profile"] == "custom_epsilon"
    assert ctrl["epsilon"] == 0.04
    assert ctrl["nominal_object_mass"] == 0.1
    assert ctrl["dither_enabled"] is True
    assert ctrl["ramp_duration"] == 3.0
    assert ctrl["use_sim_time"] is True
    assert ctrl["kd_scale"] == [1, 1, 1, 0.1, 0.1, 0.1]
    # rcl refuses mixed int/float arrays: they are written as floats.
    assert runner._ros_value(ctrl["kd_scale"]) == [1.0, 1.0, 1.0, 0.1, 0.1, 0.1]
    assert runner._ros_value(["index", "thumb"]) == ["index", "thumb"]
    paper_sim = runner.controller_parameters(get_suite("paper-sim").trials[0])
    assert paper_sim["gain_profile"] == "paper_simulation"
    assert paper_sim["tolerance_gating"] is False
    assert paper_sim["nominal_object_mass"] == 0.0


def test_domains_are_claimed_exclusively(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(runner, "DOMAIN_LOCK_DIR", tmp_path)
    with runner.claimed_domain() as first, runner.claimed_domain() as second:
        assert first != second
        assert 1 <= first <= 100
        # An id another trial holds cannot be claimed explicitly.
        with pytest.raises(runner.TrialError, match="no free ROS domain"), runner.claimed_domain(first):
            pass
    with runner.claimed_domain(first) as again:
        assert again == first
    with pytest.raises(runner.TrialError, match=r"0\.\.232"), runner.claimed_domain(500):
        pass


def test_environment_keeps_a_users_discovery_range(monkeypatch) -> None:
    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE", raising=False)
    assert runner.trial_environment(7)["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert runner.trial_environment(7)["ROS_DOMAIN_ID"] == "7"
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    assert runner.trial_environment(7)["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"  # the runner's own env is untouched


def test_command_line_to_spec(tmp_path: Path) -> None:
    args = trial_parser().parse_args(
        ["cube", "--mass", "0.2", "--reference", "0", "0", "0.04", "0", "0", "0", "--no-dither",
         "--controller-param", "kd_scale=[1, 1, 1, 0.1, 0.1, 0.1]", "--sim-param", "tip_friction=1.5"]
    )  # fmt: skip
    spec = spec_from_args(args)
    assert spec.scenario == "cube"
    assert spec.reference == (0.0, 0.0, 0.04, 0.0, 0.0, 0.0)
    assert not spec.dither
    assert spec.controller_params == {"kd_scale": [1, 1, 1, 0.1, 0.1, 0.1]}
    assert spec.sim_params == {"tip_friction": 1.5}
    # --epsilon implies the ε rule.
    assert spec_from_args(trial_parser().parse_args(["paper-prism", "--epsilon", "0.02"])).gain_profile == (
        "paper_simulation"
    )
    with pytest.raises(ValueError, match="NAME=VALUE"):
        spec_from_args(trial_parser().parse_args(["cube", "--controller-param", "kd_scale"]))
    with pytest.raises(ValueError, match="SCENARIO"):
        spec_from_args(trial_parser().parse_args([]))
    spec_file = tmp_path / "spec.json"
    spec_file.write_text(__import__("json").dumps(spec.to_dict()))
    assert spec_from_args(trial_parser().parse_args(["--spec", str(spec_file)])) == spec


def test_node_command_uses_the_installed_executable_and_config(tmp_path: Path) -> None:
    params = runner.controller_parameters(TrialSpec(name="t", scenario="sphere"))
    cmd = runner.node_command(
        "controller", "blindgrasp_controller", "controller", params=params, out_dir=tmp_path, config="controller.yaml"
    )
    assert cmd[0].endswith("lib/blindgrasp_controller/controller")
    assert Path(cmd[0]).exists()
    files = [cmd[i + 1] for i, arg in enumerate(cmd) if arg == "--params-file"]
    assert files[0].endswith("share/blindgrasp_controller/config/controller.yaml")  # package defaults first
    written = yaml.safe_load(Path(files[-1]).read_text())["/**"]["ros__parameters"]  # the trial's file wins
    assert written["tolerance"] == [0.008, 0.008, 0.008, 0.06, 0.06, 0.06]
    assert written["startup_mode"] == "OFF"  # a string, not YAML's false
    with pytest.raises(runner.TrialError, match="no executable"):
        runner.node_command("x", "blindgrasp_controller", "nope", params={}, out_dir=tmp_path, config="none.yaml")


def test_header_stamp_is_read_from_raw_cdr() -> None:
    from rclpy.serialization import serialize_message

    from blindgrasp_msgs.msg import ControllerState
    from blindgrasp_trials.recorder import header_stamp

    msg = ControllerState(controller="proposed")
    msg.header.stamp.sec = 12
    msg.header.stamp.nanosec = 345_000_000
    assert header_stamp(serialize_message(msg)) == pytest.approx(12.345)
