"""The driver's session and the emulated hand on a real SocketCAN interface, in separate processes.

As on a lab PC: the emulated hand (the package's ``emulator`` executable) runs in its own process
with its own python-can ``socketcan`` bus, the driver's :class:`HandSession` runs in the test
process on another, and the real ``candump -L`` records the interface. Every frame is checked as
candump shows it (ID, DLC, bytes); the expected bytes are written out from the V4 protocol facts
(allegro-v4.md), not computed with the codec under test.

Needs SocketCAN and an interface that is up (BLINDGRASP_VCAN_INTERFACE, default vcan0) and candump
(Debian package can-utils): `./blindgrasp test-vcan` provides both in a qemu guest. Without them
the tests skip, unless BLINDGRASP_VCAN_REQUIRED=1 (the runner sets it), where that is a failure.
"""

from __future__ import annotations

import bisect
import errno
import itertools
import logging
import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

pytestmark = pytest.mark.vcan

ROOT = Path(__file__).resolve().parents[4]
PROBE_ID = 0x7FF  # recorder start-up probe: device 3 of message 0x1FF, ignored by device 0

# Wire frames from allegro-v4.md, device 0, as `candump -L` prints them.
SERVO_ON = "100#"
SERVO_OFF = "104#"
INFO_REQUEST = "200#R"  # RTR with DLC 0, as the vendor's traffic has it
SERIAL_REQUEST = "220#R"
PERIODIC_10MS_TEMP_1S = "204#0A000000E803"
# The emulated hand is a Python process: under the guest's software emulation it cannot keep the
# 3 ms period, and falling behind it reads one frame per set it sends, so the session's torque
# frames queue up in its socket. The streaming test runs at 3 ms; the others, which check what
# the hand does with frames, at 10 ms, which it keeps.
SLOW_PERIOD_MS = 10
PERIODIC_OFF = "204#000000000000"
POSITION_IDS = ("080", "084", "088", "08C")
TORQUE_IDS = ("180", "184", "188", "18C")
ZERO_TORQUE = "0000000000000000"
# The emulator's defaults: hw 0x0400, fw 0x0100, right hand, palm 32 °C, status 0; serial EMU00001.
INFO_ANSWER = "200#00040001002000"
SERIAL_ANSWER = "220#454D553030303031"


@pytest.fixture(scope="module")
def interface(candump_interface: str) -> str:
    return candump_interface


# ---- processes ----------------------------------------------------------------------------------
class Lines:
    """A child process with its stdout lines read on a thread (kept, and queued for waiting)."""

    def __init__(self, cmd: list[str], env: dict[str, str] | None = None) -> None:
        self.cmd = cmd
        self.proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1, env=env, start_new_session=True
        )
        self.queue: queue.Queue[str] = queue.Queue()
        self.all: list[str] = []
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for raw in self.proc.stdout:
            line = raw.rstrip("\n")
            self.all.append(line)
            self.queue.put(line)

    def wait_for(self, predicate: Callable[[str], bool], timeout: float) -> str | None:
        deadline = time.monotonic() + timeout
        while (remaining := deadline - time.monotonic()) > 0:
            try:
                line = self.queue.get(timeout=min(remaining, 0.2))
            except queue.Empty:
                if self.proc.poll() is not None and self.queue.empty():
                    return None
                continue
            if predicate(line):
                return line
        return None

    def stop(self, sig: int = signal.SIGTERM) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._thread.join(timeout=5)
        return self.proc.returncode


def _emulator_cmd(interface: str) -> list[str]:
    exe = ROOT / "install" / "allegro_can_driver" / "lib" / "allegro_can_driver" / "emulator"
    base = [str(exe)] if exe.exists() else [sys.executable, "-m", "allegro_can_driver.emulator"]
    return [*base, "--interface", "socketcan", "--channel", interface]


def start_emulator(interface: str) -> Lines:
    """The emulated hand in its own process; returns once its bus is open."""
    hand = Lines(_emulator_cmd(interface))
    if hand.wait_for(lambda line: line.startswith("emulated Allegro V4"), timeout=90) is None:
        hand.stop()
        pytest.fail("the emulator did not start:\n" + "\n".join(hand.all))
    return hand


class HandProcess:
    """The emulated hand's process, which a test can power off and on again (a new process)."""

    def __init__(self, interface: str) -> None:
        self.interface = interface
        self.process: Lines | None = start_emulator(interface)

    def power_off(self) -> None:
        if self.process is not None:
            self.process.stop(signal.SIGINT)
            self.process = None

    def power_on(self) -> None:
        assert self.process is None
        self.process = start_emulator(self.interface)


@pytest.fixture(scope="module")
def hand_process(interface: str) -> Iterator[HandProcess]:
    """One emulated hand process for the module's tests (a Python start costs seconds in the guest)."""
    emulator = HandProcess(interface)
    yield emulator
    emulator.power_off()


