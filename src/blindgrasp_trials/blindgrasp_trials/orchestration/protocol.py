"""The one trial protocol: the sequence every closed-loop trial runs, whatever carries it out (no rclpy).

A :class:`TrialHand` is the simulator and the controller as the protocol sees them. Two implement
it: the ROS runner's (runner.RosHand: service calls to the simulator and controller processes)
and the in-process one (inprocess.InProcessHand: the simulator's World and the controller's law
in this process, for sweeps). :func:`run_protocol` is the sequence, defined once:

1. pause the simulator and step it until the controller has answered a joint state;
2. HOLD (x(0) := the current virtual frame, integrator reset); or, taking the grasp
   (spec.take_grasp: the hand starts open at the pre-grasp posture, the object in its fixture),
   POSTURE to the pre-grasp for PREGRASP_SETTLE, then GRASP, stepping until the controller
   reports HOLD (it enters it by itself on contact; the simulator's fixture then lets go);
3. step one tick at a time through the simulator's start-up hold until the object is released;
4. set_reference (FRAME_INITIAL: r = x(0) + Δr, the trial's tolerance and ramp) one tick after the
   release, then TRACK;
5. run to t0 + duration (t0: the simulated time of the reference command), stepping exactly to each
   external wrench pulse of the spec and applying it there; stop DROP_GRACE after a drop unless
   asked to keep going;
6. pause.

Both hands produce a :class:`~blindgrasp_trials.bags.trialdata.TrialData` judged by the same
``metrics.compute_metrics``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

from blindgrasp_controller.law.controller import Mode
from blindgrasp_trials.campaigns.suites import TrialSpec, WrenchPulse

DROP_GRACE = 0.5  # s of simulated time run after a drop before the trial stops
PREGRASP_POSTURE = "pregrasp"  # the pre-grasp's name in the controller's posture table (the runner adds it)
PREGRASP_SETTLE = 0.2  # s in POSTURE at the pre-grasp before GRASP is commanded
GRASP_MARGIN = 2.0  # s past the controller's grasp_timeout the protocol waits for GRASP to end


class ProtocolError(RuntimeError):
    """The sequence could not go on (GRASP opened again, the hold never ended)."""


@dataclass
class ProtocolState:
    """What the protocol established so far (filled in as it goes; read after a crash too)."""

    release_time: float | None = None
    grasp_command_time: float | None = None  # GRASP commanded (take_grasp)
    grasp_hold_time: float | None = None  # the controller reported HOLD after GRASP
    grasp_event: str = ""  # the controller's report of the grasp (its ControllerState.event)
    reference_time: float | None = None  # t0
    reference_goal: list[float] = field(default_factory=list)
    tolerance_in_force: list[float] = field(default_factory=list)
    tracking: bool = False  # TRACK commanded: from here on the run is a trial
    drop_seen: float | None = None  # simulated time the hand first reported the drop
    wrenches_applied: list[float] = field(default_factory=list)  # simulated times
    end_time: float | None = None


class TrialHand(Protocol):
    """The simulator + controller pair as the protocol drives it."""

    def pause(self) -> None:
        """Stop simulated time (from now on it advances only by step/run)."""

    def wait_for_controller(self) -> None:
        """Step the paused simulator until the controller has answered a joint state."""

    def hold(self) -> None:
        """Controller HOLD with the integrator reset; raises on refusal."""

    def posture(self, name: str) -> None:
        """Controller POSTURE to the named posture; raises on refusal."""

    def grasp(self) -> None:
        """Controller GRASP; raises on refusal."""

    def controller_mode(self) -> tuple[int, str]:
        """The controller's latest mode (a law.Mode value, as in ControllerState) and its latest non-empty event."""

    def step(self) -> bool:
        """One lockstep tick; returns whether the object is still held by the start-up hold."""

    def sim_time(self) -> float:
        """Simulated time of the latest tick [s]."""

    def set_reference(self, spec: TrialSpec) -> tuple[list[float], list[float]]:
        """Command FRAME_INITIAL with spec.reference, spec.tolerance, spec.ramp_time; returns (goal, tolerance)."""

    def track(self) -> None:
        """Controller TRACK (integrator kept); raises on refusal."""

    def run(self, until: float, stop: Callable[[float], bool], exact: bool) -> None:
        """Advance to simulated time `until` or until stop(now) is true (checked every tick or message).

        exact: land on `until` to the tick (the next action happens there), else as fast as possible.
        """

    def dropped(self) -> bool:
        """Whether the simulator has reported the object dropped."""

    def apply_wrench(self, pulse: WrenchPulse) -> None:
        """External wrench on the object from now for pulse.duration."""


