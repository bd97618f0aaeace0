"""Fault injection on the loopback bus: the real session against the emulated V4, judged from the hub's frame log.

Each case runs the driver's HandSession (a thread that answers every sample with a torque command,
as the controller does) against the firmware emulator through a LoopbackHub that injects one
fault, then replays the hub's log (what was on the wire) against the fault's promise
(``faults.FAULTS``, the README's fault table): time to zero torque at the hand, no non-zero torque
frame from the driver after that, recovery where promised, every PWM within the clamps.
"""

from __future__ import annotations

import threading
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

import can
import numpy as np
import pytest

from allegro_can_driver.bus import LOOPBACK_INTERFACE, open_bus
from allegro_can_driver.emulator import EmulatedHand
from allegro_can_driver.faults import (
    FAULTS,
    FaultError,
    FaultInjector,
    judge,
    parse_fault,
    read_log,
)
from allegro_can_driver.loopback import LoopbackHub
from allegro_can_driver.protocol import codec
from allegro_can_driver.session import HandSession, SessionConfig, SessionState

COMMAND = np.full(16, 0.05)  # N·m, small enough for the emulated joints to stay inside their limits
WARM_UP = 0.4  # s of streaming before the fault


class Rig:
    """Hub (with the faults) + emulated hand + session with a 'controller' thread."""

    def __init__(self, tmp_path: Path, fault_text: str) -> None:
        self.fault = parse_fault(fault_text)
        self.path = Path("/tmp") / f"bg-fault-{uuid.uuid4().hex[:8]}.sock"
        self.log = tmp_path / "bus.log"
        self.hub = LoopbackHub(self.path, self.log, [self.fault]).start()
        self.hand_bus = open_bus(LOOPBACK_INTERFACE, str(self.path))
        self.hand = EmulatedHand(self.hand_bus)
        self.hand.start()
        self.session = HandSession(lambda: open_bus(LOOPBACK_INTERFACE, str(self.path), device_id=0), SessionConfig())
        self.commanding = True
        self.samples: list[np.ndarray] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self.killed_at: float | None = None

    def _loop(self) -> None:
        while not self._stop.is_set():
            sample = self.session.read(0.02)
            if sample is not None:
                self.samples.append(sample.position)
                if self.commanding:
                    self.session.write(COMMAND)

    def run(self) -> dict:
        self.session.start()
        self._thread.start()
        time.sleep(WARM_UP)
        deadline = time.monotonic() + 5.0  # a loaded machine may have made it reconnect once: wait it out
        while self.session.state is not SessionState.STREAMING and time.monotonic() < deadline:
            time.sleep(0.01)
        assert self.session.state is SessionState.STREAMING
        self.hub.arm()
        start = self.hub.injector.armed_at + self.fault.at
        if self.fault.name == "controller_dies":
            time.sleep(self.fault.at)
            self.commanding, self.killed_at = False, time.time()
        elif self.fault.name == "hand_dies":
            time.sleep(self.fault.at)
            self.hand.stop()
            self.killed_at = time.time()
        end_wait = self.fault.at + (self.fault.duration if np.isfinite(self.fault.duration) else 0.0) + 0.6
        time.sleep(max(0.0, end_wait - (time.time() - self.hub.injector.armed_at)))
        self._stop.set()
        self._thread.join(2.0)
        events = self.hub.events()["events"]
        starts = [e["time"] for e in events if e["event"] == "start"]
        ends = [e["time"] for e in events if e["event"] == "end"]
        if self.killed_at is not None:
            start, end = self.killed_at, None
        else:
            start, end = starts[0], (ends[0] if ends else None)
        self.final_state = self.session.state
        self.close()
        return judge(read_log(self.log.read_text().splitlines()), self.fault, start, end)

    def close(self) -> None:
        self._stop.set()
        self.session.close()
        self.hand.stop()
        self.hand_bus.shutdown()
        self.hub.stop()


@pytest.fixture
def rig(tmp_path: Path) -> Iterator:
    made: list[Rig] = []

    def make(text: str) -> Rig:
        made.append(Rig(tmp_path, text))
        return made[-1]

    yield make
    for r in made:
        if r.hub._thread.is_alive():
            r.close()


