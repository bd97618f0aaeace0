"""The emulated V4 hand, driven frame by frame from a plain python-can bus."""

from __future__ import annotations

import subprocess
import sys
import time
import uuid

import can
import numpy as np
import pytest

from allegro_can_driver.bus import MULTICAST_EXAMPLE
from allegro_can_driver.emulator import EmulatedHand, JointModel
from allegro_can_driver.protocol import codec
from allegro_can_driver.protocol.ids import MessageId


@pytest.fixture
def pair():
    channel = f"emu-{uuid.uuid4().hex[:10]}"
    hand_bus = can.Bus(interface="virtual", channel=channel)
    host = can.Bus(interface="virtual", channel=channel)
    hand = EmulatedHand(hand_bus, serial="AH4R0042")
    hand.start()
    yield hand, host
    hand.stop()
    hand_bus.shutdown()
    host.shutdown()


def collect(bus, seconds):
    frames = []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        msg = bus.recv(timeout=0.01)
        if msg is not None:
            frames.append(codec.decode(msg))
    return frames


def test_silent_until_asked_and_answers_requests(pair):
    hand, host = pair
    assert collect(host, 0.05) == []  # a V4 streams nothing before set periodic read
    host.send(codec.encode_request(MessageId.INFORMATION))
    host.send(codec.encode_request(MessageId.SERIAL))
    host.send(codec.encode_request(MessageId.POSITION_3))
    host.send(codec.encode_request(MessageId.TEMPERATURE_1))
    frames = collect(host, 0.1)
    info = next(f for f in frames if isinstance(f, codec.Information))
    assert (info.hardware_version, info.right_hand, info.status.servo_on) == (0x0400, True, False)
    assert codec.Serial("AH4R0042") in frames
    position = next(f for f in frames if isinstance(f, codec.Position))
    assert position.finger == 3
    np.testing.assert_allclose(np.array(position.counts) * hand.position_resolution, hand.q[12:16], atol=1e-4)
    assert codec.Temperature(1, (32, 32, 32, 32)) in frames
    assert hand.stats.requests_answered == 4


def test_obeys_the_periodic_read_setting(pair):
    _hand, host = pair
    host.send(codec.encode_set_periodic_read(10, 0, 50, 20, length=8))
    frames = collect(host, 0.5)
    sets = sum(isinstance(f, codec.Position) and f.finger == 3 for f in frames)
    temps = sum(isinstance(f, codec.Temperature) and f.finger == 0 for f in frames)
    statuses = sum(isinstance(f, codec.Status) for f in frames)
    assert 35 <= sets <= 55  # 10 ms for 0.5 s on a shared machine
    assert 6 <= temps <= 12
    assert 15 <= statuses <= 30
    host.send(codec.encode_set_periodic_read(0))
    time.sleep(0.05)
    while host.recv(timeout=0.0) is not None:
        pass
    assert collect(host, 0.1) == []


def test_position_frames_of_a_cycle_come_in_finger_order(pair):
    _hand, host = pair
    host.send(codec.encode_set_periodic_read(3))
    frames = [f for f in collect(host, 0.2) if isinstance(f, codec.Position)]
    fingers = [f.finger for f in frames]
    first = fingers.index(0)
    usable = fingers[first : first + 4 * ((len(fingers) - first) // 4)]
    assert len(usable) >= 40
    assert usable == [0, 1, 2, 3] * (len(usable) // 4)


def test_torque_moves_joints_only_with_the_servo_on(pair):
    hand, host = pair
    start = hand.q.copy()
    host.send(codec.encode_set_periodic_read(3))
    host.send(codec.encode_set_torque(0, [0, 60, 0, 0]))  # 0.05 N·m on joint 1
    time.sleep(0.1)
    np.testing.assert_allclose(hand.q, start)  # servo off: torque frames are stored, not applied
    host.send(codec.encode_servo_on())
    host.send(codec.encode_set_torque(0, [0, 60, 0, 0]))
    time.sleep(0.2)
    assert hand.q[1] > start[1] + 0.05
    np.testing.assert_allclose(np.delete(hand.q, 1), np.delete(start, 1))
    host.send(codec.encode_servo_off())
    time.sleep(0.02)
    assert not hand.servo_on
    assert hand.pwm.tolist() == [0] * 16


def test_joint_model_is_exact_first_order_and_stops_at_limits():
    bus = can.Bus(interface="virtual", channel=f"emu-{uuid.uuid4().hex[:10]}")
    try:
        hand = EmulatedHand(bus, model=JointModel(inertia=1e-3, damping=0.1, pwm_per_nm=1000.0))
        hand.servo_on = True
        hand.pwm[5] = 50  # 0.05 N·m: terminal velocity 0.5 rad/s, time constant 10 ms
        hand.q[5] = 0.0
        hand.step(0.01)
        assert hand.dq[5] == pytest.approx(0.5 * (1 - np.exp(-1.0)), rel=1e-9)
        for _ in range(2, 400):
            hand.step(0.01)
        assert hand.q[5] == pytest.approx(hand.upper[5])
        assert hand.dq[5] == 0.0
    finally:
        bus.shutdown()


def test_config_frames_are_ignored(pair):
    hand, host = pair
    host.send(can.Message(arbitration_id=0x1A0, data=b"\x01\x00", is_extended_id=False))
    host.send(can.Message(arbitration_id=0x100, data=b"\x01", is_extended_id=False))  # malformed servo on
    time.sleep(0.05)
    assert hand.stats.config_frames_ignored == 1
    assert hand.stats.rejected["wrong_length"] == 1
    assert not hand.servo_on


def test_emulator_command_line_refuses_multicast():
    result = subprocess.run(
        [sys.executable, "-m", "allegro_can_driver.emulator", "--interface", MULTICAST_EXAMPLE, "--channel", "x"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode != 0
    assert "not allowed" in result.stderr
