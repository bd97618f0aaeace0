"""What every vcan test needs: a usable SocketCAN interface, else a skip with the reason.

BLINDGRASP_VCAN_INTERFACE names the interface (default vcan0). Where BLINDGRASP_VCAN_REQUIRED=1
(the qemu runner sets it) a missing interface is a failure, never a skip.
"""

from __future__ import annotations

import os
import shutil
import socket
from pathlib import Path

import pytest

INTERFACE = os.environ.get("BLINDGRASP_VCAN_INTERFACE", "vcan0")
REQUIRED = os.environ.get("BLINDGRASP_VCAN_REQUIRED") == "1"


def socketcan_problem(interface: str) -> str | None:
    """Why ``interface`` cannot carry frames here, or None when it can."""
    try:
        sock = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    except (AttributeError, OSError) as exc:
        return f"this kernel has no SocketCAN ({exc}); ./blindgrasp test-vcan runs these tests in a qemu guest"
    with sock:
        try:
            sock.bind((interface,))
        except OSError as exc:
            hint = (
                "on a lab PC: sudo modprobe vcan && sudo ip link add dev vcan0 type vcan && sudo ip link set vcan0 up"
            )
            return f"no usable {interface} ({exc}); {hint}"
    flags = Path("/sys/class/net") / interface / "flags"
    if flags.exists() and not int(flags.read_text(), 16) & 0x1:
        return f"{interface} is down: sudo ip link set {interface} up"
    return None


def need(problem: str | None) -> None:
    """Skip (or, where required, fail) with the reason when there is a problem."""
    if problem is None:
        return
    if REQUIRED:
        pytest.fail(f"BLINDGRASP_VCAN_REQUIRED=1 but {problem}")
    pytest.skip(problem)


def need_program(name: str, package: str, shown: str | None = None) -> str:
    """The path of a program on PATH, or skip (fail where required) naming the Debian package that has it."""
    path = shutil.which(name)
    if path is None:
        need(f"{shown or name} is not installed (Debian package {package})")
    assert path is not None
    return path


@pytest.fixture(scope="session")
def vcan_interface() -> str:
    """The SocketCAN interface under test, checked once per run."""
    need(socketcan_problem(INTERFACE))
    return INTERFACE


@pytest.fixture(scope="session")
def candump_interface(vcan_interface: str) -> str:
    """The interface, where candump (can-utils) is also there to record it."""
    need_program("candump", "can-utils")
    return vcan_interface


@pytest.fixture(scope="session")
def cangen(candump_interface: str) -> str:
    """Path of can-utils' cangen (another program sending frames)."""
    return need_program("cangen", "can-utils")


@pytest.fixture(scope="session")
def link_admin(vcan_interface: str) -> str:
    """Path of ip(8), where this process may also take the interface down (root; the guest is root).

    Not a missing interface: a lab PC user may run the suite without sudo, and then this one case
    skips with the reason, unless BLINDGRASP_VCAN_REQUIRED=1 (the guest, a vcan host's main run),
    where it fails: there it must run.
    """
    ip = need_program("ip", "iproute2", "ip(8)")
    if os.geteuid() != 0:
        need("taking the interface down needs root: sudo -E ./blindgrasp test-vcan")
    return ip


@pytest.fixture(scope="session")
def traffic_control(link_admin: str) -> str:
    """Path of tc(8), to give the interface a queue that fills (root, as link_admin)."""
    return need_program("tc", "iproute2", "tc(8)")
