"""Opening python-can buses for the driver and the emulator (never a network-multicast interface)."""

from __future__ import annotations

from typing import Any

import can
from can.interfaces import VALID_INTERFACES

from allegro_can_driver.protocol.ids import MAX_DEVICE_ID, check_device_id

# python-can interfaces that send to a multicast group on the network: never opened by this project.
FORBIDDEN_INTERFACES = frozenset(name for name in VALID_INTERFACES if "multicast" in name)
MULTICAST_EXAMPLE = min(FORBIDDEN_INTERFACES) if FORBIDDEN_INTERFACES else ""
# The python-can (4.6) interfaces whose bus takes a ``bitrate`` (a parameter of its constructor, or read
# from its keyword arguments): every adapter python-can opens itself. Not here: socketcan (the bitrate is
# `ip link`'s), socketcand (the daemon's), serial (a serial baud rate), virtual and this project's
# loopback (no wire). A test checks this set against python-can's sources.
BITRATE_INTERFACES = frozenset(
    {
        "canalystii",
        "cantact",
        "etas",
        "gs_usb",
        "iscan",
        "ixxat",
        "kvaser",
        "neousys",
        "neovi",
        "nican",
        "nixnet",
        "pcan",
        "robotell",
        "seeedstudio",
        "slcan",
        "systec",
        "usb2can",
        "vector",
    }
)
ECHO_INTERFACES = frozenset({"gs_usb"})  # adapters that return our own frames (is_rx False)
LOOPBACK_INTERFACE = "blindgrasp_loopback"  # allegro_can_driver.loopback: frames between processes, no wire


def device_filters(device_id: int) -> list[dict[str, Any]]:
    """python-can ``can_filters`` that pass only standard frames for this hand (the id's low two bits).

    SocketCAN applies them in the kernel, so the traffic of other hands on the bus never reaches
    Python; error frames are not filtered by them (SocketCAN delivers those by their own mask).
    """
    check_device_id(device_id)
    return [{"can_id": device_id, "can_mask": MAX_DEVICE_ID, "extended": False}]


def bus_kwargs(interface: str, bitrate: int, device_id: int | None) -> dict[str, Any]:
    """The keyword arguments :func:`open_bus` gives ``can.Bus`` for this interface."""
    kwargs: dict[str, Any] = {"receive_own_messages": False}
    if interface in BITRATE_INTERFACES:
        kwargs["bitrate"] = bitrate
    if device_id is not None:
        kwargs["can_filters"] = device_filters(device_id)
    return kwargs


def open_bus(interface: str, channel: str, bitrate: int = 1_000_000, device_id: int | None = None) -> can.BusABC:
    """Open a python-can bus; ValueError for an interface this project must not use, OSError naming the channel.

    ``bitrate`` goes to every interface that takes one (``BITRATE_INTERFACES``); ``device_id`` (None:
    every frame) sets the kernel filters of :func:`device_filters`.
    """
    if interface in FORBIDDEN_INTERFACES:
        raise ValueError(f"interface {interface!r} is not allowed: it sends to a network multicast group")
    if not channel:
        raise ValueError("a CAN channel is needed, e.g. can0 or vcan0")
    kwargs = bus_kwargs(interface, bitrate, device_id)
    try:
        if interface == LOOPBACK_INTERFACE:
            from allegro_can_driver.loopback import LoopbackBus  # noqa: PLC0415 - only for the emulated hand

            return LoopbackBus(channel, **kwargs)
        bus = can.Bus(interface=interface, channel=channel, **kwargs)
    except OSError as exc:
        # python-can's own error names neither the interface nor the channel ("No such device").
        hint = " (is it up? `ip link show`)" if interface == "socketcan" else ""
        raise OSError(
            exc.errno, f"cannot open CAN {interface} channel {channel!r}: {exc.strerror or exc}{hint}"
        ) from exc
    # gs_usb hands every sent frame back flagged is_rx False: the session ignores those there only.
    bus.echoes_own_frames = interface in ECHO_INTERFACES  # type: ignore[attr-defined]
    return bus
