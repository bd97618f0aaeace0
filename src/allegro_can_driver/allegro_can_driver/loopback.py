"""A CAN bus between processes of this machine: a hub on a Unix domain socket, python-can clients.

python-can's ``virtual`` bus is in-process only and this machine has no SocketCAN; the emulated
hand must run in a process of its own. The hub (:class:`LoopbackHub`, ``python -m
allegro_can_driver.loopback --hub PATH``) listens on a Unix domain socket (``AF_UNIX``,
``SOCK_SEQPACKET``: one datagram per frame, nothing on any network interface) and hands every frame
one client sends to every other client, like a CAN bus. It stamps each frame when it arrives (the
bus's own timestamps, ``time.time()``), unless the sender stamped it (a hand that stamps its sets,
as a controller's hardware timestamp would); a receiver too slow to take a frame loses it (counted)
instead of stalling the bus. :class:`LoopbackBus` is the python-can ``BusABC`` of a client, opened
by :func:`allegro_can_driver.bus.open_bus` as interface ``blindgrasp_loopback``, channel = the
socket path. Sending to a full hub raises ENOBUFS as SocketCAN does.

An optional log writes every frame the hub passed on, in ``candump -L`` format with the hub's
timestamps, so what went over the bus can be judged afterwards by an independent reader.

Faults (:mod:`allegro_can_driver.faults`, ``--fault NAME[:k=v,...]``) are injected here: frames
dropped (a rate, bursts), delayed or reordered, a bus-off (error frames to every client, nothing
passes), a stalled position stream, a second sender's torque frames (logged on channel ``fault``),
ENOBUFS (the driver's frames are not taken: its socket buffer fills, its sends fail; what it had
queued is dropped when the fault ends). Their times count from :meth:`LoopbackHub.arm` (SIGUSR1 to
the hub process, or ``--arm`` at start).
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import heapq
import itertools
import json
import os
import selectors
import signal
import socket
import struct
import threading
import time
from pathlib import Path
from types import FrameType
from typing import Any, TextIO

import can

from allegro_can_driver.faults import Fault, FaultInjector, from_hand, parse_faults

_FRAME = struct.Struct("<dIBB8s")  # timestamp, arbitration id, flags, dlc, data
_EXTENDED, _REMOTE, _ERROR = 0x01, 0x02, 0x04
_HELLO = b"\x01"  # the hub's first datagram to a client it has accepted


def pack(msg: can.Message) -> bytes:
    """A classic CAN frame as one hub datagram."""
    flags = (_EXTENDED if msg.is_extended_id else 0) | (_REMOTE if msg.is_remote_frame else 0)
    flags |= _ERROR if msg.is_error_frame else 0
    data = bytes(msg.data or b"")[:8]
    return _FRAME.pack(float(msg.timestamp or 0.0), msg.arbitration_id, flags, msg.dlc, data.ljust(8, b"\0"))


def unpack(raw: bytes) -> can.Message:
    """The frame of one hub datagram."""
    stamp, ident, flags, dlc, data = _FRAME.unpack(raw)
    remote = bool(flags & _REMOTE)
    return can.Message(
        timestamp=stamp,
        arbitration_id=ident,
        is_extended_id=bool(flags & _EXTENDED),
        is_remote_frame=remote,
        is_error_frame=bool(flags & _ERROR),
        dlc=dlc,
        data=None if remote else data[:dlc],
    )


def candump_line(msg: can.Message, channel: str = "loop") -> str:
    """``candump -L`` text of a frame: ``(stamp) channel ID#DATA``."""
    ident = f"{msg.arbitration_id:08X}" if msg.is_extended_id else f"{msg.arbitration_id:03X}"
    body = "R" + (str(msg.dlc) if msg.dlc else "") if msg.is_remote_frame else bytes(msg.data).hex().upper()
    return f"({msg.timestamp:.6f}) {channel} {ident}#{body}"


