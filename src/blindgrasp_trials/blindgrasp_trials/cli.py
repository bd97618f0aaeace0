"""Console scripts: ``trial``, ``suite``, ``report``, ``demo`` (also ``ros2 run blindgrasp_trials ...``)."""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import subprocess
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from datetime import datetime
from pathlib import Path
from typing import Any

import yaml

from blindgrasp_trials.campaigns.suites import (
    CONTROLLERS,
    DEMO_DURATION,
    DEMO_MASS_ESTIMATE,
    GAIN_PROFILES,
    SUITES,
    TrialSpec,
    configured,
    get_suite,
)

# Exit codes of `trial` and `demo`.
EXIT_SUCCESS = 0  # reached and kept the tolerance
EXIT_FAILED = 1  # could not run (refused, failed before the manipulation, ...)
EXIT_USAGE = 2  # bad arguments
EXIT_NOT_KEPT = 3  # ran, but did not reach or keep the tolerance (or dropped the object)
EXIT_CUT_SHORT = 4  # cut short by a crashed process (the partial recording is judged)
EXIT_STATES = {
    EXIT_SUCCESS: "ok",
    EXIT_NOT_KEPT: "ran, tolerance not kept",
    EXIT_CUT_SHORT: "CUT SHORT: a process crashed",
}


def exit_code(metrics: dict[str, Any]) -> int:
    """The exit code of a trial that ran, from its metrics' outcome."""
    if metrics.get("outcome") == "cut_short":
        return EXIT_CUT_SHORT
    return EXIT_SUCCESS if metrics["success"] else EXIT_NOT_KEPT


def default_root() -> Path:
    """Where trials go without --out: $BLINDGRASP_TRIALS, else <workspace>/trials, else ./trials."""
    env = os.environ.get("BLINDGRASP_TRIALS")
    if env:
        return Path(env)
    for parent in Path(__file__).absolute().parents:
        # In a colcon workspace the package is installed below <ws>/install (symlinked sources).
        if parent.name == "install" and (parent.parent / "src").is_dir():
            return parent.parent / "trials"
    return Path.cwd() / "trials"


def _stamp() -> str:
    return datetime.now().strftime("%Y%m%d-%H%M%S")


def _floats(n: int):  # noqa: ANN202 - argparse type factory
    def parse(text: str) -> float:
        value = float(text)
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"not a finite number: {text}")
        return value

    return parse


