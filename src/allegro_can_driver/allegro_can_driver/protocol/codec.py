"""Every V4 frame in both directions: encoders to ``can.Message`` and one decoder with reasons.

Pure: no I/O, no clock. Decoding never raises anything but :class:`DecodeError`, whose ``reason``
is one of :data:`DECODE_REASONS`; :class:`FrameDecoder` counts them per reason.
"""

from __future__ import annotations

import struct
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import can

from allegro_can_driver.protocol.ids import (
    NUM_FINGERS,
    POSITION_IDS,
    TEMPERATURE_IDS,
    TORQUE_IDS,
    MessageId,
    arbitration_id,
    check_device_id,
    split_id,
)

_INT16X4 = struct.Struct("<4h")
_INT8X4 = struct.Struct("<4b")
_UINT16X4 = struct.Struct("<4H")
_INFO = struct.Struct("<HHBbB")
PERIODIC_READ_LENGTHS = (6, 8)  # manual: 8 bytes; the vendor drivers send the first 6
SERIAL_LENGTH = 8
INFO_LENGTH = 7
DECODE_REASONS = (
    "error_frame",
    "extended_id",
    "fd_frame",
    "other_device",
    "unknown_id",
    "wrong_length",
    "unexpected_remote",
    "out_of_range",
)


class DecodeError(ValueError):
    """A frame that is not a valid V4 frame; ``reason`` is one of DECODE_REASONS."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


# ---- status ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class StatusBits:
    """The V4 status byte (information byte 6 and the status frame)."""

    raw: int

    @property
    def servo_on(self) -> bool:
        """Bit 0: servo on."""
        return bool(self.raw & 0x01)

    @property
    def joint_high_temperature(self) -> bool:
        """Bit 1: a joint is in high-temperature fault."""
        return bool(self.raw & 0x02)

    @property
    def throttling_or_internal_fault(self) -> bool:
        """Bit 2: manual says high-temperature throttling; vendor code says internal comm. fault."""
        return bool(self.raw & 0x04)

    @property
    def joint_comm_timeout(self) -> bool:
        """Bit 3: joint communication timeout."""
        return bool(self.raw & 0x08)

    @property
    def palm_high_temperature(self) -> bool:
        """Bit 4: palm high-temperature fault."""
        return bool(self.raw & 0x10)

    @property
    def faults(self) -> tuple[str, ...]:
        """Names of the fault bits that are set (bit 0 is not a fault)."""
        names = (
            (self.joint_high_temperature, "joint_high_temperature"),
            (self.throttling_or_internal_fault, "throttling_or_internal_fault"),
            (self.joint_comm_timeout, "joint_comm_timeout"),
            (self.palm_high_temperature, "palm_high_temperature"),
        )
        return tuple(name for is_set, name in names if is_set)


# ---- decoded frames -------------------------------------------------------------------------
@dataclass(frozen=True)
class Position:
    """Hand→host: encoder counts of joints 4f..4f+3."""

    finger: int
    counts: tuple[int, int, int, int]


@dataclass(frozen=True)
class Temperature:
    """Hand→host: joint temperatures [°C] of finger f."""

    finger: int
    celsius: tuple[int, int, int, int]


@dataclass(frozen=True)
class Status:
    """Hand→host: the status byte."""

    bits: StatusBits


@dataclass(frozen=True)
class Information:
    """Hand→host answer to the information RTR."""

    hardware_version: int
    firmware_version: int
    right_hand: bool
    palm_temperature: int
    status: StatusBits


@dataclass(frozen=True)
class Serial:
    """Hand→host answer to the serial RTR (ASCII, NULs stripped)."""

    text: str


@dataclass(frozen=True)
class Imu:
    """Hand→host: the IMU frame, 4 × int16 (the manual says a quaternion; drivers ignore it)."""

    values: tuple[int, int, int, int]


@dataclass(frozen=True)
class SetTorque:
    """Host→hand: PWM counts for joints 4f..4f+3."""

    finger: int
    pwm: tuple[int, int, int, int]


@dataclass(frozen=True)
class ServoOn:
    """Host→hand: servo on."""


@dataclass(frozen=True)
class ServoOff:
    """Host→hand: servo off."""


@dataclass(frozen=True)
class SetPeriodicRead:
    """Host→hand: periods [ms] (0 = off) of position, IMU, temperature and status streaming."""

    position_ms: int
    imu_ms: int
    temperature_ms: int
    status_ms: int


@dataclass(frozen=True)
class Config:
    """Host→hand: the non-volatile config write (decoded so it can be seen and refused)."""

    data: bytes


@dataclass(frozen=True)
class Request:
    """Host→hand RTR: asks for information, serial, a finger's position or temperature."""

    message_id: int


Frame = (
    Position
    | Temperature
    | Status
    | Information
    | Serial
    | Imu
    | SetTorque
    | ServoOn
    | ServoOff
    | SetPeriodicRead
    | Config
    | Request
)
TORQUE_MESSAGE_IDS = frozenset(TORQUE_IDS)
_REQUESTABLE = frozenset((MessageId.INFORMATION, MessageId.SERIAL, *POSITION_IDS, *TEMPERATURE_IDS))


