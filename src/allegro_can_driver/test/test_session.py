"""The hand session against the emulated hand over python-can's virtual bus (real frames, real time)."""

from __future__ import annotations

import contextlib
import math
import threading
import time
import uuid
from collections.abc import Iterator

import can
import numpy as np
import pytest

from allegro_can_driver.emulator import EmulatedHand
from allegro_can_driver.protocol import codec
from allegro_can_driver.protocol.conversions import MAX_PWM_PER_NM, PWM_CLAMPS, RAD_PER_COUNT, SPEC_MAX_TORQUE_NM
from allegro_can_driver.protocol.ids import MessageId, split_id
from allegro_can_driver.session import (
    SESSION_BOUNDS,
    HandSession,
    SecondSenderError,
    SessionConfig,
    SessionError,
    SessionState,
)


class Sniffer:
    """A passive third bus on the channel: every frame, in send order, with its send time."""

    def __init__(self, channel: str) -> None:
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.frames: list[can.Message] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self.bus.recv(timeout=0.02)
            if msg is not None:
                self.frames.append(msg)

    def ids(self) -> list[int]:
        # Sorted by send time: the virtual bus puts a frame into each receiver's queue in turn, so a
        # receiver can answer before the sniffer's copy of the frame it answered has arrived.
        return [split_id(m.arbitration_id)[0] for m in sorted(self.frames, key=lambda m: m.timestamp)]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.bus.shutdown()


@pytest.fixture
def channel():
    return f"test-{uuid.uuid4().hex[:10]}"


@pytest.fixture
def hand(channel):
    bus = can.Bus(interface="virtual", channel=channel)
    emulated = EmulatedHand(bus)
    emulated.start()
    yield emulated
    emulated.stop()
    bus.shutdown()


@pytest.fixture
def sniffer(channel):
    sniff = Sniffer(channel)
    yield sniff
    sniff.close()


@pytest.fixture
def make_session(channel):
    sessions = []

    def make(**overrides):
        # This machine stalls threads for 100+ ms at times: only the reconnect tests use a short timeout.
        overrides.setdefault("position_timeout", 1.0)
        session = HandSession(lambda: can.Bus(interface="virtual", channel=channel), SessionConfig(**overrides))
        sessions.append(session)
        return session

    yield make
    for session in sessions:
        session.close()


def run_for(session, seconds, command=None):
    """Run the cycle for ``seconds`` (re-sending the command at each sample)."""
    return run_sets(session, math.inf, command, timeout=seconds)


def run_sets(session, count, command=None, timeout=30.0):
    """Run the cycle until ``count`` samples (re-sending the command at each); the timeout bounds a hang."""
    samples = []
    deadline = time.monotonic() + timeout
    while len(samples) < count and time.monotonic() < deadline:
        sample = session.read(0.02)
        if sample is not None:
            samples.append(sample)
            if command is not None:
                session.write(command)
    return samples