@pytest.fixture
def hand(hand_process: HandProcess) -> HandProcess:
    """The module's hand, powered on again should an earlier test have left it off."""
    if hand_process.process is None or hand_process.process.proc.poll() is not None:
        hand_process.process = None
        hand_process.power_on()
    return hand_process


@dataclass(frozen=True)
class WireFrame:
    """One frame as `candump -L` printed it."""

    time: float
    text: str

    @property
    def ident(self) -> str:
        return self.text.split("#", 1)[0]

    @property
    def payload(self) -> str:
        return self.text.split("#", 1)[1]


class Candump:
    """The real candump recording the interface from before the test's first frame.

    It writes to a file, not a pipe: a pipe read by a thread of this (busy) test process fills up
    under emulation, candump then blocks and its socket drops frames. Its receive buffer is enlarged
    (-r) for the same reason: a socket holds only ≈278 classic frames by default; -d reports drops.
    """

    def __init__(self, interface: str, path: Path) -> None:
        import can

        self.interface = interface
        self.path = path
        self._out = open(path, "w")  # noqa: SIM115 - closed in stop()
        cmd = [shutil.which("candump") or "candump", "-L", "-d", "-r", str(8 << 20), interface]
        self.proc = subprocess.Popen(cmd, stdout=self._out, stderr=subprocess.STDOUT, start_new_session=True)
        # candump gives no sign of being ready: probe until it shows a probe frame.
        with can.Bus(interface="socketcan", channel=interface) as probe:
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline:
                probe.send(can.Message(arbitration_id=PROBE_ID, is_extended_id=False, data=b"\x01"))
                time.sleep(0.1)
                if f" {PROBE_ID:03X}#" in path.read_text():
                    return
        self.stop()
        raise AssertionError(f"candump -L {interface} showed nothing in 30 s: {path.read_text()}")

    def frames(self, settle: float = 0.3) -> list[WireFrame]:
        """Every frame so far but the probes (after ``settle`` s for the last lines to come in)."""
        time.sleep(settle)
        out = []
        for line in self.path.read_text().splitlines():
            assert not line.startswith("DROPCOUNT"), f"candump lost frames: {line}"
            if not line.startswith("("):
                continue  # a warning of candump's own, e.g. about the buffer size
            stamp, device, text = line.split()
            assert device == self.interface, line
            if not text.startswith(f"{PROBE_ID:03X}#"):
                out.append(WireFrame(float(stamp.strip("()")), text))
        # In the order the frames went onto the bus (kernel timestamps): candump reads two senders'
        # frames on two vCPUs and may print an answer after the frame it caused.
        out.sort(key=lambda frame: frame.time)
        return out

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._out.close()


@pytest.fixture
def wire(interface: str, tmp_path: Path) -> Iterator[Candump]:
    dump = Candump(interface, tmp_path / "candump.log")
    yield dump
    dump.stop()


@pytest.fixture
def session_factory(interface: str) -> Iterator[Callable[..., object]]:
    """Sessions on their own python-can socketcan bus; closed (zero torque, servo off) at teardown."""
    from allegro_can_driver.bus import open_bus
    from allegro_can_driver.session import HandSession, SessionConfig

    made: list[HandSession] = []

    def make(**config: object) -> HandSession:
        # Generous timeouts: under the guest's software emulation Python answers slowly and stalls
        # of 0.1-0.3 s happen; the reconnect tests set position_timeout themselves.
        values: dict[str, object] = {
            "startup_timeout": 5.0,
            "second_sender_listen": 0.1,
            "position_timeout": 1.0,
            "position_period_ms": SLOW_PERIOD_MS,
            **config,
        }
        session = HandSession(lambda: open_bus("socketcan", interface), SessionConfig(**values))
        made.append(session)
        return session

    yield make
    for session in made:
        session.close()


def run_cycles(session: object, count: int, timeout: float, on_sample: Callable[[object], None] | None = None) -> list:
    """Poll until ``count`` samples arrived or ``timeout`` s passed; returns the samples."""
    samples = []
    deadline = time.monotonic() + timeout
    while len(samples) < count and time.monotonic() < deadline:
        sample = session.read(0.05)  # type: ignore[attr-defined]
        if sample is not None:
            samples.append(sample)
            if on_sample is not None:
                on_sample(sample)
    return samples


def run_until_sent(session: object, groups: int, timeout: float, on_sample: Callable[[object], None]) -> list:
    """Poll (calling ``on_sample`` per sample) until ``groups`` more torque groups went out; the samples.

    The session sends no torque for a set it reads late (after a host stall, common under the
    guest's emulation), so a count of cycles says little about what reached the wire.
    """
    stats = session.stats  # type: ignore[attr-defined]
    target = stats.torque_frames_sent + 4 * groups
    samples = []
    deadline = time.monotonic() + timeout
    while stats.torque_frames_sent < target and time.monotonic() < deadline:
        sample = session.read(0.05)  # type: ignore[attr-defined]
        if sample is not None:
            samples.append(sample)
            on_sample(sample)
    assert stats.torque_frames_sent >= target, f"{groups} torque groups not sent in {timeout} s: {stats}"
    return samples


