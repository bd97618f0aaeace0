import os
from pathlib import Path

import pytest
import yaml

from blindgrasp_trials.campaigns.suites import BEST_KNOWN_CONTROLLER, DEMO_CONTROLLER, DEMO_SIM, TrialSpec, get_suite
from blindgrasp_trials.cli import spec_from_args, trial_parser
from blindgrasp_trials.orchestration import runner


def test_parameters_follow_the_spec() -> None:
    extra = {"kd_scale": [1, 1, 1, 0.1, 0.1, 0.1]}
    spec = TrialSpec(name="t", scenario="sphere", mass=0.2, epsilon=0.04, mass_estimate=0.1, dither=True,
                     ramp_time=3.0, hold_time=0.4, controller_params=extra)  # fmt: skip
    sim = runner.sim_parameters(spec)
    # reach: the motions the simulator plans the grasp for, the reference (here none).
    assert sim == {"scenario": "sphere", "mode": "lockstep", "start_paused": True, "lockstep_timeout": 5.0,
                   "mass": 0.2, "hold_time": 0.4, "reach": [0.0] * 6}  # fmt: skip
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
    # The best-known configuration under what the command line sets.
    assert spec.controller_params == {**BEST_KNOWN_CONTROLLER, "kd_scale": [1, 1, 1, 0.1, 0.1, 0.1]}
    assert DEMO_CONTROLLER.items() <= BEST_KNOWN_CONTROLLER.items()
    assert spec.sim_params == {"tip_friction": 1.5, **DEMO_SIM}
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
    from blindgrasp_trials.orchestration.recorder import header_stamp

    msg = ControllerState(controller="proposed")
    msg.header.stamp.sec = 12
    msg.header.stamp.nanosec = 345_000_000
    assert header_stamp(serialize_message(msg)) == pytest.approx(12.345)


def test_the_recorder_reads_clock_and_object_state_from_their_bytes(rclpy_node) -> None:
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    from blindgrasp_msgs.msg import ObjectState
    from blindgrasp_trials.orchestration.recorder import BagRecorder, header_stamp

    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = 7, 3_000_000
    assert header_stamp(serialize_message(clock)) == pytest.approx(7.003)
    recorder = BagRecorder(None, context=rclpy_node.context)
    try:
        assert (recorder.object_held, recorder.object_dropped) == (None, False)
        for held, dropped in ((True, False), (False, True)):
            recorder._object_raw = serialize_message(ObjectState(held=held, dropped=dropped))
            assert (recorder.object_held, recorder.object_dropped) == (held, dropped)
    finally:
        recorder.destroy_node()


def test_the_ros2_daemon_does_not_make_a_domain_busy_but_other_nodes_do() -> None:
    own = "/blindgrasp_trial_recorder"
    graph = [("blindgrasp_trial_recorder", "/"), ("_ros2cli_daemon_7_0a1b2c3d", "/"), ("_ros2cli_daemon_7", "/")]
    assert runner.other_participants(graph, own) == []
    graph += [("controller", "/"), ("sim", "/lab"), ("blindgrasp_trial_recorder", "/")]  # another trial's recorder
    assert runner.other_participants(graph, own) == ["/blindgrasp_trial_recorder", "/controller", "/lab/sim"]


class _NodesNotStarted(runner.TrialError):
    pass


@pytest.fixture
def trial_without_nodes(tmp_path: Path, monkeypatch) -> TrialSpec:
    """run_trial up to the start of the node processes, which raises _NodesNotStarted instead."""

    def no_start(*args: object, **kwargs: object) -> runner.RosProcess:
        raise _NodesNotStarted("this test starts no node processes")

    monkeypatch.setattr(runner, "_start", no_start)
    monkeypatch.setattr(runner, "DOMAIN_LOCK_DIR", tmp_path / "locks")  # the fixture holds the real lock
    monkeypatch.setattr(runner, "DOMAIN_SETTLE", 3.0, raising=False)  # ample discovery time for the nodes below
    return TrialSpec(name="t", scenario="sphere")


def _node_in_domain(domain: int, name: str) -> tuple[object, object]:
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=domain)
    return context, rclpy.create_node(name, context=context)


def _close(context: object, node: object) -> None:
    import rclpy

    node.destroy_node()  # type: ignore[attr-defined]
    rclpy.try_shutdown(context=context)  # type: ignore[arg-type]


def test_a_ros2_daemon_in_the_domain_does_not_refuse_the_trial(ros_domain: int, tmp_path: Path,
                                                               trial_without_nodes: TrialSpec) -> None:  # fmt: skip
    out = tmp_path / "trial"
    context, node = _node_in_domain(ros_domain, f"_ros2cli_daemon_{ros_domain}_0123456789abcdef0123456789abcdef")
    try:
        # Past the domain check, to the start of the simulator (which this test replaces).
        with pytest.raises(_NodesNotStarted, match="starts no node processes"):
            runner.run_trial(trial_without_nodes, out, progress=False, domain=ros_domain)
    finally:
        _close(context, node)
    # Failed before the manipulation: no bag left to block a rerun.
    assert not (out / "bag").exists()
    assert (out / "trial.json").is_file()