def trial_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="trial",
        description="Run one closed-loop trial: simulator + controller as ROS processes, recorded as a rosbag2 "
        "bag, judged (metrics.json) and plotted.",
    )
    p.add_argument("scenario", nargs="?", help="simulator scenario: paper-prism, sphere, cube, ...")
    p.add_argument("--controller", choices=CONTROLLERS, default="proposed")
    p.add_argument("--mass", type=_floats(1), help="true object mass [kg] (default: the scenario's)")
    p.add_argument(
        "--reference",
        nargs=6,
        type=_floats(1),
        metavar=("DX", "DY", "DZ", "DROLL", "DPITCH", "DYAW"),
        default=[0.0, 0.0, 0.0, 0.0, 0.0, 0.6],
        help="Δr from x(0): m, m, m, rad, rad, rad (default: rotate 0.6 rad about z)",
    )
    p.add_argument(
        "--duration",
        type=_floats(1),
        default=DEMO_DURATION,
        help="simulated seconds after the command (default 15, the demos': the sphere turns settle in about 10 s)",
    )
    p.add_argument("--epsilon", type=_floats(1), help="gains from the ε rule (paper_simulation M̄, K1, K2)")
    p.add_argument("--gains", choices=GAIN_PROFILES, default="paper_hardware", help="controller gain profile")
    p.add_argument(
        "--mass-estimate", type=_floats(1), help="m̂_o of the weight feed-forward [kg] (default 0.10; --paper-law: 0)"
    )
    p.add_argument("--no-dither", action="store_true", help="switch the static-friction dither off")
    p.add_argument("--ramp", type=_floats(1), default=2.0, help="reference ramp duration [s]")
    p.add_argument("--hold-time", type=_floats(1), help="simulator start-up hold [s]")
    p.add_argument("--friction", type=_floats(1), help="object friction coefficient")
    p.add_argument(
        "--tolerance",
        nargs=6,
        type=_floats(1),
        metavar="TOL",
        help="per-axis tolerance (default: the paper's rotation demo)",
    )
    p.add_argument(
        "--controller-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="extra controller parameter (YAML value), e.g. kd_scale=[1,1,1,0.1,0.1,0.1]; repeatable",
    )
    p.add_argument(
        "--sim-param", action="append", default=[], metavar="NAME=VALUE", help="extra simulator parameter; repeatable"
    )
    p.add_argument(
        "--task-frame",
        choices=("fingertips", "contacts", "object_pose"),
        help="source of the controller's task frame: the fingertips (the paper's blind law, default), measured "
        "tactile contacts, or a measured object pose (the simulator's camera model)",
    )
    p.add_argument("--pose-rate", type=_floats(1), help="camera model: object_pose rate [Hz] (default 30)")
    p.add_argument("--pose-latency", type=_floats(1), help="camera model: latency [s] (default 0.03)")
    p.add_argument(
        "--pose-noise", nargs=2, type=_floats(1), metavar=("M", "RAD"), help="camera model: noise std (0.001 0.01)"
    )
    p.add_argument("--pose-dropout", type=_floats(1), help="camera model: fraction of samples lost (default 0)")
    p.add_argument("--name", help="trial name (default: derived from the options)")
    p.add_argument("--out", type=Path, help="trial directory (default: trials/<time>-<name>)")
    p.add_argument("--domain", type=int, help="ROS_DOMAIN_ID to use (default: a free one is claimed)")
    p.add_argument("--spec", type=Path, help="a TrialSpec as JSON (used by `suite`); replaces the options above")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--keep-after-drop", action="store_true", help="record the full duration even after a drop")
    p.add_argument(
        "--paper-law",
        action="store_true",
        help="the paper's plain law (no null-space posture, dither, weight feed-forward or tolerance gating) instead "
        "of the best-known configuration (the default: the paper-demos settings, listed in the summary)",
    )
    p.add_argument(
        "--object",
        metavar="SHAPE:KEY=VALUE,...",
        help="your own object, e.g. sphere:r=0.03,mass=0.15,mu=1.5 | cube:a=0.05,mass=0.2 | box:x=0.05,y=0.04,z=0.06,"
        "mass=0.2 | cylinder:r=0.025,h=0.08,mass=0.1 (also com=DX/DY/DZ, mesh=FILE.obj); the grasp is planned for it",
    )
    p.add_argument("--object-file", type=Path, help="your own object as YAML (shape, size or its keys, mass, mu, ...)")
    p.add_argument(
        "--take-grasp",
        action="store_true",
        help="the lab sequence: the hand starts open at the pre-grasp posture (from the planned grasp) with the "
        "object in its fixture; POSTURE, GRASP (HOLD by itself on contact), the fixture lets go, then the reference "
        "and TRACK; the summary reports the grasp time and the squeeze",
    )
    p.add_argument(
        "--hand",
        choices=("sim", "can"),
        default="sim",
        help="sim: the simulator node (lockstep, the default); can: the hardware rehearsal, the real driver over "
        "the loopback CAN hub to an emulated V4 whose joints are the simulator's world (real time)",
    )
    p.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="NAME[:K=V,...]",
        help="with --hand can: inject a fault, at=S seconds after TRACK (default 1), e.g. drop:rate=0.1, "
        "stall:duration=0.5, controller_dies; repeatable; the list: allegro_can_driver README, Fault injection",
    )
    return p


