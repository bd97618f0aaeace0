"""The simulator node in its own process, driven over real topics by a controller stand-in here."""

from __future__ import annotations

import numpy as np
import pytest

from allegro_description.joints import JOINT_NAMES
from allegro_description.transforms import quaternion_matrix

pytestmark = pytest.mark.integration


class Answerer:
    """Answers every joint state with a command stamped like it (what the controller does)."""

    def __init__(self, node, effort=None, names=None) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        self.JointState = JointState
        self.states: list = []
        self.effort = np.zeros(16) if effort is None else effort
        self.names = list(JOINT_NAMES) if names is None else names
        self.answer = True
        self.pub = node.create_publisher(JointState, "effort_commands", 10)
        node.create_subscription(
            JointState, "joint_states", self._on_state, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        )

    def _on_state(self, msg) -> None:
        self.states.append(msg)
        if self.answer:
            cmd = self.JointState()
            cmd.header.stamp = msg.header.stamp
            cmd.name = self.names
            cmd.effort = [float(v) for v in (self.effort(msg) if callable(self.effort) else self.effort)]
            self.pub.publish(cmd)


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def call(node, spin, client, request, timeout=30.0):
    assert spin(node, client.service_is_ready, timeout=timeout), "service not available"
    future = client.call_async(request)
    assert spin(node, future.done, timeout=timeout), "service call did not finish"
    return future.result()


def test_lockstep_ticks_advance_one_per_answer(ros_process, rclpy_node, spin):
    from rosgraph_msgs.msg import Clock

    from blindgrasp_msgs.msg import ContactState, ObjectState

    sim = ros_process("blindgrasp_sim", "sim", params={"scenario": "sphere", "lockstep_timeout": 5.0})
    answerer = Answerer(rclpy_node)
    clocks: list = []
    objects: list = []
    rclpy_node.create_subscription(Clock, "/clock", clocks.append, 10)
    contacts: list = []
    rclpy_node.create_subscription(ObjectState, "object_state", objects.append, 10)
    rclpy_node.create_subscription(ContactState, "contact_state", contacts.append, 10)
    assert spin(rclpy_node, lambda: len(answerer.states) >= 60 and contacts, timeout=60), sim.output()
    stamps = [stamp_ns(m) for m in answerer.states]
    # Every tick exactly 3 ms after the previous one: none skipped, none repeated.
    assert np.all(np.diff(stamps) == 3_000_000), np.diff(stamps)[:20]
    msg = answerer.states[-1]
    assert list(msg.name) == list(JOINT_NAMES)
    assert len(msg.position) == len(msg.velocity) == len(msg.effort) == 16
    assert clocks
    assert objects
    assert objects[-1].held  # inside the start-up hold (0.5 s by default)
    assert max(o.contacts for o in objects) >= 2  # zero effort here: the tips only rest on the object
    assert objects[-1].header.frame_id == "palm_link"
    assert [f.finger for f in contacts[-1].fingertips] == ["index", "middle", "ring", "thumb"]
    assert not contacts[-1].fingertips[2].in_contact  # the ring finger is parked clear
    assert stamp_ns(contacts[-1]) % 3_000_000 == 0  # stamped with the tick's simulated time

    # Stop answering: lockstep waits (here 5 s) instead of running on.
    answerer.answer = False
    count = len(answerer.states)
    spin(rclpy_node, lambda: False, timeout=1.5)
    assert len(answerer.states) <= count + 1


