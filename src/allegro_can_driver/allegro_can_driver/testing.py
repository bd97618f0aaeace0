"""A queued bus on a manual clock, for deterministic tests of the session (no threads, no wall time).

Also :func:`emulated_driver_parameters`, the driver node's parameters for a test on a private
virtual bus with the emulated hand in the node.

:class:`ScriptedBus` is a python-can bus whose frames arrive at scheduled times of a
:class:`ManualClock`; ``recv(timeout)`` advances that clock to the next arrival (or by the timeout),
so a test runs hours of bus time in milliseconds and nothing depends on the machine's load.
:class:`ScriptedHand` is the minimum of a V4 on it: it answers the information and serial requests
and, once periodic read is set, streams position sets every period, with faults the test asks for
(a lost frame, a frame delayed into the next cycle, a stall of the stream). Position counts carry
their cycle number (finger f of cycle n reports counts (n, f, n, f)), so a sample that mixes two
cycles is visible in its positions.
"""

from __future__ import annotations

import heapq
import itertools
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import can

from allegro_can_driver.protocol import codec
from allegro_can_driver.protocol.conversions import RAD_PER_COUNT
from allegro_can_driver.protocol.ids import NUM_FINGERS, MessageId, split_id
from allegro_description.timing import CONTROL_PERIOD

EPOCH = 1.7e9  # the wall clock of a ManualClock = EPOCH + its monotonic time


class ManualClock:
    """Monotonic and wall time that only move when told to (``sleep``, or a ScriptedBus waiting)."""

    def __init__(self, start: float = 100.0) -> None:
        self.t = start

    def monotonic(self) -> float:
        return self.t

    def wall(self) -> float:
        return EPOCH + self.t

    def sleep(self, seconds: float) -> None:
        self.t += max(0.0, seconds)


class ScriptedBus(can.BusABC):
    """Frames scheduled at clock times; ``recv`` moves the clock; every send is recorded with its time."""

    def __init__(self, clock: ManualClock, channel: str = "scripted") -> None:
        super().__init__(channel=channel)
        self.clock = clock
        self._queue: list[tuple[float, int, can.Message]] = []
        self._order = itertools.count()
        self.sent: list[tuple[float, can.Message]] = []
        self.on_send: list[Callable[[can.Message], None]] = []
        self.sources: list[Callable[[float], None]] = []  # called with a horizon: schedule frames up to it
        self.send_error: Callable[[can.Message], Exception | None] | None = None
        self.closed = False

    def schedule(self, msg: can.Message, at: float) -> None:
        """The frame arrives at clock time ``at``; its timestamp is the wall time of its arrival."""
        msg.timestamp = EPOCH + at
        heapq.heappush(self._queue, (at, next(self._order), msg))

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if self.closed:
            raise can.CanOperationError("the bus was shut down")
        horizon = self.clock.t + (1.0 if timeout is None else max(0.0, timeout))
        for source in self.sources:
            source(horizon)
        if self._queue and self._queue[0][0] <= horizon:
            at, _, msg = heapq.heappop(self._queue)
            self.clock.t = max(self.clock.t, at)
            return msg
        self.clock.t = horizon + 1e-6  # real waiting always takes a little longer than asked
        return None

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self.closed:
            raise can.CanOperationError("the bus was shut down")
        if self.send_error is not None:
            error = self.send_error(msg)
            if error is not None:
                raise error
        self.sent.append((self.clock.t, msg))
        for hook in self.on_send:
            hook(msg)

    def shutdown(self) -> None:
        self.closed = True
        super().shutdown()

    # ---- what the tests read ---------------------------------------------------------------------
    def pending(self) -> int:
        """Frames that have arrived (by the clock) and wait to be read."""
        for source in self.sources:
            source(self.clock.t)
        return sum(1 for at, _, _ in self._queue if at <= self.clock.t)

    def sent_ids(self) -> list[int]:
        """Message ids (device bits removed) of every frame sent, in order."""
        return [split_id(m.arbitration_id)[0] for _, m in self.sent]

    def torque_frames(self) -> list[tuple[float, codec.SetTorque]]:
        """(time, decoded frame) of every set-torque frame sent."""
        out = []
        for t, m in self.sent:
            frame = codec.decode(m, split_id(m.arbitration_id)[1])
            if isinstance(frame, codec.SetTorque):
                out.append((t, frame))
        return out


