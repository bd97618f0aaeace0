"""Opening python-can buses for the driver and the emulator (never a network-multicast interface)."""

from __future__ import annotations

import can
from can.interfaces import VALID_INTERFACES

# python-can interfaces that send to a multicast group on the network: never opened by this project.
FORBIDDEN_INTERFACES = frozenset(name for name in VALID_INTERFACES if "multicast" in name)
MULTICAST_EXAMPLE = min(FORBIDDEN_INTERFACES) if FORBIDDEN_INTERFACES else ""
# python-can cannot set a SocketCAN bitrate (that is `ip link`), so it is only passed where it applies.
_BITRATE_INTERFACES = frozenset({"pcan", "kvaser", "ixxat", "vector", "slcan", "gs_usb", "nican", "canalystii"})


def open_bus(interface: str, channel: str, bitrate: int = 1_000_000) -> can.BusABC:
    """Open a python-can bus; ValueError for an interface this project must not use, OSError naming the channel."""
    if interface in FORBIDDEN_INTERFACES:
        raise ValueError(f"interface {interface!r} is not allowed: it sends to a network multicast group")
    if not channel:
        raise ValueError("a CAN channel is needed, e.g. can0 or vcan0")
    kwargs: dict[str, object] = {"receive_own_messages": False}
    if interface in _BITRATE_INTERFACES:
        kwargs["bitrate"] = bitrate
    try:
        return can.Bus(interface=interface, channel=channel, **kwargs)
    except OSError as exc:
        # python-can's own error names neither the interface nor the channel ("No such device").
        hint = " (is it up? `ip link show`)" if interface == "socketcan" else ""
        raise OSError(
            exc.errno, f"cannot open CAN {interface} channel {channel!r}: {exc.strerror or exc}{hint}"
        ) from exc
