"""The session on a queued bus with a manual clock: faults at exact frames, outcomes counted, no wall time.

Each case here was a defect (issue 15) or a rerun over a timing-dependent test (issue 18); the
scripted hand makes the fault happen at a known frame, so every assertion is an exact count.
"""

from __future__ import annotations

import errno

import can
import numpy as np
import pytest

from allegro_can_driver.bus import BITRATE_INTERFACES, bus_kwargs, device_filters, open_bus
from allegro_can_driver.protocol import codec
from allegro_can_driver.protocol.bus_errors import CAN_ERR_BUSOFF, BusState
from allegro_can_driver.session import HandSession, SecondSenderError, SessionConfig, SessionState
from allegro_can_driver.testing import ManualClock, ScriptedBus, ScriptedHand, sample_cycles


def scripted(**config: object) -> tuple[ManualClock, ScriptedBus, ScriptedHand, HandSession]:
    clock = ManualClock()
    bus = ScriptedBus(clock)
    hand = ScriptedHand(bus)
    cfg = SessionConfig(**config)  # type: ignore[arg-type]
    session = HandSession(bus, cfg, clock=clock.monotonic, wall_clock=clock.wall, sleep=clock.sleep)
    return clock, bus, hand, session


def cycles(session: HandSession, count: int, command: np.ndarray | None = None) -> list:
    """Poll until ``count`` samples (or 4 × count polls); re-command at every sample."""
    samples = []
    for _ in range(4 * count):
        sample = session.read(0.02)
        if sample is not None:
            samples.append(sample)
            if command is not None:
                session.write(command)
            if len(samples) == count:
                break
    return samples


# ---- position-set accounting (issue 15) -------------------------------------------------------------
def test_a_lost_frame_never_mixes_two_cycles_into_a_set():
    _clock, bus, hand, session = scripted()
    hand.lost = {(10, 0), (20, 2), (30, 3), (40, 1)}
    session.start()
    samples = cycles(session, 60, command=np.full(16, 0.01))
    assert len(samples) == 60
    mixed = [sorted(sample_cycles(s.position)) for s in samples if len(sample_cycles(s.position)) != 1]
    assert mixed == []
    seen = sorted(next(iter(sample_cycles(s.position))) for s in samples)
    assert not {10, 20, 30, 40} & set(seen)  # the four damaged cycles give no sample ...
    assert seen == sorted(set(seen))  # ... and no cycle is published twice
    assert session.stats.incomplete_sets == 4
    # one torque burst per complete set (4 frames), none for a partial one
    assert len(bus.torque_frames()) == 4 * session.stats.position_sets


def test_samples_carry_the_hands_clock_one_per_set_and_period():
    # The hand is the clock: each sample is stamped with its set's bus time, one period apart, and
    # each set is answered by exactly one four-frame torque burst (what the real-time test counts).
    _clock, bus, hand, session = scripted()
    session.start()
    samples = cycles(session, 100, command=np.full(16, 0.01))
    assert len(samples) == 100
    np.testing.assert_allclose(np.diff([s.stamp for s in samples]), hand.period, atol=1e-6)
    assert [s.cycle for s in samples] == list(range(1, 101))
    assert session.stats.position_sets == 100
    assert session.stats.position_frames == 400
    assert len(bus.torque_frames()) == 400
    assert session.stats.incomplete_sets == 0


def test_a_frame_delayed_into_the_next_cycle_is_dropped_not_mixed():
    _clock, _bus, hand, session = scripted()
    hand.delayed = {(12, 3): 0.0035, (25, 0): 0.0025}  # after the next cycle's first frame / after its own set
    session.start()
    samples = cycles(session, 50)
    assert all(len(sample_cycles(s.position)) == 1 for s in samples)
    published = {next(iter(sample_cycles(s.position))) for s in samples}
    assert 12 not in published
    assert 13 in published
    assert 25 not in published
    assert session.stats.incomplete_sets >= 2


def test_a_stale_stream_left_by_a_crashed_process_is_drained_on_activate():
    clock, bus, hand, session = scripted()
    session.open()
    hand.start_streaming()  # another process set periodic read and died; the hand streams on
    clock.sleep(0.0317)  # ten and a half cycles queue up in the socket, the last one half sent
    queued_before = hand.cycle
    session.start_streaming()
    samples = cycles(session, 20)
    assert all(len(sample_cycles(s.position)) == 1 for s in samples)
    first = min(next(iter(sample_cycles(s.position))) for s in samples)
    assert first >= queued_before  # nothing from before activate is published
    # and no torque went out for the stale sets: every burst answers a set read while streaming
    assert len(bus.torque_frames()) == 4 * session.stats.position_sets