@dataclass
class ScriptedHand:
    """A V4 on a ScriptedBus: answers requests, streams position sets with scripted faults."""

    bus: ScriptedBus
    device_id: int = 0
    period: float = CONTROL_PERIOD
    frame_gap: float = 0.00013  # s between the four frames of a set (≈ one 8-byte frame at 1 Mbit/s)
    answer_delay: float = 0.0005
    lost: set[tuple[int, int]] = field(default_factory=set)  # (cycle, finger) never sent
    delayed: dict[tuple[int, int], float] = field(default_factory=dict)  # (cycle, finger): extra delay [s]
    stalled: tuple[int, int] | None = None  # cycles [first, last) not sent (the stream stalls)
    cycle: int = 0  # cycles streamed so far
    streaming: bool = False
    servo_on: bool = False
    torque_frames: int = 0
    _next_at: float = 0.0

    def __post_init__(self) -> None:
        self.bus.on_send.append(self._on_host_frame)
        self.bus.sources.append(self._stream_until)

    def start_streaming(self, at: float | None = None) -> None:
        """Stream as if periodic read had been set (a stream left running by another process)."""
        self.streaming = True
        self._next_at = self.bus.clock.t if at is None else at

    def _on_host_frame(self, msg: can.Message) -> None:
        frame = codec.decode(msg, self.device_id)
        now = self.bus.clock.t
        if isinstance(frame, codec.Request) and frame.message_id == MessageId.INFORMATION:
            answer = codec.encode_information(
                0x0400, 0x0100, True, 30, 1 if self.servo_on else 0, device_id=self.device_id
            )
            self.bus.schedule(answer, now + self.answer_delay)
        elif isinstance(frame, codec.Request) and frame.message_id == MessageId.SERIAL:
            self.bus.schedule(codec.encode_serial("SCRIPTED", self.device_id), now + self.answer_delay)
        elif isinstance(frame, codec.SetPeriodicRead):
            if frame.position_ms and not self.streaming:
                self.start_streaming(now + frame.position_ms / 1000.0)
            elif not frame.position_ms:
                self.streaming = False
        elif isinstance(frame, codec.ServoOn):
            self.servo_on = True
        elif isinstance(frame, codec.ServoOff):
            self.servo_on = False
        elif isinstance(frame, codec.SetTorque):
            self.torque_frames += 1

    def _stream_until(self, horizon: float) -> None:
        while self.streaming and self._next_at <= horizon:
            n, t = self.cycle, self._next_at
            self.cycle += 1
            self._next_at += self.period
            if self.stalled is not None and self.stalled[0] <= n < self.stalled[1]:
                continue
            for f in range(NUM_FINGERS):
                if (n, f) in self.lost:
                    continue
                msg = codec.encode_position(f, cycle_counts(n, f), self.device_id)
                self.bus.schedule(msg, t + f * self.frame_gap + self.delayed.get((n, f), 0.0))


def cycle_counts(cycle: int, finger: int) -> list[int]:
    """The encoder counts ScriptedHand sends for finger f in cycle n."""
    return [cycle % 32768, finger, cycle % 32768, finger]


def sample_cycles(position: list[float] | tuple[float, ...]) -> set[int]:
    """The cycle numbers a sample's 16 positions come from (one element unless cycles were mixed)."""
    counts = [round(q / RAD_PER_COUNT) for q in position]
    return {counts[4 * f] for f in range(NUM_FINGERS)} | {counts[4 * f + 2] for f in range(NUM_FINGERS)}


def emulated_driver_parameters(channel_prefix: str, **extra: Any) -> dict[str, Any]:
    """Driver node parameters: python-can's virtual bus on a channel of its own, the emulated hand in the node.

    position_timeout 1 s: the in-process emulated hand stalls with the driver on a shared machine.
    """
    return {
        "interface": "virtual",
        "channel": f"{channel_prefix}-{uuid.uuid4().hex[:8]}",
        "emulate_hand": True,
        "position_timeout": 1.0,
        **extra,
    }
