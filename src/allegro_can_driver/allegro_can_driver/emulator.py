"""An emulated Allegro Hand V4 on a python-can bus, at the CAN level.

It answers the information, serial, position and temperature RTR requests, streams what the
periodic-read setting asks for (positions every 3 ms by default from the driver), obeys servo on/off
and integrates a simple joint model from the torques it receives: per joint
I·q̈ = τ − b·q̇ with τ = PWM / pwm_per_nm while the servo is on, hard stops at the vendor joint
limits, integrated exactly over each elapsed interval (stable for any step). It never obeys the
config message (it counts it). :meth:`EmulatedHand.unplug` / :meth:`power_cycle` model a cable drop
and a hand reset for reconnect tests.

Run alone: ``python -m allegro_can_driver.emulator --interface socketcan --channel vcan0``.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import signal
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from types import FrameType

import can
import numpy as np
from numpy.typing import NDArray

from allegro_can_driver.bus import open_bus
from allegro_can_driver.protocol import codec
from allegro_can_driver.protocol.conversions import DEFAULT_PWM_PER_NM, NUM_JOINTS, RAD_PER_COUNT, rad_to_counts
from allegro_can_driver.protocol.ids import NUM_FINGERS, MessageId
from allegro_description.geometry import joint_limits

# A relaxed, open posture inside every joint's limits (rad), driver order.
DEFAULT_POSTURE = (0.0, 0.3, 0.3, 0.3) * 3 + (0.8, 0.3, 0.3, 0.3)


@dataclass
class JointModel:
    """Per-joint reflected inertia [kg·m²] and viscous damping [N·m·s/rad] of the emulated hand."""

    inertia: float = 2.0e-4
    damping: float = 0.05
    pwm_per_nm: float = DEFAULT_PWM_PER_NM


@dataclass
class EmulatorStats:
    """What the emulated hand has sent, and the frames it decoded by kind (``received[codec.SetTorque]``).

    Every decoded kind is acted on except ``codec.Config`` (ignored, as the V4 has no use for it here);
    ``codec.Request`` frames are answered.
    """

    position_sets_sent: int = 0
    received: Counter[type] = field(default_factory=Counter)
    rejected: Counter[str] = field(default_factory=Counter)


class EmulatedHand:
    """A V4 hand on a python-can bus, served by its own thread (``start``/``stop``)."""

    def __init__(
        self,
        bus: can.BusABC,
        device_id: int = 0,
        *,
        model: JointModel | None = None,
        posture: tuple[float, ...] = DEFAULT_POSTURE,
        serial: str = "EMU00001",
        right_hand: bool = True,
        hardware_version: int = 0x0400,
        firmware_version: int = 0x0100,
        temperature: int = 32,
        answer_serial: bool = True,
    ) -> None:
        self.bus = bus
        if hasattr(bus, "preserve_timestamps"):
            # python-can's virtual bus stamps frames when they are sent; a thread switch between the four
            # frames of a set would then spread them over milliseconds. The hand stamps them itself,
            # back to back as on the wire (what SocketCAN's receive timestamps show on a real bus).
            bus.preserve_timestamps = True
        self.device_id = device_id
        self.model = model or JointModel()
        self.serial = serial
        self.right_hand = right_hand
        self.hardware_version = hardware_version
        self.firmware_version = firmware_version
        self.temperature = temperature
        self.answer_serial = answer_serial  # False: a firmware that ignores the serial request
        self.stats = EmulatorStats()
        limits = np.array(joint_limits(), dtype=np.float64)
        self.lower, self.upper = limits[:, 0], limits[:, 1]
        self._posture = np.clip(np.asarray(posture, dtype=np.float64), self.lower, self.upper)
        self.q = self._posture.copy()
        self.dq = np.zeros(NUM_JOINTS)
        self.pwm = np.zeros(NUM_JOINTS, dtype=np.int64)
        self.servo_on = False
        self.periods_ms = [0, 0, 0, 0]  # position, imu, temperature, status
        self.connected = True
        self._decoder = codec.FrameDecoder(device_id)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._next = [math.inf] * 4

    # ---- control from tests and scripts ----------------------------------------------------------
    def start(self) -> None:
        """Serve the bus from a daemon thread."""
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="allegro-emulator", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop serving (the bus stays open; the caller owns it)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def unplug(self) -> None:
        """Cable drop: send nothing and hear nothing until :meth:`plug`."""
        self.connected = False

    def plug(self) -> None:
        """Cable back: the hand carries on with its previous settings."""
        self.connected = True

    def power_cycle(self) -> None:
        """Reset: servo off, streaming off, zero torque, joints at rest (a driver must re-run start-up)."""
        with self._lock:
            self.servo_on = False
            self.periods_ms = [0, 0, 0, 0]
            self._next = [math.inf] * 4
            self.pwm[:] = 0
            self.dq[:] = 0.0

    def joint_torque(self) -> NDArray[np.float64]:
        """Torque [N·m] the joints feel now (zero with the servo off)."""
        if not self.servo_on:
            return np.zeros(NUM_JOINTS)
        return self.pwm / self.model.pwm_per_nm

    def status_bits(self) -> int:
        """Status byte: only bit 0 (servo on) is ever set by the emulator."""
        return 0x01 if self.servo_on else 0x00

    # ---- the serving loop ---------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            now = time.monotonic()
            with self._lock:
                due = min(self._next)
            timeout = min(0.05, max(0.0, due - now))
            try:
                msg = self.bus.recv(timeout=timeout)
                # Handle everything already queued before the next emission: a hand that falls
                # behind must not answer requests (or "streaming off") seconds late.
                while msg is not None:
                    if self.connected:
                        self._handle(msg)
                    msg = self.bus.recv(timeout=0.0)
            except (can.CanError, OSError):
                time.sleep(0.01)
                continue
            self._emit_due(time.monotonic())

    def _emit_due(self, now: float) -> None:
        with self._lock:
            for stream in range(4):
                if now < self._next[stream]:
                    continue
                period = self.periods_ms[stream] / 1000.0
                if stream == 0:
                    # The model runs on the hand's clock: one period per position set, also when the
                    # host made this thread late and the sets go out in a burst.
                    self.step(period)
                if self.connected:
                    self._emit(stream)
                self._next[stream] += period
                if now - self._next[stream] > 20 * period:
                    # Far behind (a stall of the machine): resynchronise instead of bursting.
                    self._next[stream] = now + period

    def _emit(self, stream: int) -> None:
        dev = self.device_id
        if stream == 0:
            counts = rad_to_counts(self.q)
            stamp = time.time()
            for f in range(NUM_FINGERS):
                msg = codec.encode_position(f, counts[4 * f : 4 * f + 4].tolist(), dev)
                self._send(msg, stamp)  # one stamp for the set: never later than the frame really left
            self.stats.position_sets_sent += 1
        elif stream == 1:
            self._send(codec.encode_imu((0, 0, 0, 0x4000), dev))  # identity quaternion, 1.0 = 2^14
        elif stream == 2:
            for f in range(NUM_FINGERS):
                self._send(codec.encode_temperature(f, (self.temperature,) * 4, dev))
        else:
            self._send(codec.encode_status(self.status_bits(), dev))

    def step(self, dt: float) -> None:
        """Advance the joint model by dt [s] under the current torques."""
        if dt <= 0.0:
            return
        tau = self.joint_torque()
        b, inertia = self.model.damping, self.model.inertia
        # Exact solution of I·v' = τ − b·v over dt with τ constant.
        decay = math.exp(-b / inertia * dt)
        v_inf = tau / b
        v_new = v_inf + (self.dq - v_inf) * decay
        self.q = self.q + v_inf * dt + (self.dq - v_inf) * (inertia / b) * (1.0 - decay)
        self.dq = v_new
        hit = (self.q < self.lower) | (self.q > self.upper)
        self.q = np.clip(self.q, self.lower, self.upper)
        self.dq[hit] = 0.0

    def _handle(self, msg: can.Message) -> None:
        frame = self._decoder.decode(msg)
        if frame is None:
            self.stats.rejected = self._decoder.rejected
            return
        dev = self.device_id
        with self._lock:
            self.stats.received[type(frame)] += 1
            if isinstance(frame, codec.SetTorque):
                self.pwm[4 * frame.finger : 4 * frame.finger + 4] = frame.pwm
            elif isinstance(frame, codec.ServoOn):
                self.servo_on = True
            elif isinstance(frame, codec.ServoOff):
                self.servo_on = False
                self.pwm[:] = 0
            elif isinstance(frame, codec.SetPeriodicRead):
                self._set_periods([frame.position_ms, frame.imu_ms, frame.temperature_ms, frame.status_ms])
            elif isinstance(frame, codec.Request):
                self._answer(frame.message_id, dev)

    def _set_periods(self, periods: list[int]) -> None:
        now = time.monotonic()
        self.periods_ms = periods
        self._next = [now + p / 1000.0 if p else math.inf for p in periods]

    def _answer(self, message_id: int, dev: int) -> None:
        if message_id == MessageId.INFORMATION:
            self._send(
                codec.encode_information(
                    self.hardware_version,
                    self.firmware_version,
                    self.right_hand,
                    self.temperature,
                    self.status_bits(),
                    device_id=dev,
                )
            )
        elif message_id == MessageId.SERIAL:
            if self.answer_serial:
                self._send(codec.encode_serial(self.serial, dev))
        elif MessageId.POSITION_0 <= message_id <= MessageId.POSITION_3:
            f = message_id - MessageId.POSITION_0
            self._send(codec.encode_position(f, rad_to_counts(self.q[4 * f : 4 * f + 4]).tolist(), dev))
        else:
            f = message_id - MessageId.TEMPERATURE_0
            self._send(codec.encode_temperature(f, (self.temperature,) * 4, dev))

    def _send(self, msg: can.Message, stamp: float | None = None) -> None:
        msg.timestamp = time.time() if stamp is None else stamp
        # A real hand does not report its own transmit failures either.
        with contextlib.suppress(can.CanError, OSError):
            self.bus.send(msg)

    @property
    def position_resolution(self) -> float:
        """Radians per encoder count."""
        return RAD_PER_COUNT


def main(argv: list[str] | None = None) -> None:
    """Console script ``emulator``: serve an emulated hand until SIGINT/SIGTERM."""
    parser = argparse.ArgumentParser(description="Emulated Allegro Hand V4 on a CAN bus")
    parser.add_argument("--interface", default="socketcan", help="python-can interface (never a network-multicast one)")
    parser.add_argument("--channel", default="vcan0")
    parser.add_argument("--device-id", type=int, default=0)
    parser.add_argument("--serial", default="EMU00001")
    parser.add_argument("--pwm-per-nm", type=float, default=DEFAULT_PWM_PER_NM)
    args = parser.parse_args(argv)
    bus = open_bus(args.interface, args.channel)
    hand = EmulatedHand(bus, args.device_id, model=JointModel(pwm_per_nm=args.pwm_per_nm), serial=args.serial)
    stop = threading.Event()

    def on_signal(_signum: int, _frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    hand.start()
    print(f"emulated Allegro V4 (device {args.device_id}) on {args.interface}:{args.channel}", flush=True)
    try:
        while not stop.wait(0.2):
            pass
    finally:
        hand.stop()
        bus.shutdown()
        print(
            f"emulator stopped: {hand.stats.position_sets_sent} position sets sent, "
            f"{hand.stats.received[codec.SetTorque]} torque frames received",
            flush=True,
        )


if __name__ == "__main__":
    main()
