"""Allegro Hand V4 CAN identifiers (allegro-v4.md): message ids and the device-id arithmetic.

Wire (arbitration) id = (message_id << 2) | device_id, 11-bit standard frames only.
"""

from __future__ import annotations

from enum import IntEnum

DEVICE_ID_BITS = 2
MAX_DEVICE_ID = (1 << DEVICE_ID_BITS) - 1
MAX_STANDARD_ID = 0x7FF
NUM_FINGERS = 4


class MessageId(IntEnum):
    """V4 message ids (before the device-id shift)."""

    STATUS = 0x010
    POSITION_0 = 0x020
    POSITION_1 = 0x021
    POSITION_2 = 0x022
    POSITION_3 = 0x023
    IMU = 0x030
    TEMPERATURE_0 = 0x038
    TEMPERATURE_1 = 0x039
    TEMPERATURE_2 = 0x03A
    TEMPERATURE_3 = 0x03B
    SERVO_ON = 0x040
    SERVO_OFF = 0x041
    SET_TORQUE_0 = 0x060
    SET_TORQUE_1 = 0x061
    SET_TORQUE_2 = 0x062
    SET_TORQUE_3 = 0x063
    CONFIG = 0x068
    INFORMATION = 0x080
    SET_PERIODIC_READ = 0x081
    SERIAL = 0x088


POSITION_IDS = tuple(MessageId.POSITION_0 + f for f in range(NUM_FINGERS))
TEMPERATURE_IDS = tuple(MessageId.TEMPERATURE_0 + f for f in range(NUM_FINGERS))
TORQUE_IDS = tuple(MessageId.SET_TORQUE_0 + f for f in range(NUM_FINGERS))


def check_device_id(device_id: int) -> int:
    """Return device_id if it fits the 2 id bits, else ValueError."""
    if not isinstance(device_id, int) or isinstance(device_id, bool) or not 0 <= device_id <= MAX_DEVICE_ID:
        raise ValueError(f"device id must be an integer 0..{MAX_DEVICE_ID}, got {device_id!r}")
    return device_id


def arbitration_id(message_id: int, device_id: int = 0) -> int:
    """Wire id of a message for a device: (message_id << 2) | device_id."""
    check_device_id(device_id)
    wire = (int(message_id) << DEVICE_ID_BITS) | device_id
    if not 0 <= wire <= MAX_STANDARD_ID:
        raise ValueError(f"message id 0x{int(message_id):03X} does not fit an 11-bit identifier")
    return wire


def split_id(can_id: int) -> tuple[int, int]:
    """(message_id, device_id) of a wire id."""
    return (can_id & ~MAX_DEVICE_ID) >> DEVICE_ID_BITS, can_id & MAX_DEVICE_ID


def finger_of(message_id: int, first: int) -> int:
    """Finger index 0..3 of a per-finger message id (position, temperature, torque)."""
    finger = int(message_id) - int(first)
    if not 0 <= finger < NUM_FINGERS:
        raise ValueError(f"message id 0x{int(message_id):03X} is not a per-finger id after 0x{int(first):03X}")
    return finger
