"""SocketCAN error frames (linux/can/error.h) → the controller's bus state, for diagnostics.

SocketCAN reports controller problems as error frames: the error class is in the CAN id bits,
details in the data bytes. python-can's socketcan bus subscribes to all of them by default.
"""

from __future__ import annotations

from enum import StrEnum

CAN_ERR_TX_TIMEOUT = 0x001
CAN_ERR_LOSTARB = 0x002
CAN_ERR_CRTL = 0x004
CAN_ERR_PROT = 0x008
CAN_ERR_TRX = 0x010
CAN_ERR_ACK = 0x020
CAN_ERR_BUSOFF = 0x040
CAN_ERR_BUSERROR = 0x080
CAN_ERR_RESTARTED = 0x100
# data[1] when CAN_ERR_CRTL is set
CAN_ERR_CRTL_RX_OVERFLOW = 0x01
CAN_ERR_CRTL_TX_OVERFLOW = 0x02
CAN_ERR_CRTL_RX_WARNING = 0x04
CAN_ERR_CRTL_TX_WARNING = 0x08
CAN_ERR_CRTL_RX_PASSIVE = 0x10
CAN_ERR_CRTL_TX_PASSIVE = 0x20
CAN_ERR_CRTL_ACTIVE = 0x40

_CLASS_NAMES = (
    (CAN_ERR_TX_TIMEOUT, "tx_timeout"),
    (CAN_ERR_LOSTARB, "lost_arbitration"),
    (CAN_ERR_CRTL, "controller"),
    (CAN_ERR_PROT, "protocol"),
    (CAN_ERR_TRX, "transceiver"),
    (CAN_ERR_ACK, "no_ack"),
    (CAN_ERR_BUSOFF, "bus_off"),
    (CAN_ERR_BUSERROR, "bus_error"),
    (CAN_ERR_RESTARTED, "restarted"),
)


class BusState(StrEnum):
    """CAN controller state as the error frames tell it."""

    ACTIVE = "active"
    WARNING = "warning"
    PASSIVE = "passive"
    BUS_OFF = "bus_off"


def error_classes(can_id: int) -> tuple[str, ...]:
    """Names of the error classes set in an error frame's id."""
    return tuple(name for bit, name in _CLASS_NAMES if can_id & bit)


def next_bus_state(previous: BusState, can_id: int, data: bytes) -> BusState:
    """Bus state after an error frame with this id and data (unchanged when it says nothing new)."""
    if can_id & CAN_ERR_BUSOFF:
        return BusState.BUS_OFF
    if can_id & CAN_ERR_RESTARTED:
        return BusState.ACTIVE
    if can_id & CAN_ERR_CRTL and len(data) > 1:
        flags = data[1]
        if flags & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE):
            return BusState.PASSIVE
        if flags & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING):
            return BusState.WARNING
        if flags & CAN_ERR_CRTL_ACTIVE:
            return BusState.ACTIVE
    return previous