def test_lockstep_timeout_goes_on_and_bad_commands_are_rejected(ros_process, rclpy_node, spin):
    sim = ros_process("blindgrasp_sim", "sim", params={"scenario": "cube", "lockstep_timeout": 0.02})
    answerer = Answerer(rclpy_node, effort=np.full(16, np.nan))
    assert spin(rclpy_node, lambda: len(answerer.states) >= 30, timeout=60), sim.output()
    # NaN commands are rejected: the applied effort (echoed) stays zero, time goes on by timeout.
    assert all(not any(m.effort) for m in answerer.states[-10:])
    answerer.names = [*JOINT_NAMES[:15], "joint_99.0"]
    answerer.effort = np.full(16, 0.1)
    n = len(answerer.states)
    assert spin(rclpy_node, lambda: len(answerer.states) >= n + 20, timeout=30)
    assert all(not any(m.effort) for m in answerer.states[-10:])
    assert "rejected" in sim.output()


def test_lockstep_waits_briefly_until_a_controller_first_answers_then_the_whole_timeout(ros_process, rclpy_node, spin):
    import time

    from diagnostic_msgs.msg import DiagnosticArray

    sim = ros_process("blindgrasp_sim", "sim", params={"scenario": "cube", "lockstep_timeout": 3.0})
    answerer = Answerer(rclpy_node)
    answerer.answer = False
    diagnostics: list = []
    rclpy_node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 10)
    # No answer yet: a tick every 0.2 s (FIRST_ANSWER_WAIT), not every 3 s, and no lockstep timeout counted.
    assert spin(rclpy_node, lambda: len(answerer.states) >= 1, timeout=30), sim.output()
    assert spin(rclpy_node, lambda: len(answerer.states) >= 6, timeout=6.0), f"{len(answerer.states)} ticks in 6 s"
    first = [stamp_ns(m) for m in answerer.states]
    assert np.all(np.diff(first) == 3_000_000)
    assert spin(rclpy_node, lambda: bool(diagnostics), timeout=10)
    values = {v.key: v.value for v in diagnostics[-1].status[0].values}
    assert values["lockstep_timeouts"] == "0"
    # Once a command has answered a state, a tick waits the whole lockstep_timeout for its answer.
    answerer.answer = True
    assert spin(rclpy_node, lambda: len(answerer.states) >= len(first) + 2, timeout=10)
    answerer.answer = False
    n = len(answerer.states)
    started = time.monotonic()
    spin(rclpy_node, lambda: len(answerer.states) > n + 1, timeout=2.0)
    assert len(answerer.states) <= n + 1, f"{len(answerer.states) - n} ticks in {time.monotonic() - started:.1f} s"


def test_effort_is_clipped_and_applied(ros_process, rclpy_node, spin):
    """A named command in any order is applied (echoed in joint_states.effort), clipped to 0.65 N·m."""
    # The stand-in is no controller (no controller_state): the world runs without waiting for a grasp.
    ros_process(
        "blindgrasp_sim", "sim", params={"scenario": "sphere", "lockstep_timeout": 5.0, "wait_for_grasp": False}
    )
    names = list(reversed(JOINT_NAMES))
    effort = np.zeros(16)
    effort[0] = 0.2  # reversed order: this is joint_15.0
    effort[1] = 5.0  # joint_14.0: far over the limit
    answerer = Answerer(rclpy_node, effort=effort, names=names)
    assert spin(rclpy_node, lambda: len(answerer.states) >= 20, timeout=60)
    applied = np.array(answerer.states[-1].effort)
    assert applied[15] == pytest.approx(0.2)
    assert applied[14] == pytest.approx(0.65)
    assert np.count_nonzero(applied) == 2