class LoopbackHub:
    """The bus: a thread that passes every client's frames to every other client."""

    def __init__(self, path: str | Path, log: str | Path | None = None, faults: list[Fault] | None = None) -> None:
        self.path = str(path)
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)
        self._server = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self._server.bind(self.path)
        self._server.listen(16)
        self._server.setblocking(False)
        self._clients: list[socket.socket] = []
        self._selector = selectors.DefaultSelector()
        self._selector.register(self._server, selectors.EVENT_READ)
        self._stop = threading.Event()
        self._log: TextIO | None = open(log, "w", buffering=1 << 16) if log else None  # noqa: SIM115
        self.frames = 0
        self.dropped = 0  # frames a full receiver could not take
        self.injector = FaultInjector(faults or [])
        self.refused = 0  # frames of the driver's side dropped after an ENOBUFS fault
        self._hosts: set[socket.socket] = set()  # clients that sent frames a hand does not send
        self._muted: set[socket.socket] = set()  # hosts not read during an ENOBUFS fault
        self._delayed: list[tuple[float, int, bytes, socket.socket | None]] = []
        self._seq = itertools.count()
        self._thread = threading.Thread(target=self._run, name="loopback-hub", daemon=True)

    def start(self) -> LoopbackHub:
        self._thread.start()
        return self

    def arm(self) -> None:
        """The faults' times count from now."""
        self.injector.arm(time.time())

    def events(self) -> dict[str, object]:
        """The faults and when they started and ended (time.time(), the log's clock)."""
        injector = self.injector
        return {
            "armed_at": injector.armed_at,
            "faults": [f.to_dict() for f in injector.faults],
            "events": list(injector.events),
            "frames_dropped_by_faults": injector.dropped,
            "frames_refused_enobufs": self.refused,
        }

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        for sock in self._clients:
            sock.close()
        self._server.close()
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)
        if self._log is not None:
            self._log.close()
            self._log = None

    def _faults(self) -> None:
        now = time.time()
        for msg in self.injector.update(now):
            self.forward(pack(msg), None, channel="fault")
        while self._delayed and self._delayed[0][0] <= now:
            _, _, raw, sender = heapq.heappop(self._delayed)
            self.forward(raw, sender, judged=True)
        refusing = self.injector.refuses(now)
        for sock in list(self._hosts - self._muted) if refusing else []:
            self._muted.add(sock)
            self._selector.unregister(sock)
        if not refusing and self._muted:
            for sock in self._muted:  # the full queue is dropped: its frames are stale now
                with contextlib.suppress(OSError):
                    while sock.recv(64):
                        self.refused += 1
                self._selector.register(sock, selectors.EVENT_READ)
            self._muted.clear()

    def _run(self) -> None:
        while not self._stop.is_set():
            timeout = 0.0005 if self.injector.faults and self.injector.armed_at is not None else 0.05
            self._faults()
            for key, _ in self._selector.select(timeout=timeout):
                sock: socket.socket = key.fileobj  # type: ignore[assignment]
                if sock is self._server:
                    with contextlib.suppress(BlockingIOError):
                        client, _ = self._server.accept()
                        client.setblocking(False)
                        self._clients.append(client)
                        self._selector.register(client, selectors.EVENT_READ)
                        client.send(_HELLO)  # from now on the client gets every frame: it may start
                    continue
                self._read(sock)

    def _read(self, sock: socket.socket) -> None:
        while True:
            try:
                raw = sock.recv(64)
            except BlockingIOError:
                return
            except OSError:
                raw = b""
            if not raw:  # the client went away
                self._selector.unregister(sock)
                self._clients.remove(sock)
                self._hosts.discard(sock)
                sock.close()
                return
            self.forward(raw, sock)

    def forward(
        self, raw: bytes, sender: socket.socket | None = None, *, channel: str = "loop", judged: bool = False
    ) -> None:
        """Stamp (unless stamped) and pass one frame to every client but its sender (the faults permitting)."""
        if len(raw) != _FRAME.size:
            return
        if _FRAME.unpack_from(raw)[0] == 0.0:
            raw = struct.pack("<d", time.time()) + raw[8:]
        if sender is not None and not judged:
            msg = unpack(raw)
            if not from_hand(msg):
                self._hosts.add(sender)
            if self.injector.faults:
                verdict = self.injector.verdict(msg, time.time())
                if verdict.drop:
                    return
                if verdict.delay > 0.0:
                    heapq.heappush(self._delayed, (time.time() + verdict.delay, next(self._seq), raw, sender))
                    return
        self.frames += 1
        for client in self._clients:
            if client is sender:
                continue
            try:
                client.send(raw)
            except (BlockingIOError, OSError):
                self.dropped += 1
        if self._log is not None:
            self._log.write(candump_line(unpack(raw), channel) + "\n")


