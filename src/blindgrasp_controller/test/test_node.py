"""The controller node in its own process, driven over real topics and services by this test."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from allegro_description.joints import JOINT_NAMES
from allegro_description.timing import CONTROL_PERIOD
from blindgrasp_controller.grasps import SPHERE_GRASP
from blindgrasp_controller.law import Frame, Mode, make_controller
from blindgrasp_controller.params import config_from, defaults

pytestmark = pytest.mark.integration
DT = CONTROL_PERIOD
KP = [500.0, 500.0, 500.0, 0.28, 0.28, 0.28]
KD = [0.008, 0.008, 0.008, 0.16, 0.16, 0.16]
# No integral action: with a fixed pose the command is then a function of the pose and the goal only.
NODE_PARAMS = {
    "gain_profile": "custom",
    "kp": str(KP),
    "ki": str([0.0] * 6),
    "kd": str(KD),
    "joint_state_timeout": 0.1,
    "diagnostics_period": 0.5,
}


class HandStandIn:
    """Publishes joint states of one pose with stamps 3 ms apart (like the simulator), at ~200 Hz wall."""

    def __init__(self, node) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        from blindgrasp_msgs.msg import ControllerState

        self.node = node
        self.tick = 0
        self.enabled = True
        self.position = SPHERE_GRASP.tolist()
        self.velocity = [0.0] * 16
        self.names = list(JOINT_NAMES)
        self.efforts: list = []
        self.states: list = []
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self._pub = node.create_publisher(JointState, "joint_states", qos)
        node.create_subscription(JointState, "effort_commands", self.efforts.append, qos)
        node.create_subscription(ControllerState, "controller_state", self.states.append, qos)
        self._msg_type = JointState
        node.create_timer(0.005, self._publish)

    def run_clock(self, with_the_hand: bool) -> None:
        """Publish /clock at the joint-state stamps (as the simulator does); stop it with the hand or not."""
        from rosgraph_msgs.msg import Clock

        pub = self.node.create_publisher(Clock, "/clock", 10)

        def tick() -> None:
            if self.enabled or not with_the_hand:
                msg = Clock()
                seconds = self.stamp_seconds(self.tick)
                msg.clock.sec, msg.clock.nanosec = int(seconds), round((seconds - int(seconds)) * 1e9)
                pub.publish(msg)

        self.node.create_timer(0.005, tick)

    def commands(self) -> list:
        """Efforts computed from our joint states (stamps ~100 s), not the watchdog's (wall-clock stamps)."""
        return [m for m in self.efforts if m.header.stamp.sec < 10**6]

    def stamp_seconds(self, tick: int) -> float:
        return 100.0 + tick * DT

    def _publish(self) -> None:
        if not self.enabled:
            return
        self.tick += 1
        msg = self._msg_type()
        seconds = self.stamp_seconds(self.tick)
        msg.header.stamp.sec = int(seconds)
        msg.header.stamp.nanosec = round((seconds - int(seconds)) * 1e9)
        msg.name = self.names
        msg.position = self.position
        msg.velocity = self.velocity
        msg.effort = [0.0] * len(self.names)
        self._pub.publish(msg)


def call(node, spin, client, request, proc=None):
    log = proc.output() if proc is not None else ""
    assert spin(node, client.service_is_ready, timeout=20), f"service not available\n{log}"
    future = client.call_async(request)
    assert spin(node, future.done, timeout=10), f"service call timed out\n{proc.output() if proc else ''}"
    return future.result()


def warning(diagnostics: list, text: str) -> Callable[[], bool]:
    """A predicate: has a WARN status whose message contains text arrived in diagnostics (DiagnosticArrays)?"""
    from diagnostic_msgs.msg import DiagnosticStatus

    return lambda: any(s.level == DiagnosticStatus.WARN and text in s.message for a in diagnostics for s in a.status)