def test_pause_step_reset_and_wrench_services(ros_process, rclpy_node, spin):
    from std_srvs.srv import SetBool

    from blindgrasp_msgs.msg import ObjectState
    from blindgrasp_msgs.srv import ApplyWrench, ResetScenario, StepSimulation

    sim = ros_process(
        "blindgrasp_sim",
        "sim",
        params={"scenario": "sphere", "start_paused": True, "lockstep_timeout": 5.0, "wait_for_grasp": False},
    )
    answerer = Answerer(rclpy_node)
    objects: list = []
    rclpy_node.create_subscription(ObjectState, "object_state", objects.append, 10)
    step = rclpy_node.create_client(StepSimulation, "step")
    pause = rclpy_node.create_client(SetBool, "pause")
    reset = rclpy_node.create_client(ResetScenario, "reset_scenario")
    wrench = rclpy_node.create_client(ApplyWrench, "apply_wrench")

    result = call(rclpy_node, spin, step, StepSimulation.Request(ticks=10))
    assert result.success, sim.output()
    assert result.sim_time == pytest.approx(0.030)
    spin(rclpy_node, lambda: False, timeout=0.5)
    assert stamp_ns(answerer.states[-1]) == 30_000_000  # paused again after the 10 ticks

    bad = call(rclpy_node, spin, reset, ResetScenario.Request(scenario="teapot"))
    assert not bad.success
    assert "unknown scenario" in bad.message
    good = call(rclpy_node, spin, reset, ResetScenario.Request(scenario="cube", mass=0.1, hold_time=0.1))
    assert good.success, good.message
    assert "cube" in good.message

    no = call(rclpy_node, spin, wrench, ApplyWrench.Request(duration=-1.0))
    assert not no.success
    req = ApplyWrench.Request(duration=0.5)
    req.wrench.force.z = -50.0  # far more than three fingertips can hold with zero effort
    assert call(rclpy_node, spin, wrench, req).success
    assert call(rclpy_node, spin, pause, SetBool.Request(data=False)).success
    # With zero effort, the pushed object is lost after the 0.1 s hold; the drop is reported.
    assert spin(rclpy_node, lambda: bool(objects) and objects[-1].dropped, timeout=60), sim.output()
    last = objects[-1]
    assert last.drop_time > 0.030  # the clock continued across the reset
    assert not last.held


def test_command_timeout_gives_zero_effort(ros_process, rclpy_node, spin):
    """The last good command is held for command_timeout of simulated time, then zero."""
    ros_process(
        "blindgrasp_sim",
        "sim",
        # A lockstep timeout long enough that a busy machine's late answers still land in their tick.
        params={"scenario": "sphere", "lockstep_timeout": 0.05, "command_timeout": 0.03, "wait_for_grasp": False},
    )
    answerer = Answerer(rclpy_node, effort=np.full(16, 0.01))
    assert spin(rclpy_node, lambda: len(answerer.states) >= 20, timeout=60)
    assert answerer.states[-1].effort[0] == pytest.approx(0.01)
    answerer.answer = False
    silent_from = stamp_ns(answerer.states[-1])
    assert spin(rclpy_node, lambda: stamp_ns(answerer.states[-1]) > silent_from + 60_000_000, timeout=30)
    by_stamp = {stamp_ns(m): m for m in answerer.states}
    held = [m for s, m in by_stamp.items() if silent_from < s <= silent_from + 27_000_000]
    zero = [m for s, m in by_stamp.items() if s > silent_from + 40_000_000]
    assert held
    assert zero
    assert all(m.effort[0] == pytest.approx(0.01) for m in held)
    assert all(not any(m.effort) for m in zero)


def test_paced_mode_runs_without_answers_and_publishes_diagnostics(ros_process, rclpy_node, spin):
    from diagnostic_msgs.msg import DiagnosticArray

    ros_process("blindgrasp_sim", "sim", params={"mode": "paced", "scenario": "cube", "diagnostics_period": 0.2})
    answerer = Answerer(rclpy_node)
    answerer.answer = False  # paced mode runs on wall time whether or not anyone answers
    diagnostics: list = []
    rclpy_node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 10)
    assert spin(rclpy_node, lambda: len(answerer.states) >= 100 and len(diagnostics) >= 2, timeout=60)
    stamps = np.array([stamp_ns(m) for m in answerer.states])
    assert np.all(np.diff(stamps) > 0)
    assert np.all(np.diff(stamps) % 3_000_000 == 0)
    status = diagnostics[-1].status[0]
    values = {kv.key: kv.value for kv in status.values}
    assert values["mode"] == "paced"
    assert values["scenario"] == "cube"
    assert float(values["sim_time"]) > 0.0


