"""Fault injection on the loopback CAN bus, and what the frames on the wire say about each fault (no rclpy).

A fault is ``NAME[:key=value,...]`` (command line ``--fault``, repeatable): it starts ``at`` seconds
after the injector is armed (the trials runner arms it when it commands TRACK) and lasts
``duration`` seconds (``inf``: to the end). Bus faults act in the hub
(:class:`FaultInjector`, used by :class:`~allegro_can_driver.loopback.LoopbackHub`); process faults
(``controller_dies``, ``hand_dies``) are carried out by whoever started the processes (the runner
kills them by PID). :func:`judge` replays a hub's frame log (``candump -L``, injected frames on
channel ``fault``) against each fault's promise (:data:`FAULTS`, the driver README's fault table).
"""

from __future__ import annotations

import math
import random
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import can
import numpy as np

from allegro_can_driver.protocol import codec
from allegro_can_driver.protocol.bus_errors import CAN_ERR_BUSOFF, CAN_ERR_RESTARTED
from allegro_can_driver.protocol.conversions import NUM_JOINTS, PWM_CLAMPS
from allegro_can_driver.protocol.ids import POSITION_IDS, TORQUE_IDS, MessageId
from allegro_can_driver.session import SessionConfig
from allegro_description.timing import CONTROL_PERIOD

_DEFAULTS = SessionConfig()
PERIOD = CONTROL_PERIOD  # s, the hand's position period
COMMAND_TIMEOUT = _DEFAULTS.command_timeout
POSITION_TIMEOUT = _DEFAULTS.position_timeout
RECONNECT_PERIOD = _DEFAULTS.reconnect_period
POLL_SLICE = 0.02  # s, the node's session.read timeout: an idle bus has its watchdogs run this often
# A command the controller published just before it died may reach the driver after the death (a
# middleware queue): the command timeout runs from its arrival, seen on the wire as the last change of
# the torque frames. Changes later than this after the death are not in transit: they are judged.
IN_TRANSIT = 0.02  # s


class FaultError(ValueError):
    """A fault description that cannot be injected."""


@dataclass(frozen=True)
class FaultKind:
    """One kind of fault: where it acts, its parameters' defaults and what the driver promises under it."""

    where: str  # "hub" or "process"
    defaults: dict[str, float]
    promise: str  # what the driver does (README fault table)
    stop_within: float | None  # s from the fault to zero torque at the hand (None: torque may go on)
    recovers: bool  # the driver streams torque again once the fault is over
    stop_from_end: bool = False  # stop_within counts from the fault's end (bus-off: nothing passes until then)


FAULTS: dict[str, FaultKind] = {
    "drop": FaultKind(
        "hub",
        {"rate": 0.1, "burst": 1.0, "duration": math.inf},
        "a set with a lost frame is dropped and counted (incomplete_sets), never mixed; torque goes on",
        None,
        True,
    ),
    "delay": FaultKind(
        "hub",
        {"ms": 2.0, "jitter_ms": 0.0, "duration": math.inf},
        "late frames: sets whose frames are spread over more than a period are dropped; torque goes on",
        None,
        True,
    ),
    "reorder": FaultKind(
        "hub",
        {"p": 0.05, "duration": math.inf},
        "a frame passed by the next one: its set is dropped and counted; torque goes on",
        None,
        True,
    ),
    "stall": FaultKind(
        "hub",
        {"duration": 0.5},
        "no position set: no torque frame; servo off (and re-start) after position_timeout, checked every read "
        "slice (20 ms); streams again after",
        POSITION_TIMEOUT + POLL_SLICE + PERIOD,
        True,
    ),
    "bus_off": FaultKind(
        "hub",
        {"duration": 0.3},
        "nothing passes while bus-off (the hand keeps its last PWM); the driver drops its command, re-opens the "
        "bus and re-runs the start-up (servo off first, every reconnect_period) once it is back; then torque again",
        RECONNECT_PERIOD + POLL_SLICE + PERIOD,
        True,
        stop_from_end=True,
    ),
    "second_sender": FaultKind(
        "hub",
        {"duration": 0.1, "pwm": 0.0},
        "another program's torque frames: no torque frame from the driver answers a set read after them, "
        "until it is reactivated",
        None,
        False,
    ),
    "enobufs": FaultKind(
        "hub",
        {"duration": 0.2},
        "a refused frame is dropped and counted (enobufs), the next cycle sends fresh ones; no stale burst",
        None,
        True,
    ),
    "controller_dies": FaultKind(
        "process",
        {},
        "no fresh command: zero torque frames after command_timeout (from the last command received), every cycle",
        COMMAND_TIMEOUT + PERIOD,
        False,
    ),
    "hand_dies": FaultKind(
        "process",
        {},
        "no position set: no torque frame beyond the answers to the sets already read; reconnect attempts",
        None,
        False,
    ),
}


