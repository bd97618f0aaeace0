"""Where to put an object in the hand, at reset: a placement search for the object and its motions.

What tools/grasp_search.py did offline for the sphere and the cube, fast enough for a reset and
for any object: the scenario's own grasp (the fingers' rest postures decide where the object
sits, grasp.solve_grasp) is tried first; when it does not make every motion the object is asked to
keep reachable, object centres on a 2 cm grid in front of the palm are tried at two pinch tilts
(SEARCH_TILTS): tips placed by per-finger IK (cheap), the best postures by room to the joint
limits then scored by the reach check (grasp.motion_margin: every motion made by the rigid tip
triangle without a joint limit or a link meeting the object), and the best refined on a 1 cm grid
around it. Ranking: the number of motions made to the end, then the smallest margin over the
posture and the motions, then |tilt|.

Results are cached per (object geometry and friction, grasp spec, tip radius): in memory, and on
disk under $BLINDGRASP_GRASP_CACHE (default ~/.cache/blindgrasp/grasps), so the simulator nodes
and sweep workers of one machine plan each object once.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from blindgrasp_sim.physics.grasp import (
    GraspPlan,
    GraspSpec,
    clear_of_palm_and_ring,
    contact_targets,
    plan_motion_margins,
    solve_grasp,
)
from blindgrasp_sim.physics.objects import ObjectSpec

SEARCH_TILTS = (0.4, 0.7)  # rad, pinch tilts of the placement search
COARSE = {"x": (0.04, 0.12), "y": (-0.01, 0.05), "z": (-0.03, 0.05)}  # palm-frame centre ranges [m]
COARSE_STEP = 0.02
FINE_STEP = 0.01
SCORED_PER_ROUND = 8  # candidates per round whose reach motions are checked (the expensive part)
MAX_TIP_RESIDUAL = 5e-4  # m, as World.MAX_IK_RESIDUAL
CACHE_VERSION = 2  # 2: reach motions turn about the frame's axes at x(0)


def score(plan: GraspPlan) -> tuple[int, float, float]:
    """(motions made to the end, smallest margin over posture and motions, |tilt|): larger is better."""
    made = sum(m >= 0.0 for m in plan.motion_margins)
    return made, plan.motion_margin, abs(plan.tilt)


def perfect(plan: GraspPlan, n_motions: int, margin: float) -> bool:
    """Every motion made with `margin` [rad] to spare."""
    return len(plan.motion_margins) == n_motions and plan.motion_margin >= margin


def _grid(ranges: dict[str, tuple[float, float]], step: float) -> list[tuple[float, float, float]]:
    axes = [np.round(np.arange(lo, hi + step / 2, step), 4) for lo, hi in ranges.values()]
    return [tuple(float(v) for v in c) for c in itertools.product(*axes)]


def _placed(
    obj: ObjectSpec, spec: GraspSpec, tilt: float, centre: tuple[float, ...], tip_radius: float
) -> GraspPlan | None:
    rotation = contact_targets(obj, spec, tilt, tip_radius)[0]
    if not clear_of_palm_and_ring(obj, np.asarray(centre), rotation, tip_radius):
        return None
    plan = solve_grasp(obj, replace(spec, placement=tuple(centre)), tilt, tip_radius, motions=False)
    return plan if plan.residual <= MAX_TIP_RESIDUAL and plan.limit_margin > 0.0 else None


def _round(
    obj: ObjectSpec, spec: GraspSpec, tip_radius: float, trials: list[tuple[float, tuple[float, ...]]]
) -> list[GraspPlan]:
    """Place every (tilt, centre); score the reach motions of the SCORED_PER_ROUND roomiest postures."""
    placed = []
    for tilt, centre in trials:
        try:
            plan = _placed(obj, spec, tilt, centre, tip_radius)
        except ValueError:  # no surface point for a contact ray at this tilt
            continue
        if plan is not None:
            placed.append(plan)
    placed.sort(key=lambda p: -p.limit_margin)
    return [plan_motion_margins(p, obj, spec.reach, tip_radius) for p in placed[:SCORED_PER_ROUND]]


def search_placement(obj: ObjectSpec, spec: GraspSpec, tip_radius: float, margin: float = 0.1) -> list[GraspPlan]:
    """Placed candidates for spec.reach, best first (module docstring); empty when none reaches the object."""
    coarse = [(t, c) for t in SEARCH_TILTS for c in _grid(COARSE, COARSE_STEP)]
    found = _round(obj, spec, tip_radius, coarse)
    found.sort(key=score, reverse=True)
    if not found or perfect(found[0], len(spec.reach), margin):
        return found
    refine: list[tuple[float, tuple[float, ...]]] = []
    for best in found[:1]:
        c = best.object_position
        ranges = {k: (float(v) - FINE_STEP, float(v) + FINE_STEP) for k, v in zip("xyz", c, strict=True)}
        refine += [(best.tilt, centre) for centre in _grid(ranges, FINE_STEP)]
    found += _round(obj, spec, tip_radius, refine)
    found.sort(key=score, reverse=True)
    return found


# -- cache -----------------------------------------------------------------------------------------


def cache_dir() -> Path:
    """Where planned grasps are kept between processes."""
    env = os.environ.get("BLINDGRASP_GRASP_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "blindgrasp" / "grasps"


def cache_key(obj: ObjectSpec, spec: GraspSpec, tip_radius: float, clearance: float) -> str:
    """A digest of everything a plan depends on (mass and centre of mass do not move the grasp)."""
    geometry = {"shape": obj.shape, "size": obj.size, "friction": obj.friction, "mesh": getattr(obj, "mesh", "")}
    text = json.dumps([CACHE_VERSION, geometry, asdict(spec), tip_radius, clearance], sort_keys=True, default=list)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def load_plan(key: str) -> GraspPlan | None:
    """A cached plan, or None (missing or unreadable)."""
    path = cache_dir() / f"{key}.json"
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    arrays = ("q_contact", "q_squeeze", "object_position", "object_rotation", "contact_points", "contact_normals")
    try:
        return GraspPlan(
            **{k: np.asarray(d[k], dtype=float) for k in arrays},
            tilt=float(d["tilt"]),
            residual=float(d["residual"]),
            limit_margin=float(d["limit_margin"]),
            motion_margins=tuple(float(v) for v in d["motion_margins"]),
        )
    except (KeyError, TypeError, ValueError):
        return None


def save_plan(key: str, plan: GraspPlan) -> None:
    """Store a plan (atomically: concurrent workers may write the same key)."""
    directory = cache_dir()
    try:
        directory.mkdir(parents=True, exist_ok=True)
        d = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in plan.__dict__.items()}
        d["motion_margins"] = list(plan.motion_margins)
        tmp = directory / f".{key}.{os.getpid()}.tmp"
        tmp.write_text(json.dumps(d))
        tmp.replace(directory / f"{key}.json")
    except OSError:
        pass  # a read-only home: plan again next time