# ---- encoders (host→hand, and hand→host for the emulator) ------------------------------------
def _msg(
    message_id: int, device_id: int, data: bytes = b"", remote: bool = False, dlc: int | None = None
) -> can.Message:
    return can.Message(
        arbitration_id=arbitration_id(message_id, device_id),
        is_extended_id=False,
        is_remote_frame=remote,
        data=None if remote else data,
        dlc=len(data) if dlc is None else dlc,
    )


def _int16s(values: Sequence[int], what: str) -> tuple[int, int, int, int]:
    if len(values) != 4:
        raise ValueError(f"{what} needs 4 values, got {len(values)}")
    ints = tuple(int(v) for v in values)
    if any(not -32768 <= v <= 32767 for v in ints):
        raise ValueError(f"{what} values must fit int16, got {ints}")
    return ints  # type: ignore[return-value]


def _finger(finger: int) -> int:
    if not 0 <= finger < NUM_FINGERS:
        raise ValueError(f"finger must be 0..3, got {finger}")
    return finger


def encode_servo_on(device_id: int = 0) -> can.Message:
    """Servo on (DLC 0)."""
    return _msg(MessageId.SERVO_ON, device_id)


def encode_servo_off(device_id: int = 0) -> can.Message:
    """Servo off (DLC 0)."""
    return _msg(MessageId.SERVO_OFF, device_id)


def encode_set_torque(finger: int, pwm: Sequence[int], device_id: int = 0) -> can.Message:
    """Set torque of finger f: 4 × int16 LE PWM counts (clamps are applied by the caller)."""
    values = _int16s(pwm, "set torque")
    return _msg(MessageId.SET_TORQUE_0 + _finger(finger), device_id, _INT16X4.pack(*values))


def encode_set_periodic_read(
    position_ms: int,
    imu_ms: int = 0,
    temperature_ms: int = 0,
    status_ms: int = 0,
    *,
    device_id: int = 0,
    length: int = 6,
) -> can.Message:
    """Set periodic read: uint16 LE periods [ms]; ``length`` 6 (vendor drivers) or 8 (manual, with status)."""
    periods = (position_ms, imu_ms, temperature_ms, status_ms)
    if any(not 0 <= int(p) <= 0xFFFF for p in periods):
        raise ValueError(f"periods must be 0..65535 ms, got {periods}")
    if length not in PERIODIC_READ_LENGTHS:
        raise ValueError(f"periodic read length must be 6 or 8, got {length}")
    if length == 6 and status_ms:
        raise ValueError("a status period needs the 8-byte periodic read")
    data = _UINT16X4.pack(*(int(p) for p in periods))[:length]
    return _msg(MessageId.SET_PERIODIC_READ, device_id, data)


def encode_request(message_id: int, device_id: int = 0) -> can.Message:
    """RTR request for information, serial, a finger's position or temperature, with DLC 0.

    DLC 0 is what the vendor's own traffic uses (the decoder takes a request with any DLC).
    """
    if message_id not in _REQUESTABLE:
        raise ValueError(f"message 0x{int(message_id):03X} cannot be requested by RTR")
    return _msg(message_id, device_id, remote=True, dlc=0)


def encode_position(finger: int, counts: Sequence[int], device_id: int = 0) -> can.Message:
    """Hand→host position frame (emulator)."""
    return _msg(MessageId.POSITION_0 + _finger(finger), device_id, _INT16X4.pack(*_int16s(counts, "position")))


def encode_temperature(finger: int, celsius: Sequence[int], device_id: int = 0) -> can.Message:
    """Hand→host temperature frame, 4 × int8 °C (emulator)."""
    values = tuple(int(c) for c in celsius)
    if len(values) != 4 or any(not -128 <= c <= 127 for c in values):
        raise ValueError(f"temperature needs 4 int8 values, got {values}")
    return _msg(MessageId.TEMPERATURE_0 + _finger(finger), device_id, _INT8X4.pack(*values))


def encode_status(bits: int, device_id: int = 0) -> can.Message:
    """Hand→host status frame (emulator)."""
    if not 0 <= bits <= 0xFF:
        raise ValueError(f"status must be one byte, got {bits}")
    return _msg(MessageId.STATUS, device_id, bytes((bits,)))


def encode_information(
    hardware_version: int,
    firmware_version: int,
    right_hand: bool,
    palm_temperature: int,
    status: int,
    *,
    device_id: int = 0,
) -> can.Message:
    """Hand→host information answer, DLC 7 (emulator)."""
    data = _INFO.pack(hardware_version, firmware_version, 0 if right_hand else 1, palm_temperature, status)
    return _msg(MessageId.INFORMATION, device_id, data)