class LoopbackBus(can.BusABC):
    """A python-can client of a :class:`LoopbackHub` (channel = the hub's socket path)."""

    def __init__(self, channel: str, receive_own_messages: bool = False, **kwargs: Any) -> None:
        super().__init__(channel=channel, **kwargs)
        self.channel_info = f"loopback hub {channel}"
        self.receive_own_messages = receive_own_messages
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        try:
            self._sock.connect(channel)
        except OSError as exc:
            self._sock.close()
            raise OSError(exc.errno, f"no loopback CAN hub at {channel}: {exc.strerror}") from exc
        # Wait until the hub has taken us in: a frame sent before that would not reach us.
        self._sock.settimeout(5.0)
        try:
            hello = self._sock.recv(64)
        except OSError as exc:
            self._sock.close()
            raise OSError(errno.ETIMEDOUT, f"the loopback CAN hub at {channel} did not accept us: {exc}") from exc
        if hello != _HELLO:
            self._sock.close()
            raise OSError(errno.EPROTO, f"{channel} is not a loopback CAN hub")
        self._sock.setblocking(False)
        self._selector = selectors.DefaultSelector()
        self._selector.register(self._sock, selectors.EVENT_READ)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        try:
            raw = self._sock.recv(64)
        except BlockingIOError:
            if timeout == 0.0 or not self._selector.select(timeout):
                return None, False
            try:
                raw = self._sock.recv(64)
            except BlockingIOError:
                return None, False
        except OSError as exc:
            raise can.CanOperationError(f"loopback receive: {exc}", exc.errno) from exc
        if not raw:
            raise can.CanOperationError("the loopback CAN hub went away", errno.ENOTCONN)
        msg = unpack(raw)
        # Error frames are not subject to the id filters (SocketCAN delivers them by their own mask).
        return msg, msg.is_error_frame

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        try:
            self._sock.send(pack(msg))
        except BlockingIOError:
            raise can.CanOperationError("Failed to transmit: No buffer space available", errno.ENOBUFS) from None
        except OSError as exc:
            raise can.CanOperationError(f"loopback send: {exc}", exc.errno) from exc

    def shutdown(self) -> None:
        super().shutdown()
        self._selector.close()
        self._sock.close()


def main_parser() -> argparse.ArgumentParser:
    """The hub's command line."""
    parser = argparse.ArgumentParser(description="A CAN bus between processes over a Unix domain socket")
    parser.add_argument("--hub", required=True, help="socket path (the channel of the clients)")
    parser.add_argument("--log", help="write every frame passed on, candump -L format")
    parser.add_argument("--events", help="write the injected faults' events here (JSON) when stopped")
    parser.add_argument(
        "--fault", action="append", default=[], metavar="NAME[:K=V,...]", help="inject a fault (repeatable)"
    )
    parser.add_argument("--arm", action="store_true", help="fault times count from the start (else from SIGUSR1)")
    return parser


def main(argv: list[str] | None = None) -> None:
    """``loopback_hub --hub PATH [--log FILE]`` (``python -m allegro_can_driver.loopback``): serve until a signal."""
    parser = main_parser()
    args = parser.parse_args(argv)
    try:
        faults = parse_faults(args.fault)
    except ValueError as exc:
        parser.error(str(exc))
    hub = LoopbackHub(args.hub, args.log, faults).start()
    if args.arm:
        hub.arm()
    done = threading.Event()

    def on_signal(_signum: int, _frame: FrameType | None) -> None:
        done.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGUSR1, lambda _s, _f: hub.arm())
    print(f"loopback CAN hub on {args.hub}", flush=True)
    while not done.wait(0.2):
        pass
    hub.stop()
    if args.events:
        Path(args.events).write_text(json.dumps(hub.events(), indent=2) + "\n")
    print(f"loopback hub stopped: {hub.frames} frames, {hub.dropped} dropped at receivers", flush=True)


if __name__ == "__main__":
    main()