def test_bad_parameters_are_refused(ros_process, rclpy_node, spin):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    bad = ros_process("blindgrasp_sim", "sim", params={"mode": "turbo"})
    assert bad.proc.wait(timeout=60) != 0
    assert "mode must be one of" in bad.output()

    ros_process("blindgrasp_sim", "sim", params={"scenario": "sphere", "lockstep_timeout": 0.01})
    client = rclpy_node.create_client(SetParameters, "blindgrasp_sim/set_parameters")

    def set_param(name, value):
        kind = ParameterType.PARAMETER_DOUBLE if isinstance(value, float) else ParameterType.PARAMETER_STRING
        pv = ParameterValue(type=kind)
        if isinstance(value, float):
            pv.double_value = value
        else:
            pv.string_value = value
        return call(rclpy_node, spin, client, SetParameters.Request(parameters=[Parameter(name=name, value=pv)]))

    assert not set_param("torque_limit", 5.0).results[0].successful  # start-up only
    assert not set_param("lockstep_timeout", -1.0).results[0].successful
    assert not set_param("mode", "turbo").results[0].successful
    assert not set_param("marker_period", -0.5).results[0].successful
    assert set_param("marker_period", 0.0).results[0].successful  # RViz markers off at run time
    assert set_param("mode", "paced").results[0].successful


def _quaternion_matrix(q) -> np.ndarray:
    return quaternion_matrix(np.array([q.x, q.y, q.z, q.w]))


