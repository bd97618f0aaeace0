"""A trial in one process without ROS: the shared in-process trial, summarised on one line, with study switches.

For parameter studies: each trial runs through blindgrasp_trials.orchestration.inprocess.run_inprocess, i.e. the
same TrialSpec and parameter mapping as the runner (runner.sim_parameters /
runner.controller_parameters over the nodes' defaults), the one trial protocol
(protocol.run_protocol: HOLD on the first answer, through the start-up hold, the reference one tick
after the release, TRACK, the spec's wrench pulses, DROP_GRACE after a drop) and the shared metrics
(metrics.compute_metrics); no bag and no processes, so a 10 s trial takes seconds. This tool adds
candidate pinch tilts (--tilts), a state trace (--trace) and the used joints' least limit margin;
the suites' numbers come from the recorded runs.

  ./blindgrasp exec python src/blindgrasp_trials/tools/fast_trial.py SUITE [--set k=v ...] [--sim k=v ...]
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pybullet as pb

from blindgrasp_controller.law import Mode
from blindgrasp_sim.parameters import start_scenario
from blindgrasp_sim.physics import World
from blindgrasp_trials.campaigns.suites import TrialSpec, get_suite
from blindgrasp_trials.orchestration.inprocess import InProcessHand, run_inprocess
from blindgrasp_trials.orchestration.runner import sim_parameters

TRACE = 0  # ticks between state prints; 0 = none
TILTS: tuple[float, ...] = ()  # candidate pinch tilts replacing the scenario's; () = the scenario's
USED_JOINTS = np.r_[0:8, 12:16]  # index, middle, thumb: the ring is parked


@dataclass
class Summary:
    """What a fast trial shows: the shared metrics' virtual-frame figures, plus the least limit margin."""

    name: str
    dropped_at: float | None  # s after the reference command
    final_error: list[float]
    tolerance: list[float]
    first_in: float | None
    settled: float | None
    peak_abs_error: list[float]
    saturated_fraction: float
    min_limit_margin: float
    min_contacts: int

    def line(self) -> str:
        """One line of text."""
        e = self.final_error
        state = f"LOST {self.dropped_at:.2f}s" if self.dropped_at is not None else "held"
        first = "-" if self.first_in is None else f"{self.first_in:.2f}"
        settled = "-" if self.settled is None else f"{self.settled:.2f}"
        return (
            f"{self.name:34s} {state:11s} in@{first:>5s} settled@{settled:>5s} "
            f"e=({e[0] * 1e3:+.1f},{e[1] * 1e3:+.1f},{e[2] * 1e3:+.1f})mm "
            f"({e[3]:+.3f},{e[4]:+.3f},{e[5]:+.3f})rad sat {self.saturated_fraction * 100:.0f}% "
            f"margin {self.min_limit_margin:.3f} contacts>={self.min_contacts}"
        )


class StudyHand(InProcessHand):
    """The in-process hand with this tool's switches: the TILTS grasp candidates and the TRACE print."""

    def __init__(self, spec: TrialSpec) -> None:
        scenario = start_scenario(sim_parameters(spec))
        if TILTS:
            scenario = replace(scenario, grasp=replace(scenario.grasp, tilts=TILTS))
        super().__init__(spec, scenario=scenario)
        self._tracked = 0

    def _answer(self) -> None:
        super()._answer()
        if TRACE and self.law.mode == Mode.TRACK:
            self._tracked += 1
            if self._tracked % TRACE == 1:
                q = self._rows["q"][-1]
                _trace(self.world, self.world.time, q=q, margin=joint_margins(q), info=self.info)

    def min_limit_margin(self, since: float) -> float:
        """The used joints' least distance to a joint limit from simulated time `since` on [rad]."""
        t = np.asarray(self._rows["t"])
        q = np.asarray(self._rows["q"])[t >= since]
        return float(np.min(joint_margins(q)[..., USED_JOINTS]))


