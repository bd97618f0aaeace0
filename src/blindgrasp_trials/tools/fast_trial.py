"""A trial in one process without ROS: the simulator's World and the controller's law, lockstep.

For parameter studies: the same TrialSpec, the same parameter mapping (runner.sim_parameters /
runner.controller_parameters over the nodes' defaults) and the same sequence as the runner (HOLD
on the first answer, through the start-up hold, the reference one tick after the release, TRACK),
but no bag and no processes, so a 10 s trial takes seconds. Results are a short summary per trial,
not the recorded trial's metrics; the suites' numbers come from the real runs.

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

from blindgrasp_controller.law import make_controller
from blindgrasp_controller.params import config_from, defaults
from blindgrasp_sim.parameters import physics_settings, start_scenario
from blindgrasp_sim.physics import Scenario, World
from blindgrasp_trials.inprocess import SensorFeed
from blindgrasp_trials.runner import controller_parameters, sim_parameters
from blindgrasp_trials.suites import TrialSpec, get_suite

TRACE = 0  # ticks between state prints; 0 = none
TILTS: tuple[float, ...] = ()  # candidate pinch tilts replacing the scenario's; () = the scenario's


@dataclass
class Summary:
    """What a fast trial shows."""

    name: str
    dropped_at: float | None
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


def world_for(spec: TrialSpec) -> tuple[World, Scenario]:
    """The World and scenario the simulator node would build for this trial."""
    params = sim_parameters(spec)
    scenario = start_scenario(params)
    if TILTS:
        scenario = replace(scenario, grasp=replace(scenario.grasp, tilts=TILTS))
    return World(physics_settings(params)), scenario


def run(spec: TrialSpec) -> Summary:
    """Run one trial in process and summarise it."""
    from blindgrasp_sim.physics.kinematics import finger_limits  # noqa: PLC0415

    values = defaults()
    values.update(controller_parameters(spec))
    law = make_controller(values["controller"], config_from(values))
    world, scenario = world_for(spec)
    limits = np.vstack([finger_limits(f) for f in ("index", "middle", "ring", "thumb")])
    used = np.r_[0:8, 12:16]
    with world:
        world.reset(scenario)
        sensors = SensorFeed(sim_parameters(spec), law)  # object_pose / tactile as the simulator gives them
        sensors.feed(world)
        q, qd, _ = world.joint_state()
        law.step(world.time, q, qd)
        world.step(np.zeros(16))
        sensors.feed(world)
        q, qd, _ = world.joint_state()
        law.step(world.time, q, qd)
        ok, message = law.set_mode(1, reset_integrator=True)
        if not ok:
            raise RuntimeError(message)
        while world.held:
            sensors.feed(world)
            q, qd, _ = world.joint_state()
            effort, _ = law.step(world.time, q, qd)
            world.step(effort)
        result = law.set_reference(0, spec.reference[:3], spec.reference[3:], spec.tolerance, spec.ramp_time)
        if not result.accepted:
            raise RuntimeError(result.message)
        goal = result.reference_goal
        law.set_mode(2)
        t0 = world.time
        ticks = round(spec.duration / 0.003)
        errors, times, saturated, margins, contacts = [], [], 0, [], []
        dropped_at = None
        for _ in range(ticks):
            sensors.feed(world)
            q, qd, _ = world.joint_state()
            effort, info = law.step(world.time, q, qd)
            e = info.x - goal
            e[3:] = (e[3:] + np.pi) % (2 * np.pi) - np.pi
            errors.append(e)
            times.append(world.time - t0)
            saturated += info.saturated_joints > 0
            joint_margin = np.minimum(q - limits[:, 0], limits[:, 1] - q)
            margins.append(float(np.min(joint_margin[used])))
            if TRACE and len(times) % TRACE == 1:
                _trace(world, times[-1], q=q, margin=joint_margin, used=used, e=e, info=info)
            world.step(effort)
            state = world.object_state()
            contacts.append(state.contacts)
            if state.dropped:
                dropped_at = state.drop_time - t0
                break
    err = np.array(errors)
    t = np.array(times)
    tol = np.asarray(spec.tolerance)
    inside = np.all(np.abs(err) <= tol, axis=1)
    first = float(t[np.argmax(inside)]) if inside.any() else None
    settled = None
    if dropped_at is None and inside[-1]:
        outside = np.nonzero(~inside)[0]
        settled = 0.0 if outside.size == 0 else float(t[min(outside[-1] + 1, len(t) - 1)])
    return Summary(
        spec.name,
        dropped_at,
        err[-1].tolist(),
        tol.tolist(),
        first,
        settled,
        np.max(np.abs(err), axis=0).tolist(),
        saturated / len(t),
        float(min(margins)),
        int(min(contacts)),
    )


def _trace(
    world: World, t: float, *, q: np.ndarray, margin: np.ndarray, used: np.ndarray, e: np.ndarray, info: Any
) -> None:
    """Every TRACE ticks: error, the joint nearest a limit, integrator, and which hand links touch the object."""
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
