"""``sweep``: robustness sweeps on Dask distributed, in-process trials checked against ROS-process trials.

Samples (random, or the full grid) over the axes below; every sample runs with both laws. A trial
is the one trial protocol (protocol.run_protocol) on the in-process hand (inprocess.py: the World
and the law in one process, no ROS) and is judged by metrics.compute_metrics. Success: the
object was not dropped and the virtual frame is in tolerance at the end (the object's own
in-tolerance is reported beside it). A sampled fraction is re-run as ROS-process trials
(runner.run_trial) and compared.

Resumable: one JSON file per trial in <out>/trials/ (and <out>/ros/ for the ROS re-runs); a rerun
skips the finished ones. Dask: a LocalCluster on 127.0.0.1 (one single-threaded worker process
per core, no dashboard) unless --scheduler names an existing one.
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import math
import os
import random
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from blindgrasp_trials.campaigns.suites import CONTROLLERS, ROTATION_DEMO_TOLERANCE, TrialSpec, WrenchPulse, configured

# Objects: (scenario the object replaces, shape, size [m]); named for the tables. The prism is the
# paper's simulation object, grasped 5 cm off its centre of mass as the paper does (not in the
# default axis: --axis object=prism-200x35mm).
OBJECTS: dict[str, tuple[str, str, tuple[float, ...]]] = {
    "sphere-37.5mm": ("sphere", "sphere", (0.0375,)),
    "sphere-30mm": ("sphere", "sphere", (0.030,)),
    "cube-60mm": ("cube", "cube", (0.060,)),
    "cube-50mm": ("cube", "cube", (0.050,)),
    "cylinder-25x80mm": ("cylinder", "cylinder", (0.025, 0.08)),
    "prism-200x35mm": ("paper-prism", "prism", (0.20, 0.0354, 0.0354)),
}
OPT_IN_OBJECTS = ("prism-200x35mm",)  # named with --axis object=... only
DEFAULT_OBJECTS = tuple(name for name in OBJECTS if name not in OPT_IN_OBJECTS)
# References Δr (x, y, z [m], roll, pitch, yaw [rad]): direction and size.
REFERENCES: dict[str, tuple[float, ...]] = {
    "yaw+0.3": (0.0, 0.0, 0.0, 0.0, 0.0, 0.3),
    "yaw+0.6": (0.0, 0.0, 0.0, 0.0, 0.0, 0.6),
    "yaw-0.3": (0.0, 0.0, 0.0, 0.0, 0.0, -0.3),
    "roll+0.2": (0.0, 0.0, 0.0, 0.2, 0.0, 0.0),
    "pitch+0.2": (0.0, 0.0, 0.0, 0.0, 0.2, 0.0),
    "z+0.02": (0.0, 0.0, 0.02, 0.0, 0.0, 0.0),
    "x+0.01": (0.01, 0.0, 0.0, 0.0, 0.0, 0.0),
    "y-0.01,yaw+0.3": (0.0, -0.01, 0.0, 0.0, 0.0, 0.3),
}
# Kinematic error in the controller's model: its fingertip offsets (distal link lengths) scaled, or
# its tip point moved along the distal axis (a tip radius it gets wrong).
KINEMATIC_ERRORS = ("none", "tip-length+10%", "tip-length-10%", "tip-point+5mm")
# External wrench pulses at 2 s after the command, 0.2 s long (palm frame).
WRENCHES: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "none": ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    "push-x-1N": ((1.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    "down-2N": ((0.0, 0.0, -2.0), (0.0, 0.0, 0.0)),
    "twist-z-0.02Nm": ((0.0, 0.0, 0.0), (0.0, 0.0, 0.02)),
}
WRENCH_START, WRENCH_DURATION = 2.0, 0.2

AXES: dict[str, tuple[Any, ...]] = {
    "object": DEFAULT_OBJECTS,
    "mass": (0.1, 0.2, 0.3),  # kg
    "friction": (1.0, 1.5, 2.0),  # object friction (μ with the tips' 1.0)
    "mass_estimate_error": (-0.5, 0.0, 0.5),  # m̂_o = m (1 + e)
    "kinematic_error": KINEMATIC_ERRORS,
    "wrench": tuple(WRENCHES),
    "reference": tuple(REFERENCES),
}
SUCCESS = "not dropped and the virtual frame in tolerance at the end"


@dataclass
class SweepConfig:
    """What to sample and how long each trial runs."""

    axes: dict[str, tuple[Any, ...]] = field(default_factory=lambda: dict(AXES))
    samples: int = 150  # random samples (each run with both laws); ignored with grid
    grid: bool = False
    seed: int = 0
    # s after the command: the best-known squeeze settles roll and pitch turns in 6-10 s (trial: 15 s).
    duration: float = 10.0
    ramp: float = 2.0
    laws: tuple[str, ...] = CONTROLLERS
    paper_law: bool = False


def sample_points(config: SweepConfig) -> list[dict[str, Any]]:
    """The axis values of every sample (without the law), deterministic for a seed."""
    names = list(config.axes)
    if config.grid:
        return [dict(zip(names, values, strict=True)) for values in itertools.product(*config.axes.values())]
    rng = random.Random(config.seed)
    return [{name: rng.choice(config.axes[name]) for name in names} for _ in range(config.samples)]


def trial_id(point: dict[str, Any], law: str) -> str:
    """A stable file name for a sample and a law."""
    text = json.dumps(point, sort_keys=True, default=str)
    return f"{hashlib.sha1(text.encode()).hexdigest()[:12]}-{law}"


def _model_params(error: str) -> dict[str, Any]:
    from allegro_description.geometry import RIGHT_HAND  # noqa: PLC0415
    from allegro_description.joints import FINGERS  # noqa: PLC0415

    if error == "none":
        return {}
    offsets = [list(RIGHT_HAND[f].tip_xyz) for f in FINGERS]
    if error.startswith("tip-length"):
        scale = 1.1 if "+" in error else 0.9
        return {"model_tip_offsets": [v * scale for row in offsets for v in row]}
    if error == "tip-point+5mm":
        return {"model_tip_points": [0.0, 0.0, 0.005] * 4}
    raise ValueError(f"unknown kinematic error {error!r}; known: {KINEMATIC_ERRORS}")


def spec_for(point: dict[str, Any], law: str, config: SweepConfig) -> TrialSpec:
    """The TrialSpec of one sample with one law (the best-known configuration under it)."""
    obj = point.get("object", "sphere-37.5mm")
    scenario, shape, size = OBJECTS[obj]
    mass = float(point.get("mass", 0.2))
    reference = REFERENCES[point.get("reference", "yaw+0.3")]
    force, torque = WRENCHES[point.get("wrench", "none")]
    pulses = (
        () if point.get("wrench", "none") == "none" else (WrenchPulse(WRENCH_START, force, torque, WRENCH_DURATION),)
    )
    # The grasp is planned for every reference the sweep asks of the object (one plan per object).
    reach = tuple(REFERENCES[r] for r in config.axes.get("reference", (point.get("reference", "yaw+0.3"),)))
    base = TrialSpec(
        name=trial_id(point, law),
        scenario=scenario,
        controller=law,
        mass=mass,
        reference=reference,
        duration=config.duration,
        mass_estimate=max(0.0, mass * (1.0 + float(point.get("mass_estimate_error", 0.0)))),
        dither=True,
        tolerance=ROTATION_DEMO_TOLERANCE,
        ramp_time=config.ramp,
        friction=float(point.get("friction", 2.0)),
        controller_params=_model_params(point.get("kinematic_error", "none")),
        sim_params={"object_shape": shape, "object_size": list(size)},
        wrench_pulses=pulses,
        reach=reach,
        label=f"{obj} {law}",
    )
    spec = configured(base, paper_law=config.paper_law)
    # The mass estimate is an axis of its own: keep it under --paper-law too.
    return spec.with_changes(mass_estimate=base.mass_estimate)


def judge(metrics: dict[str, Any]) -> dict[str, Any]:
    """The sweep's verdict of one trial's metrics."""
    vf = metrics["virtual_frame"]
    obj = metrics.get("object") or {}
    dropped = bool(metrics.get("dropped"))
    frame_in = bool(vf["in_tolerance_at_end"]) and not dropped
    reference = (metrics.get("trial") or {}).get("reference")
    reach = (metrics.get("trial") or {}).get("reach") or [reference]
    margins = (metrics.get("grasp") or {}).get("motion_margins") or []
    reachable = None
    if reference in reach and len(margins) == len(reach):
        reachable = margins[reach.index(reference)] >= 0.0
    tq = metrics.get("torque") or {}
    return {
        "dropped": dropped,
        "drop_time": metrics.get("drop_time_after_reference"),
        "frame_in_tolerance": frame_in,
        "object_in_tolerance": bool(obj.get("in_tolerance_at_end")) and not dropped,
        "success": (not dropped) and frame_in,
        "reachable": reachable,
        "final_error": vf["final_error"],
        "saturated_fraction": tq.get("saturated_fraction"),
    }


def run_one(point: dict[str, Any], law: str, config: SweepConfig, out: str) -> dict[str, Any]:
    """One in-process trial -> <out>/trials/<id>.json (runs in a Dask worker)."""
    from blindgrasp_trials.analysis.provenance import commit  # noqa: PLC0415
    from blindgrasp_trials.orchestration.inprocess import run_inprocess  # noqa: PLC0415

    spec = spec_for(point, law, config)
    path = Path(out) / "trials" / f"{spec.name}.json"
    result: dict[str, Any] = {"id": spec.name, "point": point, "law": law, "spec": spec.to_dict(), "commit": commit()}
    started = time.monotonic()
    try:
        metrics = run_inprocess(spec)
        result.update(judge(metrics), grasp=metrics.get("grasp"), outcome=metrics["outcome"], error=None)
    except Exception as exc:
        result.update(outcome="could_not_run", error=f"{type(exc).__name__}: {exc}", success=False)
    result["wall_seconds"] = time.monotonic() - started
    _write_json(path, result)
    return result


def run_ros(point: dict[str, Any], law: str, config: SweepConfig, out: str) -> dict[str, Any]:
    """The same trial as ROS processes (runner.run_trial) -> <out>/ros/<id>.json."""
    from blindgrasp_trials.orchestration.runner import run_trial  # noqa: PLC0415

    spec = spec_for(point, law, config)
    path = Path(out) / "ros" / f"{spec.name}.json"
    result: dict[str, Any] = {"id": spec.name, "point": point, "law": law}
    started = time.monotonic()
    try:
        outcome = run_trial(spec, Path(out) / "ros" / spec.name, progress=False)
        metrics = outcome.metrics
        metrics["grasp"] = None
        result.update(judge(metrics), outcome=metrics["outcome"], error=None)
    except Exception as exc:
        result.update(outcome="could_not_run", error=f"{type(exc).__name__}: {exc}", success=False)
    result["wall_seconds"] = time.monotonic() - started
    _write_json(path, result)
    return result


def plan_object(point: dict[str, Any], config: SweepConfig) -> str:
    """Plan (and cache on disk) the grasp of one sample's object for the sweep's motions."""
    from blindgrasp_sim.parameters import physics_settings, start_scenario  # noqa: PLC0415
    from blindgrasp_sim.physics import World  # noqa: PLC0415
    from blindgrasp_trials.orchestration.runner import sim_parameters  # noqa: PLC0415

    params = sim_parameters(spec_for(point, config.laws[0], config))
    with World(physics_settings(params)) as world:
        try:
            world.reset(start_scenario(params))
        except RuntimeError as exc:
            return f"{point.get('object')} μ {point.get('friction', 2.0)}: {exc}"
        blocked = world.unreachable_motions()
    name = f"{point.get('object')} μ {point.get('friction', 2.0)}"
    return f"{name}: planned" + (f"; out of reach: {'; '.join(blocked)}" if blocked else "")


def _write_json(path: Path, value: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(json.dumps(value, indent=1, default=str) + "\n")
    tmp.replace(path)


def load_results(directory: Path) -> dict[str, dict[str, Any]]:
    """Finished results by id (unreadable files are not finished)."""
    out = {}
    for path in sorted(directory.glob("*.json")):
        try:
            d = json.loads(path.read_text())
        except ValueError:
            continue
        out[d["id"]] = d
    return out


# -- Dask ------------------------------------------------------------------------------------------


def make_client(scheduler: str | None, workers: int | None) -> tuple[Any, Any]:
    """(client, cluster or None): an existing scheduler, or a LocalCluster on 127.0.0.1."""
    from dask.distributed import Client, LocalCluster  # noqa: PLC0415

    if scheduler:
        return Client(scheduler), None
    cluster = LocalCluster(
        n_workers=workers or os.cpu_count() or 1,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        memory_limit=0,
    )
    return Client(cluster), cluster


def run_sweep(
    config: SweepConfig,
    out: Path,
    *,
    client: Any,
    ros_fraction: float = 0.05,
    progress: bool = True,
) -> dict[str, Any]:
    """Run what is not finished yet, then write summary.md and the heatmaps; returns the summary's numbers."""
    from dask.distributed import as_completed  # noqa: PLC0415
    from tqdm import tqdm  # noqa: PLC0415

    out.mkdir(parents=True, exist_ok=True)
    points = sample_points(config)
    (out / "sweep.json").write_text(json.dumps({"config": _config_dict(config), "points": points}, indent=1) + "\n")
    done = load_results(out / "trials")
    todo = [(p, law) for p in points for law in config.laws if trial_id(p, law) not in done]
    started = time.monotonic()
    if todo:
        # One grasp plan per object and friction first (the fingers' spread depends on μ; cached on
        # disk), so the trials do not all plan it at once.
        objects = {(p.get("object"), p.get("friction")): p for p, _ in todo}
        for line in client.gather([client.submit(plan_object, p, config, pure=False) for p in objects.values()]):
            print(f"  grasp: {line}", flush=True)
        futures = [client.submit(run_one, p, law, config, str(out), pure=False) for p, law in todo]
        bar = tqdm(total=len(todo), desc="sweep trials", unit="trial", disable=not progress)
        for future in as_completed(futures):
            r = future.result()
            bar.set_postfix_str(f"{r['law'][:4]} {r.get('outcome')}")
            bar.update(1)
        bar.close()
    wall = time.monotonic() - started
    results = load_results(out / "trials")
    ros_done = load_results(out / "ros")
    checks = ros_sample(
        [r for r in results.values() if r["id"] in {trial_id(p, law) for p in points for law in config.laws}],
        ros_fraction,
        config.seed,
    )
    ros_todo = [r for r in checks if r["id"] not in ros_done]
    if ros_todo:
        futures = [client.submit(run_ros, r["point"], r["law"], config, str(out), pure=False) for r in ros_todo]
        bar = tqdm(total=len(futures), desc="ROS re-runs", unit="trial", disable=not progress)
        for _ in as_completed(futures):
            bar.update(1)
        bar.close()
    ros_done = load_results(out / "ros")
    wanted = {trial_id(p, law) for p in points for law in config.laws}
    rows = [r for r in results.values() if r["id"] in wanted]
    info = {"wall_seconds_this_run": wall, "trials": len(rows), "workers": _n_workers(client)}
    prior = _read_json(out / "run.json")
    info["wall_seconds_total"] = float(prior.get("wall_seconds_total", 0.0)) + wall
    _write_json(out / "run.json", {"id": "run", **info})
    from blindgrasp_trials.analysis.sweep_report import write_summary  # noqa: PLC0415

    return write_summary(out, rows, [ros_done[r["id"]] for r in checks if r["id"] in ros_done], config, info)