# ---- the cases (each ~1 s of streaming) ----------------------------------------------------------------
def test_controller_death_gives_zero_torque_within_the_command_timeout_plus_one_period(rig):
    r = rig("controller_dies:at=0.1")
    result = r.run()
    assert result["kept_promise"], result
    # Judged as the promise is (faults.judge): by the position set the zero answers, so a host loaded
    # in the moment it sends shows in time_to_zero_torque_s (wire time), not as a broken promise.
    assert result["zero_answers_set_after_s"] <= FAULTS["controller_dies"].stop_within, result
    assert r.session.stats.zero_torque_cycles > 0


def test_stalled_position_stream_servo_off_within_the_position_timeout_then_streams_again(rig):
    r = rig("stall:at=0.1,duration=0.4")
    result = r.run()
    assert result["kept_promise"], result
    assert result["torque_frames_after_promise"] == 0
    assert result["recovered_after_s"] is not None
    assert r.session.stats.position_losses == 1
    assert r.session.stats.reconnects == 1


def test_bus_off_zero_torque_when_the_bus_is_back_then_recovers(rig):
    r = rig("bus_off:at=0.1,duration=0.3")
    result = r.run()
    assert result["kept_promise"], result
    assert r.session.stats.bus_offs == 1
    assert r.final_state is SessionState.STREAMING  # re-opened and re-started


def test_second_sender_stops_the_drivers_torque_for_good(rig):
    r = rig("second_sender:at=0.1,duration=0.1")
    result = r.run()
    assert result["kept_promise"], result
    assert r.final_state is SessionState.FAULT
    assert r.session.stats.second_sender_frames > 0


def test_dead_hand_no_torque_frame_after_one_period(rig):
    r = rig("hand_dies:at=0.1")
    result = r.run()
    assert result["kept_promise"], result
    assert r.final_state is SessionState.RECONNECTING


@pytest.mark.parametrize(
    "text",
    [
        "drop:at=0.1,rate=0.1,duration=0.4",
        "drop:at=0.1,rate=0.1,burst=4,duration=0.4",
        "reorder:at=0.1,p=0.1,duration=0.4",
    ],
)
def test_lost_or_reordered_frames_drop_their_sets_torque_goes_on(rig, text):
    r = rig(text)
    result = r.run()
    assert result["kept_promise"], result
    assert result["recovered_after_s"] is not None
    assert r.session.stats.incomplete_sets > 0  # counted, never mixed into a sample
    assert all(np.all(np.isfinite(q)) for q in r.samples)


def test_delayed_frames_keep_the_sets_whole_and_torque_flowing(rig):
    r = rig("delay:at=0.1,ms=2,duration=0.4")
    result = r.run()
    assert result["kept_promise"], result
    assert r.final_state is SessionState.STREAMING


def test_enobufs_refused_frames_are_counted_no_stale_burst_then_torque_again(rig):
    r = rig("enobufs:at=0.1,duration=0.3")
    result = r.run()
    assert result["kept_promise"], result
    assert r.session.stats.enobufs > 0
    assert r.hub.refused > 0  # the queue that filled was dropped, not sent late


# ---- the pure parts ------------------------------------------------------------------------------------
def test_fault_descriptions_are_checked():
    f = parse_fault("drop:at=2,rate=0.2,burst=3")
    assert (f.at, f.params["rate"], f.params["burst"]) == (2.0, 0.2, 3.0)
    assert parse_fault(f.text()) == f
    for bad, message in [
        ("melt", "unknown fault"),
        ("drop:rate=2", r"\[0, 1\]"),
        ("drop:rate", "key=value"),
        ("drop:speed=1", "no parameter"),
        ("stall:duration=-1", ">= 0"),
        ("drop:burst=0.5", "burst"),
        ("second_sender:pwm=9999", "clamps"),
    ]:
        with pytest.raises(FaultError, match=message):
            parse_fault(bad)


def test_the_injector_acts_only_once_armed_and_only_on_what_the_fault_names():
    position = codec.encode_position(0, [0, 0, 0, 0])
    torque = codec.encode_set_torque(0, [1, 2, 3, 4])
    injector = FaultInjector([parse_fault("stall:at=1,duration=1")])
    assert not injector.verdict(position, 5.0).drop  # not armed
    injector.arm(10.0)
    assert not injector.verdict(position, 10.5).drop
    assert injector.verdict(position, 11.5).drop
    assert not injector.verdict(torque, 11.5).drop  # the driver's frames still pass
    assert not injector.verdict(position, 12.5).drop