@dataclass(frozen=True)
class Fault:
    """One fault to inject: its kind, start (s after arming) and parameters."""

    name: str
    at: float = 1.0
    params: dict[str, float] = field(default_factory=dict)

    @property
    def kind(self) -> FaultKind:
        return FAULTS[self.name]

    @property
    def duration(self) -> float:
        return self.params.get("duration", math.inf)

    def text(self) -> str:
        """The command-line form of the fault."""
        items = [f"at={self.at:g}"] + [f"{k}={v:g}" for k, v in sorted(self.params.items())]
        return f"{self.name}:{','.join(items)}"

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "at": self.at, "params": dict(self.params)}


def parse_fault(text: str) -> Fault:
    """``NAME[:key=value,...]`` → Fault (FaultError naming the problem)."""
    name, _, rest = text.partition(":")
    if name not in FAULTS:
        raise FaultError(f"unknown fault {name!r}; known: {', '.join(FAULTS)}")
    kind = FAULTS[name]
    params = dict(kind.defaults)
    at = 1.0
    for item in filter(None, rest.split(",")):
        key, sep, value = item.partition("=")
        if not sep:
            raise FaultError(f"fault {name}: {item!r} is not key=value")
        try:
            number = float(value)
        except ValueError:
            raise FaultError(f"fault {name}: {key}={value!r} is not a number") from None
        if math.isnan(number) or number < 0.0 or (math.isinf(number) and key != "duration"):
            raise FaultError(f"fault {name}: {key} must be >= 0 and finite (duration may be inf), got {value}")
        if key == "at":
            at = number
        elif key in params:
            params[key] = number
        else:
            raise FaultError(f"fault {name} has no parameter {key!r}; it takes at, {', '.join(params) or '-'}")
    if ("rate" in params and params["rate"] > 1.0) or ("p" in params and params["p"] > 1.0):
        raise FaultError(f"fault {name}: a rate or probability must be in [0, 1]")
    if "burst" in params and params["burst"] < 1.0:
        raise FaultError(f"fault {name}: burst is a mean number of frames, >= 1")
    if name == "second_sender" and abs(params["pwm"]) > int(PWM_CLAMPS.min()):
        raise FaultError(f"fault second_sender: pwm must be within the clamps (|pwm| <= {int(PWM_CLAMPS.min())})")
    return Fault(name, at, params)


def parse_faults(texts: Iterable[str]) -> list[Fault]:
    return [parse_fault(t) for t in texts]


def from_hand(msg: can.Message) -> bool:
    """Whether a frame is one the hand sends (positions, temperatures, status, IMU, answers) by its id."""
    if msg.is_error_frame:
        return False
    message_id = msg.arbitration_id >> 2
    requests = (MessageId.INFORMATION, MessageId.SERIAL, *POSITION_IDS)
    return message_id < MessageId.SERVO_ON or (message_id in requests and not msg.is_remote_frame)


@dataclass
class Verdict:
    """What the hub does with one frame now: pass it (after `delay` s), or drop it, and what to inject."""

    drop: bool = False
    delay: float = 0.0


