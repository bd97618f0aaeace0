"""``./blindgrasp bench driver``: per-cycle processing time and frame-to-torque latency on the virtual bus.

By default one process: the emulated hand, the driver's session and a passive sniffer share a
python-can virtual bus (on SocketCAN the emulated hand runs in a process of its own). Per cycle the
session reads the four position frames, sends four torque frames, and the host side then builds the
joint_states message and converts the next command (what the node does). The sniffer sees every
frame with its send time, so the latency from the last position frame of a cycle to the fourth
torque frame is measured on the bus itself.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import subprocess
import sys
import threading
import time
import uuid

import can
import numpy as np
from blindgrasp_bringup.processes import interrupt
from sensor_msgs.msg import JointState  # the node's per-cycle message, built but not published

from allegro_can_driver.bus import open_bus
from allegro_can_driver.emulator import EmulatedHand
from allegro_can_driver.protocol.ids import MessageId, split_id
from allegro_can_driver.session import HandSession, SessionConfig
from allegro_description import JOINT_NAMES


def _sniff(bus: can.BusABC, out: list[tuple[float, int]], stop: threading.Event) -> None:
    while not stop.is_set():
        msg = bus.recv(timeout=0.05)
        if msg is not None:
            out.append((msg.timestamp, msg.arbitration_id))


def frame_to_torque_latencies(frames: list[tuple[float, int]]) -> list[float]:
    """Seconds from each cycle's last position frame (finger 3) to the fourth torque frame after it."""
    latencies: list[float] = []
    # By send time: the virtual bus fills its receivers' queues one after the other, so the sniffer
    # can get a torque frame before its copy of the position frame that caused it.
    frames = sorted(frames)
    last_position: float | None = None
    torques = 0
    for stamp, can_id in frames:
        message_id, _ = split_id(can_id)
        if message_id == MessageId.POSITION_3:
            last_position, torques = stamp, 0
        elif MessageId.SET_TORQUE_0 <= message_id <= MessageId.SET_TORQUE_3 and last_position is not None:
            torques += 1
            if torques == 4:
                latencies.append(stamp - last_position)
                last_position = None
    return latencies


class _HandProcess:
    """The emulated hand in a process of its own, as on a lab PC (``emulator --channel vcan0``).

    On SocketCAN the driver's frame timing is judged by kernel timestamps: an emulator thread in the
    bench's process would share the GIL with the session and the sniffer, and a set's four frames
    could leave further apart than a period (the session then drops it as incomplete).
    """

    def __init__(self, interface: str, channel: str, ready_timeout: float = 90.0) -> None:
        cmd = [sys.executable, "-m", "allegro_can_driver.emulator", "--interface", interface, "--channel", channel]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        assert self.proc.stdout is not None
        deadline = time.monotonic() + ready_timeout
        lines: list[str] = []
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()  # EOF ("") when the emulator exits
            if not line:
                break
            lines.append(line.rstrip())
            if line.startswith("emulated Allegro V4"):
                return
        self.stop()
        raise RuntimeError(f"the emulator did not start on {interface}:{channel}: {' | '.join(lines)}")

    def stop(self) -> None:
        interrupt(self.proc)
        if self.proc.stdout is not None:
            self.proc.stdout.close()