def _index(frames: list[WireFrame], text: str, start: int = 0) -> int:
    for i in range(start, len(frames)):
        if frames[i].text == text:
            return i
    raise AssertionError(f"{text} not on the wire after frame {start}: {[f.text for f in frames[start : start + 40]]}")


def _torque_groups(frames: list[WireFrame]) -> list[tuple[str, str, str, str]]:
    """The torque frames' payloads, checked to come in finger order 0..3, one group per cycle."""
    torque = [f for f in frames if f.ident in TORQUE_IDS]
    assert len(torque) % 4 == 0, [f.text for f in torque[-8:]]
    groups = []
    for i in range(0, len(torque), 4):
        group = torque[i : i + 4]
        assert tuple(f.ident for f in group) == TORQUE_IDS, [f.text for f in group]
        groups.append(tuple(f.payload for f in group))
    return groups


def _int16le(values: tuple[int, ...]) -> str:
    return "".join((v & 0xFFFF).to_bytes(2, "little").hex().upper() for v in values)


# ---- the suite -------------------------------------------------------------------------------------
def test_torque_frames_carry_the_clamped_pwm(hand, wire, session_factory):
    # The longest command timeout a session takes (0.5 s): a stall of the emulated machine must not
    # turn a group into zeros here (the watchdog has its own test).
    session = session_factory(max_torque_nm=0.65, pwm_per_nm=1200.0, command_timeout=0.5)
    session.start()
    run_cycles(session, 20, timeout=20)
    start_q = session.read(1.0)
    assert start_q is not None
    # Beyond every limit: +1 N·m on index and middle, −1 N·m on ring and thumb.
    over = [1.0] * 8 + [-1.0] * 8
    late = run_until_sent(session, 30, timeout=60, on_sample=lambda _s: session.write(over))
    # The emulated hand (another process) feels them: index/middle flex, ring/thumb extend.
    begin_q = start_q.position

    def moved() -> bool:
        q = late[-1].position
        return bool(all(q[j] > begin_q[j] for j in range(8)) and all(q[j] < begin_q[j] for j in range(8, 16)))

    deadline = time.monotonic() + 20
    while not moved() and time.monotonic() < deadline:
        late += run_cycles(session, 10, timeout=5, on_sample=lambda _s: session.write(over))
    assert moved(), f"the hand did not move as commanded: from {begin_q} to {late[-1].position}"
    # Small commands go through exactly: 0.01·(k+1) N·m → 12·(k+1) PWM.
    small = [0.01 * (k + 1) for k in range(16)]
    run_until_sent(session, 10, timeout=30, on_sample=lambda _s: session.write(small))
    with pytest.raises(ValueError, match="finite"):
        session.write([float("nan")] * 16)
    # The rejected command changes nothing: the next cycles still carry the small command.
    run_cycles(session, 5, timeout=5)
    session.stop()
    groups = _torque_groups(wire.frames())

    # Per-joint PWM clamps (index/middle/ring 375, 675, 450, 285; thumb 525, 405, 270, 270), int16 LE.
    clamped = (_int16le((375, 675, 450, 285)),) * 2 + (
        _int16le((-375, -675, -450, -285)),
        _int16le((-525, -405, -270, -270)),
    )
    assert clamped == ("7701A302C2011D01", "7701A302C2011D01", "89FE5DFD3EFEE3FE", "F3FD6BFEF2FEF2FE")
    exact = tuple(_int16le(tuple(12 * (4 * f + j + 1) for j in range(4))) for f in range(4))
    # The first group of each phase can still carry the previous command.
    assert groups.count(clamped) >= 29, f"{groups.count(clamped)} clamped groups of {len(groups)}; {session.stats}"
    assert groups.count(exact) >= 9, f"{groups.count(exact)} exact groups of {len(groups)}"
    assert max(i for i, g in enumerate(groups) if g == clamped) < min(i for i, g in enumerate(groups) if g == exact)
    last_exact = max(i for i, g in enumerate(groups) if g == exact)
    assert all(g in (exact, (ZERO_TORQUE,) * 4) for g in groups[last_exact:])
    assert set(groups) <= {clamped, exact, (ZERO_TORQUE,) * 4}, "a torque frame with unexpected bytes"