def library_command(mode_calls: list, goal_request: dict | None = None) -> np.ndarray:
    """What the library computes for the fixed pose after the same mode/reference calls."""
    values = defaults()
    values.update(gain_profile="custom", kp=KP, ki=[0.0] * 6, kd=KD)
    controller = make_controller("proposed", config_from(values))
    t = 0.0
    controller.step(t, SPHERE_GRASP, np.zeros(16))
    for mode in mode_calls:
        assert controller.set_mode(mode)[0]
    if goal_request is not None:
        assert controller.set_reference(**goal_request).accepted
    for _ in range(10):
        t += DT
        tau, _ = controller.step(t, SPHERE_GRASP, np.zeros(16))
    return tau


def test_node_commands_match_the_library_and_fail_safe(ros_process, rclpy_node, spin):
    from blindgrasp_msgs.srv import SetControllerMode, SetReference

    proc = ros_process("blindgrasp_controller", "controller", params=NODE_PARAMS)
    hand = HandStandIn(rclpy_node)
    mode_client = rclpy_node.create_client(SetControllerMode, "set_mode")
    ref_client = rclpy_node.create_client(SetReference, "set_reference")
    assert spin(rclpy_node, lambda: len(hand.states) > 5, timeout=30), proc.output()

    # OFF: it answers every joint state with zero effort, stamped with the joint state's stamp.
    off = hand.commands()[-1]
    assert list(off.name) == list(JOINT_NAMES)
    np.testing.assert_array_equal(off.effort, 0.0)
    assert hand.states[-1].mode == Mode.OFF
    seconds = off.header.stamp.sec + 1e-9 * off.header.stamp.nanosec
    tick = round((seconds - 100.0) / DT)
    assert 1 <= tick <= hand.tick
    assert seconds == pytest.approx(hand.stamp_seconds(tick), abs=1e-9)  # one of the joint states' stamps

    response = call(rclpy_node, spin, mode_client, SetControllerMode.Request(mode=SetControllerMode.Request.MODE_TRACK))
    assert response.success, response.message
    assert response.mode == Mode.TRACK
    expected = library_command([Mode.TRACK])
    count = len(hand.commands())
    assert spin(rclpy_node, lambda: len(hand.commands()) > count + 10, timeout=10)
    command = hand.commands()[-1]
    assert list(command.name) == list(JOINT_NAMES)
    effort = np.array(command.effort)
    assert np.all(np.isfinite(effort))
    assert np.max(np.abs(effort)) <= 0.65
    assert np.max(np.abs(effort)) > 0.01  # squeeze, gravity and weight compensation: not zero
    np.testing.assert_allclose(effort, expected, atol=1e-9)
    state = hand.states[-1]
    assert state.mode == Mode.TRACK
    assert state.controller == "proposed"
    np.testing.assert_allclose(state.x, state.x_initial, atol=1e-12)
    assert state.compute_time > 0.0

    # A reference: accepted with its goal; after the (short) ramp the command is the library's again.
    request = SetReference.Request(frame=SetReference.Request.FRAME_INITIAL, duration=0.01)
    request.translation = [0.0, -0.004, 0.003]
    request.rotation = [0.0, 0.0, 0.05]
    request.tolerance = [0.004, 0.004, 0.004, 0.06, 0.06, 0.06]
    reply = call(rclpy_node, spin, ref_client, request)
    assert reply.accepted, reply.message
    goal = {
        "frame": Frame.INITIAL,
        "translation": [0.0, -0.004, 0.003],
        "rotation": [0.0, 0.0, 0.05],
        "tolerance": list(request.tolerance),
        "duration": 0.01,
    }
    expected = library_command([Mode.TRACK], goal)
    count = len(hand.commands())
    assert spin(rclpy_node, lambda: len(hand.commands()) > count + 20, timeout=10)
    np.testing.assert_allclose(hand.commands()[-1].effort, expected, atol=1e-9)
    np.testing.assert_allclose(hand.states[-1].reference_goal, reply.reference_goal, atol=1e-12)
    assert hand.states[-1].saturated == bool(np.any(np.abs(expected) >= 0.65))

    bad = SetReference.Request(frame=SetReference.Request.FRAME_INITIAL)
    bad.translation = [math.nan, 0.0, 0.0]
    refused = call(rclpy_node, spin, ref_client, bad, proc)
    assert not refused.accepted
    assert "NaN" in refused.message
    np.testing.assert_allclose(refused.reference_goal, reply.reference_goal)
    far = SetReference.Request(frame=SetReference.Request.FRAME_INITIAL)
    far.translation = [0.0, 0.0, 0.2]
    assert "max_translation" in call(rclpy_node, spin, ref_client, far).message

    # NaN joint states: rejected, no command from them; after the timeout zero effort.
    hand.position = [math.nan] * 16
    count = len(hand.efforts)

    def zero_after(start: int) -> bool:
        return len(hand.efforts) > start and not np.any(hand.efforts[-1].effort)

    assert spin(rclpy_node, lambda: zero_after(count), timeout=10), proc.output()
    for msg in hand.efforts[count:]:
        assert np.all(np.isfinite(msg.effort))
    assert "NaN" in proc.output()

    # Valid again: commands resume; wrong lengths are rejected too.
    hand.position = SPHERE_GRASP.tolist()
    assert spin(rclpy_node, lambda: np.any(hand.efforts[-1].effort), timeout=10)
    hand.names = list(JOINT_NAMES[:12])
    hand.position = SPHERE_GRASP[:12].tolist()
    hand.velocity = [0.0] * 12
    count = len(hand.efforts)
    assert spin(rclpy_node, lambda: zero_after(count), timeout=10)
    assert spin(rclpy_node, lambda: "12 names" in proc.output(), timeout=5)  # logged at most once a second

    # Stale: no joint states at all -> zero effort from the watchdog.
    hand.names, hand.position, hand.velocity = list(JOINT_NAMES), SPHERE_GRASP.tolist(), [0.0] * 16
    assert spin(rclpy_node, lambda: np.any(hand.efforts[-1].effort), timeout=10)
    hand.enabled = False
    count = len(hand.efforts)
    assert spin(rclpy_node, lambda: zero_after(count), timeout=10)
    assert proc.alive()