def test_object_size_and_com_offset_parameters(ros_process, rclpy_node, spin):
    from visualization_msgs.msg import Marker, MarkerArray

    from blindgrasp_msgs.msg import ContactState, ObjectState
    from blindgrasp_msgs.srv import ResetScenario, StepSimulation

    sim = ros_process(
        "blindgrasp_sim",
        "sim",
        params={
            "scenario": "cube",
            "object_size": "[0.05]",
            "com_offset": "[0.005, 0.0, 0.0]",
            "start_paused": True,
            "lockstep_timeout": 5.0,
            "wait_for_grasp": False,
        },
    )
    Answerer(rclpy_node)
    objects: list = []
    contacts: list = []
    rclpy_node.create_subscription(ObjectState, "object_state", objects.append, 10)
    rclpy_node.create_subscription(ContactState, "contact_state", contacts.append, 10)
    markers: list = []
    rclpy_node.create_subscription(MarkerArray, "sim_markers", markers.append, 10)
    reset = rclpy_node.create_client(ResetScenario, "reset_scenario")
    # A 5 cm cube does not fit the 6 cm cube's stored placement: the simulator searches one at
    # start-up before it offers its services (tens of seconds on a loaded machine, cached after).
    ok = call(rclpy_node, spin, reset, ResetScenario.Request(), timeout=300.0)
    assert ok.success, sim.output()
    assert "cube [0.05] m" in ok.message
    assert "CoM offset [0.005, 0.0, 0.0]" in ok.message
    step = rclpy_node.create_client(StepSimulation, "step")
    stepped = call(rclpy_node, spin, step, StepSimulation.Request(ticks=10))
    assert stepped.success, sim.output()
    last_ns = round(stepped.sim_time * 1e9)

    def stepped_state() -> bool:
        return bool(objects and contacts) and stamp_ns(objects[-1]) == stamp_ns(contacts[-1]) == last_ns

    assert spin(rclpy_node, stepped_state, timeout=30), sim.output()
    # Physically a 5 cm cube (the default is 6 cm): each touching fingertip's contact point, in the
    # cube's frame, lies on a face, 25 mm from the geometric centre (the CoM minus the offset).
    pose = objects[-1].pose
    rotation = _quaternion_matrix(pose.orientation)
    com = np.array([pose.position.x, pose.position.y, pose.position.z])
    centre = com - rotation @ np.array([0.005, 0.0, 0.0])
    touching = [f for f in contacts[-1].fingertips if f.in_contact]
    assert len(touching) >= 2, contacts[-1]
    for tip in touching:
        local = rotation.T @ (np.array([tip.position.x, tip.position.y, tip.position.z]) - centre)
        assert np.max(np.abs(local)) == pytest.approx(0.025, abs=5e-4), (tip.finger, local)
    # A sphere takes one size value too; a prism needs three: refused, nothing changed.
    refused = call(rclpy_node, spin, reset, ResetScenario.Request(scenario="paper-prism"))
    assert not refused.success
    assert "3 size values" in refused.message

    # RViz (sim_markers, every 0.1 s of stamps): the 5 cm cube at its geometric centre, the contacts.
    assert call(rclpy_node, spin, step, StepSimulation.Request(ticks=40)).success  # > 0.1 s: one is due

    def drawn_since_the_steps() -> bool:
        return any(stamp_ns(m.markers[0]) > last_ns for m in markers)

    assert spin(rclpy_node, drawn_since_the_steps, timeout=30), sim.output()
    drawn = markers[-1]
    at = stamp_ns(drawn.markers[0])
    state = next(o for o in objects if stamp_ns(o) == at)
    tips = next(c for c in contacts if stamp_ns(c) == at)
    (body,) = [m for m in drawn.markers if m.ns == "object"]
    assert body.type == Marker.CUBE
    np.testing.assert_allclose([body.scale.x, body.scale.y, body.scale.z], 0.05)
    rotation = _quaternion_matrix(state.pose.orientation)
    com = np.array([state.pose.position.x, state.pose.position.y, state.pose.position.z])
    centre = com - rotation @ np.array([0.005, 0.0, 0.0])
    np.testing.assert_allclose([body.pose.position.x, body.pose.position.y, body.pose.position.z], centre, atol=1e-9)
    drawn_tips = [
        np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z]) for m in drawn.markers if m.ns == "contacts"
    ]
    touching = [np.array([f.position.x, f.position.y, f.position.z]) for f in tips.fingertips if f.in_contact]
    assert len(drawn_tips) == len(touching) >= 2
    np.testing.assert_allclose(drawn_tips, touching, atol=1e-9)


class ControllerStandIn(Answerer):
    """Answers like the controller: an effort command, then a controller_state in `mode`, per joint state."""

    def __init__(self, node) -> None:
        from blindgrasp_msgs.msg import ControllerState

        self.ControllerState = ControllerState
        self.mode = ControllerState.MODE_OFF
        self.state_pub = node.create_publisher(ControllerState, "controller_state", 10)
        super().__init__(node)

    def _on_state(self, msg) -> None:
        super()._on_state(msg)
        state = self.ControllerState(mode=self.mode)
        state.header.stamp = msg.header.stamp
        self.state_pub.publish(state)


