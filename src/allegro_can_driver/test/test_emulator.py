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


def collect_until(bus, done, timeout=10.0):
    """Frames until done(frames) holds (the deadline bounds a hang; it is not a check on speed)."""
    frames = []
    deadline = time.monotonic() + timeout
    while not done(frames) and time.monotonic() < deadline:
        msg = bus.recv(timeout=0.01)
        if msg is not None:
            frames.append(codec.decode(msg))
    return frames


def drain(bus):
    frames = []
    while (msg := bus.recv(timeout=0.0)) is not None:
        frames.append(codec.decode(msg))
    return frames


@pytest.fixture
def stepped():
    """A hand with no serving thread, on the test's clock: ``tell(frame)`` hands it a host frame,
    ``advance(seconds)`` runs its emission loop in 1 ms steps of that clock. Counts are exact."""
    channel = f"emu-{uuid.uuid4().hex[:10]}"
    hand_bus = can.Bus(interface="virtual", channel=channel)
    host = can.Bus(interface="virtual", channel=channel)
    hand = EmulatedHand(hand_bus)
    clock = [0.0]

    def tell(msg):
        host.send(msg)
        while (received := hand_bus.recv(timeout=0.0)) is not None:
            hand._handle(received)
        started = [due - p / 1000.0 for due, p in zip(hand._next, hand.periods_ms, strict=True) if p]
        if started:  # the periods were set on the real clock: go on from there, half a step off the dues
            clock[0] = started[0] + 0.0005

    def advance(seconds):
        for _ in range(round(seconds / 0.001)):
            clock[0] += 0.001
            hand._emit_due(clock[0])

    yield hand, host, tell, advance
    hand_bus.shutdown()
    host.shutdown()


def test_silent_until_asked_and_answers_requests(pair):
    hand, host = pair
    assert collect(host, 0.05) == []  # a V4 streams nothing before set periodic read
    host.send(codec.encode_request(MessageId.INFORMATION))
    host.send(codec.encode_request(MessageId.SERIAL))
    host.send(codec.encode_request(MessageId.POSITION_3))
    host.send(codec.encode_request(MessageId.TEMPERATURE_1))
    frames = collect_until(host, lambda got: len(got) >= 7)  # information, serial, position, 4 temperatures
    info = next(f for f in frames if isinstance(f, codec.Information))
    assert (info.hardware_version, info.right_hand, info.status.servo_on) == (0x0400, True, False)
    assert codec.Serial("AH4R0042") in frames
    position = next(f for f in frames if isinstance(f, codec.Position))
    assert position.finger == 3
    np.testing.assert_allclose(np.array(position.counts) * hand.position_resolution, hand.q[12:16], atol=1e-4)
    assert codec.Temperature(1, (32, 32, 32, 32)) in frames
    assert hand.stats.received[codec.Request] == 4


def test_obeys_the_periodic_read_setting(stepped):
    # 0.5 s of the hand's clock at 10 ms positions, 50 ms temperatures, 20 ms status: counted per period.
    hand, host, tell, advance = stepped
    tell(codec.encode_set_periodic_read(10, 0, 50, 20, length=8))
    assert hand.periods_ms == [10, 0, 50, 20]
    advance(0.5)
    frames = drain(host)
    sets = sum(isinstance(f, codec.Position) and f.finger == 3 for f in frames)
    temps = sum(isinstance(f, codec.Temperature) and f.finger == 0 for f in frames)
    statuses = sum(isinstance(f, codec.Status) for f in frames)
    assert (sets, temps, statuses) == (50, 10, 25)
    assert not any(isinstance(f, codec.Imu) for f in frames)  # period 0: that stream is off
    assert hand.stats.position_sets_sent == 50
    tell(codec.encode_set_periodic_read(0))
    advance(0.5)
    assert drain(host) == []


def test_position_frames_of_a_cycle_come_in_finger_order(stepped):
    _hand, host, tell, advance = stepped
    tell(codec.encode_set_periodic_read(3))
    advance(0.3)
    fingers = [f.finger for f in drain(host) if isinstance(f, codec.Position)]
    assert fingers == [0, 1, 2, 3] * 100


def test_torque_moves_joints_only_with_the_servo_on(stepped):
    hand, _host, tell, advance = stepped
    start = hand.q.copy()
    tell(codec.encode_set_periodic_read(3))
    tell(codec.encode_set_torque(0, [0, 60, 0, 0]))  # 0.05 N·m on joint 1
    advance(0.1)
    np.testing.assert_allclose(hand.q, start)  # servo off: torque frames are stored, not applied
    tell(codec.encode_servo_on())
    tell(codec.encode_set_torque(0, [0, 60, 0, 0]))
    sets = hand.stats.position_sets_sent
    advance(0.2)
    assert hand.stats.position_sets_sent - sets == 66  # the model moves one period per set
    assert hand.q[1] > start[1] + 0.05
    np.testing.assert_allclose(np.delete(hand.q, 1), np.delete(start, 1))
    tell(codec.encode_servo_off())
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


def test_config_frames_are_ignored(stepped):
    hand, _host, tell, _advance = stepped
    tell(can.Message(arbitration_id=0x1A0, data=b"\x01\x00", is_extended_id=False))
    tell(can.Message(arbitration_id=0x100, data=b"\x01", is_extended_id=False))  # malformed servo on
    assert hand.stats.received[codec.Config] == 1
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
