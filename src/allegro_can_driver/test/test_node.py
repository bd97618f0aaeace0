"""The driver node in its own process (virtual bus, emulator in-process), talked to over real topics."""

from __future__ import annotations

import itertools
import math
import time

import numpy as np
import pytest

from allegro_can_driver.bus import MULTICAST_EXAMPLE
from allegro_can_driver.protocol.conversions import PWM_CLAMPS
from allegro_can_driver.testing import emulated_driver_parameters
from allegro_description import JOINT_NAMES

pytestmark = pytest.mark.integration
NODE = "allegro_can_driver"


# (parameter, value) pairs that would switch a torque limit or a watchdog off.
SWITCHED_OFF = [
    ("max_torque", 1e9),
    ("max_torque", 0.71),
    ("torque_scale", 1e9),
    ("torque_scale", math.inf),
    ("command_timeout", 1e9),
    ("command_timeout", 0.51),
    ("position_timeout", 1e9),
    ("reconnect_period", 1e9),
    ("startup_timeout", 1e9),
    ("second_sender_listen", 1e9),
]


def driver_params(**extra):
    return emulated_driver_parameters("node", **extra)


class Probe:
    """Subscribes joint_states and /diagnostics, publishes effort_commands like the controller does."""

    def __init__(self, node):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        self.node = node
        self.states = []
        self.diagnostics = []
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(JointState, "joint_states", self.states.append, qos)
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, qos)
        self.pub = node.create_publisher(JointState, "effort_commands", qos)
        self.JointState = JointState

    def _on_diag(self, msg):
        for status in msg.status:
            if status.name.startswith("allegro_can_driver"):
                self.diagnostics.append({kv.key: kv.value for kv in status.values} | {"_message": status.message})

    def command(self, efforts, names=JOINT_NAMES):
        msg = self.JointState(name=list(names), effort=[float(e) for e in efforts])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(msg)


class Lifecycle:
    """The driver's change_state / get_state services from the test node, failing with the driver's output."""

    def __init__(self, node, spin, proc) -> None:
        from lifecycle_msgs.srv import ChangeState, GetState

        self.node, self.spin, self.proc = node, spin, proc
        self._change = node.create_client(ChangeState, f"/{NODE}/change_state")
        self._get = node.create_client(GetState, f"/{NODE}/get_state")
        ready = spin(node, lambda: self._change.service_is_ready() and self._get.service_is_ready(), timeout=30)
        assert ready, proc.output()

    def transition(self, tid: int) -> bool:
        """Request transition tid; whether the driver took it."""
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        future = self._change.call_async(ChangeState.Request(transition=Transition(id=tid)))
        assert self.spin(self.node, future.done, timeout=10), self.proc.output()
        return future.result().success

    def state(self) -> str:
        """The driver's lifecycle state label."""
        from lifecycle_msgs.srv import GetState

        future = self._get.call_async(GetState.Request())
        assert self.spin(self.node, future.done, timeout=10), self.proc.output()
        return future.result().current_state.label


def spin_commanding(probe, spin, predicate, timeout, efforts=None, *, names=JOINT_NAMES):
    """Spin, publishing a command at every received joint state (as the controller does)."""
    seen = [len(probe.states)]

    def step():
        if efforts is not None and len(probe.states) > seen[0]:
            seen[0] = len(probe.states)
            probe.command(efforts, names)
        return predicate()

    return spin(probe.node, step, timeout)