def run_protocol(
    hand: TrialHand,
    spec: TrialSpec,
    *,
    stop_after_drop: bool = True,
    state: ProtocolState | None = None,
    max_hold_ticks: int = 100_000,
    grasp_timeout: float = 5.0,
) -> ProtocolState:
    """Run the trial protocol (module docstring) on `hand`; returns (and fills) `state`.

    grasp_timeout: the controller's (take_grasp), GRASP_MARGIN added.
    """
    state = state if state is not None else ProtocolState()
    hand.pause()
    hand.wait_for_controller()
    if spec.take_grasp:
        take_grasp(hand, state, grasp_timeout)
    else:
        hand.hold()
    for _ in range(max_hold_ticks):
        if not hand.step():
            break
    else:
        raise ProtocolError("the simulator never released the object (start-up hold never ended)")
    state.release_time = state.reference_time = t0 = hand.sim_time()
    goal, tolerance = hand.set_reference(spec)
    state.reference_goal, state.tolerance_in_force = list(goal), list(tolerance)
    hand.track()
    state.tracking = True
    end = t0 + spec.duration

    def stop(now: float) -> bool:
        if state.drop_seen is None and hand.dropped():
            state.drop_seen = now
        return stop_after_drop and state.drop_seen is not None and now >= state.drop_seen + DROP_GRACE

    for pulse in pulses_within(spec.wrench_pulses, spec.duration):
        hand.run(t0 + pulse.start, stop, exact=True)
        if stop(hand.sim_time()):
            break
        hand.apply_wrench(pulse)
        state.wrenches_applied.append(hand.sim_time())
    if not stop(hand.sim_time()):
        hand.run(end, stop, exact=False)
    hand.pause()
    state.end_time = hand.sim_time()
    return state


def take_grasp(hand: TrialHand, state: ProtocolState, grasp_timeout: float = 5.0) -> None:
    """POSTURE to the pre-grasp, settle, GRASP, step until the controller reports HOLD (state filled in).

    ProtocolError when GRASP ends otherwise (it opened again: no contact, or closed on nothing).
    """
    hand.posture(PREGRASP_POSTURE)
    settle_until = hand.sim_time() + PREGRASP_SETTLE
    while hand.sim_time() < settle_until - 1e-9:
        hand.step()
    state.grasp_command_time = hand.sim_time()
    hand.grasp()
    give_up = state.grasp_command_time + grasp_timeout + GRASP_MARGIN
    seen_grasp = False
    while hand.sim_time() < give_up:
        hand.step()
        mode, event = hand.controller_mode()
        if mode == Mode.GRASP:
            seen_grasp = True
        elif mode == Mode.HOLD and seen_grasp:
            state.grasp_hold_time = hand.sim_time()
            state.grasp_event = event
            return
        elif seen_grasp:
            raise ProtocolError(f"GRASP did not take the object (mode {mode} now): {event or 'no event reported'}")
    raise ProtocolError(f"GRASP did not end within {grasp_timeout + GRASP_MARGIN:.1f} s of simulated time")


def pulses_within(pulses: Sequence[WrenchPulse], duration: float) -> list[WrenchPulse]:
    """The pulses that start inside the trial, in time order."""
    return sorted((p for p in pulses if 0.0 <= p.start < duration), key=lambda p: p.start)