def test_node_publishes_diagnostics_and_refuses_bad_parameters(ros_process, rclpy_node, spin):
    from diagnostic_msgs.msg import DiagnosticArray
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    proc = ros_process("blindgrasp_controller", "controller", params=NODE_PARAMS)
    hand = HandStandIn(rclpy_node)
    diagnostics: list = []
    rclpy_node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 10)

    def loop_status():
        for array in diagnostics[1:]:
            for status in array.status:
                values = {kv.key: kv.value for kv in status.values}
                if int(values.get("cycles", "0")) > 20:
                    return values
        return None

    assert spin(rclpy_node, lambda: loop_status() is not None, timeout=30), proc.output()
    values = loop_status()
    # The timing figures are reported, not judged (rates belong in `bench`): numbers, in order.
    for prefix, unit in (("compute", "us"), ("period", "ms")):
        p50, p99 = (float(values[f"{prefix}_{q}_{unit}"]) for q in ("p50", "p99"))
        assert math.isfinite(p50), values
        assert 0.0 <= p50 <= p99, values
    assert int(values["rejected_joint_states"]) == 0
    assert values["mode"] == "OFF"
    assert values["controller"] == "proposed"
    assert hand.efforts

    client = rclpy_node.create_client(SetParameters, "controller/set_parameters")

    def set_param(name: str, value: ParameterValue):
        return call(rclpy_node, spin, client, SetParameters.Request(parameters=[Parameter(name=name, value=value)]))

    nan_gain = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[math.nan] * 6)
    assert not set_param("kp", nan_gain).results[0].successful
    wrong = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="bang_bang")
    result = set_param("gain_profile", wrong).results[0]
    assert not result.successful
    assert "gain_profile" in result.reason
    ok = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=0.05)
    assert set_param("nominal_object_mass", ok).results[0].successful