def test_a_busy_domain_is_refused_naming_the_nodes_and_leaves_nothing_behind(
    ros_domain: int, tmp_path: Path, trial_without_nodes: TrialSpec
) -> None:
    out = tmp_path / "trial"
    context, node = _node_in_domain(ros_domain, "someone_elses_node")
    try:
        with pytest.raises(runner.TrialError, match=f"domain {ros_domain} is in use by /someone_elses_node"):
            runner.run_trial(trial_without_nodes, out, progress=False, domain=ros_domain)
    finally:
        _close(context, node)
    assert not out.exists()  # refused before anything was written: the directory it made is gone
    # What existed before a refused run stays.
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    context, node = _node_in_domain(ros_domain, "someone_elses_node")
    try:
        with pytest.raises(runner.TrialError, match="in use"):
            runner.run_trial(trial_without_nodes, out, progress=False, domain=ros_domain)
    finally:
        _close(context, node)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    # A rerun into the same directory is not blocked by the refused ones.
    with pytest.raises(_NodesNotStarted, match="starts no node processes"):
        runner.run_trial(trial_without_nodes, out, progress=False, domain=ros_domain)
    assert not (out / "bag").exists()
    assert (out / "notes.txt").read_text() == "mine"


def test_an_existing_bag_is_never_removed(tmp_path: Path, trial_without_nodes: TrialSpec) -> None:
    bag = tmp_path / "trial" / "bag"
    bag.mkdir(parents=True)
    (bag / "metadata.yaml").write_text("kept")
    with pytest.raises(runner.TrialError, match="exists already"):
        runner.run_trial(trial_without_nodes, tmp_path / "trial", progress=False, domain=5)
    assert (bag / "metadata.yaml").read_text() == "kept"


def test_a_suite_into_a_directory_with_recorded_trials_is_refused_before_anything_runs(tmp_path: Path, capsys) -> None:
    from blindgrasp_trials.cli import suite_main

    name = get_suite("paper-sim").trials[1].name
    (tmp_path / name / "bag").mkdir(parents=True)
    (tmp_path / "suite.json").write_text("earlier")
    assert suite_main(["paper-sim", "--out", str(tmp_path)]) == 2
    assert f"already holds recorded trials ({name})" in capsys.readouterr().err
    assert (tmp_path / "suite.json").read_text() == "earlier"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([name, "suite.json"])


def test_exit_descriptions_name_the_signal() -> None:
    assert runner.exit_description(-11) == "was killed by SIGSEGV (exit code -11)"
    assert runner.exit_description(1) == "exited with code 1"


def test_a_trial_cut_short_by_a_crash_has_its_own_exit_code(tmp_path: Path, monkeypatch, capsys) -> None:
    from blindgrasp_trials.cli import trial_main

    crash = {"process": "controller", "exit_code": -11, "signal": "SIGSEGV", "sim_time": 3.3,
             "description": "was killed by SIGSEGV (exit code -11)", "time_after_reference": 2.8}  # fmt: skip
    outcomes = {
        "cut_short": {"success": False, "outcome": "cut_short", "cut_short": crash},
        "tolerance_not_kept": {"success": False, "outcome": "tolerance_not_kept", "cut_short": None},
        "dropped": {"success": False, "outcome": "dropped", "cut_short": None},
        "success": {"success": True, "outcome": "success", "cut_short": None},
    }
    codes = {}
    for name, metrics in outcomes.items():
        monkeypatch.setattr(runner, "run_trial", lambda *a, m=metrics, **k: runner.TrialOutcome(tmp_path, m, "text"))
        codes[name] = trial_main(["sphere", "--out", str(tmp_path / name), "--no-progress"])
    assert codes == {"cut_short": 4, "tolerance_not_kept": 3, "dropped": 3, "success": 0}
    assert "text" in capsys.readouterr().out


def test_the_can_path_runs_real_time_where_the_runner_may(tmp_path: Path) -> None:
    import os
    import sys

    from blindgrasp_trials.orchestration.runner import REAL_TIME_NICE, REAL_TIME_PRIORITY, RosProcess

    probe = "import os; print(os.sched_getscheduler(0), os.sched_getparam(0).sched_priority, os.nice(0))"
    proc = RosProcess("probe", [sys.executable, "-c", probe], dict(os.environ), tmp_path / "probe.log", real_time=True)
    assert proc.proc.wait(timeout=30) == 0
    policy, priority, nice = map(int, (tmp_path / "probe.log").read_text().split())
    plain = RosProcess("plain", [sys.executable, "-c", probe], dict(os.environ), tmp_path / "plain.log")
    assert plain.proc.wait(timeout=30) == 0
    assert int((tmp_path / "plain.log").read_text().split()[0]) == os.SCHED_OTHER  # only the CAN path
    proc.stop()
    plain.stop()
    try:
        os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(REAL_TIME_PRIORITY))  # may this process?
    except OSError:
        permitted = False
    else:
        permitted = True
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    if permitted:
        assert (policy, priority) == (os.SCHED_RR, REAL_TIME_PRIORITY)
    else:
        assert policy == os.SCHED_OTHER
        assert nice in (0, REAL_TIME_NICE)  # nice where permitted, else the default


def test_a_can_trial_waits_for_a_process_fault_due_inside_its_duration():
    """Fault times count from TRACK (wall), the end from the reference (world time): a slow TRACK must not skip one."""
    from allegro_can_driver.faults import parse_faults
    from blindgrasp_trials.orchestration.runner import CanRosHand

    hand = CanRosHand.__new__(CanRosHand)  # only the fault bookkeeping: no session, no processes
    hand.faults = parse_faults(["controller_dies:at=1.5", "hand_dies:at=5"])
    assert [fault.name for fault in hand.pending_faults(3.0)] == ["controller_dies"]
    assert hand.pending_faults(1.5) == []  # due at the end itself: the trial is over by then
    hand.faults = []  # fired (_process_faults removes it)
    assert hand.pending_faults(3.0) == []