def test_reconnect_restarts_the_set_assembly():
    _clock, _bus, hand, session = scripted(position_timeout=0.05, reconnect_period=0.02)
    session.start()
    cycles(session, 10)
    hand.lost = {(hand.cycle + 1, 2), (hand.cycle + 1, 3)}
    hand.stalled = (hand.cycle + 2, hand.cycle + 40)  # the hand stops streaming mid-set for 0.11 s
    for _ in range(100):
        session.read(0.02)
        if session.state is SessionState.RECONNECTING:
            break
    samples = cycles(session, 20)
    assert session.state is SessionState.STREAMING
    assert session.stats.reconnects == 1
    assert all(len(sample_cycles(s.position)) == 1 for s in samples)


# ---- listen before talking on activate (issue 15) ---------------------------------------------------
def test_activate_refuses_a_hand_another_program_took_since_configure():
    clock, bus, hand, session = scripted()
    session.open()  # configure: the bus was quiet
    sent_at_configure = len(bus.sent)
    for k in range(20):  # then another program streams torque to the hand
        bus.schedule(codec.encode_set_torque(0, [5, 5, 5, 5]), clock.t + 0.003 * k)
    with pytest.raises(SecondSenderError, match="another sender"):
        session.start_streaming()
    assert session.state is SessionState.FAULT
    assert len(bus.sent) == sent_at_configure  # nothing said to the hand: no periodic read, no servo on
    assert not hand.streaming
    assert not hand.servo_on


# ---- bus faults -----------------------------------------------------------------------------------
def test_bus_off_reopens_the_bus_resets_its_state_and_streams_again():
    clock = ManualClock()
    buses: list[ScriptedBus] = []
    hands: list[ScriptedHand] = []

    def factory() -> ScriptedBus:
        bus = ScriptedBus(clock)
        hands.append(ScriptedHand(bus))
        buses.append(bus)
        return bus

    session = HandSession(factory, SessionConfig(reconnect_period=0.02), clock.monotonic, clock.wall, clock.sleep)
    session.start()
    cycles(session, 10, command=np.full(16, 0.02))
    off = can.Message(arbitration_id=CAN_ERR_BUSOFF, is_error_frame=True, is_extended_id=False, data=bytes(8))
    buses[0].schedule(off, clock.t)
    torque_before = len(buses[0].torque_frames())
    for _ in range(100):
        session.read(0.001)
        if session.state is SessionState.RECONNECTING:
            break
    assert session.stats.bus_offs == 1
    assert session.command_age() == float("inf")  # the command from before the bus-off is dropped
    samples = cycles(session, 10)
    assert len(samples) == 10
    assert session.state is SessionState.STREAMING
    assert len(buses) == 2
    assert buses[0].closed
    assert session.stats.bus_state is BusState.ACTIVE
    assert len(buses[0].torque_frames()) == torque_before  # nothing more went to the bus that went off
    assert not any(f.pwm != (0, 0, 0, 0) for _, f in buses[1].torque_frames())  # zero until a new command


def test_an_adapters_echo_of_our_own_frames_is_not_a_second_sender():
    clock, bus, _hand, session = scripted()

    def echo(msg: can.Message) -> None:  # gs_usb hands every sent frame back, flagged is_rx=False
        copy = can.Message(
            arbitration_id=msg.arbitration_id, data=msg.data, is_extended_id=False, is_rx=False,
            is_remote_frame=msg.is_remote_frame, dlc=msg.dlc,
        )  # fmt: skip
        bus.schedule(copy, clock.t + 0.0001)

    bus.on_send.append(echo)
    bus.echoes_own_frames = True  # what open_bus marks a gs_usb bus with
    session.start()
    samples = cycles(session, 30, command=np.full(16, 0.05))
    assert len(samples) == 30
    assert session.state is SessionState.STREAMING
    assert session.stats.second_sender_frames == 0
    assert session.stats.own_echo_frames >= 4 * 29