def test_node_runs_on_sim_time(ros_process, rclpy_node, spin):
    """With use_sim_time the watchdog and its zero commands follow /clock, not the wall clock."""

    proc = ros_process("blindgrasp_controller", "controller", params={**NODE_PARAMS, "use_sim_time": True})
    hand = HandStandIn(rclpy_node)
    hand.run_clock(with_the_hand=False)  # the clock runs on when the joint states stop
    assert spin(rclpy_node, lambda: len(hand.commands()) > 20, timeout=30), proc.output()
    hand.enabled = False  # joint states stop, the clock keeps running (paused hand, running sim clock)

    def zero_in_sim_time() -> bool:
        tail = hand.efforts[-1]
        return not np.any(tail.effort) and 100.0 <= tail.header.stamp.sec + 1e-9 * tail.header.stamp.nanosec < 1e6

    def advance() -> None:  # sim time keeps moving while no joint states are published
        hand.tick += 1

    rclpy_node.create_timer(0.005, advance)
    assert spin(rclpy_node, zero_in_sim_time, timeout=15), proc.output()


def test_conventional_node_matches_the_library(ros_process, rclpy_node, spin):
    from blindgrasp_msgs.srv import SetControllerMode

    proc = ros_process("blindgrasp_controller", "controller", params={**NODE_PARAMS, "controller": "conventional"})
    hand = HandStandIn(rclpy_node)
    client = rclpy_node.create_client(SetControllerMode, "set_mode")
    assert spin(rclpy_node, lambda: len(hand.states) > 5, timeout=30), proc.output()
    assert call(rclpy_node, spin, client, SetControllerMode.Request(mode=SetControllerMode.Request.MODE_HOLD)).success
    count = len(hand.commands())
    assert spin(rclpy_node, lambda: len(hand.commands()) > count + 10, timeout=10)
    values = defaults()
    values.update(gain_profile="custom", kp=KP, ki=[0.0] * 6, kd=KD, controller="conventional")
    controller = make_controller("conventional", config_from(values))
    controller.step(0.0, SPHERE_GRASP, np.zeros(16))
    assert controller.set_mode(Mode.HOLD)[0]
    expected, _ = controller.step(DT, SPHERE_GRASP, np.zeros(16))
    np.testing.assert_allclose(hand.commands()[-1].effort, expected, atol=1e-9)
    assert hand.states[-1].controller == "conventional"
    assert hand.states[-1].mode == Mode.HOLD
    # SIGINT: the node's last word is a zero command (joint states keep coming, so not the watchdog).
    assert np.any(expected)
    assert proc.stop() == 0
    spin(rclpy_node, lambda: False, timeout=1.0)
    assert not np.any(hand.efforts[-1].effort), proc.log_path.read_text()