def test_the_world_waits_for_the_controllers_grasp_and_one_node_answers_by_its_name(ros_process, rclpy_node, spin):
    """A person needs seconds to type set_mode: the object stays in the grasp until the controller takes it."""
    from rcl_interfaces.srv import GetParameters
    from std_srvs.srv import Trigger

    from blindgrasp_msgs.msg import ObjectState
    from blindgrasp_msgs.srv import ResetScenario

    # Renamed as a launch file's name= does: the process's internal node must keep a name of its own.
    sim = ros_process(
        "blindgrasp_sim",
        "sim",
        "--ros-args",
        "-r",
        "__node:=blindgrasp_sim",
        "-p",
        "scenario:=sphere",
        "-p",
        "lockstep_timeout:=5.0",
    )
    hand = ControllerStandIn(rclpy_node)
    objects: list = []
    rclpy_node.create_subscription(ObjectState, "object_state", objects.append, 10)
    assert spin(rclpy_node, lambda: len(hand.states) >= 300, timeout=90), sim.output()  # 0.9 s > the 0.5 s hold
    positions = np.array([m.position for m in hand.states[-250:]])
    assert np.all(positions == positions[0]), "the world must stand still while the controller is OFF"
    assert objects[-1].held
    assert not objects[-1].dropped
    assert np.all(np.diff([stamp_ns(m) for m in hand.states]) == 3_000_000), "time runs on while waiting"
    assert "stale command" not in sim.output(), "answers to the waiting ticks are no stale commands"

    names = rclpy_node.get_node_names()
    assert names.count("blindgrasp_sim") == 1, names
    params = rclpy_node.create_client(GetParameters, "blindgrasp_sim/get_parameters")
    for _ in range(4):
        answer = call(rclpy_node, spin, params, GetParameters.Request(names=["mode", "wait_for_grasp"]))
        assert [answer.values[0].string_value, answer.values[1].bool_value] == ["lockstep", True]

    hand.mode = hand.ControllerState.MODE_HOLD  # the controller takes the grasp
    count = len(hand.states)
    assert spin(rclpy_node, lambda: bool(objects) and not objects[-1].held, timeout=60), sim.output()
    after = np.array([m.position for m in hand.states[count:]])
    assert np.ptp(after, axis=0).max() > 0.0, "the physics runs once the controller holds"
    start = rclpy_node.create_client(Trigger, "start")
    refused = call(rclpy_node, spin, start, Trigger.Request())
    assert not refused.success
    assert "not waiting" in refused.message

    # After a reset a controller still in HOLD carries the old grasp's x(0): OFF first, then HOLD.
    reset = rclpy_node.create_client(ResetScenario, "reset_scenario")
    answer = call(rclpy_node, spin, reset, ResetScenario.Request(scenario="sphere"))
    assert answer.success, answer.message
    assert "set_mode OFF, then HOLD" in answer.message, answer.message
    count = len(hand.states)
    assert spin(rclpy_node, lambda: len(hand.states) >= count + 200, timeout=60)
    frozen = np.array([m.position for m in hand.states[count + 5 :]])
    assert np.all(frozen == frozen[0])
    assert objects[-1].held
    started = call(rclpy_node, spin, start, Trigger.Request())  # or the start service, by hand
    assert started.success, started.message
    assert spin(rclpy_node, lambda: bool(objects) and not objects[-1].held, timeout=60), sim.output()


def test_the_open_start_holds_the_object_until_release_object(ros_process, rclpy_node, spin):
    """start:=open: the hand at the pre-grasp, the object in its fixture through the physics until released."""
    from std_srvs.srv import Trigger

    from blindgrasp_msgs.msg import ObjectState

    params = {"scenario": "sphere", "start": "open", "hold_time": 0.2, "lockstep_timeout": 5.0}
    sim = ros_process("blindgrasp_sim", "sim", params=params)
    hand = ControllerStandIn(rclpy_node)
    hand.mode = hand.ControllerState.MODE_POSTURE  # leaves OFF: the physics runs, the fixture still holds
    objects: list = []
    rclpy_node.create_subscription(ObjectState, "object_state", objects.append, 10)
    assert spin(rclpy_node, lambda: len(hand.states) >= 200, timeout=90), sim.output()
    assert "pre-grasp posture" in sim.output()
    assert objects[-1].held, "0.6 s past hold_time and no grasp reported: still in the fixture"
    release = rclpy_node.create_client(Trigger, "release_object")
    answer = call(rclpy_node, spin, release, Trigger.Request())
    assert answer.success, answer.message
    again = call(rclpy_node, spin, release, Trigger.Request())
    assert not again.success
    assert "letting go already" in again.message
    assert spin(rclpy_node, lambda: not objects[-1].held, timeout=60), sim.output()
    assert not call(rclpy_node, spin, release, Trigger.Request()).success  # nothing left to let go