def test_watchdog_zeroes_torque_when_commands_stop(hand, wire, session_factory):
    # 0.2 s: under the guest's software emulation on a loaded host a set can take tens of ms, and the
    # command must outlive at least two of them; at 333 Hz it is 67 sets, under the bound below.
    session = session_factory(command_timeout=0.2)
    session.start()
    run_cycles(session, 10, timeout=20)
    command = [0.1] * 16  # 120 PWM on every joint, inside every clamp
    run_until_sent(session, 3, timeout=30, on_sample=lambda _s: session.write(command))
    samples = run_cycles(session, 150, timeout=30)  # the command is no longer refreshed
    session.stop()
    groups = _torque_groups(wire.frames())
    active = (_int16le((120,) * 4),) * 4
    assert active == ("7800780078007800",) * 4
    sent = [i for i, g in enumerate(groups) if g == active]
    assert len(sent) >= 2, "the command did not reach the wire"
    # Only the command's own window carries torque; every group after it is zero.
    assert sent == list(range(sent[0], sent[-1] + 1))
    after = groups[sent[-1] + 1 :]
    assert len(after) >= 10
    assert set(after) == {(ZERO_TORQUE,) * 4}
    assert len(sent) < 100, f"{len(sent)} groups of torque from a command not refreshed (timeout 0.2 s)"
    assert session.stats.zero_torque_cycles >= 10
    assert samples[-1].effort.max() == 0.0


def test_a_second_torque_sender_is_detected(hand, wire, session_factory, cangen):
    from allegro_can_driver.session import SecondSenderError, SessionState

    session = session_factory()
    session.start()
    assert len(run_cycles(session, 20, timeout=20)) == 20
    # Another program sending set-torque frames for finger 0 every 10 ms: can-utils' cangen.
    other = Lines([cangen, wire.interface, "-I", "180", "-L", "8", "-D", ZERO_TORQUE, "-g", "10"])
    try:
        deadline = time.monotonic() + 20
        while session.state is not SessionState.FAULT and time.monotonic() < deadline:
            session.read(0.05)
        assert session.state is SessionState.FAULT, session.stats
        assert "0x180" in session.fault
        assert "another sender" in session.fault
        sent = session.stats.torque_frames_sent
        run_cycles(session, 50, timeout=2)
        assert session.stats.torque_frames_sent == sent, "torque sent after another sender was seen"
        # A new session refuses to start while the other sender is on the bus.
        late = session_factory(second_sender_listen=0.5)
        with pytest.raises(SecondSenderError, match="another sender"):
            late.start()
    finally:
        other.stop()
        session.stop()  # in FAULT this only switches the hand's streaming off


def test_hand_power_cycle_is_recovered_by_rerunning_the_startup(hand, wire, session_factory):
    from allegro_can_driver.session import SessionState

    session = session_factory(position_timeout=0.5, reconnect_period=0.5)
    session.start()
    assert len(run_cycles(session, 50, timeout=20)) == 50
    losses, reconnects = session.stats.position_losses, session.stats.reconnects
    hand.power_off()  # the hand's process ends: no more position frames
    deadline = time.monotonic() + 10
    while session.state is not SessionState.RECONNECTING and time.monotonic() < deadline:
        session.read(0.05)
    assert session.state is SessionState.RECONNECTING
    assert session.stats.position_losses == losses + 1
    lost_at = time.time()
    hand.power_on()  # a fresh hand: servo off, streaming off until asked again
    samples = run_cycles(session, 50, timeout=30)
    session.stop()
    assert len(samples) == 50, session.stats
    assert session.stats.reconnects >= reconnects + 1
    frames = wire.frames()
    rerun = [f for f in frames if f.time > lost_at]
    texts = [f.text for f in rerun]
    # The start-up sequence was sent again to the new hand, which then streamed.
    assert PERIODIC_10MS_TEMP_1S in texts
    assert SERVO_ON in texts[texts.index(PERIODIC_10MS_TEMP_1S) :]
    assert any(f.ident in POSITION_IDS for f in rerun[texts.index(PERIODIC_10MS_TEMP_1S) :])


def _set_link(interface: str, state: str) -> None:
    subprocess.run(["ip", "link", "set", interface, state], check=True, capture_output=True)


def test_a_bus_off_error_frame_reopens_the_bus_and_streaming_resumes(hand, interface, session_factory):
    import can

    from allegro_can_driver.protocol.bus_errors import BusState
    from allegro_can_driver.session import SessionState

    session = session_factory(reconnect_period=0.05)
    session.start()
    assert len(run_cycles(session, 20, timeout=20)) == 20
    old_bus = session.bus
    # A bus-off error frame (CAN_ERR_BUSOFF, class 0x040) as a controller reports it. A socket's
    # receive queue overflows when the guest's emulation stalls the session (incomplete_sets counts
    # the position frames lost so): then the error frame is lost with them and is sent again.
    for _ in range(5):
        with can.Bus(interface="socketcan", channel=interface) as injector:
            injector.send(can.Message(arbitration_id=0x040, is_error_frame=True, is_extended_id=False, data=bytes(8)))
        assert len(run_cycles(session, 20, timeout=20)) == 20
        if session.stats.error_frames:
            break
    assert session.stats.error_frames == 1
    assert session.stats.bus_offs == 1
    assert session.stats.reconnects == 1  # the bus was re-opened and the start-up re-run ...
    assert session.bus is not old_bus
    assert session.stats.bus_state is BusState.ACTIVE  # ... and the bus state starts afresh
    assert session.state is SessionState.STREAMING
    session.stop()