def test_a_stopped_simulated_clock_gives_zero_effort_and_a_warning(ros_process, rclpy_node, spin):
    """use_sim_time with a stalled or killed simulator: the node clock freezes, the wall-clock guard acts.

    Also: `-p startup_mode:=OFF` reaches the node as YAML's bool false and is taken as OFF, and limits
    past what the V4 takes are refused live.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    from blindgrasp_msgs.srv import SetControllerMode

    params = {**NODE_PARAMS, "use_sim_time": True, "clock_wall_timeout": 0.5, "startup_mode": "OFF"}
    proc = ros_process("blindgrasp_controller", "controller", params=params)
    hand = HandStandIn(rclpy_node)
    hand.run_clock(with_the_hand=True)  # a stalled simulator stops both
    diagnostics: list = []
    rclpy_node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 10)
    hold = rclpy_node.create_client(SetControllerMode, "set_mode")
    assert spin(rclpy_node, lambda: len(hand.commands()) > 20, timeout=30), proc.output()
    assert call(rclpy_node, spin, hold, SetControllerMode.Request(mode=SetControllerMode.Request.MODE_HOLD)).success
    count = len(hand.commands())
    assert spin(rclpy_node, lambda: len(hand.commands()) > count + 20, timeout=10)
    assert np.any(hand.commands()[-1].effort), "HOLD commands a squeeze"
    hand.enabled = False  # the simulator stalls: no joint states, no /clock
    stalled_at = len(hand.efforts)

    def zero_after_stall() -> bool:
        return len(hand.efforts) > stalled_at and not np.any(hand.efforts[-1].effort)

    assert spin(rclpy_node, zero_after_stall, timeout=10), proc.output()

    assert spin(rclpy_node, warning(diagnostics, "simulated clock stands still"), timeout=10), proc.output()
    assert "simulated clock stands" in proc.output()
    assert proc.alive()

    client = rclpy_node.create_client(SetParameters, "controller/set_parameters")
    for name, value in (("torque_limit", 1e9), ("joint_state_timeout", 1e9), ("clock_wall_timeout", 1e9)):
        request = SetParameters.Request(
            parameters=[
                Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))
            ]
        )
        result = call(rclpy_node, spin, client, request).results[0]
        assert not result.successful, name
        assert name in result.reason


def test_the_pose_stream_stops_mid_track_and_the_controller_falls_back_without_a_jump(ros_process, rclpy_node, spin):
    """object_pose over a real topic; a refused sample changes nothing; the stream stops: no jump, a WARN."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from visualization_msgs.msg import MarkerArray

    from blindgrasp_controller.hand_model import HandModel
    from blindgrasp_controller.law import compute_frame
    from blindgrasp_msgs.srv import SetControllerMode, SetReference

    params = {**NODE_PARAMS, "task_frame": "object_pose", "object_pose_timeout": 0.1, "pose_correction_time": 0.0}
    proc = ros_process("blindgrasp_controller", "controller", params=params)
    hand = HandStandIn(rclpy_node)
    diagnostics: list = []
    rclpy_node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 10)
    markers: list = []
    rclpy_node.create_subscription(MarkerArray, "controller_markers", markers.append, 10)
    pose_pub = rclpy_node.create_publisher(PoseStamped, "object_pose", 10)
    frame = compute_frame(HandModel().fingertip_positions(SPHERE_GRASP)[[0, 1, 3]])
    centroid = frame.centroid
    stream = {"on": True, "turn": 0.0, "frame": "palm_link"}

    def publish_pose() -> None:
        if not stream["on"] or hand.tick == 0:
            return
        msg = PoseStamped()
        seconds = hand.stamp_seconds(hand.tick)  # measured now, on the hand's clock
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(seconds), round((seconds - int(seconds)) * 1e9)
        msg.header.frame_id = stream["frame"]
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, centroid)
        # The object turned about the virtual frame's own z axis (γ), the tips did not.
        c, s_ = np.cos(stream["turn"]), np.sin(stream["turn"])
        turn = frame.rotation @ np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]]) @ frame.rotation.T
        w = np.sqrt(1.0 + np.trace(turn)) / 2.0
        o = msg.pose.orientation
        o.x, o.y, o.z = (
            (turn[2, 1] - turn[1, 2]) / (4 * w),
            (turn[0, 2] - turn[2, 0]) / (4 * w),
            (turn[1, 0] - turn[0, 1]) / (4 * w),
        )
        o.w = float(w)
        pose_pub.publish(msg)

    rclpy_node.create_timer(1.0 / 30.0, publish_pose)

    def stamp(state) -> float:
        return state.header.stamp.sec + 1e-9 * state.header.stamp.nanosec

    mode = rclpy_node.create_client(SetControllerMode, "set_mode")
    ref = rclpy_node.create_client(SetReference, "set_reference")
    assert spin(rclpy_node, lambda: len(hand.states) > 20, timeout=30), proc.output()
    assert call(rclpy_node, spin, mode, SetControllerMode.Request(mode=SetControllerMode.Request.MODE_HOLD)).success
    held_at = hand.stamp_seconds(hand.tick)

    def anchored() -> bool:  # HOLD re-ties the object frame to the hand with the next samples
        last = hand.states[-1]
        return last.mode == 1 and last.task_frame == "object_pose" and stamp(last) > held_at + 0.1

    assert spin(rclpy_node, anchored, timeout=10), proc.output()
    stream["turn"] = 0.05
    assert spin(rclpy_node, lambda: abs(hand.states[-1].error[5] - 0.05) < 0.01, timeout=10), proc.output()
    request = SetReference.Request(frame=SetReference.Request.FRAME_INITIAL, duration=0.5)
    request.rotation = [0.0, 0.0, 0.05]  # follow the object's turn: the error returns to 0
    assert call(rclpy_node, spin, ref, request).accepted
    assert call(rclpy_node, spin, mode, SetControllerMode.Request(mode=SetControllerMode.Request.MODE_TRACK)).success
    assert spin(rclpy_node, lambda: abs(hand.states[-1].error[5]) < 0.005, timeout=10), proc.output()

    def drawn() -> set[str]:
        return {m.ns for m in markers[-1].markers} if markers else set()

    # RViz: the measured pose where it was measured, beside the frame, reference, band, forces.
    assert spin(rclpy_node, lambda: "object_pose" in drawn(), timeout=10), proc.output()
    assert {"virtual_frame", "reference", "tolerance", "tip_forces", "status"} <= drawn()
    origin = next(m for m in markers[-1].markers if m.ns == "object_pose").points[0]
    np.testing.assert_allclose([origin.x, origin.y, origin.z], centroid, atol=1e-6)

    stream["frame"] = "camera_link"  # refused: not the palm frame; nothing changes
    since = hand.stamp_seconds(hand.tick)

    # Past the 0.1 s pose timeout on the hand's clock: the refused samples did not count as fresh.
    assert spin(rclpy_node, lambda: stamp(hand.states[-1]) > since + 0.2, timeout=10)
    assert hand.states[-1].task_frame == "fingertips"

    def refusals() -> int:
        values = [
            {kv.key: kv.value for kv in s.values} for a in diagnostics for s in a.status if "control loop" in s.name
        ]
        return max((int(v.get("object_pose_refused", "0")) for v in values), default=0)

    assert spin(rclpy_node, lambda: refusals() > 0, timeout=10), proc.output()
    stream["frame"] = "palm_link"
    assert spin(rclpy_node, lambda: hand.states[-1].task_frame == "object_pose", timeout=10), proc.output()

    start = len(hand.states)
    stream["on"] = False  # the camera stops mid-TRACK
    assert spin(rclpy_node, lambda: hand.states[-1].task_frame == "fingertips", timeout=10), proc.output()
    assert spin(rclpy_node, lambda: len(hand.states) > start + 60, timeout=10)
    assert spin(rclpy_node, lambda: "object_pose" not in drawn(), timeout=10), "a stale pose is not drawn"
    states = hand.states[start:]
    errors = np.array([s.error for s in states])
    assert np.max(np.abs(np.diff(errors, axis=0))) < 1e-3, "the fallback must not jump"
    assert np.max(np.abs(errors[:, 5])) < 0.005  # still the object's last known turn, not the fingertips' 0.05

    assert spin(rclpy_node, warning(diagnostics, "object_pose unavailable"), timeout=10), proc.output()
    assert "task frame: object_pose unavailable" in proc.output()


