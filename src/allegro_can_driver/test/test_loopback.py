"""The loopback CAN bus between processes: frames intact, in order, stamped, nothing on a network."""

from __future__ import annotations

import subprocess
import sys
import uuid
from pathlib import Path

import can
import numpy as np
import pytest

from allegro_can_driver.bus import LOOPBACK_INTERFACE, open_bus
from allegro_can_driver.emulator import EmulatedHand
from allegro_can_driver.loopback import LoopbackHub, candump_line, pack, unpack
from allegro_can_driver.protocol import codec
from allegro_can_driver.session import HandSession, JointSample, SessionConfig, SessionState
from allegro_description.hand import close_loop


@pytest.fixture
def hub(tmp_path: Path):
    path = Path("/tmp") / f"bg-loop-{uuid.uuid4().hex[:8]}.sock"  # AF_UNIX paths are short
    hub = LoopbackHub(path, tmp_path / "bus.log").start()
    yield hub
    hub.stop()


FRAMES = [
    can.Message(arbitration_id=0x104, is_extended_id=False, data=b""),
    can.Message(arbitration_id=0x200, is_extended_id=False, is_remote_frame=True, dlc=0),
    can.Message(arbitration_id=0x7FE, is_extended_id=False, data=bytes(range(8))),
    can.Message(arbitration_id=0x1FFFFFFF, is_extended_id=True, data=b"\x01\x02"),
    can.Message(arbitration_id=0x040, is_error_frame=True, is_extended_id=False, data=bytes(8)),
]


def test_frames_round_trip_the_wire_format():
    for msg in FRAMES:
        back = unpack(pack(msg))
        assert (back.arbitration_id, back.is_extended_id, back.is_remote_frame, back.is_error_frame, back.dlc) == (
            msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame, msg.is_error_frame, msg.dlc,
        )  # fmt: skip
        assert bytes(back.data) == bytes(msg.data or b"")
    assert candump_line(unpack(pack(FRAMES[1]))).endswith("200#R")


def test_every_other_client_gets_every_frame_in_order_stamped_by_the_hub(hub):
    a, b, c = (open_bus(LOOPBACK_INTERFACE, hub.path) for _ in range(3))
    try:
        for k in range(200):
            a.send(codec.encode_set_torque(k % 4, [k, -k, 0, 1]))
        got_b = [b.recv(2.0) for _ in range(200)]
        got_c = [c.recv(2.0) for _ in range(200)]
        assert a.recv(0.05) is None  # not its own frames
    finally:
        for bus in (a, b, c):
            bus.shutdown()
    for got in (got_b, got_c):
        assert [codec.decode(m).pwm[0] for m in got] == list(range(200))
        stamps = [m.timestamp for m in got]
        assert stamps == sorted(stamps)
        assert stamps[0] > 1e9  # epoch time from the hub
    assert hub.frames == 200


def test_a_missing_hub_is_an_oserror_naming_the_path():
    with pytest.raises(OSError, match="no loopback CAN hub at /tmp/nonexistent-hub"):
        open_bus(LOOPBACK_INTERFACE, "/tmp/nonexistent-hub.sock")


def test_the_session_and_an_emulated_hand_in_another_process(hub, tmp_path):
    script = (
        "import sys, time\n"
        "from allegro_can_driver.bus import open_bus\n"
        "from allegro_can_driver.emulator import EmulatedHand\n"
        "from allegro_can_driver.protocol import codec\n"
        f"bus = open_bus('{LOOPBACK_INTERFACE}', sys.argv[1])\n"
        "hand = EmulatedHand(bus); hand.start()\n"
        "print('ready', flush=True)\n"
        # Told how many the session sent, the hand waits for the last ones still on their way through
        # the hub (stopping at once lost one of 404 in CI), then reports what it got.
        "want = int(sys.stdin.readline())\n"
        "deadline = time.monotonic() + 5.0\n"
        "while hand.stats.received[codec.SetTorque] < want and time.monotonic() < deadline:\n"
        "    time.sleep(0.01)\n"
        "hand.stop(); bus.shutdown()\n"
        "print(hand.stats.received[codec.SetTorque], flush=True)\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", script, hub.path], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout.readline().strip() == "ready"
        session = HandSession(lambda: open_bus(LOOPBACK_INTERFACE, hub.path), SessionConfig(position_timeout=1.0))
        session.start()
        samples: list[JointSample] = []
        answered = close_loop(
            session, lambda _sample: np.full(16, 0.02), 100, timeout=1.0, after=lambda s, _a: samples.append(s)
        )
        assert answered == 100
        assert session.state is SessionState.STREAMING
        session.close()  # + the four zero-torque frames
        sent = session.stats.torque_frames_sent
        out, _ = proc.communicate(f"{sent}\n", timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert len(samples) == 100
    assert session.stats.incomplete_sets == 0
    assert int(out.split()[-1]) == sent  # the other process's hand got every torque frame the session sent
    hub._log.flush()
    log = (tmp_path / "bus.log").read_text().splitlines()
    assert sum("#" in line and " 180#" in line for line in log) == sent // 4  # the hub's own record


def test_an_emulated_hand_accepts_the_loopback_bus(hub):
    bus = open_bus(LOOPBACK_INTERFACE, hub.path)
    try:
        hand = EmulatedHand(bus)
        assert hand.bus is bus
    finally:
        bus.shutdown()
