"""SocketCAN itself on a real vcan interface: frames between processes, as candump shows them.

The baseline under the driver's vcan suite: if these fail, the kernel's CAN stack or python-can's
socketcan bus is at fault, not the driver. Needs SocketCAN and an interface that is up
(BLINDGRASP_VCAN_INTERFACE, default vcan0); `./blindgrasp test-vcan` provides one in a qemu guest
on machines whose kernel has none. Without one the tests skip, unless BLINDGRASP_VCAN_REQUIRED=1
(the runner sets it), where a missing interface is a failure.

Run as a script, this file is the peer process of the echo test.
"""

from __future__ import annotations

import queue
import random
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytestmark = pytest.mark.vcan

PROBE_ID = 0x7FF  # candump start-up probe, never used by the frames under test
CAN_EFF_MASK = 0x1FFFFFFF


@pytest.fixture
def interface(vcan_interface: str) -> str:
    return vcan_interface


@pytest.fixture
def bus(interface: str) -> Iterator[object]:
    import can

    with can.Bus(interface="socketcan", channel=interface) as opened:
        yield opened


def candump_text(arbitration_id: int, data: bytes, extended: bool = False, remote: bool = False) -> str:
    """A classic frame as `candump -L` writes it: 3 or 8 hex digits of ID, '#', bytes or 'R'."""
    ident = f"{arbitration_id:08X}" if extended else f"{arbitration_id:03X}"
    return f"{ident}#R" if remote else f"{ident}#{data.hex().upper()}"


def frame_set(count: int, seed: int) -> list[tuple[int, bytes, bool, bool]]:
    """Frames covering every DLC, standard and extended IDs and remote requests, in a fixed order."""
    rng = random.Random(seed)
    frames = []
    for i in range(count):
        extended = i % 7 == 3
        remote = i % 23 == 11
        ident = rng.randrange(1 << 29) if extended else rng.randrange(0x7FF)  # 0x7FF is the probe
        data = b"" if remote else bytes(rng.randrange(256) for _ in range(i % 9))
        frames.append((ident, data, extended, remote))
    # The edges: ID 0, the largest IDs, empty and full payloads of 0x00 / 0xFF.
    frames += [(0x000, b"", False, False), (0x7FE, b"\xff" * 8, False, False), (CAN_EFF_MASK, b"\x00" * 8, True, False)]
    return frames


def _message(frame: tuple[int, bytes, bool, bool]) -> object:
    import can

    ident, data, extended, remote = frame
    return can.Message(
        arbitration_id=ident, data=data, is_extended_id=extended, is_remote_frame=remote, dlc=0 if remote else len(data)
    )


def _send_paced(bus: object, frames: list[tuple[int, bytes, bool, bool]], burst: int = 40) -> None:
    # A receiving socket holds ≈278 classic frames: bursts bounded well below that, as the hand's
    # 8 frames per 3 ms are, so a reader under emulation keeps up.
    for start in range(0, len(frames), burst):
        for frame in frames[start : start + burst]:
            bus.send(_message(frame))  # type: ignore[attr-defined]
        time.sleep(0.005)