def encode_serial(text: str, device_id: int = 0) -> can.Message:
    """Hand→host serial answer, 8 ASCII bytes, NUL padded (emulator)."""
    raw = text.encode("ascii")
    if len(raw) > SERIAL_LENGTH:
        raise ValueError(f"serial is at most 8 ASCII characters, got {text!r}")
    return _msg(MessageId.SERIAL, device_id, raw.ljust(SERIAL_LENGTH, b"\0"))


def encode_imu(values: Sequence[int], device_id: int = 0) -> can.Message:
    """Hand→host IMU frame (emulator)."""
    return _msg(MessageId.IMU, device_id, _INT16X4.pack(*_int16s(values, "imu")))


# ---- decoder --------------------------------------------------------------------------------
_EXPECTED_LENGTH: dict[int, int] = {
    MessageId.STATUS: 1,
    **dict.fromkeys(POSITION_IDS, 8),
    MessageId.IMU: 8,
    **dict.fromkeys(TEMPERATURE_IDS, 4),
    MessageId.SERVO_ON: 0,
    MessageId.SERVO_OFF: 0,
    **dict.fromkeys(TORQUE_IDS, 8),
    MessageId.INFORMATION: INFO_LENGTH,
    MessageId.SERIAL: SERIAL_LENGTH,
}


def decode(msg: Any, device_id: int = 0) -> Frame:
    """Decode a received ``can.Message`` (either direction) for one device; DecodeError otherwise."""
    if getattr(msg, "is_error_frame", False):
        raise DecodeError("error_frame", "CAN error frame")
    if msg.is_extended_id:
        raise DecodeError("extended_id", f"29-bit id 0x{msg.arbitration_id:08X}; V4 uses 11-bit ids")
    if getattr(msg, "is_fd", False):
        raise DecodeError("fd_frame", f"CAN FD frame 0x{msg.arbitration_id:03X}")
    message_id, device = split_id(msg.arbitration_id)
    if device != device_id:
        raise DecodeError("other_device", f"id 0x{msg.arbitration_id:03X} is for device {device}, not {device_id}")
    try:
        mid = MessageId(message_id)
    except ValueError:
        raise DecodeError("unknown_id", f"id 0x{msg.arbitration_id:03X} (message 0x{message_id:03X})") from None
    if msg.is_remote_frame:
        if mid not in _REQUESTABLE:
            raise DecodeError("unexpected_remote", f"RTR for {mid.name}, which cannot be requested")
        return Request(mid)
    data = bytes(msg.data[: msg.dlc])
    if mid == MessageId.CONFIG:
        return Config(data)
    if mid == MessageId.SET_PERIODIC_READ:
        if len(data) not in PERIODIC_READ_LENGTHS:
            raise DecodeError("wrong_length", f"{mid.name} has {len(data)} bytes, expected 6 or 8")
        periods = struct.unpack(f"<{len(data) // 2}H", data) + (0,) * (4 - len(data) // 2)
        return SetPeriodicRead(*periods)
    expected = _EXPECTED_LENGTH[mid]
    if len(data) != expected:
        raise DecodeError("wrong_length", f"{mid.name} has {len(data)} bytes, expected {expected}")
    if mid in POSITION_IDS:
        return Position(mid - MessageId.POSITION_0, _INT16X4.unpack(data))
    if mid in TORQUE_IDS:
        return SetTorque(mid - MessageId.SET_TORQUE_0, _INT16X4.unpack(data))
    if mid in TEMPERATURE_IDS:
        return Temperature(mid - MessageId.TEMPERATURE_0, _INT8X4.unpack(data))
    if mid == MessageId.STATUS:
        return Status(StatusBits(data[0]))
    if mid == MessageId.INFORMATION:
        hw, fw, hand, palm, status = _INFO.unpack(data)
        if hand not in (0, 1):
            raise DecodeError("out_of_range", f"information hand byte {hand}, expected 0 (right) or 1 (left)")
        return Information(hw, fw, hand == 0, palm, StatusBits(status))
    if mid == MessageId.SERIAL:
        try:
            text = data.rstrip(b"\0").decode("ascii")
        except UnicodeDecodeError:
            raise DecodeError("out_of_range", f"serial is not ASCII: {data!r}") from None
        return Serial(text)
    if mid == MessageId.IMU:
        return Imu(_INT16X4.unpack(data))
    if mid == MessageId.SERVO_ON:
        return ServoOn()
    return ServoOff()


class FrameDecoder:
    """Decodes frames for one device and counts the rejected ones per reason; never raises."""

    def __init__(self, device_id: int = 0) -> None:
        self.device_id = check_device_id(device_id)
        self.rejected: Counter[str] = Counter()
        self.decoded = 0
        self.last_error = ""

    def decode(self, msg: Any) -> Frame | None:
        """The decoded frame, or None (counted under its reason) for a frame that is not valid V4."""
        try:
            frame = decode(msg, self.device_id)
        except DecodeError as exc:
            self.rejected[exc.reason] += 1
            self.last_error = str(exc)
            return None
        self.decoded += 1
        return frame
