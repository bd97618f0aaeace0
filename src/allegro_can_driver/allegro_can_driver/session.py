"""A session with one Allegro Hand V4 over any python-can bus, independent of ROS.

A ``Hand`` (``allegro_description.hand``: read the joints, write torques), like the simulator's
World. The hand is the clock: :meth:`HandSession.read` reads frames until the four finger position frames
of a cycle are in, sends the four set-torque frames at once (the newest command, or zero when it
is older than ``command_timeout``) and returns one :class:`JointSample`. Everything else the hand
sends (temperatures, status, information, serial) is decoded and kept in :attr:`HandSession.hand`.

Safety rules kept here, whatever the caller does: the per-joint PWM clamps and the N·m limit; zero
torque when commands stop; no torque at all once another sender's torque frames are seen; zero
torque, servo off and streaming off on :meth:`HandSession.stop`. The config message (0x068) has no
encoder in the codec, so it can never be sent.

Usable from a plain script::

    session = HandSession(lambda: open_bus("socketcan", "can0"))
    session.start()
    close_loop(session, lambda sample: my_law(sample.position, sample.velocity), cycles=333 * 60)
"""

from __future__ import annotations

import errno
import math
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum

import can
import numpy as np
from numpy.typing import ArrayLike, NDArray

from allegro_can_driver.protocol import codec
from allegro_can_driver.protocol.bus_errors import BusState, error_classes, next_bus_state
from allegro_can_driver.protocol.conversions import (
    DEFAULT_MAX_TORQUE_NM,
    DEFAULT_PWM_PER_NM,
    MAX_PWM_PER_NM,
    NUM_JOINTS,
    RAD_PER_COUNT,
    SPEC_MAX_TORQUE_NM,
    nm_to_pwm,
)
from allegro_can_driver.protocol.ids import NUM_FINGERS, check_device_id
from allegro_can_driver.velocity import VelocityEstimator
from allegro_description.hand import JointReading
from allegro_description.timing import CONTROL_PERIOD_NS

_ALL_FINGERS = (1 << NUM_FINGERS) - 1
_DRAIN_LIMIT = 100_000
_SERIAL_GRACE = 0.1  # s to wait for the serial answer once the information answer is in
_EPOCH_SLACK = 60.0  # s; frame timestamps further than this from time.time() are not epoch-based


class SessionState(StrEnum):
    """Where the session is."""

    CLOSED = "closed"  # no bus
    IDLE = "idle"  # bus open, hand answered, not streaming
    STREAMING = "streaming"  # position sets arrive, torque is sent
    RECONNECTING = "reconnecting"  # position frames stopped; re-running the start-up sequence
    FAULT = "fault"  # another sender's torque frames: this session sends no torque


class SessionError(RuntimeError):
    """The hand could not be brought up (no answer, bus failure)."""


class SecondSenderError(SessionError):
    """Another program is sending torque frames to this hand: refuse to run."""


@dataclass(frozen=True)
class Bound:
    """The interval a number of the configuration must lie in, and why (README, "Limits")."""

    low: float
    high: float
    unit: str
    why: str
    low_inclusive: bool = False  # (low, high] by default; [low, high] when True

    def __str__(self) -> str:
        return f"{'[' if self.low_inclusive else '('}{self.low:g}, {self.high:g}] {self.unit}"

    def contains(self, value: float) -> bool:
        """True if ``value`` is a finite number inside the interval (NaN and ±inf never are)."""
        if not math.isfinite(value):
            return False
        above = value >= self.low if self.low_inclusive else value > self.low
        return above and value <= self.high

    def check(self, name: str, value: float) -> float:
        """``value`` as a float, or ValueError naming ``name``, the interval and the reason."""
        if not self.contains(value):
            raise ValueError(f"{name} must be in {self} ({self.why}), got {value!r}")
        return float(value)