def joint_margins(q: np.ndarray) -> np.ndarray:
    """Distance of each joint (..., 16) to its nearer limit [rad]."""
    from blindgrasp_sim.physics.kinematics import finger_limits  # noqa: PLC0415

    limits = np.vstack([finger_limits(f) for f in ("index", "middle", "ring", "thumb")])
    return np.minimum(q - limits[:, 0], limits[:, 1] - q)


def world_for(spec: TrialSpec) -> tuple[World, Any]:
    """The World and scenario a fast trial runs (the simulator node's, with TILTS if given); close the World."""
    hand = StudyHand(spec)
    return hand.world, hand.scenario


def run(spec: TrialSpec) -> Summary:
    """Run one trial in process (the shared protocol and metrics) and summarise it."""
    hand = StudyHand(spec)
    metrics = run_inprocess(spec, hand=hand)
    vf = metrics["virtual_frame"]
    axes = vf["axes"]
    return Summary(
        spec.name,
        metrics["drop_time_after_reference"],
        list(vf["final_error"]),
        list(metrics["tolerance"]),
        vf["first_in_tolerance"],
        vf["settling_time"],
        [axes[a]["peak_abs"] for a in ("x", "y", "z", "roll", "pitch", "yaw")],
        float(metrics["torque"]["saturated_fraction"]),
        hand.min_limit_margin(since=metrics["reference_time"]),
        int(metrics["min_contacts"]),
    )


def _trace(world: World, t: float, *, q: np.ndarray, margin: np.ndarray, info: Any) -> None:
    """Every TRACE ticks under TRACK (t: simulated time): error, nearest limit, integrator, links touching."""
    used = USED_JOINTS
    e = info.x - info.reference_goal
    e[3:] = (e[3:] + np.pi) % (2 * np.pi) - np.pi
    j = int(used[np.argmin(margin[used])])
    touching = sorted(
        {(pt[3], round(pt[9], 2)) for pt in pb.getContactPoints(world.hand, world.obj, physicsClientId=world.client)}
    )
    print(f"  t={t:5.2f} e={np.round(e, 3).tolist()} joint {j} at {q[j]:+.3f}, margin {margin[j]:.3f}")
    print(f"     ∫e {np.round(info.integrator, 3).tolist()} u_m {np.round(info.manipulation_wrench, 3).tolist()}")
    print(f"     (link, N) on the object: {touching}; tau sat {info.saturated_joints}")
    slips = [round(c.slip_speed * 1e3, 1) for c in world.contacts()]
    tau = np.round(info.tau_unsaturated[used], 2).tolist()
    print(f"     tip slip mm/s {slips} tau (used joints) {tau}", flush=True)


def _parse(items: list[str]) -> dict[str, Any]:
    out = {}
    for item in items:
        key, _, raw = item.partition("=")
        out[key] = json.loads(raw)
    return out


def main(argv: list[str] | None = None) -> int:
    """Run a suite's trials (or some of them) in process, in parallel."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("suite")
    parser.add_argument("--only", nargs="*", default=[], help="trial name substrings")
    parser.add_argument("--set", nargs="*", default=[], help="TrialSpec field=JSON")
    parser.add_argument("--ctl", nargs="*", default=[], help="controller parameter=JSON")
    parser.add_argument("--sim", nargs="*", default=[], help="simulator parameter=JSON")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--tilts", type=float, nargs="*", default=[], help="candidate pinch tilts [rad]")
    parser.add_argument("--trace", type=int, default=0, metavar="TICKS", help="print the state every TICKS ticks")
    args = parser.parse_args(argv)
    global TRACE, TILTS  # noqa: PLW0603 - a study script's switches
    TRACE = args.trace
    TILTS = tuple(args.tilts)
    specs = []
    for spec in get_suite(args.suite).trials:
        if args.only and not any(s in spec.name for s in args.only):
            continue
        changes = _parse(args.set)
        controller = {**spec.controller_params, **_parse(args.ctl)}
        sim = {**spec.sim_params, **_parse(args.sim)}
        specs.append(spec.with_changes(controller_params=controller, sim_params=sim, **changes))
    with ProcessPoolExecutor(args.jobs) as pool:
        for summary in pool.map(run, specs):
            print(summary.line(), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