def command_until(session, command, predicate, timeout=10.0):
    """Run the cycle, re-sending the command at every sample, until predicate() holds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if session.read(0.02) is not None:
            session.write(command)
        if predicate():
            return True
    return predicate()


def wait_until(predicate, timeout, session=None):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        if session is not None:
            session.read(0.01)
        else:
            time.sleep(0.005)
    return predicate()


# ---- start-up and shutdown ---------------------------------------------------------------------------
def test_start_up_sequence_order_and_hand_info(hand, sniffer, make_session):
    session = make_session(temperature_period_ms=30)
    session.start()
    assert session.state is SessionState.STREAMING
    assert session.hand.serial == "EMU00001"
    assert session.hand.hardware_version == 0x0400
    assert session.hand.right_hand is True
    assert wait_until(lambda: session.hand.joint_temperatures == [32] * 16, 10.0, session)
    host = [
        i
        for i in sniffer.ids()
        if i
        in (
            MessageId.SERVO_OFF,
            MessageId.INFORMATION,
            MessageId.SERIAL,
            MessageId.SET_PERIODIC_READ,
            MessageId.SERVO_ON,
        )
    ]
    # servo off, then information and serial requests (their answers share the ids), then streaming, then servo on
    first = [host[0], *sorted(set(host[1:3]))]
    assert first == [MessageId.SERVO_OFF, MessageId.INFORMATION, MessageId.SERIAL]
    assert host.index(MessageId.SET_PERIODIC_READ) < host.index(MessageId.SERVO_ON)
    assert MessageId.CONFIG not in sniffer.ids()
    assert hand.servo_on
    assert hand.periods_ms[0] == 3


def test_stop_sends_zero_torque_servo_off_and_streaming_off(hand, sniffer, make_session):
    session = make_session()
    session.start()
    run_for(session, 0.1, command=np.full(16, 0.1))
    assert wait_until(hand.pwm.any, 1.0, session)
    session.stop()
    assert wait_until(lambda: not hand.servo_on and hand.periods_ms == [0, 0, 0, 0], 1.0)
    assert wait_until(lambda: sniffer.ids().count(MessageId.SET_PERIODIC_READ) == 2, 10.0)  # the sniffer's copy
    frames = [(split_id(m.arbitration_id)[0], bytes(m.data)) for m in sniffer.frames]
    host = [t for t in frames if t[0] in (*codec.TORQUE_MESSAGE_IDS, MessageId.SERVO_OFF, MessageId.SET_PERIODIC_READ)]
    assert host[-7][1] != bytes(8)  # the last command before stop was not zero ...
    assert host[-6:-2] == [(MessageId.SET_TORQUE_0 + f, bytes(8)) for f in range(4)]  # ... then zero torque
    assert host[-2:] == [(MessageId.SERVO_OFF, b""), (MessageId.SET_PERIODIC_READ, bytes(6))]
    assert hand.pwm.tolist() == [0] * 16
    assert session.state is SessionState.IDLE


def test_no_hand_is_a_clear_start_up_error(channel, make_session):
    session = make_session(startup_timeout=0.2)
    with pytest.raises(SessionError, match="did not answer"):
        session.start()


def test_a_hand_that_does_not_answer_the_serial_request_still_starts(hand, make_session):
    hand.answer_serial = False
    session = make_session()
    session.start()
    assert session.state is SessionState.STREAMING
    assert session.hand.serial is None
    assert session.hand.hardware_version == 0x0400
    assert "serial" in session.stats.last_error


# ---- streaming: the hand is the clock ----------------------------------------------------------------
def test_one_sample_and_four_torque_frames_per_position_set(hand, sniffer, make_session):
    session = make_session()
    session.start()
    samples = run_sets(session, 300, command=np.zeros(16))
    assert len(samples) == 300
    assert hand.periods_ms[0] == 3  # it streams at the period the session asked for
    session.stop()
    assert session.stats.position_sets == len(samples)
    # every set the session read while streaming became exactly one sample
    assert session.stats.position_frames == 4 * len(samples)
    assert hand.stats.position_sets_sent >= len(samples)
    # one burst per set (a catch-up after a stall skips repeats of unchanged frames) + the zero frames of stop()
    assert session.stats.torque_frames_sent == 4 * (len(samples) - session.stats.skipped_torque_sets) + 4
    assert session.stats.incomplete_sets == 0
    assert [s.cycle for s in samples] == list(range(1, len(samples) + 1))
    assert wait_until(lambda: hand.periods_ms == [0, 0, 0, 0], 10.0)  # and streaming off after stop()
    assert hand.stats.received[codec.SetPeriodicRead] == 2
    sample = samples[-1]
    np.testing.assert_allclose(sample.position, hand.q, atol=RAD_PER_COUNT)
    assert sample.position.shape == sample.velocity.shape == sample.effort.shape == (16,)


def test_every_torque_burst_follows_a_complete_position_set(hand, sniffer, make_session):
    session = make_session()
    session.start()
    assert len(run_sets(session, 100, command=np.full(16, 0.01))) == 100
    bursts_sent = session.stats.torque_frames_sent // 4
    assert wait_until(lambda: sniffer.ids().count(MessageId.SET_TORQUE_0) >= bursts_sent, 2.0)
    ids = sniffer.ids()
    # Causality on the wire: the n-th torque burst after servo on comes after the n-th complete set.
    # (Bursts may lag their set when the host is late; they never lead it.)
    start = ids.index(MessageId.SERVO_ON)
    first_set = ids.index(MessageId.POSITION_0, start)
    pending: set[int] = set()
    sets = bursts = 0
    for mid in ids[first_set:]:
        if MessageId.POSITION_0 <= mid <= MessageId.POSITION_3:
            pending.add(mid)
            if len(pending) == 4:
                sets += 1
                pending = set()
        elif mid == MessageId.SET_TORQUE_0:
            bursts += 1
            assert bursts <= sets, "a torque burst went out before the complete position set it answers"
    # one burst per set, none skipped: each set had a fresh command (the first set's burst is zero torque)
    assert bursts == bursts_sent == session.stats.position_sets - session.stats.skipped_torque_sets
    assert session.stats.skipped_torque_sets == 0
    assert bursts >= 100  # (the hand streams on after the loop: later sets have no burst yet)


def test_velocity_follows_the_emulated_motion(hand, make_session):
    session = make_session()
    session.start()
    command = np.zeros(16)
    command[1] = 0.02  # index proximal: steady 0.4 rad/s in the emulator (τ/b)
    hand.q[1] = 0.0
    samples = run_sets(session, 200, command=command)
    assert len(samples) == 200
    moving = [s.velocity[1] for s in samples[-60:]]
    assert np.median(moving) == pytest.approx(command[1] / hand.model.damping, rel=0.15)
    assert abs(np.median([s.velocity[0] for s in samples[-60:]])) < 1e-6


# ---- clamps and commands ---------------------------------------------------------------------------
@pytest.mark.parametrize("scale", [1200.0, MAX_PWM_PER_NM])
def test_pwm_clamps_hold_whatever_is_commanded(hand, make_session, scale):
    session = make_session(pwm_per_nm=scale, max_torque_nm=SPEC_MAX_TORQUE_NM)  # the largest a session takes
    session.start()
    applied = session.write(np.full(16, 1e6))
    np.testing.assert_array_equal(np.rint(applied * scale), PWM_CLAMPS)
    assert command_until(session, np.full(16, 1e6), lambda: hand.pwm.tolist() == PWM_CLAMPS.tolist())
    assert command_until(session, np.full(16, -1e6), lambda: hand.pwm.tolist() == (-PWM_CLAMPS).tolist())
    assert hand.pwm.max() <= PWM_CLAMPS.max()


def test_newton_metre_limit_and_echoed_effort(hand, make_session):
    session = make_session(max_torque_nm=0.1)
    session.start()
    command = np.linspace(-0.5, 0.5, 16)
    expected = np.clip(command, -0.1, 0.1)
    expected_pwm = np.clip(np.rint(expected * 1200), -PWM_CLAMPS, PWM_CLAMPS)
    assert command_until(session, command, lambda: hand.pwm.tolist() == expected_pwm.tolist())
    samples = run_sets(session, 3, command=command)
    np.testing.assert_allclose(samples[-1].effort, expected_pwm / 1200.0)


def test_bad_commands_change_nothing(hand, make_session):
    session = make_session()
    session.start()
    good = np.full(16, 0.05)
    session.write(good)
    for bad in (np.full(16, np.nan), np.full(15, 0.0), np.full(16, np.inf)):
        with pytest.raises(ValueError, match=r"finite|16"):
            session.write(bad)
    samples = run_sets(session, 3)
    np.testing.assert_allclose(samples[-1].effort, np.rint(good * 1200) / 1200)


def test_watchdog_zeroes_torque_when_commands_stop(hand, make_session):
    session = make_session(command_timeout=0.03)
    session.start()
    assert command_until(session, np.full(16, 0.1), hand.pwm.any)
    zero_before = session.stats.zero_torque_cycles
    assert wait_until(lambda: not hand.pwm.any(), 10.0, session)  # no new commands
    samples = run_sets(session, 3)
    assert session.stats.zero_torque_cycles > zero_before
    assert not samples[-1].effort.any()
    assert session.command_age() > 0.03


# The host-stall catch-up is tested on a scripted bus with a manual clock (test_session_scripted.py).


# ---- reconnect ------------------------------------------------------------------------------------------
def test_reconnect_after_the_hand_drops_out_and_resets(hand, make_session):
    session = make_session(position_timeout=0.05, reconnect_period=0.1)
    session.start()
    run_for(session, 0.1, command=np.full(16, 0.05))
    hand.unplug()
    assert wait_until(lambda: session.state is SessionState.RECONNECTING, 1.0, session)
    assert session.stats.position_losses == 1
    assert session.command_age() == float("inf")  # commands from before the loss are dropped
    hand.power_cycle()  # the hand comes back reset: nothing streams until the start-up is re-run
    hand.plug()
    assert wait_until(lambda: session.state is SessionState.STREAMING, 2.0, session)
    assert session.stats.reconnects == 1
    assert session.stats.reconnect_attempts >= 1
    assert hand.stats.received[codec.SetPeriodicRead] >= 2
    assert hand.servo_on
    samples = run_sets(session, 10)
    assert len(samples) == 10
    assert not samples[-1].effort.any()  # zero until a fresh command arrives


def test_reconnect_reopens_a_broken_bus(hand, channel, make_session):
    session = make_session(position_timeout=0.05, reconnect_period=0.05)
    session.start()
    old_bus = session.bus
    old_bus.shutdown()  # the socket dies under the session (interface down, adapter unplugged)
    assert wait_until(lambda: session.stats.receive_errors > 0, 1.0, session)
    assert wait_until(lambda: session.state is SessionState.STREAMING and session.bus is not old_bus, 2.0, session)
    assert len(run_sets(session, 10)) == 10


# ---- another sender ------------------------------------------------------------------------------------
@contextlib.contextmanager
def another_sender(channel) -> Iterator[None]:
    """A second program sending torque frames on the bus (every 3 ms) while the block runs."""
    stop = threading.Event()

    def send() -> None:
        bus = can.Bus(interface="virtual", channel=channel)
        try:
            while not stop.is_set():
                bus.send(codec.encode_set_torque(0, [10, 10, 10, 10]))
                time.sleep(0.003)
        finally:
            bus.shutdown()

    other = threading.Thread(target=send, daemon=True)
    other.start()
    try:
        yield
    finally:
        stop.set()
        other.join()


def test_refuses_to_start_when_another_sender_is_on_the_bus(hand, channel, make_session):
    with another_sender(channel):
        session = make_session()
        with pytest.raises(SecondSenderError, match="another sender"):
            session.start()
        assert session.state is SessionState.FAULT
        assert session.stats.torque_frames_sent == 0
        assert hand.stats.received[codec.ServoOff] == 0  # it did not touch the hand the other program drives


def test_stops_sending_torque_when_another_sender_appears(hand, channel, make_session):
    session = make_session()
    session.start()
    run_for(session, 0.1, command=np.full(16, 0.05))
    with another_sender(channel):
        assert wait_until(lambda: session.state is SessionState.FAULT, 1.0, session)
        sent = session.stats.torque_frames_sent
        samples = run_for(session, 0.1, command=np.full(16, 0.05))
        assert samples == []
        assert session.stats.torque_frames_sent == sent
        assert session.stats.second_sender_frames > 0
        assert "another sender" in session.fault
        with pytest.raises(SecondSenderError, match="another sender"):
            session.start_streaming()
        servo_off, periodic = hand.stats.received[codec.ServoOff], hand.stats.received[codec.SetPeriodicRead]
        session.stop()  # must not disturb the other program: no servo off, no streaming off
        time.sleep(0.05)
        assert (hand.stats.received[codec.ServoOff], hand.stats.received[codec.SetPeriodicRead]) == (
            servo_off,
            periodic,
        )
        assert hand.periods_ms[0] == 3


# ---- bus errors ---------------------------------------------------------------------------------------
# ENOBUFS: test_session_scripted.py (a scripted bus whose every 7th send fails; no wall time).


def test_error_frames_and_malformed_frames_are_counted_not_fatal(hand, channel, make_session):
    session = make_session()
    session.start()
    noise = can.Bus(interface="virtual", channel=channel)
    try:
        passive = bytes([0, 0x20, 0, 0, 0, 0, 0, 0])
        noise.send(can.Message(arbitration_id=0x004, data=passive, is_error_frame=True, is_extended_id=False))
        noise.send(can.Message(arbitration_id=0x080, data=b"\x00\x01", is_extended_id=False))
        noise.send(can.Message(arbitration_id=0x3FC, data=b"", is_extended_id=False))
        noise.send(can.Message(arbitration_id=0x12345, data=b"", is_extended_id=True))
        samples = run_sets(session, 20)
    finally:
        noise.shutdown()
    assert session.stats.error_frames == 1
    assert session.stats.bus_state == "passive"
    assert session.stats.error_classes == {"controller": 1}
    assert session.stats.rejected["wrong_length"] == 1
    assert session.stats.rejected["unknown_id"] == 1
    assert session.stats.rejected["extended_id"] == 1
    assert len(samples) == 20
    assert session.state is SessionState.STREAMING


# Field: values that would switch a limit or a watchdog off (or are no number of seconds at all).
UNBOUNDED = {
    "max_torque_nm": [1e9, 0.7000001, math.inf, 0.0, -0.1, math.nan],
    "pwm_per_nm": [1e9, MAX_PWM_PER_NM * 1.001, math.inf, 0.0, math.nan],
    "command_timeout": [1e9, 0.5000001, math.inf, 0.0, math.nan],
    "position_timeout": [1e9, 1.0000001, math.inf, 0.0],
    "reconnect_period": [1e9, 5.1, math.inf, 0.0, 0.001],
    "startup_timeout": [1e9, 10.1, math.inf, 0.0],
    "second_sender_listen": [1e9, 1.1, math.inf, -0.01],
}


@pytest.mark.parametrize(("name", "value"), [(n, v) for n, values in UNBOUNDED.items() for v in values])
def test_limits_and_watchdogs_cannot_be_switched_off(name, value):
    with pytest.raises(ValueError, match=rf"{name} must be in .*\(.+\), got"):
        SessionConfig(**{name: value}).validate()


def test_the_bounds_themselves_are_accepted():
    for name, bound in SESSION_BOUNDS.items():
        SessionConfig(**{name: bound.high}).validate()
        if bound.low_inclusive:
            SessionConfig(**{name: bound.low}).validate()
    SessionConfig(max_torque_nm=SPEC_MAX_TORQUE_NM, pwm_per_nm=MAX_PWM_PER_NM, command_timeout=0.5).validate()
    assert SESSION_BOUNDS["max_torque_nm"].high == 0.70  # the V4 spec sheet's maximum motor torque
    assert SESSION_BOUNDS["command_timeout"].high == 0.5


def test_position_timeout_must_cover_two_position_periods():
    SessionConfig(position_timeout=0.02, position_period_ms=10).validate()
    with pytest.raises(ValueError, match="position_timeout must be at least two position periods"):
        SessionConfig(position_timeout=0.019, position_period_ms=10).validate()


def test_bad_configuration_is_refused():
    with pytest.raises(ValueError, match="status_period_ms"):
        SessionConfig(status_period_ms=100).validate()
    with pytest.raises(ValueError, match="command_timeout"):
        SessionConfig(command_timeout=0.0).validate()
    with pytest.raises(ValueError, match="device id"):
        SessionConfig(device_id=5).validate()