def test_the_interface_going_down_is_reported_and_recovered(hand, interface, session_factory, link_admin):
    from allegro_can_driver.session import SessionState

    session = session_factory(position_timeout=0.2, reconnect_period=0.3)
    session.start()
    assert len(run_cycles(session, 20, timeout=20)) == 20
    try:
        _set_link(interface, "down")
        deadline = time.monotonic() + 10
        while session.state is not SessionState.RECONNECTING and time.monotonic() < deadline:
            session.read(0.05)
        assert session.state is SessionState.RECONNECTING
        deadline = time.monotonic() + 10  # the reconnect attempts meet the downed interface
        while session.stats.receive_errors + session.stats.send_errors == 0 and time.monotonic() < deadline:
            session.read(0.05)
        failures = session.stats.receive_errors + session.stats.send_errors
        assert failures >= 1, session.stats
        assert "Network is down" in session.stats.last_error or "No such device" in session.stats.last_error, (
            session.stats.last_error
        )
    finally:
        _set_link(interface, "up")
    samples = run_cycles(session, 30, timeout=30)
    assert len(samples) == 30, session.stats
    assert session.state is SessionState.STREAMING
    assert session.stats.reconnects >= 1
    session.stop()


def test_a_missing_interface_is_reported_with_its_name(interface, caplog):
    from allegro_can_driver.bus import open_bus
    from allegro_can_driver.session import HandSession

    absent = "vcan97"
    assert not (Path("/sys/class/net") / absent).exists()
    session = HandSession(lambda: open_bus("socketcan", absent))
    with caplog.at_level(logging.ERROR, logger="can"), pytest.raises(OSError, match="No such device") as raised:
        session.open()
    assert raised.value.errno == errno.ENODEV
    assert any(absent in record.getMessage() for record in caplog.records), caplog.text


SETS = 50  # complete position sets the start-up test streams


def test_startup_streaming_and_shutdown_as_candump_shows_them(hand, wire, session_factory):
    # The fixture's 10 ms period, not the V4's 3 ms: the session drops a set whose four frames spread
    # over more than a period, and under the guest's software emulation the hand's process spreads
    # them over more than 3 ms at times (15 complete sets of ~4000 in 60 s seen). The order on the
    # wire is what counts here; the 3 ms encoding is the codec's test.
    session = session_factory()
    session.start()
    samples = run_cycles(session, SETS, timeout=60)
    session.stop()
    frames = wire.frames()
    assert hand.process is not None
    texts = [f.text for f in frames]
    assert len(samples) == SETS, f"{len(samples)} position sets in 60 s; session stats {session.stats}"

    # Start-up: servo off, information and serial requests, their answers, streaming on, servo on.
    off = _index(frames, SERVO_OFF)
    info_req = _index(frames, INFO_REQUEST, off)
    serial_req = _index(frames, SERIAL_REQUEST, info_req)
    info = _index(frames, INFO_ANSWER, info_req)
    serial = _index(frames, SERIAL_ANSWER, serial_req)
    periodic = _index(frames, PERIODIC_10MS_TEMP_1S, max(info, serial))
    servo_on = _index(frames, SERVO_ON, periodic)
    first_position = next(i for i, f in enumerate(frames) if f.ident in POSITION_IDS)
    assert first_position > periodic, "the hand streamed before it was asked to"
    assert session.hand.serial == "EMU00001"
    assert session.hand.hardware_version == 0x0400
    assert session.hand.right_hand is True
    assert SERVO_ON not in texts[:servo_on]

    # Streaming: position frames of fingers 0..3 in turn, DLC 8; one group of 4 torque frames per set.
    positions = [f for f in frames[periodic:] if f.ident in POSITION_IDS]
    sets = len(positions) // 4
    assert sets >= SETS
    for i in range(0, 4 * sets, 4):
        assert tuple(f.ident for f in positions[i : i + 4]) == POSITION_IDS
        assert all(len(f.payload) == 16 for f in positions[i : i + 4])
    # What the session says it sent is what candump saw: a group per set (the session skips sets of
    # a backlog after a host stall) and the zero group of stop().
    groups = _torque_groups(frames)
    stats = session.stats
    assert len(groups) == stats.torque_frames_sent // 4, f"{len(groups)} torque groups on the wire; {stats}"
    assert 1 <= len(groups) <= stats.position_sets + 1, stats
    assert set(groups) == {(ZERO_TORQUE,) * 4}, "no command was set: zero torque only"

    # The period is the periodic read's bytes (10 ms, checked above); the rate an emulated hand keeps
    # depends on the CPU (under the guest's software emulation it cannot): `./blindgrasp bench driver`.

    # Shutdown: zero torque, servo off and streaming off, in that order.
    last = len(frames) - 1 - texts[::-1].index(PERIODIC_OFF)
    off_again = len(frames) - 1 - texts[::-1].index(SERVO_OFF)
    assert off_again < last
    assert [f.payload for f in frames[:off_again] if f.ident in TORQUE_IDS][-4:] == [ZERO_TORQUE] * 4
    # That the hand's stream then ends is the emulator's behaviour (its own tests): under emulation
    # it lags seconds behind its receive queue, so it is not timed here.