def ros_sample(results: Sequence[dict[str, Any]], fraction: float, seed: int) -> list[dict[str, Any]]:
    """The trials re-run as ROS processes: a seeded fraction of those that ran (at least one if any)."""
    ran = sorted((r for r in results if r.get("outcome") != "could_not_run"), key=lambda r: r["id"])
    if fraction <= 0 or not ran:
        return []
    n = max(1, math.ceil(fraction * len(ran)))
    return random.Random(seed + 1).sample(ran, min(n, len(ran)))


def _n_workers(client: Any) -> int:
    try:
        return len(client.scheduler_info()["workers"])
    except Exception:
        return 0


def _read_json(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def _config_dict(config: SweepConfig) -> dict[str, Any]:
    return {
        "axes": {k: list(v) for k, v in config.axes.items()},
        "samples": config.samples,
        "grid": config.grid,
        "seed": config.seed,
        "duration": config.duration,
        "ramp": config.ramp,
        "laws": list(config.laws),
        "paper_law": config.paper_law,
    }


def parse_axis(text: str) -> tuple[str, tuple[Any, ...]]:
    """``NAME=V1,V2,...`` (numbers where they parse) for --axis."""
    name, sep, values = text.partition("=")
    if not sep or name not in AXES:
        raise ValueError(f"--axis needs NAME=V1,V2 with NAME one of {', '.join(AXES)}, got {text!r}")
    parsed: list[Any] = []
    for item in values.split(";" if name == "reference" else ","):
        raw = item.strip()
        try:
            parsed.append(float(raw) if name not in ("object", "kinematic_error", "wrench", "reference") else raw)
        except ValueError:
            raise ValueError(f"--axis {name}: not a number: {raw!r}") from None
    known = {"object": OBJECTS, "kinematic_error": KINEMATIC_ERRORS, "wrench": WRENCHES, "reference": REFERENCES}
    if name in known:
        unknown = [v for v in parsed if v not in known[name]]
        if unknown:
            raise ValueError(f"--axis {name}: unknown {unknown}; known: {', '.join(known[name])}")
    if not parsed:
        raise ValueError(f"--axis {name}: no values")
    return name, tuple(parsed)


def main(argv: Sequence[str] | None = None) -> int:
    """``sweep [options]``."""
    p = argparse.ArgumentParser(prog="sweep", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, help="sweep directory (default: trials/<time>-sweep); rerun to resume")
    p.add_argument("--samples", type=int, default=150, help="random samples, each run with both laws (default 150)")
    p.add_argument("--grid", action="store_true", help="the full grid of the axes instead of random samples")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds after the command (default 10)")
    p.add_argument("--ramp", type=float, default=2.0, help="reference ramp [s]")
    p.add_argument(
        "--axis", action="append", default=[], metavar="NAME=V1,V2",
        help=f"replace an axis' values (reference values separated by ';'); axes: {', '.join(AXES)}",
    )  # fmt: skip
    p.add_argument("--only-axes", nargs="+", metavar="NAME", help="sample only these axes (the others at defaults)")
    p.add_argument("--laws", nargs="+", choices=CONTROLLERS, default=list(CONTROLLERS))
    p.add_argument("--paper-law", action="store_true", help="the paper's plain law instead of the best-known one")
    p.add_argument("--workers", type=int, help="LocalCluster workers (default: one per core)")
    p.add_argument("--scheduler", help="address of an existing Dask scheduler (e.g. tcp://127.0.0.1:8786)")
    p.add_argument("--ros-fraction", type=float, default=0.05, help="fraction re-run as ROS processes (default 0.05)")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    try:
        axes = dict(AXES)
        if args.only_axes:
            unknown = set(args.only_axes) - set(AXES)
            if unknown:
                raise ValueError(f"unknown axes {sorted(unknown)}; known: {', '.join(AXES)}")
            axes = {k: v for k, v in AXES.items() if k in args.only_axes}
        for item in args.axis:
            name, values = parse_axis(item)
            axes[name] = values
        if args.samples < 1 or not (math.isfinite(args.duration) and args.duration > 0):
            raise ValueError("--samples must be >= 1 and --duration > 0")
        if not 0.0 <= args.ros_fraction <= 1.0:
            raise ValueError("--ros-fraction must be in [0, 1]")
    except ValueError as exc:
        print(f"sweep: {exc}", file=sys.stderr)
        return 2
    config = SweepConfig(
        axes=axes, samples=args.samples, grid=args.grid, seed=args.seed, duration=args.duration, ramp=args.ramp,
        laws=tuple(args.laws), paper_law=args.paper_law,
    )  # fmt: skip
    from blindgrasp_trials.cli import _stamp, default_root  # noqa: PLC0415

    out = args.out or default_root() / f"{_stamp()}-sweep"
    client, cluster = make_client(args.scheduler, args.workers)
    try:
        print(f"sweep into {out}: dask {client.dashboard_link if cluster is None else 'LocalCluster'} "
              f"with {_n_workers(client)} workers", flush=True)  # fmt: skip
        summary = run_sweep(config, out, client=client, ros_fraction=args.ros_fraction, progress=not args.no_progress)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    print(summary["text"])
    print(f"\nsummary: {out / 'summary.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
