"""Where to put an object in the hand: a search over object positions for a scenario's motions.

The simulator forms a grasp where the fingers' rest postures reach (sim README, "Grasp
formation"), or where the scenario says the object was put (``GraspSpec.placement``). This search
finds such placements: for every candidate pinch tilt and every object centre on a grid (palm
frame), the grasp is formed there (``solve_grasp`` with the placement, the planner's own code) and
scored by the planner's reach check (``motion_margin``: every motion of ``GraspSpec.reach`` made
by the rigid tip triangle without a joint limit or a finger link meeting the object). The best are
printed; the sphere and cube placements in scenarios.py come from it.

  ./blindgrasp exec python src/blindgrasp_trials/tools/grasp_search.py sphere [--tilts ...] [--x A B STEP] ...
"""

from __future__ import annotations

import argparse
import itertools
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace

import numpy as np
from tqdm import tqdm

from blindgrasp_sim.physics import PhysicsSettings, get_scenario
from blindgrasp_sim.physics.grasp import clear_of_palm_and_ring, contact_targets, solve_grasp
from blindgrasp_sim.physics.world import MAX_IK_RESIDUAL


@dataclass(frozen=True)
class Candidate:
    """A formed placement and how far its motions get."""

    tilt: float
    centre: tuple[float, float, float]
    limit_margin: float  # rad, the grasp posture's room to the joint limits
    motion_margins: tuple[float, ...]  # rad per reach motion; negative: blocked, minus the fraction left

    @property
    def score(self) -> float:
        """The smallest margin over the posture and every motion."""
        return min((self.limit_margin, *self.motion_margins))

    def line(self) -> str:
        """One line of text."""
        centre = ", ".join(f"{v:+.3f}" for v in self.centre)
        motions = " ".join(f"{m:+.3f}" for m in self.motion_margins)
        return (
            f"{self.score:+.3f}  tilt {self.tilt:+.2f}  centre ({centre}) m  "
            f"posture {self.limit_margin:.3f}  motions {motions}"
        )


def evaluate(
    scenario_name: str, tilt: float, centres: list[tuple[float, float, float]], tip_radius: float
) -> list[Candidate]:
    """The placements at one tilt whose tips reach the surface with the object clear of palm and ring."""
    scenario = get_scenario(scenario_name)
    rotation = contact_targets(scenario.object, scenario.grasp, tilt, tip_radius)[0]
    found = []
    for centre in centres:
        if not clear_of_palm_and_ring(scenario.object, np.asarray(centre), rotation, tip_radius):
            continue
        spec = replace(scenario.grasp, placement=centre)
        plan = solve_grasp(scenario.object, spec, tilt, tip_radius)
        if plan.residual <= MAX_IK_RESIDUAL:
            found.append(Candidate(tilt, centre, plan.limit_margin, plan.motion_margins))
    return found


def search(
    scenario_name: str,
    tilts: list[float],
    axes: tuple[np.ndarray, np.ndarray, np.ndarray],
    tip_radius: float,
    jobs: int = 1,
) -> list[Candidate]:
    """Every reachable placement on the grid, best score first."""
    centres = [tuple(float(v) for v in c) for c in itertools.product(*axes)]
    found: list[Candidate] = []
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(evaluate, scenario_name, t, centres, tip_radius) for t in tilts]
        for future in tqdm(futures, desc="tilts", unit="tilt", disable=not sys.stderr.isatty()):
            found.extend(future.result())
    return sorted(found, key=lambda c: -c.score)


def _axis(values: list[float]) -> np.ndarray:
    start, stop, step = values
    return np.round(np.arange(start, stop + step / 2, step), 6)


def main(argv: list[str] | None = None) -> int:
    """Command line: print the best placements of a scenario."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scenario")
    parser.add_argument("--tilts", type=float, nargs="*", help="candidate pinch tilts [rad] (default: the scenario's)")
    parser.add_argument("--x", type=float, nargs=3, default=[0.04, 0.11, 0.01], metavar=("FROM", "TO", "STEP"))
    parser.add_argument("--y", type=float, nargs=3, default=[-0.01, 0.06, 0.01], metavar=("FROM", "TO", "STEP"))
    parser.add_argument("--z", type=float, nargs=3, default=[-0.03, 0.06, 0.01], metavar=("FROM", "TO", "STEP"))
    parser.add_argument("--top", type=int, default=15)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args(argv)
    scenario = get_scenario(args.scenario)
    tilts = list(args.tilts) if args.tilts else list(scenario.grasp.tilts)
    found = search(
        args.scenario, tilts, (_axis(args.x), _axis(args.y), _axis(args.z)), PhysicsSettings().tip_radius, args.jobs
    )
    print(f"{len(found)} reachable placements of {args.scenario!r}; motions {scenario.grasp.reach}")
    for candidate in found[: args.top]:
        print(candidate.line())
    return 0


if __name__ == "__main__":
    sys.exit(main())