def test_kernel_filters_keep_other_hands_traffic_out_of_python(interface):
    import can

    from allegro_can_driver.bus import open_bus

    own = open_bus("socketcan", interface, device_id=1)
    try:
        with can.Bus(interface="socketcan", channel=interface) as other:
            other.send(can.Message(arbitration_id=0x080, data=bytes(8), is_extended_id=False))  # hand 0
            other.send(can.Message(arbitration_id=0x08A, data=bytes(8), is_extended_id=False))  # hand 2
            other.send(can.Message(arbitration_id=0x081, data=bytes(8), is_extended_id=True))  # 29-bit
            other.send(can.Message(arbitration_id=0x085, data=bytes(8), is_extended_id=False))  # hand 1
        first = own.recv(5.0)
        second = own.recv(0.5)
    finally:
        own.shutdown()
    assert first is not None
    assert (first.arbitration_id, first.is_extended_id) == (0x085, False)
    assert second is None


# ---- the fault table's SocketCAN cases (README "Hardware rehearsal and fault injection") --------------
def _unanswered_sets(frames: list[WireFrame], until: float) -> int:
    """Position sets on the wire up to ``until`` that no torque burst up to then answered.

    Counted from the last servo on before ``until`` (from there the driver answers every set it
    reads); a set the driver skipped (a backlog caught up with one burst) counts as unanswered, so
    this errs on the lenient side, as faults.judge does.
    """
    since = max((f.time for f in frames if f.time <= until and f.text == SERVO_ON), default=-1.0)
    window = [f for f in frames if since <= f.time <= until]
    sets = sum(1 for f in window if f.ident == POSITION_IDS[-1])
    bursts = sum(1 for f in window if f.ident in TORQUE_IDS) // 4
    return max(0, sets - bursts)