def test_joint_states_effort_echo_rejects_and_watchdog(ros_process, rclpy_node, spin):
    proc = ros_process("allegro_can_driver", "driver", params=driver_params(autostart=True, command_timeout=0.05))
    probe = Probe(rclpy_node)
    assert spin(rclpy_node, lambda: len(probe.states) >= 50, timeout=30), proc.output()

    msg = probe.states[-1]
    assert list(msg.name) == list(JOINT_NAMES)
    assert len(msg.position) == len(msg.velocity) == len(msg.effort) == 16
    assert not any(msg.effort)  # no command yet: zero torque is sent and echoed
    stamps = [s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec for s in probe.states[-40:]]
    assert all(b > a for a, b in itertools.pairwise(stamps))
    assert abs(stamps[-1] - time.time()) < 5.0

    # A command in reversed name order, one joint far over every limit: echoed in driver order, clamped.
    efforts = np.linspace(-0.2, 0.2, 16)
    efforts[13] = 50.0
    expected = np.rint(np.clip(efforts, -0.65, 0.65) * 1200)
    expected = np.clip(expected, -PWM_CLAMPS, PWM_CLAMPS) / 1200
    order = list(reversed(range(16)))
    names = [JOINT_NAMES[i] for i in order]

    def echoed():
        return bool(probe.states) and np.allclose(probe.states[-1].effort, expected)

    assert spin_commanding(probe, spin, echoed, 15, efforts[order], names=names), proc.output()
    assert probe.states[-1].effort[13] == pytest.approx(405 / 1200)

    # Bad commands are rejected and counted (spaced out: the subscription keeps only the newest sample).
    bad = [
        (list(JOINT_NAMES[:15]), [0.3] * 15),
        ([*JOINT_NAMES[:15], "joint_16.0"], [0.3] * 16),
        (list(JOINT_NAMES), [float("nan")] + [0.3] * 15),
    ]
    for bad_names, bad_efforts in bad:
        probe.command(bad_efforts, bad_names)
        spin(rclpy_node, lambda: False, timeout=0.1)
    probe.diagnostics.clear()

    def rejected_all():
        return bool(probe.diagnostics) and int(probe.diagnostics[-1]["commands_rejected"]) == 3

    assert spin_commanding(probe, spin, rejected_all, 10, efforts[order], names=names), proc.output()
    assert not any(np.allclose(s.effort[:12], 0.3) for s in probe.states)
    assert spin_commanding(probe, spin, echoed, 5, efforts[order], names=names), proc.output()
    assert echoed()

    def temperatures_in():
        return bool(probe.diagnostics) and probe.diagnostics[-1]["joint_temperatures_c"].startswith("32,")

    assert spin_commanding(probe, spin, temperatures_in, 10, efforts[order], names=names), probe.diagnostics[-1]
    diag = probe.diagnostics[-1]
    assert diag["session_state"] == "streaming"
    assert diag["serial"] == "EMU00001"
    assert float(diag["position_set_rate_hz"]) > 0
    assert "last_command_reject" in diag

    # Commands stop: after command_timeout the driver sends and echoes zero.
    assert spin(rclpy_node, lambda: bool(probe.states) and not any(probe.states[-1].effort), timeout=5), proc.output()
    assert proc.alive()
    assert proc.stop() == 0


def test_lifecycle_transitions_gate_streaming_and_commands(ros_process, rclpy_node, spin):
    from lifecycle_msgs.msg import Transition

    proc = ros_process("allegro_can_driver", "driver", params=driver_params())
    probe = Probe(rclpy_node)
    lifecycle = Lifecycle(rclpy_node, spin, proc)
    transition, state = lifecycle.transition, lifecycle.state

    assert state() == "unconfigured"
    assert transition(Transition.TRANSITION_CONFIGURE)
    assert state() == "inactive"
    spin(rclpy_node, lambda: False, timeout=0.5)
    assert probe.states == []  # configured, not streaming
    probe.command([0.1] * 16)
    assert spin(rclpy_node, lambda: bool(probe.diagnostics), timeout=5)
    assert probe.diagnostics[-1]["commands_accepted"] == "0"  # ignored while inactive

    assert transition(Transition.TRANSITION_ACTIVATE)
    assert spin_commanding(
        probe, spin, lambda: bool(probe.states) and np.allclose(probe.states[-1].effort, 0.1), 10, [0.1] * 16
    ), proc.output()

    assert transition(Transition.TRANSITION_DEACTIVATE)
    spin(rclpy_node, lambda: False, timeout=0.3)
    count = len(probe.states)
    spin(rclpy_node, lambda: False, timeout=0.5)
    assert len(probe.states) == count  # streaming stopped
    probe.diagnostics.clear()
    assert spin(rclpy_node, lambda: bool(probe.diagnostics), timeout=5)
    assert probe.diagnostics[-1]["session_state"] == "idle"
    assert probe.diagnostics[-1]["lifecycle_active"] == "False"

    assert transition(Transition.TRANSITION_ACTIVATE)  # and back: the start-up is re-run
    assert spin(rclpy_node, lambda: len(probe.states) > count + 20, timeout=10), proc.output()
    assert transition(Transition.TRANSITION_DEACTIVATE)
    assert transition(Transition.TRANSITION_CLEANUP)
    assert state() == "unconfigured"
    assert proc.stop() == 0