class FaultInjector:
    """The hub's side of the faults: per frame, drop / delay it; per moment, what to inject; a timeline."""

    def __init__(self, faults: Sequence[Fault], seed: int = 0) -> None:
        self.faults = [f for f in faults if f.kind.where == "hub"]
        self.armed_at: float | None = None
        self.events: list[dict[str, Any]] = []  # {"fault", "event": start|end, "time"}
        self._rng = random.Random(seed)
        self._burst_left = 0
        self._started: set[int] = set()
        self._ended: set[int] = set()
        self._next_injection = 0.0
        self.dropped = 0

    def arm(self, now: float) -> None:
        """Fault times count from now."""
        if self.armed_at is None:
            self.armed_at = now

    def active(self, name: str, now: float) -> Fault | None:
        if self.armed_at is None:
            return None
        for fault in self.faults:
            if fault.name != name:
                continue
            start = self.armed_at + fault.at
            if start <= now < start + fault.duration:
                return fault
        return None

    def update(self, now: float) -> list[can.Message]:
        """Record starts and ends; the frames to inject now (bus-off error frames, a second sender's torque)."""
        out: list[can.Message] = []
        if self.armed_at is None:
            return out
        for i, fault in enumerate(self.faults):
            start = self.armed_at + fault.at
            if i not in self._started and now >= start:
                self._started.add(i)
                self.events.append({"fault": fault.text(), "name": fault.name, "event": "start", "time": now})
                if fault.name == "bus_off":
                    out.append(can.Message(is_error_frame=True, arbitration_id=CAN_ERR_BUSOFF, dlc=8, timestamp=now))
            if i in self._started and i not in self._ended and now >= start + fault.duration:
                self._ended.add(i)
                self.events.append({"fault": fault.text(), "name": fault.name, "event": "end", "time": now})
                if fault.name == "bus_off":
                    restarted = can.Message(is_error_frame=True, arbitration_id=CAN_ERR_RESTARTED, dlc=8, timestamp=now)
                    out.append(restarted)
        second = self.active("second_sender", now)
        if second is not None and now >= self._next_injection:
            self._next_injection = now + PERIOD
            pwm = [int(second.params["pwm"])] * 4
            for finger in range(4):
                msg = codec.encode_set_torque(finger, pwm)
                msg.timestamp = now
                out.append(msg)
        return out

    def verdict(self, msg: can.Message, now: float) -> Verdict:
        """What happens to one frame a client sent."""
        if self.active("bus_off", now) is not None:
            return self._dropped()
        if self.active("stall", now) is not None and from_hand(msg) and msg.arbitration_id >> 2 in POSITION_IDS:
            return self._dropped()
        drop = self.active("drop", now)
        if drop is not None:
            if self._burst_left > 0:
                self._burst_left -= 1
                return self._dropped()
            # Bursts start at rate/burst per frame so that `rate` of all frames is lost on average.
            burst = drop.params["burst"]
            if self._rng.random() < drop.params["rate"] / burst:
                self._burst_left = max(0, round(self._rng.expovariate(1.0 / burst)) - 1) if burst > 1 else 0
                return self._dropped()
        verdict = Verdict()
        delay = self.active("delay", now)
        if delay is not None:
            jitter = delay.params["jitter_ms"] * self._rng.random()
            verdict.delay = (delay.params["ms"] + jitter) * 1e-3
        reorder = self.active("reorder", now)
        if reorder is not None and self._rng.random() < reorder.params["p"]:
            verdict.delay = max(verdict.delay, 0.5 * PERIOD / 4)  # passed by the next frame of its set
        return verdict

    def refuses(self, now: float) -> bool:
        """ENOBUFS: the hub takes no frame from the driver's side now (its socket buffer fills)."""
        return self.active("enobufs", now) is not None

    def _dropped(self) -> Verdict:
        self.dropped += 1
        return Verdict(drop=True)


# ---- judging a frame log -----------------------------------------------------------------------------
_LINE = re.compile(r"\((?P<t>[\d.]+)\) (?P<ch>\S+) (?P<id>[0-9A-Fa-f]+)#(?P<body>\S*)")


@dataclass(frozen=True)
class WireFrame:
    t: float
    channel: str
    arbitration_id: int
    data: bytes
    remote: bool


def read_log(lines: Iterable[str]) -> list[WireFrame]:
    """The frames of a ``candump -L`` log (error frames and foreign lines are skipped)."""
    out = []
    for line in lines:
        m = _LINE.match(line.strip())
        if m is None:
            continue
        body = m["body"]
        remote = body.startswith("R")
        data = b"" if remote else bytes.fromhex(body)
        out.append(WireFrame(float(m["t"]), m["ch"], int(m["id"], 16), data, remote))
    return out


def _torque(frame: WireFrame) -> tuple[int, list[int]] | None:
    if frame.remote or frame.arbitration_id >> 2 not in TORQUE_IDS or len(frame.data) != 8:
        return None
    finger = (frame.arbitration_id >> 2) - TORQUE_IDS[0]
    return finger, [int.from_bytes(frame.data[2 * j : 2 * j + 2], "little", signed=True) for j in range(4)]


