"""The driver node on a real SocketCAN interface, with the emulated hand in another process.

What a lab PC without a hand runs: ``emulator --interface socketcan --channel vcan0`` in one
process, ``driver`` (interface socketcan) in a second, and this test's ROS node in a third, talking
over real topics. Needs SocketCAN and an interface that is up (BLINDGRASP_VCAN_INTERFACE, default
vcan0); skips with the reason otherwise, unless BLINDGRASP_VCAN_REQUIRED=1 (then it fails).
"""

from __future__ import annotations

import numpy as np
import pytest

from allegro_can_driver.protocol.conversions import PWM_CLAMPS
from allegro_description import JOINT_NAMES

pytestmark = pytest.mark.vcan


@pytest.fixture
def vcan(vcan_interface: str) -> str:
    return vcan_interface


def test_bench_on_socketcan_reports_every_figure(vcan):
    from allegro_can_driver.bench import run

    # A 10 ms period: the session drops a set whose four frames spread over more than a period, and
    # under the guest's software emulation the hand's process spreads them over more than 3 ms at
    # times (every set of a run seen dropped). The bench stops at 200 sets or after 7 s: fewer fit
    # on a busy host, so the figures are checked for consistency, not for how many there were.
    figures = run(200, "socketcan", vcan, position_period_ms=10)
    print(figures)
    cycles = figures["cycles"]
    assert 0 < cycles <= 200, figures
    assert 0 <= figures["skipped_torque_sets"] < cycles
    assert figures["torque_frames_sent"] == 4 * (cycles - figures["skipped_torque_sets"]) + 4
    for key in ("processing", "latency"):
        p50, p99 = figures[f"{key}_p50_ms"], figures[f"{key}_p99_ms"]
        assert np.isfinite(p50), key
        assert np.isfinite(p99), key
        assert 0.0 < p50 <= p99, key


@pytest.mark.integration
@pytest.mark.slow  # ≈90 s under qemu TCG: three Python/ROS processes start
# The driver once exited 1 on Ctrl-C here: rclpy's handler shuts the context down from another thread,
# and a diagnostics timer already picked by the executor then published on it (RCLError out of
# spin_once). Fixed in node.py; test_node_safety.py reproduces it in-process. No rerun: exit 0 is the
# zero-torque shutdown.
def test_driver_node_and_emulator_processes_over_socketcan(vcan, ros_process, rclpy_node, spin):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    hand = ros_process("allegro_can_driver", "emulator", "--interface", "socketcan", "--channel", vcan)
    driver = ros_process(
        "allegro_can_driver",
        "driver",
        params={"interface": "socketcan", "channel": vcan, "autostart": True, "startup_timeout": 5.0},
    )
    states: list[JointState] = []
    qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    rclpy_node.create_subscription(JointState, "joint_states", states.append, qos)
    commands = rclpy_node.create_publisher(JointState, "effort_commands", qos)

    def logs() -> str:
        return f"emulator:\n{hand.output()}\ndriver:\n{driver.output()}"

    assert spin(rclpy_node, lambda: len(states) >= 30, timeout=120), logs()
    assert list(states[-1].name) == list(JOINT_NAMES)
    assert not any(states[-1].effort)

    efforts = np.full(16, 5.0)  # over every limit: the echo is the per-joint clamp
    expected = np.minimum(np.rint(0.65 * 1200), PWM_CLAMPS) / 1200
    seen = [len(states)]

    def echoed() -> bool:
        if len(states) > seen[0]:
            seen[0] = len(states)
            commands.publish(JointState(name=list(JOINT_NAMES), effort=efforts.tolist()))
        return np.allclose(states[-1].effort, expected)

    assert spin(rclpy_node, echoed, timeout=60), logs()
    assert hand.alive()
    assert driver.alive()
    code = driver.stop()
    assert code == 0, f"driver exit code {code} on Ctrl-C\n{logs()}"  # zero torque, servo off, streaming off
    assert "emulated Allegro V4" in hand.output()