def _assignments(items: Sequence[str], what: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise ValueError(f"{what} must be NAME=VALUE, got {item!r}")
        out[name] = yaml.safe_load(value)
    return out


def _sensing_controller(args: argparse.Namespace) -> dict[str, Any]:
    return {} if args.task_frame is None else {"task_frame": args.task_frame}


def _sensing_sim(args: argparse.Namespace) -> dict[str, Any]:
    """The simulator's sensor-model parameters the options set (names of blindgrasp_sim's config)."""
    out: dict[str, Any] = {}
    if args.pose_rate is not None:
        out["object_pose_rate"] = args.pose_rate
    if args.pose_latency is not None:
        out["object_pose_latency"] = args.pose_latency
    if args.pose_noise is not None:
        out["object_pose_position_noise"], out["object_pose_orientation_noise"] = args.pose_noise
    if args.pose_dropout is not None:
        out["object_pose_dropout"] = args.pose_dropout
    return out


def spec_from_args(args: argparse.Namespace) -> TrialSpec:
    """The TrialSpec the command line describes."""
    if args.spec is not None:
        return TrialSpec.from_dict(json.loads(args.spec.read_text()))
    user_object = _user_object(args)
    if not args.scenario and user_object:
        # The scenario of the nearest shape: its hold time; the object and its grasp are the user's.
        args.scenario = {"prism": "cube"}.get(user_object["object_shape"], user_object["object_shape"])
    if not args.scenario:
        raise ValueError("a SCENARIO is required (or --object, --spec FILE)")
    kwargs: dict[str, Any] = {}
    if args.tolerance is not None:
        kwargs["tolerance"] = tuple(args.tolerance)
    name = args.name or f"{args.scenario}-{args.controller}" + ("" if args.mass is None else f"-{args.mass:g}kg")
    if args.task_frame is not None and args.name is None:
        name += f"-{args.task_frame}"
    if args.take_grasp and args.name is None:
        name += "-take-grasp"
    if user_object:
        name = args.name or f"{user_object['object_shape']}-{args.controller}"
    spec = TrialSpec(
        name=name,
        scenario=args.scenario,
        controller=args.controller,
        mass=args.mass if args.mass is not None else user_object.get("mass"),
        reference=tuple(args.reference),
        duration=args.duration,
        epsilon=args.epsilon,
        gain_profile="paper_simulation" if args.epsilon is not None and args.gains == "paper_hardware" else args.gains,
        mass_estimate=DEMO_MASS_ESTIMATE if args.mass_estimate is None else args.mass_estimate,
        dither=not args.no_dither,
        ramp_time=args.ramp,
        hold_time=args.hold_time,
        friction=args.friction if args.friction is not None else user_object.get("friction"),
        label=name,
        take_grasp=args.take_grasp,
        controller_params=_sensing_controller(args) | _assignments(args.controller_param, "--controller-param"),
        sim_params=_object_sim(user_object) | _sensing_sim(args) | _assignments(args.sim_param, "--sim-param"),
        **kwargs,
    )
    # The best-known configuration under the options given (or the paper's plain law).
    configured_spec = configured(spec, paper_law=args.paper_law)
    if args.paper_law and args.mass_estimate is not None:
        configured_spec = configured_spec.with_changes(mass_estimate=args.mass_estimate)
    return configured_spec


def _user_object(args: argparse.Namespace) -> dict[str, Any]:
    """--object / --object-file as simulator parameters ({} when neither is given)."""
    from blindgrasp_sim.objectfile import load_object_file, parse_object  # noqa: PLC0415

    if args.object and args.object_file:
        raise ValueError("give --object or --object-file, not both")
    if args.object:
        return parse_object(args.object)
    if args.object_file:
        return load_object_file(args.object_file)
    return {}


def _object_sim(user_object: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in user_object.items() if k not in ("mass", "friction")}


def trial_main(argv: Sequence[str] | None = None) -> int:
    """``trial SCENARIO [options]``."""
    from blindgrasp_trials.orchestration.runner import TrialError, run_trial  # noqa: PLC0415 - rclpy only when needed

    args = trial_parser().parse_args(argv)
    try:
        spec = spec_from_args(args)
    except (ValueError, OSError) as exc:
        print(f"trial: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if args.take_grasp and args.hand != "sim":
        print(
            "trial: --take-grasp needs --hand sim (the emulated CAN hand starts with its grasp formed)", file=sys.stderr
        )
        return EXIT_USAGE
    if args.fault and args.hand != "can":
        print("trial: --fault needs --hand can (faults are injected on the CAN path)", file=sys.stderr)
        return EXIT_USAGE
    from allegro_can_driver.faults import FaultError, parse_faults  # noqa: PLC0415

    try:
        faults = parse_faults(args.fault)
    except FaultError as exc:
        print(f"trial: {exc}", file=sys.stderr)
        return EXIT_USAGE
    out = args.out or default_root() / f"{_stamp()}-{spec.name}"
    try:
        outcome = run_trial(
            spec,
            out,
            progress=not args.no_progress,
            domain=args.domain,
            stop_after_drop=not args.keep_after_drop,
            hand=args.hand,
            faults=faults,
        )
    except TrialError as exc:
        print(f"trial {spec.name} failed: {exc}\n  logs: {out}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        kept = "partial recording in" if (out / "bag").exists() else "nothing recorded; logs in"
        print(f"trial {spec.name} interrupted; {kept} {out}", file=sys.stderr)
        return 130
    print(outcome.summary)
    return exit_code(outcome.metrics)


def _run_child(spec: TrialSpec, out: Path) -> tuple[int, float]:
    out.mkdir(parents=True, exist_ok=True)
    spec_path = out / "spec.json"
    spec_path.write_text(json.dumps(spec.to_dict(), indent=2) + "\n")
    started = time.monotonic()
    with open(out / "trial-output.txt", "w") as log:
        code = subprocess.call(
            [sys.executable, "-m", "blindgrasp_trials.cli", "trial", "--spec", str(spec_path), "--out", str(out),
             "--no-progress"],
            stdout=log,
            stderr=subprocess.STDOUT,
        )  # fmt: skip
    return code, time.monotonic() - started


def _first_line(path: Path) -> str:
    """The first line of a child's output: where a failed trial says why."""
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        return f"no output ({exc.strerror})"
    return lines[0] if lines else "no output"


def suite_main(argv: Sequence[str] | None = None) -> int:
    """``suite NAME [--out DIR] [--jobs N]``: the suite's trials in parallel, a table and a figure."""
    p = argparse.ArgumentParser(prog="suite", description="Run a named suite of trials in parallel.")
    p.add_argument("name", choices=sorted(SUITES))
    p.add_argument("--out", type=Path, help="suite directory (default: trials/<time>-<suite>)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="trials at once (default: the cores)")
    p.add_argument("--only", nargs="+", help="run only the trials with these names")
    p.add_argument(
        "--controller-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a controller parameter in every trial (a variant of the suite; recorded in each bag)",
    )
    p.add_argument("--sim-param", action="append", default=[], metavar="NAME=VALUE")
    args = p.parse_args(argv)
    suite = get_suite(args.name)
    try:
        ctrl_over = _assignments(args.controller_param, "--controller-param")
        sim_over = _assignments(args.sim_param, "--sim-param")
    except ValueError as exc:
        print(f"suite: {exc}", file=sys.stderr)
        return 2
    trials = [
        t.with_changes(controller_params={**t.controller_params, **ctrl_over}, sim_params={**t.sim_params, **sim_over})
        for t in suite.trials
        if not args.only or t.name in args.only
    ]
    if not trials:
        print(f"suite {suite.name}: no trial matches {args.only}", file=sys.stderr)
        return 2
    out = args.out or default_root() / f"{_stamp()}-{suite.name}"
    recorded = [t.name for t in trials if (out / t.name / "bag").exists()]
    if recorded:  # a trial refuses to record over its bag: the table would show the old runs as new
        print(
            f"suite: {out} already holds recorded trials ({', '.join(recorded)}): choose a new --out", file=sys.stderr
        )
        return 2
    out.mkdir(parents=True, exist_ok=True)
    marker = {"suite": suite.name, "trials": [t.name for t in trials], "controller_params": ctrl_over,
              "sim_params": sim_over}  # fmt: skip
    (out / "suite.json").write_text(json.dumps(marker, indent=2) + "\n")
    print(f"suite {suite.name}: {len(trials)} trials, {max(1, args.jobs)} at a time, into {out}", flush=True)
    results: dict[str, tuple[int, float]] = {}

    def one(spec: TrialSpec) -> None:
        code, seconds = _run_child(spec, out / spec.name)
        results[spec.name] = (code, seconds)
        state = EXIT_STATES.get(code, f"FAILED (exit {code})")
        if code not in EXIT_STATES:
            state += f": {_first_line(out / spec.name / 'trial-output.txt')}"
        print(f"  {spec.name}: {state} in {seconds:.0f} s", flush=True)

    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        list(pool.map(one, trials))
    from blindgrasp_trials.analysis.report import write_suite_report  # noqa: PLC0415

    text = write_suite_report(suite, out, [t.name for t in trials])
    print(text)
    failed = [n for n, (code, _) in results.items() if code not in (0, 3)]
    return 1 if failed else 0


def report_main(argv: Sequence[str] | None = None) -> int:
    """``report DIR...``: recompute metrics and figures from recorded bags (ours or ros2 bag record)."""
    from blindgrasp_trials.analysis.report import report_dirs  # noqa: PLC0415

    p = argparse.ArgumentParser(prog="report", description="Recompute metrics and plots from recorded bags.")
    p.add_argument("dirs", nargs="+", type=Path, help="trial directories, bag directories or suite directories")
    p.add_argument("--reference", nargs=6, type=_floats(1), help="Δr, for bags that do not record it")
    p.add_argument("--tolerance", nargs=6, type=_floats(1), help="per-axis tolerance override")
    p.add_argument("--reference-time", type=_floats(1), help="t0 [s, bag clock] override")
    p.add_argument("--torque-limit", type=_floats(1), default=0.65)
    p.add_argument("--out", type=Path, help="write the results here instead of next to each bag")
    p.add_argument("--compare", type=Path, help="also a comparison figure of all runs (PNG path) and a table")
    p.add_argument("--component", type=int, choices=range(6), help="compare only this error component (0..5)")
    args = p.parse_args(argv)
    return report_dirs(
        args.dirs,
        delta=args.reference,
        tolerance=args.tolerance,
        reference_time=args.reference_time,
        torque_limit=args.torque_limit,
        out=args.out,
        compare=args.compare,
        component=args.component,
    )


def demo_main(argv: Sequence[str] | None = None) -> int:
    """``demo``: the paper's demonstration 1 (sphere 0.20 kg, rotate 0.6 rad) end to end."""
    from blindgrasp_trials.campaigns.suites import demo_trials  # noqa: PLC0415
    from blindgrasp_trials.orchestration.runner import TrialError, run_trial  # noqa: PLC0415

    p = argparse.ArgumentParser(prog="demo", description=demo_main.__doc__)
    p.add_argument("--out", type=Path)
    args = p.parse_args(argv)
    spec = demo_trials()[0]
    out = args.out or default_root() / f"{_stamp()}-{spec.name}"
    print(f"demo 1 of the paper in simulation: {spec.label}; hardware gains, m̂_o = 0.10 kg, dither", flush=True)
    try:
        outcome = run_trial(spec, out)
    except TrialError as exc:
        print(f"demo failed: {exc}\n  logs: {out}", file=sys.stderr)
        return 1
    print(outcome.summary)
    print(f"  paper: {spec.paper}")
    print(f"\nplot: {out / 'errors.png'}\n      {out / 'torques.png'}\n      {out / 'contacts.png'}")
    return exit_code(outcome.metrics)


# The rehearsal's fault table: each fault alone, 1 s after TRACK, on a short sphere trial.
REHEARSAL_FAULTS = (
    "drop:at=1,rate=0.05,duration=1",
    "drop:at=1,rate=0.05,burst=4,duration=1",
    "delay:at=1,ms=2,jitter_ms=1,duration=1",
    "reorder:at=1,p=0.05,duration=1",
    "stall:at=1,duration=0.5",
    "bus_off:at=1,duration=0.3",
    "second_sender:at=1,duration=0.1",
    "enobufs:at=1,duration=0.2",
    "controller_dies:at=1",
    "hand_dies:at=1",
)


def _errors(block: dict[str, Any]) -> str:
    e = block.get("final_error") or [math.nan] * 6
    return f"{1e3 * e[0]:+.1f}, {1e3 * e[1]:+.1f}, {1e3 * e[2]:+.1f}; {e[3]:+.3f}, {e[4]:+.3f}, {e[5]:+.3f}"


def _seconds(value: float | None) -> str:
    return "—" if value is None else f"{value:.2f}"


REHEARSAL_HEADER = (
    "| trial | judged | kept the tolerance | first in tol. [s] | settled [s] | judged final e [mm; rad] "
    "| object final e [mm; rad] | dropped | efforts finite | real-time factor | controller cycles |",
    "|---|---|---|---|---|---|---|---|---|---|---|",
)


def _row(name: str, metrics: dict[str, Any], trial: dict[str, Any]) -> str:
    """One sphere trial of the rehearsal: the judged block (frame or object), the object beside it."""
    judged = metrics.get("judged") or "virtual_frame"
    block = metrics.get(judged) or {}
    torque = metrics.get("torque") or {}
    finite = all(math.isfinite(float(torque.get(k, math.nan))) for k in ("peak", "rms"))
    loss = metrics.get("recording_loss") or {}
    skipped, cycles = loss.get("controller_skipped_cycles"), loss.get("controller_cycles")
    return (
        f"| {name} | {judged.replace('_', ' ')} | {'yes' if metrics.get('success') else 'no'} | "
        f"{_seconds(block.get('first_in_tolerance'))} | {_seconds(block.get('settling_time'))} | {_errors(block)} | "
        f"{_errors(metrics.get('object') or {})} | {'yes' if metrics.get('dropped') else 'no'} | "
        f"{'yes' if finite else 'NO'} | {trial.get('real_time_factor') or math.nan:.2f} | "
        f"{cycles} answered, {skipped} skipped |"
    )


def rehearsal_main(argv: Sequence[str] | None = None) -> int:
    """``rehearsal --out DIR``: sphere on the simulator node and over CAN side by side, then the fault table."""
    from allegro_can_driver.faults import parse_fault  # noqa: PLC0415
    from blindgrasp_trials.orchestration.runner import TrialError, run_trial  # noqa: PLC0415

    p = argparse.ArgumentParser(prog="rehearsal", description=rehearsal_main.__doc__)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--duration", type=_floats(1), default=DEMO_DURATION, help="simulated s of the two sphere trials")
    p.add_argument("--fault-duration", type=_floats(1), default=3.0, help="s of each fault trial")
    p.add_argument("--no-faults", action="store_true")
    p.add_argument("--rejudge", action="store_true", help="judge the trials already in --out again, run nothing")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    base = spec_from_args(trial_parser().parse_args(["sphere", "--duration", str(args.duration)]))
    lines = list(REHEARSAL_HEADER)
    # One at a time: the CAN path runs in wall time and must not share the cores with another trial.
    for hand in ("sim", "can"):
        name = f"sphere-{hand}"
        try:
            if not args.rejudge:
                run_trial(base.with_changes(name=name), args.out / name, progress=False, hand=hand)
        except TrialError as exc:
            lines.append(f"| {name} | failed to run: {exc} |" + " |" * 10)
            continue
        metrics = json.loads((args.out / name / "metrics.json").read_text())
        trial = json.loads((args.out / name / "trial.json").read_text())
        lines.append(_row(name, metrics, trial))
        print(f"  {name}: {'kept' if metrics['success'] else 'not kept'}", flush=True)
    table = ["| fault | what the driver does | zero torque promised within [s] | measured: set answered [s] (wire) | "
             "non-zero torque frames after | recovered after [s] | PWM out of range | kept |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for text in () if args.no_faults else REHEARSAL_FAULTS:
        fault = parse_fault(text)
        name = "fault-" + text.split(":")[0] + ("-burst" if "burst" in text else "")
        spec = base.with_changes(name=name, duration=args.fault_duration)
        try:
            if args.rejudge:
                from blindgrasp_trials.orchestration.runner import judge_faults  # noqa: PLC0415

                killed = json.loads((args.out / name / "trial.json").read_text()).get("killed_by_faults", {})
                judge_faults(args.out / name, [fault], killed, None)
            else:
                run_trial(spec, args.out / name, progress=False, hand="can", faults=[fault], stop_after_drop=False)
        except TrialError as exc:
            table.append(f"| `{text}` | failed to run: {exc} | | | | | | |")
            continue
        for v in json.loads((args.out / name / "faults.json").read_text()):
            if not v.get("injected"):
                table.append(f"| `{v['fault']}` | not injected | | | | | | no |")
                continue
            promised, measured = v["zero_torque_within_s"], v["zero_answers_set_after_s"]
            recovered = v.get("recovered_after_s", "—")
            wire = v["time_to_zero_torque_s"]
            measured_text = "—" if measured is None else f"{measured:.3f} (wire {wire:.3f}; from {v['counted_from']})"
            table.append(
                f"| `{v['fault']}` | {v['promise']} | {'—' if promised is None else f'{promised:.3f}'} | "
                f"{measured_text} | "
                f"{v['torque_frames_after_promise']} | "
                f"{recovered if not isinstance(recovered, float) else f'{recovered:.3f}'} | "
                f"{v['pwm_out_of_range_frames']} | {'yes' if v['kept_promise'] else 'NO'} |"
            )
        print(f"  {name}: done", flush=True)
    from blindgrasp_trials.analysis.provenance import generated_by  # noqa: PLC0415

    command = shlex.join(["./blindgrasp", "rehearsal", *(argv if argv is not None else sys.argv[1:])])
    text = "\n".join([generated_by(command), "## sphere: the simulator node and the CAN path", "", *lines, "",
                       "## faults on the CAN path", "", *table, ""])  # fmt: skip
    (args.out / "rehearsal.md").write_text(text)
    print(text)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m blindgrasp_trials.cli trial|suite|report|demo|rehearsal ...``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    tools = {"trial": trial_main, "suite": suite_main, "report": report_main, "demo": demo_main,
             "rehearsal": rehearsal_main}  # fmt: skip
    if not argv or argv[0] not in tools:
        print(f"usage: python -m blindgrasp_trials.cli {{{','.join(tools)}}} ...", file=sys.stderr)
        return 2
    return tools[argv[0]](argv[1:])


if __name__ == "__main__":
    sys.exit(main())