# Every number that limits the torque or runs a watchdog has an upper bound: a huge value would switch
# the limit or the watchdog off. The reasons are the README's "Limits" section in short.
SESSION_BOUNDS: dict[str, Bound] = {
    "pwm_per_nm": Bound(
        0.0,
        MAX_PWM_PER_NM,
        "PWM/N·m",
        "10x the vendor's 1200; past it every PWM clamp is reached below 0.056 N·m, 8 % of the V4's 0.70 N·m",
    ),
    "max_torque_nm": Bound(0.0, SPEC_MAX_TORQUE_NM, "N·m", "the V4 spec sheet's maximum motor torque"),
    "command_timeout": Bound(0.0, 0.5, "s", "the longest a command may be held before zero torque"),
    "position_timeout": Bound(
        0.0, 1.0, "s", "a hand that stopped streaming gets servo off from the reconnect only after this"
    ),
    "reconnect_period": Bound(
        0.01, 5.0, "s", "faster floods the bus with start-up frames; slower leaves a lost hand alone", True
    ),
    "startup_timeout": Bound(0.0, 10.0, "s", "configure blocks the node's executor for this long at most"),
    "second_sender_listen": Bound(0.0, 1.0, "s", "configure blocks the node's executor for this long", True),
}


@dataclass
class SessionConfig:
    """Parameters of a session; see the README's parameter table for the meaning of each."""

    device_id: int = 0
    pwm_per_nm: float = DEFAULT_PWM_PER_NM
    max_torque_nm: float = DEFAULT_MAX_TORQUE_NM
    command_timeout: float = 0.05
    position_timeout: float = 0.1
    reconnect_period: float = 0.5
    startup_timeout: float = 0.5
    second_sender_listen: float = 0.05
    position_period_ms: int = CONTROL_PERIOD_NS // 1_000_000  # the hand streams one set per control tick
    temperature_period_ms: int = 1000
    status_period_ms: int = 0
    periodic_read_length: int = 6
    info_period: float = 1.0
    velocity_cutoff_hz: float = 60.0

    def validate(self) -> SessionConfig:
        """Return self, or ValueError naming the first bad field."""
        check_device_id(self.device_id)
        for name, bound in SESSION_BOUNDS.items():
            bound.check(name, getattr(self, name))
        for name in ("info_period", "velocity_cutoff_hz"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        if not 1 <= self.position_period_ms <= 100:
            raise ValueError(f"position_period_ms must be 1..100, got {self.position_period_ms}")
        if self.position_timeout < 2 * self.position_period_ms / 1000.0:
            # One late set must not count as a lost hand (each reconnect attempt sends servo off).
            raise ValueError(
                f"position_timeout must be at least two position periods ({2 * self.position_period_ms} ms), "
                f"got {self.position_timeout!r} s"
            )
        for name in ("temperature_period_ms", "status_period_ms"):
            if not 0 <= getattr(self, name) <= 0xFFFF:
                raise ValueError(f"{name} must be 0..65535 ms")
        if self.periodic_read_length not in codec.PERIODIC_READ_LENGTHS:
            raise ValueError(f"periodic_read_length must be 6 or 8, got {self.periodic_read_length}")
        if self.status_period_ms and self.periodic_read_length != 8:
            raise ValueError("status_period_ms needs periodic_read_length 8 (the 6-byte form has no status period)")
        return self


@dataclass(frozen=True)
class JointSample(JointReading):
    """One complete position set: what joint_states publishes.

    stamp: receive time of the set's last frame, seconds since the epoch (python-can clock);
    velocity: filtered differences; effort: N·m actually sent this cycle (after clamps and watchdog).
    """

    cycle: int
    processing_time: float  # s from the set's last frame read to the fourth torque frame sent


@dataclass
class HandInfo:
    """What the hand reported about itself."""

    hardware_version: int | None = None
    firmware_version: int | None = None
    right_hand: bool | None = None
    serial: str | None = None
    palm_temperature: int | None = None
    status: codec.StatusBits | None = None
    joint_temperatures: list[int | None] = field(default_factory=lambda: [None] * NUM_JOINTS)


@dataclass
class SessionStats:
    """Counters since the session was made (never reset, so rates can be differenced)."""

    frames_received: int = 0
    position_frames: int = 0
    position_sets: int = 0
    incomplete_sets: int = 0
    torque_frames_sent: int = 0
    zero_torque_cycles: int = 0  # cycles sent as zero because the command was missing or stale
    skipped_torque_sets: int = 0  # backlog sets within half a period of an identical burst: not resent
    enobufs: int = 0
    send_errors: int = 0  # all failed sends, ENOBUFS included
    receive_errors: int = 0
    error_frames: int = 0
    second_sender_frames: int = 0
    foreign_host_frames: int = 0  # servo/periodic-read frames from another host program
    own_echo_frames: int = 0  # our own frames handed back by the adapter (gs_usb echo, is_rx False): ignored
    bus_offs: int = 0  # times the controller went bus-off (each one re-opens the bus)
    position_losses: int = 0
    reconnect_attempts: int = 0
    reconnects: int = 0  # losses recovered
    error_classes: Counter[str] = field(default_factory=Counter)  # SocketCAN error-frame classes seen
    bus_state: BusState = BusState.ACTIVE
    rejected: Counter[str] = field(default_factory=Counter)
    last_error: str = ""


class HandSession:
    """Start-up, streaming, torque, watchdogs and reconnect for one V4 hand on one python-can bus (a Hand)."""

    def __init__(
        self,
        bus: can.BusABC | Callable[[], can.BusABC],
        config: SessionConfig | None = None,
        clock: Callable[[], float] = time.monotonic,
        wall_clock: Callable[[], float] = time.time,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.config = (config or SessionConfig()).validate()
        self._factory: Callable[[], can.BusABC] | None
        if isinstance(bus, can.BusABC):
            self._factory, self.bus = None, bus
        else:
            self._factory, self.bus = bus, None
        self._clock = clock
        self._wall = wall_clock  # the epoch clock the bus timestamps are on (injected in tests)
        self._sleep = sleep
        self.state = SessionState.CLOSED if self.bus is None else SessionState.IDLE
        self.fault = ""
        self.hand = HandInfo()
        self.stats = SessionStats()
        self._decoder = codec.FrameDecoder(self.config.device_id)
        self._dev = self.config.device_id
        self._counts = [0] * NUM_JOINTS
        self._mask = 0
        self._set_start = 0.0  # bus timestamp of the first frame of the set being assembled
        # The four frames of one cycle leave the hand back to back (≈ 0.5 ms at 1 Mbit/s); a set that
        # mixes two cycles despite the finger order (four or more frames lost in a row) spans more than
        # a period. One period, not less: an emulated hand under software emulation (the vcan guest)
        # spreads its four sends over milliseconds.
        self._set_window = self.config.position_period_ms / 1000.0
        self._cycle = 0
        self._velocity = VelocityEstimator(
            NUM_JOINTS, self.config.position_period_ms / 1000.0, self.config.velocity_cutoff_hz
        )
        self._zero_frames = self._torque_frames(np.zeros(NUM_JOINTS, dtype=np.int64))
        # (frames, applied N·m, monotonic time) swapped atomically by write from any thread.
        self._command: tuple[list[can.Message], NDArray[np.float64], float] | None = None
        self._last_set_time = 0.0
        self._last_attempt = -math.inf
        self._last_info_request = 0.0
        self._bus_broken = False
        self._bus_idle = True
        self._last_frame_stamp = 0.0
        self._min_burst_gap = 0.5 * self.config.position_period_ms / 1000.0
        self._last_burst = -math.inf
        self._last_frames: list[can.Message] | None = None
        self.processing_times: deque[float] = deque(maxlen=4000)
        self._lock = threading.Lock()  # serialises sends from read() and stop()

    # ---- commands -----------------------------------------------------------------------------
    def write(self, effort_nm: ArrayLike, now: float | None = None) -> NDArray[np.float64]:
        """Hand.write: store 16 torques [N·m] (driver order) to send from the next cycle; returns what will be sent.

        The frames are built here, not in the cycle, so the cycle only sends. ValueError (and the
        previous command kept) for a wrong shape or a non-finite value.
        """
        effort = np.asarray(effort_nm, dtype=np.float64)
        if effort.shape == (NUM_JOINTS,) and not np.all(np.isfinite(effort)):
            raise ValueError("torques must be finite")  # refused, previous kept (nm_to_pwm would saturate ±inf)
        pwm = nm_to_pwm(effort, self.config.pwm_per_nm, self.config.max_torque_nm)
        applied = pwm / self.config.pwm_per_nm
        self._command = (self._torque_frames(pwm), applied, self._clock() if now is None else now)
        return applied

    def command_age(self, now: float | None = None) -> float:
        """Seconds since the stored command was set (inf when there is none)."""
        command = self._command
        if command is None:
            return math.inf
        return (self._clock() if now is None else now) - command[2]

    def _torque_frames(self, pwm: NDArray[np.int64]) -> list[can.Message]:
        return [codec.encode_set_torque(f, pwm[4 * f : 4 * f + 4].tolist(), self._dev) for f in range(NUM_FINGERS)]

    # ---- bring-up and shutdown ------------------------------------------------------------------
    def open(self) -> None:
        """Open (or reuse) the bus, drain it, check for another sender, servo off, read info and serial.

        SecondSenderError if another program's torque frames are on the bus; SessionError if the hand
        does not answer the information and serial requests within ``startup_timeout``.
        """
        if self.bus is None or self._bus_broken:
            self._reopen_bus()
        self._drain()
        self._listen_for_second_sender(self.config.second_sender_listen)
        self._send(codec.encode_servo_off(self._dev))
        self.hand.serial = None
        self.hand.hardware_version = None
        deadline = self._clock() + self.config.startup_timeout
        retried = False
        self._send(codec.encode_request(codec.MessageId.INFORMATION, self._dev))
        self._send(codec.encode_request(codec.MessageId.SERIAL, self._dev))
        info_at: float | None = None
        while self.hand.serial is None or self.hand.hardware_version is None:
            now = self._clock()
            if self.hand.hardware_version is not None:
                info_at = now if info_at is None else info_at
                if now - info_at > _SERIAL_GRACE:
                    # The hand answered information: it is there. A missing serial is reported, not fatal.
                    self.stats.last_error = "the hand did not answer the serial request"
                    break
            if now >= deadline:
                raise SessionError(
                    f"the hand (device {self._dev}) did not answer the information request within "
                    f"{self.config.startup_timeout} s: is it powered and is the bus at 1 Mbit/s?"
                )
            if not retried and now >= deadline - self.config.startup_timeout / 2:
                # One retry: the first request can be lost while a hand is still booting.
                retried = True
                self._send(codec.encode_request(codec.MessageId.INFORMATION, self._dev))
                self._send(codec.encode_request(codec.MessageId.SERIAL, self._dev))
            self._receive_one(min(0.01, deadline - now))
            if self.state is SessionState.FAULT:
                raise SecondSenderError(self.fault)
        self.state = SessionState.IDLE

    def start_streaming(self) -> None:
        """Listen before talking, then set periodic read (positions every position_period_ms) and servo on.

        The socket is drained first (a stream a crashed process left running, frames queued since
        :meth:`open`) and the bus is listened to for ``second_sender_listen`` again: another
        program may have taken the hand since :meth:`open` (SecondSenderError, nothing sent).
        Commands start at zero.
        """
        if self.state is SessionState.FAULT:
            raise SecondSenderError(self.fault)
        if self.bus is None:
            raise SessionError("open() the session first")
        self._drain()
        self._listen_for_second_sender(self.config.second_sender_listen)
        self._send_startup_streaming()
        now = self._clock()
        self._last_set_time = now
        self._last_info_request = now
        self.state = SessionState.STREAMING

    def start(self) -> None:
        """The whole start-up sequence: :meth:`open` then :meth:`start_streaming`."""
        self.open()
        self.start_streaming()

    def stop(self) -> None:
        """Zero torque, servo off, all periodic reads off. Best effort: send failures are counted."""
        self._command = None
        if self.bus is None:
            return
        self._mask = 0
        if self.state is SessionState.FAULT:
            # Another program drives the hand: zero torque, servo off or streaming off from us would
            # interfere with it (the periodic-read setting is the hand's, not ours). Send nothing.
            return
        for frame in self._zero_frames:
            self._send(frame)
        self._send(codec.encode_servo_off(self._dev))
        self._send(self._periodic_read(0, 0, 0))
        self.state = SessionState.IDLE

    def close(self) -> None:
        """Stop, then shut the bus down if this session opened it."""
        try:
            if self.bus is not None and self.state in (SessionState.STREAMING, SessionState.RECONNECTING):
                self.stop()
        finally:
            if self._factory is not None and self.bus is not None:
                self.bus.shutdown()
                self.bus = None
                self.state = SessionState.CLOSED

    def reset_fault(self) -> None:
        """Leave FAULT (the caller has made sure the other sender is gone); open() re-checks."""
        if self.state is SessionState.FAULT:
            self.state = SessionState.IDLE
            self.fault = ""

    # ---- the cycle --------------------------------------------------------------------------------
    def read(self, timeout: float = 0.0) -> JointSample | None:
        """Hand.read: read frames for up to ``timeout`` s; return the first complete position set, or None.

        Sends the cycle's four torque frames before returning the sample. Also runs the watchdogs:
        position loss → RECONNECTING and periodic re-runs of the start-up sequence.
        """
        deadline = self._clock() + timeout
        while True:
            now = self._clock()
            self._watchdogs(now)
            remaining = deadline - now
            if remaining < 0.0:
                return None
            sample = self._receive_one(remaining)
            if sample is not None:
                return sample

    def _receive_one(self, timeout: float) -> JointSample | None:
        if self.bus is None:
            self._sleep(max(0.0, min(timeout, 0.01)))
            return None
        try:
            msg = self.bus.recv(timeout=max(0.0, timeout))
        except (can.CanError, OSError) as exc:
            self.stats.receive_errors += 1
            self.stats.last_error = f"receive: {exc}"
            self._bus_broken = True
            self._bus_idle = True  # nothing is coming from a broken bus
            self._sleep(0.005)  # a broken socket fails at once; do not spin
            return None
        if msg is None:
            self._bus_idle = True
            return None
        self._bus_idle = False
        return self._handle(msg)

    def _handle(self, msg: can.Message) -> JointSample | None:
        started = time.perf_counter()
        self.stats.frames_received += 1
        self._last_frame_stamp = msg.timestamp
        if msg.is_rx is False and getattr(self.bus, "echoes_own_frames", False):
            # An adapter's echo of a frame this session sent (gs_usb hands them back): not a second sender.
            # Only there: SocketCAN flags every frame of a local socket is_rx False (MSG_DONTROUTE), and
            # another local program's torque frames are exactly what must be seen.
            self.stats.own_echo_frames += 1
            return None
        if msg.is_error_frame:
            self.stats.error_frames += 1
            classes = error_classes(msg.arbitration_id)
            self.stats.error_classes.update(classes)
            previous = self.stats.bus_state
            self.stats.bus_state = next_bus_state(previous, msg.arbitration_id, bytes(msg.data))
            self.stats.last_error = f"error frame: {', '.join(classes) or 'unspecified'}"
            if self.stats.bus_state is BusState.BUS_OFF and previous is not BusState.BUS_OFF:
                self._on_bus_off()
            return None
        frame = self._decoder.decode(msg)
        if frame is None:
            self.stats.rejected = self._decoder.rejected
            return None
        if isinstance(frame, codec.Position):
            return self._on_position(frame, msg.timestamp, started)
        if isinstance(frame, codec.SetTorque):
            self._on_second_sender(msg)
        elif isinstance(frame, codec.Temperature):
            self.hand.joint_temperatures[4 * frame.finger : 4 * frame.finger + 4] = list(frame.celsius)
        elif isinstance(frame, codec.Status):
            self.hand.status = frame.bits
        elif isinstance(frame, codec.Information):
            self.hand.hardware_version = frame.hardware_version
            self.hand.firmware_version = frame.firmware_version
            self.hand.right_hand = frame.right_hand
            self.hand.palm_temperature = frame.palm_temperature
            self.hand.status = frame.status
        elif isinstance(frame, codec.Serial):
            self.hand.serial = frame.text
        elif isinstance(frame, codec.ServoOn | codec.ServoOff | codec.SetPeriodicRead | codec.Config):
            self.stats.foreign_host_frames += 1
        return None

    def _on_position(self, frame: codec.Position, stamp: float, started: float) -> JointSample | None:
        self.stats.position_frames += 1
        bit = 1 << frame.finger
        if self._mask and (self._mask >= bit or abs(stamp - self._set_start) > self._set_window):
            # The V4 sends the four frames of a cycle back to back in finger order. A finger that is
            # not after every finger of the set so far (the same one again, or the next cycle's
            # first), or a frame more than a period after the set's first one (bus timestamps),
            # means a frame was lost or delayed: the partial set is dropped and counted, never mixed.
            self.stats.incomplete_sets += 1
            self._mask = 0
        if not self._mask:
            self._set_start = stamp
        self._counts[4 * frame.finger : 4 * frame.finger + 4] = frame.counts
        self._mask |= bit
        if self._mask != _ALL_FINGERS:
            return None
        self._mask = 0
        now = self._clock()
        self._last_set_time = now
        if self.state is SessionState.RECONNECTING:
            if self._bus_broken:
                return None  # bus-off or a failed socket: the bus is re-opened and the start-up re-run first
            self.stats.reconnects += 1
            self.state = SessionState.STREAMING
        if self.state is not SessionState.STREAMING:
            return None
        wall = self._wall()
        if abs(wall - stamp) > _EPOCH_SLACK:
            stamp = wall  # this interface's timestamps are not on the epoch clock: use the host's
        command = self._command
        if command is not None and now - command[2] <= self.config.command_timeout:
            frames, effort = command[0], command[1]
        else:
            frames, effort = self._zero_frames, np.zeros(NUM_JOINTS)
            self.stats.zero_torque_cycles += 1
        if frames is self._last_frames and now - self._last_burst < self._min_burst_gap:
            # Catching up on a backlog of sets after a host stall, with no new command since the last
            # burst: repeating the same frames would only flood the bus (ENOBUFS). The hand keeps them.
            self.stats.skipped_torque_sets += 1
        else:
            self._last_burst = now
            self._last_frames = frames
            for torque in frames:
                self._send(torque)
        processing = time.perf_counter() - started
        self.processing_times.append(processing)
        self.stats.position_sets += 1
        self._cycle += 1
        position = np.asarray(self._counts, dtype=np.float64) * RAD_PER_COUNT
        velocity = self._velocity.update(position, stamp)
        return JointSample(stamp, position, velocity, effort, cycle=self._cycle, processing_time=processing)

    def _on_second_sender(self, msg: can.Message) -> None:
        self.stats.second_sender_frames += 1
        if self.state is not SessionState.FAULT:
            self.fault = (
                f"another sender's set-torque frame 0x{msg.arbitration_id:03X} is on the bus: "
                "refusing to send torque (stop the other program, then reactivate)"
            )
            self.state = SessionState.FAULT
            self._command = None

    def _on_bus_off(self) -> None:
        # The controller left the bus: nothing we send arrives. Drop the command (stale by the time the
        # bus is back), re-open the bus and re-run the start-up as after a position loss (README).
        self.stats.bus_offs += 1
        self._bus_broken = True
        if self.state is SessionState.STREAMING:
            self.stats.position_losses += 1
            self._enter_reconnecting("the CAN controller went bus-off")

    def _enter_reconnecting(self, why: str) -> None:
        self.stats.last_error = why
        self.state = SessionState.RECONNECTING
        self._command = None  # commands from before the loss are stale by definition
        self._velocity.reset()
        self._mask = 0
        self._last_attempt = -math.inf

    # ---- watchdogs and reconnect ----------------------------------------------------------------------
    def _watchdogs(self, now: float) -> None:
        # A host stall leaves frames queued in the socket: that is not a lost hand. Only judge the
        # position watchdog once caught up (bus idle, or the last frame read is recent).
        caught_up = self._bus_idle or self._wall() - self._last_frame_stamp < self.config.position_timeout / 2
        if self.state is SessionState.STREAMING:
            if caught_up and now - self._last_set_time > self.config.position_timeout:
                self.stats.position_losses += 1
                self._enter_reconnecting(f"no position set for {now - self._last_set_time:.3f} s")
            elif self.config.info_period and now - self._last_info_request >= self.config.info_period:
                # Information carries the status bits and the palm temperature.
                self._last_info_request = now
                self._send(codec.encode_request(codec.MessageId.INFORMATION, self._dev))
        if self.state is SessionState.RECONNECTING and now - self._last_attempt >= self.config.reconnect_period:
            self._last_attempt = now
            self.stats.reconnect_attempts += 1
            if self._bus_broken:
                try:
                    self._reopen_bus()
                except (can.CanError, OSError, ValueError) as exc:
                    self.stats.last_error = f"reopen: {exc}"
                    return
            # No drain here: whatever is queued is read by read() as usual (a set in it is a sample).
            self._send(codec.encode_servo_off(self._dev))
            self._send(codec.encode_request(codec.MessageId.INFORMATION, self._dev))
            self._send_startup_streaming()

    def _send_startup_streaming(self) -> None:
        c = self.config
        self._send(self._periodic_read(c.position_period_ms, c.temperature_period_ms, c.status_period_ms))
        self._send(codec.encode_servo_on(self._dev))
        self._velocity.reset()
        self._mask = 0
        self._last_frames = None  # the first burst after (re)start is always sent

    def _periodic_read(self, position_ms: int, temperature_ms: int, status_ms: int) -> can.Message:
        return codec.encode_set_periodic_read(
            position_ms, 0, temperature_ms, status_ms, device_id=self._dev, length=self.config.periodic_read_length
        )

    # ---- bus plumbing -------------------------------------------------------------------------------
    def _reopen_bus(self) -> None:
        if self._factory is None:
            if self.bus is None:
                raise SessionError("no bus")
            self._bus_broken = False  # a bus we were given cannot be reopened; keep using it
            return
        if self.bus is not None:
            try:
                self.bus.shutdown()
            except (can.CanError, OSError) as exc:
                self.stats.last_error = f"shutdown: {exc}"
        self.bus = None
        self.bus = self._factory()
        self._bus_broken = False
        self.stats.bus_state = BusState.ACTIVE  # a fresh socket (and controller restart): the old state is gone
        if self.state is SessionState.CLOSED:
            self.state = SessionState.IDLE

    def _drain(self) -> None:
        assert self.bus is not None
        for _ in range(_DRAIN_LIMIT):
            try:
                msg = self.bus.recv(timeout=0.0)
            except (can.CanError, OSError) as exc:
                self.stats.receive_errors += 1
                self.stats.last_error = f"receive: {exc}"
                return
            if msg is None:
                return
            self._handle(msg)  # still watch for torque frames of another sender while draining

    def _listen_for_second_sender(self, duration: float) -> None:
        deadline = self._clock() + duration
        while (remaining := deadline - self._clock()) > 0.0:
            self._receive_one(remaining)
        if self.state is SessionState.FAULT:
            raise SecondSenderError(self.fault)

    def _send(self, msg: can.Message) -> bool:
        bus = self.bus
        if bus is None:
            return False
        try:
            with self._lock:
                bus.send(msg)
        except (can.CanError, OSError) as exc:
            self.stats.send_errors += 1
            code = getattr(exc, "error_code", None) or getattr(exc, "errno", None)
            if code == errno.ENOBUFS or "No buffer space" in str(exc):
                # txqueuelen too small (default 10): the frame is dropped, the next cycle sends fresh ones.
                self.stats.enobufs += 1
            self.stats.last_error = f"send 0x{msg.arbitration_id:03X}: {exc}"
            return False
        if msg.arbitration_id >> 2 in codec.TORQUE_MESSAGE_IDS:
            self.stats.torque_frames_sent += 1
        return True

    # ---- figures ---------------------------------------------------------------------------------------
    def processing_percentiles(self) -> tuple[float, float]:
        """(p50, p99) of the per-cycle processing time [s] over the recent cycles (nan if none)."""
        if not self.processing_times:
            return math.nan, math.nan
        values = np.fromiter(self.processing_times, dtype=np.float64)
        return float(np.percentile(values, 50)), float(np.percentile(values, 99))