def _pct(values: list[float] | np.ndarray, q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else math.nan


def run(
    cycles: int,
    interface: str = "virtual",
    channel: str | None = None,
    real_hand: bool = False,
    position_period_ms: int = SessionConfig.position_period_ms,
) -> dict[str, float]:
    """Run the bench for ``cycles`` position sets; figures in milliseconds and counts.

    Default: everything on a fresh python-can virtual bus. ``interface="socketcan"`` runs the same
    on a SocketCAN channel (vcan0, or can0 with ``real_hand``: then no emulator is started and the
    commanded torque is zero, so the bench is safe on a real hand). position_period_ms: the
    periodic read asked of the hand (the V4's 3 ms by default).
    """
    channel = channel or f"bench-{uuid.uuid4().hex[:8]}"
    # The virtual bus lives in this process only: its emulated hand is a thread here.
    in_process = not real_hand and interface == "virtual"
    hand_bus = open_bus(interface, channel) if in_process else None
    drv_bus = open_bus(interface, channel)
    sniff_bus = open_bus(interface, channel)  # a SocketCAN socket sees the other local sockets' frames
    frames: list[tuple[float, int]] = []
    stop = threading.Event()
    sniffer = threading.Thread(target=_sniff, args=(sniff_bus, frames, stop), daemon=True)
    hand = None if hand_bus is None else EmulatedHand(hand_bus)
    hand_process: _HandProcess | None = None
    amplitude = 0.0 if real_hand else 0.05
    session = HandSession(drv_bus, SessionConfig(position_period_ms=position_period_ms))
    names = list(JOINT_NAMES)
    host_times: list[float] = []
    try:
        if hand is not None:
            hand.start()
        elif not real_hand:
            hand_process = _HandProcess(interface, channel)
        sniffer.start()
        session.start()
        gc.freeze()
        started = time.monotonic()
        while session.stats.position_sets < cycles and time.monotonic() - started < cycles * 0.01 + 5.0:
            sample = session.read(0.05)
            if sample is None:
                continue
            t0 = time.perf_counter()
            msg = JointState(name=names)
            msg.position = sample.position.tolist()
            msg.velocity = sample.velocity.tolist()
            msg.effort = sample.effort.tolist()
            session.write(amplitude * np.sin(2.0 * np.pi * 0.5 * sample.stamp + np.arange(16)))
            host_times.append(sample.processing_time + time.perf_counter() - t0)
        elapsed = time.monotonic() - started
        session.stop()
        time.sleep(0.05)
    finally:
        stop.set()
        sniffer.join(timeout=1.0)
        if hand is not None:
            hand.stop()
        if hand_process is not None:
            hand_process.stop()
        for bus in (drv_bus, hand_bus, sniff_bus):
            if bus is not None:
                bus.shutdown()
    processing = list(session.processing_times)[-cycles:]
    latency = frame_to_torque_latencies(frames)
    stamps = [t for t, i in frames if split_id(i)[0] == MessageId.POSITION_3]
    periods = np.diff(stamps) if len(stamps) > 1 else np.array([])
    return {
        "cycles": float(session.stats.position_sets),
        "set_rate_hz": session.stats.position_sets / elapsed,
        "processing_p50_ms": _pct(processing, 50) * 1e3,
        "processing_p99_ms": _pct(processing, 99) * 1e3,
        "host_cycle_p50_ms": _pct(host_times, 50) * 1e3,
        "host_cycle_p99_ms": _pct(host_times, 99) * 1e3,
        "latency_p50_ms": _pct(latency, 50) * 1e3,
        "latency_p99_ms": _pct(latency, 99) * 1e3,
        "latency_over_3ms": float(sum(1 for x in latency if x > 0.003)),
        "hand_period_p50_ms": _pct(periods, 50) * 1e3,
        "hand_period_p99_ms": _pct(periods, 99) * 1e3,
        "incomplete_sets": float(session.stats.incomplete_sets),
        "torque_frames_sent": float(session.stats.torque_frames_sent),
        "skipped_torque_sets": float(session.stats.skipped_torque_sets),
        "position_losses": float(session.stats.position_losses),
    }


def main(argv: list[str] | None = None) -> None:
    """Console script ``bench``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=3000, help="position sets to run (333 per second)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.add_argument("--interface", default="virtual", help="virtual (default) or socketcan")
    parser.add_argument("--channel", default=None, help="e.g. vcan0; default: a fresh virtual channel")
    parser.add_argument("--real-hand", action="store_true", help="no emulator, zero torque: a real hand answers")
    args = parser.parse_args(argv)
    figures = run(args.cycles, args.interface, args.channel, args.real_hand)
    if args.json:
        print(json.dumps(figures, indent=2))
        return
    f = figures
    where = f"{args.interface}:{args.channel or 'virtual'}"
    hand = "a real hand (zero torque)" if args.real_hand else "emulated V4 hand"
    print(f"allegro_can_driver bench: {f['cycles']:.0f} cycles on {where}, {hand}")
    print(
        f"  hand set rate        {f['set_rate_hz']:.1f} Hz "
        f"(period p50 {f['hand_period_p50_ms']:.3f} ms, p99 {f['hand_period_p99_ms']:.3f} ms)"
    )
    print(
        f"  cycle processing     p50 {f['processing_p50_ms']:.3f} ms  p99 {f['processing_p99_ms']:.3f} ms"
        "  (4th position frame read -> 4th torque frame sent)"
    )
    print(
        f"  host cycle           p50 {f['host_cycle_p50_ms']:.3f} ms  p99 {f['host_cycle_p99_ms']:.3f} ms"
        "  (the above + JointState build + next command conversion)"
    )
    print(
        f"  bus latency          p50 {f['latency_p50_ms']:.3f} ms  p99 {f['latency_p99_ms']:.3f} ms"
        f"  (last position frame -> 4th torque frame; {f['latency_over_3ms']:.0f} over 3 ms)"
    )
    print(
        f"  incomplete sets {f['incomplete_sets']:.0f}, torque frames sent {f['torque_frames_sent']:.0f}, "
        f"sets without a torque burst (backlog after a stall) {f['skipped_torque_sets']:.0f}, "
        f"position losses {f['position_losses']:.0f}"
    )


if __name__ == "__main__":
    main()