def test_posture_gravity_and_grasp_modes_over_the_service(ros_process, rclpy_node, spin, tmp_path):
    from blindgrasp_msgs.msg import ControllerState
    from blindgrasp_msgs.srv import SetControllerMode

    # A user's own posture table (posture_file), one posture only.
    flat = [0.2, 0.1, 0.1, 0.1, 0.0, 0.1, 0.1, 0.1, 0.0, 1.2, 1.2, 1.0, 0.9, 0.2, 0.1, 0.1]
    table = tmp_path / "my_postures.yaml"
    table.write_text(f"postures:\n  flat: {flat}\n")
    params = {**NODE_PARAMS, "posture_file": str(table), "posture_speed": 50.0, "mode_torque_rate": 20.0}
    params["grasp_open_posture"] = "flat"  # GRASP needs a posture of this table to open to
    proc = ros_process("blindgrasp_controller", "controller", params=params)
    hand = HandStandIn(rclpy_node)
    client = rclpy_node.create_client(SetControllerMode, "set_mode")
    assert spin(rclpy_node, lambda: len(hand.states) > 5, timeout=30), proc.output()

    def request(mode: int, posture: str = "") -> SetControllerMode.Response:
        return call(rclpy_node, spin, client, SetControllerMode.Request(mode=mode, posture=posture), proc)

    refused = request(SetControllerMode.Request.MODE_POSTURE, "open")  # not in this table
    assert not refused.success
    assert "unknown posture 'open'" in refused.message
    assert "flat" in refused.message
    assert refused.mode == Mode.OFF

    values = defaults()
    values.update(gain_profile="custom", kp=KP, ki=[0.0] * 6, kd=KD, posture_file=str(table), grasp_open_posture="flat")
    config = config_from(values)
    model = make_controller("proposed", config).model
    gravity = model.gravity_torques(SPHERE_GRASP, config.gravity)

    reply = request(SetControllerMode.Request.MODE_POSTURE, "flat")
    assert reply.success, reply.message
    assert reply.mode == ControllerState.MODE_POSTURE
    # The stand-in hand does not move: after the ramp the command is K_p (posture - q) + τ_g, clipped.
    expected = np.clip(gravity + 0.5 * (np.array(flat) - SPHERE_GRASP), -0.65, 0.65)
    done = lambda: bool(hand.commands()) and np.allclose(hand.commands()[-1].effort, expected, atol=1e-9)  # noqa: E731
    assert spin(rclpy_node, done, timeout=10), (hand.commands()[-1].effort, expected)
    state = hand.states[-1]
    assert state.mode == ControllerState.MODE_POSTURE
    assert state.posture == "flat"

    reply = request(SetControllerMode.Request.MODE_GRAVITY)
    assert reply.success, reply.message
    assert reply.mode == ControllerState.MODE_GRAVITY
    floating = lambda: bool(hand.commands()) and np.allclose(hand.commands()[-1].effort, gravity, atol=1e-9)  # noqa: E731
    assert spin(rclpy_node, floating, timeout=10), (hand.commands()[-1].effort, gravity)
    assert any(s.torque_rate_limited for s in hand.states)  # the change was shaped by the rate limit
    assert hand.states[-1].mode == ControllerState.MODE_GRAVITY
    assert hand.states[-1].posture == ""

    # GRASP on the still stand-in hand: the tips "stop on an object", the node goes to HOLD by itself.
    reply = request(SetControllerMode.Request.MODE_GRASP)
    assert reply.success, reply.message
    assert reply.mode == ControllerState.MODE_GRASP
    held = lambda: bool(hand.states) and hand.states[-1].mode == ControllerState.MODE_HOLD  # noqa: E731
    assert spin(rclpy_node, held, timeout=15), proc.output()
    events = [s.event for s in hand.states if s.event]
    assert len(events) == 1
    assert "contact after" in events[0]
    assert events[0].endswith("HOLD")


def test_the_state_message_carries_the_attitude_base():
    from sensor_msgs.msg import JointState

    from allegro_description.transforms import quaternion_matrix
    from blindgrasp_controller.node import state_message

    msg = JointState(name=list(JOINT_NAMES), position=list(SPHERE_GRASP), velocity=[0.0] * 16, effort=[0.0] * 16)
    for attitude in ("palm", "grasp"):
        values = defaults()
        values["attitude_frame"] = attitude
        controller = make_controller("proposed", config_from(values))
        controller.step(0.0, SPHERE_GRASP, np.zeros(16))
        assert controller.set_mode(Mode.HOLD)[0]
        _, info = controller.step(0.003, SPHERE_GRASP, np.zeros(16))
        q = state_message(controller, 2, msg, info, period=0.003, compute=1e-4).attitude_base
        np.testing.assert_allclose(quaternion_matrix([q.x, q.y, q.z, q.w]), info.attitude_base, atol=1e-12)
        assert (attitude == "palm") == bool(np.allclose(info.attitude_base, np.eye(3)))
