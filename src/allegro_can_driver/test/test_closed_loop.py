"""Closed loop over ROS topics: the driver (emulated hand in-process) and the controller in two processes."""

from __future__ import annotations

import numpy as np
import pytest

from allegro_can_driver.protocol.conversions import PWM_CLAMPS
from allegro_can_driver.testing import emulated_driver_parameters
from allegro_description import JOINT_NAMES

# No skip for an unbuilt controller: ros_process fails with "build the workspace" (as the root conftest does).
pytestmark = pytest.mark.integration


def _applied(effort: np.ndarray) -> np.ndarray:
    """What the driver sends for a command with its default parameters (0.65 N·m, 1200 PWM/N·m, clamps)."""
    pwm = np.clip(np.rint(np.clip(effort, -0.65, 0.65) * 1200.0), -PWM_CLAMPS, PWM_CLAMPS)
    return pwm / 1200.0


def test_controller_closes_the_loop_through_the_driver(ros_process, rclpy_node, spin):
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    driver = ros_process("allegro_can_driver", "driver", params=emulated_driver_parameters("loop", autostart=True))
    controller = ros_process("blindgrasp_controller", "controller", params={"startup_mode": "HOLD"})
    states, commands, diagnostics = [], [], []
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    rclpy_node.create_subscription(JointState, "joint_states", states.append, qos)
    rclpy_node.create_subscription(JointState, "effort_commands", commands.append, qos)

    def on_diag(msg):
        diagnostics.extend(
            {kv.key: kv.value for kv in s.values} for s in msg.status if s.name.startswith("allegro_can_driver")
        )

    rclpy_node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, qos)

    def logs():
        return f"driver:\n{driver.output()}\ncontroller:\n{controller.output()}"

    # Both subscriptions of this probe must be matched (discovery takes a moment per pair of processes).
    assert spin(rclpy_node, lambda: len(states) >= 100 and len(commands) >= 100, timeout=60), logs()
    states.clear()
    commands.clear()
    assert spin(rclpy_node, lambda: len(states) >= 600 and len(commands) >= 600, timeout=60), logs()

    # The controller is clocked by the driver: its commands carry the stamps of the driver's joint states.
    state_stamps = {(m.header.stamp.sec, m.header.stamp.nanosec): i for i, m in enumerate(states)}
    matched = [state_stamps.get((c.header.stamp.sec, c.header.stamp.nanosec)) for c in commands[-300:]]
    assert sum(m is not None for m in matched) > 200, logs()
    assert all(sorted(c.name) == sorted(JOINT_NAMES) for c in commands[-300:])

    # The driver applies them. Every echoed effort is zero (watchdog) or the clamped form of a command
    # the controller published; most are that of a command computed from one of the few joint states
    # just before (how far back depends on how late the controller is on this shared machine).
    by_state: dict[int, np.ndarray] = {}
    for command in commands:
        index = state_stamps.get((command.header.stamp.sec, command.header.stamp.nanosec))
        if index is not None:
            by_state[index] = np.asarray(command.effort)
    published = {tuple(_applied(np.asarray(c.effort))) for c in commands} | {(0.0,) * 16}
    window = range(len(states) - 300, len(states))
    known = sum(tuple(states[i].effort) in published for i in window)
    assert known >= 0.95 * len(window), (known, len(window))
    recent = 0
    for i in window:
        candidates = [by_state[j] for j in range(i - 20, i) if j in by_state]
        recent += any(np.allclose(states[i].effort, _applied(c), atol=1e-9) for c in candidates)
    assert recent > 0.6 * len(window), (recent, len(window))  # 299-300 of 300 measured at load 7 on 2 cores
    assert any(np.any(np.asarray(s.effort) != 0.0) for s in states[-300:])  # HOLD really commands torque

    diagnostics.clear()
    assert spin(rclpy_node, lambda: bool(diagnostics), timeout=5)
    assert int(diagnostics[-1]["commands_accepted"]) > 200
    assert diagnostics[-1]["commands_rejected"] == "0"
    assert driver.alive()
    assert controller.alive()
