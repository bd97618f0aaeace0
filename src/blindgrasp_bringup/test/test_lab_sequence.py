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


class Person:
    """What a person at the lab PC sees and types: controller_state, object_state, set_mode, set_reference."""

    def __init__(self, procs: list[Any], rclpy_node: Any, spin: Any) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from blindgrasp_msgs.msg import ControllerState, ObjectState
        from blindgrasp_msgs.srv import SetControllerMode, SetReference

        self.procs, self.node, self.spin = procs, rclpy_node, spin
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.states: list[ControllerState] = []
        self.objects: list[ObjectState] = []
        rclpy_node.create_subscription(ControllerState, "controller_state", self.states.append, qos)
        rclpy_node.create_subscription(ObjectState, "object_state", self.objects.append, qos)
        self._set_mode = rclpy_node.create_client(SetControllerMode, "set_mode")
        self._set_reference = rclpy_node.create_client(SetReference, "set_reference")

    def logs(self) -> str:
        return "\n".join(p.output()[-3000:] for p in self.procs)

    def wait(self, until: Any, timeout: float) -> bool:
        return self.spin(self.node, until, timeout=timeout)

    def pause(self, seconds: float) -> None:
        self.spin(self.node, lambda: False, timeout=seconds)

    def _call(self, client: Any, request: Any) -> Any:
        assert self.wait(client.service_is_ready, 60), self.logs()
        future = client.call_async(request)
        assert self.wait(future.done, 20), self.logs()
        return future.result()

    def set_mode(self, mode: int) -> Any:
        from blindgrasp_msgs.srv import SetControllerMode

        return self._call(self._set_mode, SetControllerMode.Request(mode=mode))

    def set_reference(self, rotation: list[float], duration: float) -> Any:
        from blindgrasp_msgs.srv import SetReference

        request = SetReference.Request(frame=SetReference.Request.FRAME_INITIAL, duration=duration)
        request.translation = [0.0, 0.0, 0.0]
        request.rotation = rotation
        request.tolerance = TOLERANCE
        return self._call(self._set_reference, request)


def stamp(msg: Any) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def test_a_person_types_the_readme_sequence_and_the_sphere_is_held_and_turned(ros_process, rclpy_node, spin, tmp_path):
    from blindgrasp_msgs.msg import ControllerState
    from blindgrasp_msgs.srv import SetControllerMode

    procs = start_launch("bringup_launch.py", {"use_sim": "true"}, ros_process, tmp_path)
    person = Person(procs, rclpy_node, spin)
    states, objects, logs = person.states, person.objects, person.logs
    try:
        assert person.wait(lambda: len(objects) > 50 and len(states) > 50, 90), logs()
        # A person reads the start-up log, then types: 5 s before the first call.
        person.pause(5.0)
        assert all(p.alive() for p in procs), logs()
        waited = objects[-1]
        assert waited.held, "the object must stay in the grasp until the controller takes it"
        assert not waited.dropped
        assert stamp(waited) > 1.0, "simulated time runs while waiting"

        hold = person.set_mode(SetControllerMode.Request.MODE_HOLD)
        assert hold.success, hold.message
        person.pause(2.0)
        reference = person.set_reference([0.0, 0.0, 0.6], 4.0)
        assert reference.accepted, reference.message
        person.pause(1.5)
        track = person.set_mode(SetControllerMode.Request.MODE_TRACK)
        assert track.success, track.message
        # Simulated time: the paced simulator may run slower than the wall clock on a loaded machine.
        end = stamp(states[-1]) + 15.0
        assert person.wait(lambda: bool(states) and stamp(states[-1]) >= end, 240), logs()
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
    from blindgrasp_msgs.msg import ControllerState
    from blindgrasp_msgs.srv import SetControllerMode

    given = {"use_sim": "true", "sim_start": "open", "scenario": "cube"}
    procs = start_launch("bringup_launch.py", given, ros_process, tmp_path)
    person = Person(procs, rclpy_node, spin)
    states, objects, logs = person.states, person.objects, person.logs
    try:
        assert person.wait(lambda: len(objects) > 10 and len(states) > 10, 90), logs()
        person.pause(3.0)
        gravity = person.set_mode(SetControllerMode.Request.MODE_GRAVITY)
        assert gravity.success, gravity.message
        person.pause(2.0)
        assert objects[-1].held, "the fixture holds the object until the grasp is taken"
        grasp = person.set_mode(SetControllerMode.Request.MODE_GRASP)
        assert grasp.success, grasp.message
        assert person.wait(lambda: bool(states) and states[-1].mode == ControllerState.MODE_HOLD, 120), logs()
        events = [s.event for s in states if s.event]
        assert any("HOLD" in e for e in events), events
        t_hold = stamp(states[-1])
        # The fixture lets go hold_time (0.5 s) after HOLD: the squeeze carries the cube.
        assert person.wait(lambda: bool(objects) and not objects[-1].held, 60), logs()
        person.wait(lambda: bool(states) and stamp(states[-1]) >= t_hold + 1.5, 60)
        assert not any(o.dropped for o in objects), logs()

        reference = person.set_reference([0.0, 0.0, 0.3], 3.0)
        assert reference.accepted, reference.message
        track = person.set_mode(SetControllerMode.Request.MODE_TRACK)
        assert track.success, track.message
        end = stamp(states[-1]) + 10.0
        assert person.wait(lambda: bool(states) and stamp(states[-1]) >= end, 240), logs()
        assert not any(o.dropped for o in objects), logs()
        last = [s for s in states if stamp(s) >= end - 1.0 and s.mode == ControllerState.MODE_TRACK]
        assert last, "no TRACK states in the last second"
        errors = np.array([s.error for s in last])
        assert np.all(np.abs(errors) <= np.array(TOLERANCE)), f"max |e| in the last second {np.abs(errors).max(axis=0)}"
    finally:
        for proc in reversed(procs):
            proc.stop()