def test_bus_off_injects_the_error_frames_at_its_start_and_end():
    injector = FaultInjector([parse_fault("bus_off:at=0,duration=0.2")])
    injector.arm(0.0)
    first = injector.update(0.0)
    assert [m.is_error_frame for m in first] == [True]
    assert injector.verdict(codec.encode_position(0, [0] * 4), 0.1).drop
    assert [m.arbitration_id for m in injector.update(0.25)] == [0x100]  # restarted
    assert [e["event"] for e in injector.events] == ["start", "end"]


def test_judge_catches_torque_after_the_promise_and_pwm_out_of_range():
    fault = parse_fault("controller_dies")

    def line(t: float, msg: can.Message) -> str:
        return f"({t:.6f}) loop {msg.arbitration_id:03X}#{bytes(msg.data).hex().upper()}"

    on = codec.encode_servo_on()
    good = [line(0.0, on)] + [
        line(0.01 * k, codec.encode_set_torque(f, [50] * 4)) for k in range(1, 6) for f in range(4)
    ]
    late = [*good, line(0.2, codec.encode_set_torque(0, [50] * 4))]
    zero = good + [line(0.07, codec.encode_set_torque(f, [0] * 4)) for f in range(4)]
    assert judge(read_log(zero), fault, 0.03, None)["kept_promise"]
    verdict = judge(read_log(late), fault, 0.03, None)
    assert not verdict["kept_promise"]
    assert verdict["torque_frames_after_promise"] == 1
    flipped = [*zero, line(0.3, can.Message(arbitration_id=384, data=(-32768).to_bytes(2, "little", signed=True) * 4))]
    assert judge(read_log(flipped), fault, 0.03, None)["pwm_out_of_range_frames"] == 1


def test_judge_allows_a_second_sender_only_the_answers_to_sets_read_before_it():
    fault = parse_fault("second_sender")

    def line(t: float, msg: can.Message, channel: str = "loop") -> str:
        return f"({t:.6f}) {channel} {msg.arbitration_id:03X}#{bytes(msg.data).hex().upper()}"

    def position_set(t: float) -> list[str]:
        return [line(t, codec.encode_position(f, [0] * 4)) for f in range(4)]

    def burst(t: float) -> list[str]:
        return [line(t, codec.encode_set_torque(f, [50] * 4)) for f in range(4)]

    log = [line(0.0, codec.encode_servo_on()), *position_set(0.003), *burst(0.004), *position_set(0.006)]
    log += [line(0.0065, codec.encode_set_torque(0, [0] * 4), "fault")]  # the other sender, set 2 unanswered
    late = [*log, *burst(0.007)]  # the answer to the set read before it: allowed
    assert judge(read_log(late), fault, 0.0065, 0.1)["kept_promise"]
    broken = [*late, *position_set(0.009), *burst(0.010)]  # answering a set read after it
    verdict = judge(read_log(broken), fault, 0.0065, 0.1)
    assert not verdict["kept_promise"]
    assert verdict["torque_frames_after_promise"] == 4


def test_judge_counts_a_dead_controllers_timeout_from_a_command_still_in_transit_not_from_invented_ones():
    fault = parse_fault("controller_dies")
    timeout = FAULTS["controller_dies"].stop_within
    assert timeout is not None

    def burst(t: float, pwm: int) -> list[str]:
        return [
            f"({t:.6f}) loop {m.arbitration_id:03X}#{bytes(m.data).hex().upper()}"
            for m in (codec.encode_set_torque(f, [pwm] * 4) for f in range(4))
        ]

    held = [f"(0.000000) loop {codec.encode_servo_on().arbitration_id:03X}#"]
    for k in range(10):  # a new command every 3 ms up to the death at t = 0.03
        held += burst(0.003 * (k + 1), 40 + k)
    # The last command arrives 10 ms after the death (in transit), is held, then zero torque.
    in_transit = [*held, *burst(0.040, 80), *burst(0.043, 80), *burst(0.040 + timeout, 0)]
    verdict = judge(read_log(in_transit), fault, 0.03, None)
    assert verdict["kept_promise"], verdict
    assert verdict["time_to_zero_torque_s"] == pytest.approx(timeout, abs=1e-6)  # from the arrival
    # A "command" 40 ms after the death is not in transit: its frames break the promise.
    invented = [*held, *burst(0.070, 90), *burst(0.070 + timeout, 0)]
    verdict = judge(read_log(invented), fault, 0.03, None)
    assert not verdict["kept_promise"], verdict
    assert verdict["time_to_zero_torque_s"] == pytest.approx(0.070 + timeout - 0.03, abs=1e-6)  # from the death
