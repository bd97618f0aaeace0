"""The README's lab-PC sequence with the simulated hand, at a person's pace, on the launch file's nodes.

The simulator and the controller are started as separate processes with exactly the names and
parameters bringup_launch.py gives them (graph.resolve: the launch file is built from the same
table), then commanded over real services with the pauses of someone typing `ros2 service call`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from blindgrasp_bringup.graph import LAUNCHES, overrides_file, resolve, ros_arguments

pytestmark = pytest.mark.integration
SRC = Path(__file__).resolve().parents[2]
TOLERANCE = [0.008, 0.008, 0.008, 0.06, 0.06, 0.06]


def start_launch(file: str, given: dict[str, str], ros_process: Any, tmp_path: Path) -> list[Any]:
    """Start a launch file's nodes as processes, as `ros2 launch` would (names, parameter files)."""
    procs = []
    for node in resolve(LAUNCHES[file], given):
        overrides = tmp_path / f"{node.spec.name}_launch_params.yaml"
        overrides.write_text(yaml.safe_dump(overrides_file(node)))
        config = SRC / node.spec.package / "config" / node.spec.config
        args = ros_arguments(node, str(config), str(overrides))
        procs.append(ros_process(node.spec.package, node.spec.executable, *args))
    return procs


def test_a_person_types_the_readme_sequence_and_the_sphere_is_held_and_turned(ros_process, rclpy_node, spin, tmp_path):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from blindgrasp_msgs.msg import ControllerState, ObjectState
    from blindgrasp_msgs.srv import SetControllerMode, SetReference

    procs = start_launch("bringup_launch.py", {"use_sim": "true"}, ros_process, tmp_path)
    logs = lambda: "\n".join(p.output()[-3000:] for p in procs)  # noqa: E731
    try:
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        states: list[ControllerState] = []
        objects: list[ObjectState] = []
        rclpy_node.create_subscription(ControllerState, "controller_state", states.append, qos)
        rclpy_node.create_subscription(ObjectState, "object_state", objects.append, qos)
        set_mode = rclpy_node.create_client(SetControllerMode, "set_mode")
        set_reference = rclpy_node.create_client(SetReference, "set_reference")

        def call(client: Any, request: Any) -> Any:
            assert spin(rclpy_node, client.service_is_ready, timeout=60), logs()
            future = client.call_async(request)
            assert spin(rclpy_node, future.done, timeout=20), logs()
            return future.result()

        assert spin(rclpy_node, lambda: len(objects) > 50 and len(states) > 50, timeout=90), logs()
        # A person reads the start-up log, then types: 5 s before the first call.
        spin(rclpy_node, lambda: False, timeout=5.0)
        assert all(p.alive() for p in procs), logs()
        waited = objects[-1]
        assert waited.held, "the object must stay in the grasp until the controller takes it"
        assert not waited.dropped
        assert waited.header.stamp.sec + 1e-9 * waited.header.stamp.nanosec > 1.0, "simulated time runs while waiting"

        hold = call(set_mode, SetControllerMode.Request(mode=SetControllerMode.Request.MODE_HOLD))
        assert hold.success, hold.message
        spin(rclpy_node, lambda: False, timeout=2.0)
        request = SetReference.Request(frame=SetReference.Request.FRAME_INITIAL, duration=4.0)
        request.translation = [0.0, 0.0, 0.0]
        request.rotation = [0.0, 0.0, 0.6]
        request.tolerance = TOLERANCE
        reference = call(set_reference, request)
        assert reference.accepted, reference.message
        spin(rclpy_node, lambda: False, timeout=1.5)
        track = call(set_mode, SetControllerMode.Request(mode=SetControllerMode.Request.MODE_TRACK))
        assert track.success, track.message
        t_track = states[-1].header.stamp.sec + 1e-9 * states[-1].header.stamp.nanosec

        def stamp(msg: Any) -> float:
            return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec

        # Simulated time: the paced simulator may run slower than the wall clock on a loaded machine.
        end = t_track + 15.0
        assert spin(rclpy_node, lambda: bool(states) and stamp(states[-1]) >= end, timeout=240), logs()
        assert not any(o.dropped for o in objects), logs()
        assert objects[-1].held is False  # handed over to the squeeze
        last_second = [s for s in states if stamp(s) >= end - 1.0 and s.mode == ControllerState.MODE_TRACK]
        assert last_second, "no TRACK states in the last second"
        errors = np.array([s.error for s in last_second])
        assert np.all(np.abs(errors) <= np.array(TOLERANCE)), (
            f"virtual frame outside the tolerance in the last second: max |e| {np.abs(errors).max(axis=0)}"
        )
        assert np.isclose(last_second[-1].reference_goal[5] - last_second[-1].x_initial[5], 0.6)
    finally:
        for proc in reversed(procs):
            proc.stop()  # the fixture stops them too; here first, so that the logs are complete