class LineReader:
    """Lines of a child process's stdout, read on a thread so a test can wait with a timeout."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.lines: queue.Queue[str] = queue.Queue()
        self._thread = threading.Thread(target=self._read, args=(proc,), daemon=True)
        self._thread.start()

    def _read(self, proc: subprocess.Popen[str]) -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            self.lines.put(line.rstrip("\n"))

    def get(self, timeout: float) -> str | None:
        try:
            return self.lines.get(timeout=timeout)
        except queue.Empty:
            return None


def _stop(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_candump_shows_every_frame_in_order(bus, candump_interface, tmp_path):
    interface = candump_interface
    candump = shutil.which("candump")
    # To a file, with a large receive buffer (-r) and drop reports (-d): a descheduled candump
    # (the guest's vCPUs are host threads on a shared machine) must not lose frames unseen.
    log = tmp_path / "candump.log"
    with open(log, "w") as out:
        proc = subprocess.Popen([candump, "-L", "-d", "-r", str(8 << 20), interface], stdout=out, stderr=out)
        try:
            # candump gives no sign of being ready: probe until it shows a probe frame.
            deadline = time.monotonic() + 30
            while f" {PROBE_ID:03X}#" not in log.read_text() and time.monotonic() < deadline:
                bus.send(_message((PROBE_ID, b"\x01", False, False)))
                time.sleep(0.1)
            assert f" {PROBE_ID:03X}#" in log.read_text(), f"candump -L {interface} showed nothing in 30 s"
            frames = frame_set(600, seed=7)
            _send_paced(bus, frames)
            expected = [candump_text(*frame) for frame in frames]
            shown: list[str] = []
            deadline = time.monotonic() + 30
            while len(shown) < len(frames) and time.monotonic() < deadline:
                time.sleep(0.2)
                shown = []
                for line in log.read_text().splitlines():
                    assert not line.startswith("DROPCOUNT"), f"candump lost frames: {line}"
                    if not line.startswith("("):
                        continue  # candump's own notes, e.g. on the buffer size it got
                    timestamp, device, text = line.split()
                    assert device == interface
                    assert timestamp.startswith("(")
                    assert timestamp.endswith(")")
                    if not text.startswith(f"{PROBE_ID:03X}#"):
                        shown.append(text)  # all but the probes
        finally:
            _stop(proc)
    assert len(shown) == len(frames), f"candump showed {len(shown)} of {len(frames)} frames"
    assert shown == expected


def test_two_processes_exchange_frames_in_order(bus, interface, tmp_path):
    frames = frame_set(200, seed=11)
    peer = subprocess.Popen(
        [sys.executable, __file__, "--echo", interface, str(len(frames))],
        stdout=subprocess.PIPE,
        stderr=open(tmp_path / "peer.err", "w"),  # noqa: SIM115 - closed with the process
        text=True,
        bufsize=1,
    )
    try:
        reader = LineReader(peer)
        assert reader.get(timeout=60) == "ready", (tmp_path / "peer.err").read_text()
        received: list[object] = []
        sender = threading.Thread(target=_send_paced, args=(bus, frames), daemon=True)
        sender.start()
        deadline = time.monotonic() + 60
        while len(received) < len(frames) and time.monotonic() < deadline:
            message = bus.recv(timeout=1.0)
            if message is not None:
                received.append(message)
        sender.join(timeout=10)
        assert len(received) == len(frames), (tmp_path / "peer.err").read_text()
        for sent, echo in zip(frames, received, strict=True):
            ident, data, extended, remote = sent
            # The peer answers each frame with the ID's lowest bit flipped and the bytes reversed.
            assert echo.arbitration_id == ident ^ 0x1
            assert echo.is_extended_id == extended
            assert echo.is_remote_frame == remote
            assert echo.dlc == len(data)
            assert bytes(echo.data) == data[::-1]
            assert not echo.is_error_frame
        assert reader.get(timeout=30) == f"echoed {len(frames)}"
        assert peer.wait(timeout=30) == 0
    finally:
        _stop(peer)


def test_frames_of_two_senders_reach_a_third_socket_with_their_ids(interface):
    import can

    with (
        can.Bus(interface="socketcan", channel=interface) as first,
        can.Bus(interface="socketcan", channel=interface) as second,
        can.Bus(interface="socketcan", channel=interface) as listener,
    ):
        for i in range(50):
            first.send(can.Message(arbitration_id=0x180, data=i.to_bytes(2, "little"), is_extended_id=False))
            second.send(can.Message(arbitration_id=0x184, data=i.to_bytes(2, "little"), is_extended_id=False))
        got = [listener.recv(timeout=5.0) for _ in range(100)]
    assert all(m is not None for m in got)
    assert [m.arbitration_id for m in got] == [0x180, 0x184] * 50
    assert [int.from_bytes(m.data, "little") for m in got[::2]] == list(range(50))


def test_a_missing_interface_is_an_error_naming_the_device(vcan_interface):
    import can

    absent = "vcan97"
    assert not (Path("/sys/class/net") / absent).exists()
    # (vcan_interface: the check means something only where SocketCAN exists)
    with pytest.raises(OSError, match="No such device"):
        can.Bus(interface="socketcan", channel=absent)


def _echo(interface: str, count: int) -> int:
    """Peer process: echo ``count`` frames with the ID's lowest bit flipped and the bytes reversed."""
    import can

    with can.Bus(interface="socketcan", channel=interface) as peer_bus:
        print("ready", flush=True)
        echoed = 0
        deadline = time.monotonic() + 120
        while echoed < count and time.monotonic() < deadline:
            message = peer_bus.recv(timeout=1.0)
            if message is None:
                continue
            peer_bus.send(
                can.Message(
                    arbitration_id=message.arbitration_id ^ 0x1,
                    is_extended_id=message.is_extended_id,
                    is_remote_frame=message.is_remote_frame,
                    dlc=message.dlc,
                    data=bytes(message.data)[::-1],
                )
            )
            echoed += 1
        print(f"echoed {echoed}", flush=True)
    return 0 if echoed == count else 1


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "--echo":
        sys.exit(_echo(sys.argv[2], int(sys.argv[3])))
    sys.exit(f"usage: {sys.argv[0]} --echo INTERFACE COUNT")