def test_an_invalid_transition_is_refused_and_the_driver_keeps_running(ros_process, rclpy_node, spin):
    from lifecycle_msgs.msg import Transition

    proc = ros_process("allegro_can_driver", "driver", params=driver_params(autostart=True))
    probe = Probe(rclpy_node)
    lifecycle = Lifecycle(rclpy_node, spin, proc)
    transition, state = lifecycle.transition, lifecycle.state
    assert spin(rclpy_node, lambda: len(probe.states) >= 10, timeout=30), proc.output()

    # Not valid while active: configure, 5 (unconfigured-shutdown), an id no transition has.
    for tid in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_UNCONFIGURED_SHUTDOWN, 99):
        assert transition(tid) is False, tid
        assert proc.alive(), proc.output()
    assert state() == "active"
    count = len(probe.states)
    assert spin(rclpy_node, lambda: len(probe.states) > count + 20, timeout=10), proc.output()  # still streaming
    assert transition(Transition.TRANSITION_DEACTIVATE) is True  # valid requests still go through
    assert state() == "inactive"
    assert transition(Transition.TRANSITION_DEACTIVATE) is False  # and again while inactive
    assert state() == "inactive"
    assert "change_state refused" in proc.output()
    assert proc.stop() == 0


def test_parameters_are_validated(ros_process, rclpy_node, spin):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    proc = ros_process("allegro_can_driver", "driver", params=driver_params(autostart=True))
    client = AsyncParameterClient(rclpy_node, NODE)
    assert spin(rclpy_node, client.services_are_ready, timeout=30), proc.output()

    def set_param(name, value):
        future = client.set_parameters([Parameter(name, value=value)])
        assert spin(rclpy_node, future.done, timeout=10)
        return future.result().results[0]

    refused = set_param("max_torque", -1.0)
    assert not refused.successful
    assert "max_torque" in refused.reason
    assert not set_param("interface", MULTICAST_EXAMPLE).successful
    assert not set_param("torque_scale", "big").successful
    assert set_param("max_torque", 0.2).successful
    # Values that would switch a limit or a watchdog off are refused live as well, with the bound.
    for name, value in SWITCHED_OFF:
        refused = set_param(name, value)
        assert not refused.successful, (name, value)
        assert f"{name} must be in" in refused.reason, refused.reason
    assert set_param("max_torque", 0.7).successful  # the V4 spec sheet's maximum motor torque
    assert set_param("command_timeout", 0.5).successful
    assert proc.alive()


@pytest.mark.parametrize(("name", "value"), [("max_torque", 1e9), ("torque_scale", 1e9), ("command_timeout", 1e9)])
def test_unbounded_start_up_values_stop_the_process_with_the_bound(ros_process, name, value):
    proc = ros_process("allegro_can_driver", "driver", params=driver_params(**{name: value}))
    deadline = time.monotonic() + 30
    while proc.alive() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not proc.alive()
    assert proc.proc.returncode != 0
    assert f"{name} must be in" in proc.output()


def test_bad_start_up_parameters_stop_the_process_with_a_reason(ros_process):
    proc = ros_process("allegro_can_driver", "driver", params={"interface": MULTICAST_EXAMPLE, "channel": "x"})
    deadline = time.monotonic() + 30
    while proc.alive() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not proc.alive()
    assert proc.proc.returncode != 0
    assert "not allowed" in proc.output()