def judge(frames: Sequence[WireFrame], fault: Fault, start: float, end: float | None) -> dict[str, Any]:
    """One fault against the frames on the wire: time to zero torque at the hand, torque after it, recovery.

    The hand's torque is replayed from every frame it received (servo on/off, the last PWM per
    finger): "zero" is the first moment after `start` at which it is zero on every joint
    (``time_to_zero_torque_s``, wire time). The promise is judged on ``zero_answers_set_after_s``:
    for a zero torque answer the stamp of the position set it answers (the hand's clock: a loaded
    host answering late shows in the difference, not as a broken promise), for a servo off its own
    time. The driver's frames are those on channel ``loop``; injected ones are on ``fault``.
    """
    kind = fault.kind
    pwm = np.zeros(NUM_JOINTS, dtype=np.int64)
    servo = False
    zero_at: float | None = None
    torque_after: list[float] = []  # driver's non-zero torque frames after the promise, during the fault
    out_of_range = 0
    resumed: float | None = None
    fault_end = end if end is not None else math.inf
    # Torque frames must stay off to the fault's end if the driver recovers, for good if it must not.
    window_end = fault_end if kind.recovers else math.inf
    stop_ref = fault_end if kind.stop_from_end and math.isfinite(fault_end) else start
    if fault.name == "controller_dies":
        # From the last command the driver received: the death, or a command still in transit then.
        stop_ref = max(start, min(_last_command_change(frames, start + IN_TRANSIT), start + IN_TRANSIT))
    due = stop_ref + kind.stop_within if kind.stop_within is not None else math.inf
    allowance = 0
    last_set: float | None = None
    zero_set: float | None = None
    if fault.name in ("second_sender", "hand_dies"):
        # Load-independent, from the order on the wire: the driver answers sets in the order it reads
        # them, so after the fault only the sets it had not answered yet may still get their torque
        # frames (each set one burst of four); every further burst breaks the promise.
        due = start
        allowance = 4 * _unanswered_sets(frames, start)
    if fault.name == "hand_dies":
        zero_at = start  # a dead hand applies nothing: what counts is that no torque frame follows
    for f in frames:
        mid = f.arbitration_id >> 2
        if mid == MessageId.SERVO_ON and not f.remote:
            servo = True
        elif mid == MessageId.SERVO_OFF and not f.remote:
            servo = False
            pwm[:] = 0
        torque = _torque(f)
        if torque is not None:
            finger, values = torque
            pwm[4 * finger : 4 * finger + 4] = values
            clamps = PWM_CLAMPS[4 * finger : 4 * finger + 4]
            out_of_range += int(np.any(np.abs(values) > clamps))
            nonzero = any(values)
            if f.channel == "loop" and f.t >= start:
                if due < f.t < window_end and nonzero:
                    if allowance:
                        allowance -= 1
                    else:
                        torque_after.append(f.t)
                if nonzero and f.t >= fault_end and resumed is None:
                    resumed = f.t
        if mid == POSITION_IDS[-1] and not f.remote:
            last_set = f.t
        if f.t >= stop_ref and zero_at is None and (not servo or not pwm.any()):
            zero_at = f.t
            # A zero answer: judged by the set it answers (the hand's clock), not by when the loaded
            # host got it out; a servo off (a watchdog) by its own time.
            zero_set = last_set if torque is not None and last_set is not None and last_set >= stop_ref else f.t
    result: dict[str, Any] = {
        "fault": fault.text(),
        "promise": kind.promise,
        "zero_torque_within_s": kind.stop_within,
        "time_to_zero_torque_s": None if zero_at is None else zero_at - stop_ref,
        "zero_answers_set_after_s": None if zero_set is None else zero_set - stop_ref,
        "counted_from": "fault end" if stop_ref != start else "fault start",
        "torque_frames_after_promise": len(torque_after),
        "pwm_out_of_range_frames": out_of_range,
    }
    if kind.recovers and math.isfinite(fault_end):
        result["recovered_after_s"] = None if resumed is None else resumed - fault_end
    ok = out_of_range == 0 and not torque_after
    if kind.stop_within is not None:
        ok = ok and zero_set is not None and zero_set - stop_ref <= kind.stop_within
    if kind.recovers and math.isfinite(fault_end):
        ok = ok and resumed is not None
    result["kept_promise"] = ok
    return result


def _last_command_change(frames: Sequence[WireFrame], until: float) -> float:
    """The wire time, up to `until`, of the driver's last torque frame that differs from its predecessor.

    The driver repeats a held command's frames unchanged every set; a new command changes them.
    """
    last: dict[int, list[int]] = {}
    changed = -math.inf
    for f in frames:
        if f.t > until or f.channel != "loop":
            continue
        torque = _torque(f)
        if torque is None:
            continue
        finger, values = torque
        if last.get(finger) != values and any(values):
            changed = f.t
        last[finger] = values
    return changed


def _unanswered_sets(frames: Sequence[WireFrame], start: float) -> int:
    """Position sets on the wire before start that the driver's torque bursts before start had not answered.

    Counted from the driver's last servo on before start; a set it skipped (a backlog caught up with
    one burst) counts as unanswered, so the allowance errs on the lenient side by those.
    """
    # From the driver's last servo on (its start-up or re-start): from there on it answers every set.
    since = max((f.t for f in frames if f.t < start and f.arbitration_id >> 2 == MessageId.SERVO_ON), default=-math.inf)
    window = [f for f in frames if since <= f.t < start]
    sets = sum(1 for f in window if f.arbitration_id >> 2 == POSITION_IDS[-1])
    bursts = sum(1 for f in window if f.channel == "loop" and _torque(f) is not None) // 4
    return max(0, sets - bursts)