def test_a_stalled_firmware_stream_gets_servo_off_and_the_startup_rerun(hand, wire, session_factory):
    from allegro_can_driver.faults import POLL_SLICE
    from allegro_can_driver.session import SessionState

    period = SLOW_PERIOD_MS / 1000.0
    position_timeout = 0.5  # the longest a guest's stall of the hand alone must not reach before the fault
    session = session_factory(position_timeout=position_timeout, reconnect_period=0.3, command_timeout=0.5)
    session.start()
    command = [0.1] * 16  # 120 PWM on every joint, inside every clamp
    active = (_int16le((120,) * 4),) * 4
    run_until_sent(session, 20, timeout=30, on_sample=lambda _s: session.write(command))
    losses, attempts = session.stats.position_losses, session.stats.reconnect_attempts
    assert hand.process is not None
    pid = hand.process.proc.pid
    # (wall start, wall end) of every poll call in the stall: where the guest did not run this process
    # for longer than a slice, the watchdog could not run either; that gap is measured, not assumed.
    calls: list[tuple[float, float]] = []
    os.kill(pid, signal.SIGSTOP)  # the firmware's loop stops where it is; its socket stays bound
    try:
        deadline = time.monotonic() + 20
        while session.stats.reconnect_attempts < attempts + 3 and time.monotonic() < deadline:
            begin = time.time()
            session.read(POLL_SLICE)  # the node's slice
            calls.append((begin, time.time()))
            session.write(command)  # a live controller goes on commanding: no set, still no torque
        assert session.state is SessionState.RECONNECTING, session.stats
        stalled_sent = session.stats.torque_frames_sent
    finally:
        # Taken before SIGCONT: the continued hand may send its next set (on the other vCPU) before
        # this process reads the clock again.
        resumed_at = time.time()
        os.kill(pid, signal.SIGCONT)
    run_until_sent(session, 20, timeout=30, on_sample=lambda _s: session.write(command))
    assert session.state is SessionState.STREAMING
    session.stop()
    stats = session.stats
    assert stats.position_losses >= losses + 1, stats
    assert stats.reconnects >= 1, stats
    assert stats.torque_frames_sent >= stalled_sent + 80
    frames = wire.frames()

    # The stall on the wire: the hand's last complete set before SIGCONT, and the driver's servo off.
    last_set = max(f.time for f in frames if f.ident == POSITION_IDS[-1] and f.time < resumed_at)
    # (SIGSTOP may stop the hand between two frames of a set: at most three frames of it follow.)
    stalled = [f.text for f in frames if f.ident in POSITION_IDS and last_set < f.time < resumed_at]
    assert len(stalled) <= 3, f"the stopped hand streamed: {stalled[:8]}"
    back = min(f.time for f in frames if f.ident in POSITION_IDS and f.time > resumed_at)
    off = min((f.time for f in frames if f.text == SERVO_OFF and last_set < f.time < back), default=None)
    around = [f"{f.time - last_set:+.3f} {f.text}" for f in frames if f.time > last_set - 0.03][:40]
    assert off is not None, f"no servo off while the stream was stalled: {stats}; on the wire: {around}"
    torque = [f for f in frames if f.ident in TORQUE_IDS]
    # No torque frame later than a period after the last set but the answers to sets read by then,
    # and none at all from the servo off until the stream is back (a controller commanded throughout).
    late = [f for f in torque if last_set + period < f.time < back]
    allowed = 4 * _unanswered_sets(frames, last_set + period)
    assert len(late) <= allowed, f"{len(late)} torque frames after the stream stopped, {allowed} answers due"
    assert not [f for f in late if f.time > off], "torque frames after the servo off, with no set"
    answers = [f for f in torque if f.time < off]
    assert {f.payload for f in answers[-4:]} == {active[0]}
    # The promise (README fault table): servo off within position_timeout + a poll slice + a period.
    # Not before position_timeout has passed since the last set on the wire (the driver read it later).
    assert off - last_set >= position_timeout, f"servo off {off - last_set:.3f} s after the last set"
    # The watchdog counts from the set the driver read last, whose answer is the last torque burst
    # (a set skipped in a backlog is read within half a period of it). Under the guest's emulation this
    # process can be descheduled past a slice: the watchdog then runs at the next moment it runs, so
    # the slice in the bound is the largest gap between two watchdog checks (poll calls' starts and
    # ends) after the timeout ran out, never less than the slice itself.
    answered = answers[-1].time
    due = answered + position_timeout
    checks = sorted(t for call in calls for t in call)
    gaps = [b - a for a, b in itertools.pairwise(checks) if b >= due and a <= off]
    slice_ = max([POLL_SLICE, *gaps])
    bound = position_timeout + slice_ + period
    assert off - answered <= bound, (
        f"servo off {off - answered:.3f} s after the last answer; promised {bound:.3f} s "
        f"(largest gap between watchdog checks {slice_:.3f} s)"
    )
    # After SIGCONT: the start-up was re-run (streaming on, servo on; the stopped hand queued them and
    # reads them before its next set), then the sets come and the command's torque again.
    rerun = [f.text for f in frames if off <= f.time < back]
    assert PERIODIC_10MS_TEMP_1S in rerun
    assert SERVO_ON in rerun[rerun.index(PERIODIC_10MS_TEMP_1S) :]
    again = _torque_groups([f for f in frames if back <= f.time])
    assert again.count(active) >= 10, f"{again.count(active)} commanded groups after the stall of {len(again)}"
    print(
        f"stall: servo off {off - last_set:.3f} s after the last set, {off - answered:.3f} s after its answer "
        f"(bound {bound:.3f} s); {len(late)} answer frames after it ({allowed} allowed); "
        f"{again.count(active)} groups after SIGCONT"
    )


# device 0's four set-torque IDs 0x180/0x184/0x188/0x18C (em_canid: ID/mask), and no other frame
TORQUE_MATCH = "canid(sff 0x180:0x7F3)"
TBF = "10:"
_TBF_STATS = re.compile(r"qdisc tbf 10: .*?Sent \d+ bytes (\d+) pkt \(dropped (\d+),.*?backlog \S+ (\d+)p", re.S)


def _tc(tc: str, *args: str) -> str:
    result = subprocess.run([tc, *args], capture_output=True, text=True, check=False)
    assert result.returncode == 0, f"tc {' '.join(args)} failed ({result.returncode}): {result.stderr.strip()}"
    return result.stdout


def _tbf_counts(tc: str, interface: str) -> tuple[int, int, int]:
    """The kernel's counts of the torque queue: (frames sent, frames dropped, frames queued)."""
    text = _tc(tc, "-s", "qdisc", "show", "dev", interface)
    match = _TBF_STATS.search(text)
    assert match is not None, text
    sent, dropped, queued = (int(g) for g in match.groups())
    return sent, dropped, queued