def test_enobufs_is_counted_dropped_and_the_session_carries_on():
    _clock, bus, _hand, session = scripted()
    sends = [0]

    def every_seventh(msg: can.Message) -> Exception | None:
        sends[0] += 1
        if sends[0] % 7 == 0:
            return can.CanOperationError("Failed to transmit: No buffer space available", errno.ENOBUFS)
        return None

    bus.send_error = every_seventh
    session.start()
    samples = cycles(session, 100, command=np.full(16, 0.02))
    assert len(samples) == 100
    assert session.stats.enobufs == sends[0] // 7
    assert session.stats.send_errors == session.stats.enobufs
    assert "No buffer space" in session.stats.last_error
    assert session.state is SessionState.STREAMING
    assert session.stats.position_losses == 0


def test_a_host_stall_is_caught_up_without_reconnect_or_a_torque_flood():
    # The host stalls 0.3 s (longer than position_timeout) while the hand streams on: 100 sets queue.
    clock, bus, _hand, session = scripted(position_timeout=0.2, command_timeout=0.5)
    session.start()
    cycles(session, 20)
    session.write(np.full(16, 0.02))
    sent = len(bus.torque_frames())
    clock.sleep(0.3)
    backlog = bus.pending() // 4  # what the hand sent meanwhile
    assert backlog >= 99  # 0.3 s of 3 ms cycles
    samples = cycles(session, backlog)
    assert session.stats.position_losses == 0
    assert session.state is SessionState.STREAMING
    assert len(samples) == backlog  # every queued measurement is published
    bursts = (len(bus.torque_frames()) - sent) // 4
    # The unchanged command goes out at most once per half period of bus time: the backlog is read in
    # far less than that, so one burst for the whole backlog instead of a hundred.
    assert bursts == 1
    assert session.stats.skipped_torque_sets == backlog - 1
    session.write(np.full(16, 0.03))  # a new command always goes out at the next set
    cycles(session, 1)
    assert len(bus.torque_frames()) - sent == 8


# ---- bus options (issue 15) ------------------------------------------------------------------------
def test_the_bitrate_goes_to_every_python_can_interface_that_takes_one():
    import importlib.util
    import re
    from pathlib import Path

    from can.interfaces import BACKENDS

    takes = set()
    for name, (module, _cls) in BACKENDS.items():
        spec = importlib.util.find_spec(module)
        assert spec is not None
        assert spec.origin is not None
        origin = Path(spec.origin)
        files = [origin] if origin.name != "__init__.py" else sorted(origin.parent.glob("*.py"))
        text = "".join(f.read_text() for f in files)
        # a constructor parameter, or read from the keyword arguments
        if re.search(r"def __init__\((?:[^()]|\([^()]*\))*?\bbitrate\b", text) or re.search(
            r"""kwargs(?:\.get\(|\[)\s*["']bitrate["']""", text
        ):
            takes.add(name)
    # socketcan and socketcand mention a bitrate only in documentation: `ip link` and the daemon set it
    assert takes == BITRATE_INTERFACES
    for name in BITRATE_INTERFACES:
        assert bus_kwargs(name, 1_000_000, None)["bitrate"] == 1_000_000
    assert "bitrate" not in bus_kwargs("socketcan", 1_000_000, None)


def test_kernel_filters_pass_only_this_hands_standard_frames():
    assert device_filters(2) == [{"can_id": 2, "can_mask": 3, "extended": False}]
    own = open_bus("virtual", "filters-test", device_id=1)
    other = open_bus("virtual", "filters-test")
    try:
        other.send(codec.encode_position(0, [1, 2, 3, 4], device_id=0))
        other.send(codec.encode_position(0, [1, 2, 3, 4], device_id=2))
        other.send(can.Message(arbitration_id=0x81, is_extended_id=True, data=b""))
        other.send(codec.encode_position(1, [5, 6, 7, 8], device_id=1))
        received = [own.recv(0.2) for _ in range(2)]
    finally:
        own.shutdown()
        other.shutdown()
    assert [m.arbitration_id if m else None for m in received] == [0x085, None]


def test_on_socketcan_a_local_programs_frames_flagged_is_rx_false_are_still_a_second_sender():
    # SocketCAN flags every frame from a local socket is_rx False (MSG_DONTROUTE): on such a bus the
    # flag says nothing about the frame being ours, and another local program's torque must be seen.
    clock, bus, _hand, session = scripted()
    session.start()
    cycles(session, 5)
    msg = codec.encode_set_torque(0, [5, 5, 5, 5])
    msg.is_rx = False
    bus.schedule(msg, clock.t)
    cycles(session, 5)
    assert session.state is SessionState.FAULT
    assert session.stats.second_sender_frames == 1