def test_a_person_takes_the_grasp_from_the_open_hand_and_turns_the_cube(ros_process, rclpy_node, spin, tmp_path):
    """sim_start:=open: GRAVITY (the fingers float at the pre-grasp), GRASP, HOLD by itself, the fixture lets go."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from blindgrasp_msgs.msg import ControllerState, ObjectState
    from blindgrasp_msgs.srv import SetControllerMode, SetReference

    given = {"use_sim": "true", "sim_start": "open", "scenario": "cube"}
    procs = start_launch("bringup_launch.py", given, ros_process, tmp_path)
    logs = lambda: "\n".join(p.output()[-3000:] for p in procs)  # noqa: E731
    try:
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        states: list[ControllerState] = []
        objects: list[ObjectState] = []
        rclpy_node.create_subscription(ControllerState, "controller_state", states.append, qos)
        rclpy_node.create_subscription(ObjectState, "object_state", objects.append, qos)
        set_mode = rclpy_node.create_client(SetControllerMode, "set_mode")
        set_reference = rclpy_node.create_client(SetReference, "set_reference")

        def call(client: Any, request: Any) -> Any:
            assert spin(rclpy_node, client.service_is_ready, timeout=60), logs()
            future = client.call_async(request)
            assert spin(rclpy_node, future.done, timeout=20), logs()
            return future.result()

        def stamp(msg: Any) -> float:
            return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec

        assert spin(rclpy_node, lambda: len(objects) > 10 and len(states) > 10, timeout=90), logs()
        spin(rclpy_node, lambda: False, timeout=3.0)
        gravity = call(set_mode, SetControllerMode.Request(mode=SetControllerMode.Request.MODE_GRAVITY))
        assert gravity.success, gravity.message
        spin(rclpy_node, lambda: False, timeout=2.0)
        assert objects[-1].held, "the fixture holds the object until the grasp is taken"
        grasp = call(set_mode, SetControllerMode.Request(mode=SetControllerMode.Request.MODE_GRASP))
        assert grasp.success, grasp.message
        took = lambda: bool(states) and states[-1].mode == ControllerState.MODE_HOLD  # noqa: E731
        assert spin(rclpy_node, took, timeout=120), logs()
        events = [s.event for s in states if s.event]
        assert any("HOLD" in e for e in events), events
        t_hold = stamp(states[-1])
        # The fixture lets go hold_time (0.5 s) after HOLD: the squeeze carries the cube.
        assert spin(rclpy_node, lambda: bool(objects) and not objects[-1].held, timeout=60), logs()
        spin(rclpy_node, lambda: bool(states) and stamp(states[-1]) >= t_hold + 1.5, timeout=60)
        assert not any(o.dropped for o in objects), logs()

        request = SetReference.Request(frame=SetReference.Request.FRAME_INITIAL, duration=3.0)
        request.translation = [0.0, 0.0, 0.0]
        request.rotation = [0.0, 0.0, 0.3]
        request.tolerance = TOLERANCE
        reference = call(set_reference, request)
        assert reference.accepted, reference.message
        track = call(set_mode, SetControllerMode.Request(mode=SetControllerMode.Request.MODE_TRACK))
        assert track.success, track.message
        end = stamp(states[-1]) + 10.0
        assert spin(rclpy_node, lambda: bool(states) and stamp(states[-1]) >= end, timeout=240), logs()
        assert not any(o.dropped for o in objects), logs()
        last = [s for s in states if stamp(s) >= end - 1.0 and s.mode == ControllerState.MODE_TRACK]
        assert last, "no TRACK states in the last second"
        errors = np.array([s.error for s in last])
        assert np.all(np.abs(errors) <= np.array(TOLERANCE)), f"max |e| in the last second {np.abs(errors).max(axis=0)}"
    finally:
        for proc in reversed(procs):
            proc.stop()