def test_a_full_transmit_queue_refuses_frames_and_only_fresh_ones_follow(hand, wire, session_factory, traffic_control):
    from allegro_can_driver.session import SessionState

    tc, interface = traffic_control, wire.interface
    session = session_factory()  # command_timeout 50 ms
    session.start()
    commands: list[tuple[float, int]] = []  # (wall time it was set, PWM on every joint), in order
    counter = itertools.count()

    def fresh(_sample: object) -> None:
        # A new command every set, 12..240 PWM: a frame on the wire tells which command it carried.
        step = next(counter) % 20 + 1
        session.write([0.01 * step] * 16)
        commands.append((time.time(), 12 * step))

    run_until_sent(session, 10, timeout=30, on_sample=fresh)
    sent_before = session.stats.torque_frames_sent
    # A real full queue: the driver's torque frames (and only they: the hand's stream and the driver's
    # other frames pass a pfifo) go through a token bucket of 10 kbit/s, ≈ 78 frames/s, with room for
    # 200 bytes (12 frames); the kernel refuses the rest with ENOBUFS, as a can0 whose txqueuelen
    # is full does. (vcan's own queue is noqueue: txqueuelen alone never fills it.)
    throttled_at = time.time()
    try:
        _tc(tc, "qdisc", "add", "dev", interface, "root", "handle", "1:", "prio", "bands", "2", "priomap", *["1"] * 16)
        _tc(
            tc,
            "qdisc",
            "add",
            "dev",
            interface,
            "parent",
            "1:1",
            "handle",
            TBF,
            "tbf",
            "rate",
            "10kbit",
            "burst",
            "200",
            "limit",
            "200",
        )
        _tc(tc, "qdisc", "add", "dev", interface, "parent", "1:2", "handle", "20:", "pfifo", "limit", "1000")
        _tc(
            tc,
            "filter",
            "add",
            "dev",
            interface,
            "parent",
            "1:",
            "protocol",
            "all",
            "prio",
            "1",
            "basic",
            "match",
            TORQUE_MATCH,
            "flowid",
            "1:1",
        )
        samples = run_cycles(session, 150, timeout=60, on_sample=fresh)  # poll never raises
        assert len(samples) == 150, session.stats
        assert session.state is SessionState.STREAMING
        assert "No buffer space" in session.stats.last_error, session.stats.last_error
        # Not polling now: the queue drains at its rate until the kernel holds nothing of ours.
        deadline = time.monotonic() + 10
        while (counts := _tbf_counts(tc, interface))[2] and time.monotonic() < deadline:
            time.sleep(0.05)
        kernel_sent, kernel_dropped, queued = counts
        assert queued == 0, f"the torque queue did not drain: {counts}"
        drained_at = time.time()
        throttled_sent = session.stats.torque_frames_sent - sent_before
    finally:
        subprocess.run([tc, "qdisc", "del", "dev", interface, "root"], capture_output=True, check=False)
    deleted_at = time.time()
    assert "noqueue" in _tc(tc, "qdisc", "show", "dev", interface)
    run_until_sent(session, 20, timeout=30, on_sample=fresh)
    assert session.state is SessionState.STREAMING
    session.stop()
    stats = session.stats
    frames = wire.frames()

    # Every frame the kernel refused the session counted, and nothing else failed.
    assert kernel_dropped >= 50, f"the queue refused only {kernel_dropped} frames: {stats}"
    assert stats.enobufs == kernel_dropped, stats
    assert stats.send_errors == stats.enobufs, stats
    # What the kernel took it sent once, and the wire shows exactly that: a refused frame is never
    # sent again, by the session or the kernel.
    assert throttled_sent == kernel_sent, f"the session sent {throttled_sent}, the queue passed {kernel_sent}"
    torque = [f for f in frames if f.ident in TORQUE_IDS]
    assert len([f for f in torque if throttled_at < f.time < drained_at]) == kernel_sent
    assert len(torque) == stats.torque_frames_sent
    # Once the queue is gone, torque streams in whole groups again, each frame with the command that was
    # the newest when it went out: no burst of the refused or queued frames comes late.
    after = [f for f in frames if f.time > deleted_at]
    set_times = [t for t, _pwm in commands]
    stale = []
    for frame in (f for f in after if f.ident in TORQUE_IDS and f.payload != ZERO_TORQUE):
        newest = commands[bisect.bisect_left(set_times, frame.time) - 1][1]
        if frame.payload != _int16le((newest,) * 4):
            stale.append(f"{frame.time:.4f} {frame.text} (newest {newest})")
    assert not stale, f"{len(stale)} stale torque frames after the queue drained: {stale[:5]}"
    groups = _torque_groups(after)
    assert len(groups) >= 20, f"{len(groups)} groups after the queue was removed"
    assert sum(1 for g in groups if g != (ZERO_TORQUE,) * 4) >= 10
    print(
        f"enobufs: {kernel_dropped} frames refused, {kernel_sent} passed the queue; "
        f"{len(groups)} groups after it was removed"
    )
