"""Peak memory of `report` on a long synthetic trial bag, against the bag's size.

Writes a trial bag with the project's own writer (TrialBagWriter, every recorded topic at the
333 Hz tick, /diagnostics at 1 Hz; 5 minutes by default), then runs `report` on it in a fresh
process, twice: once for the peak resident set (ru_maxrss, includes the interpreter and the
imported libraries; the RSS after the imports is printed too) and once under tracemalloc (the peak
of Python and NumPy allocations while reporting).

    ./blindgrasp exec python src/blindgrasp_trials/tools/bench_report.py [--seconds 300] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np

from allegro_description.timing import CONTROL_RATE

RATE = CONTROL_RATE  # Hz, the control tick
FINGERS = ("index", "middle", "ring", "thumb")


def _bag_bytes(bag: Path) -> int:
    return sum(p.stat().st_size for p in bag.iterdir() if p.is_file())


def write_long_bag(trial_dir: Path, seconds: float = 300.0) -> int:
    """A trial directory with bag/ of ``seconds`` of simulated trial; returns the bag's size [bytes]."""
    from allegro_description import JOINT_NAMES  # noqa: PLC0415 - ROS-side imports only here
    from blindgrasp_controller.law.controller import Mode  # noqa: PLC0415
    from blindgrasp_trials.bags.bagfile import TrialBagWriter, make_typestore, object_state_message  # noqa: PLC0415
    from blindgrasp_trials.campaigns.suites import TrialSpec  # noqa: PLC0415

    store = make_typestore()
    T = store.types
    ticks = round(seconds * RATE)
    dt = 1.0 / RATE
    t0 = 0.5
    spec = TrialSpec(name="bench", scenario="sphere", duration=seconds - t0 - 10 * dt)
    meta = {"spec": spec.to_dict(), "reference_time": t0}
    rng = np.random.default_rng(0)
    names = list(JOINT_NAMES)
    tol = np.array([0.008] * 3 + [0.06] * 3)
    with TrialBagWriter(trial_dir / "bag", meta, typestore=store) as bag:
        for k in range(ticks):
            t = k * dt
            sec = int(t)
            stamp = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((t - sec) * 1e9))
            header = T["std_msgs/msg/Header"](stamp=stamp, frame_id="palm")
            ns = int(1e9 * (1.7e9 + t))
            q = 0.5 + 0.1 * np.sin(0.3 * t + np.arange(16)) + 1e-4 * rng.standard_normal(16)
            tau = 0.2 * np.cos(0.7 * t + np.arange(16))
            js = T["sensor_msgs/msg/JointState"](header=header, name=names, position=q, velocity=0.1 * q, effort=tau)
            bag.write_message("joint_states", ns, js)
            cmd = T["sensor_msgs/msg/JointState"](
                header=header, name=names, position=np.zeros(0), velocity=np.zeros(0), effort=tau
            )
            bag.write_message("effort_commands", ns, cmd)
            yaw = 0.0 if t < t0 else 0.6 * (1 - np.exp(-(t - t0) / 2.0))
            x = np.array([0.0, 0.0, 0.1, 0.0, 0.0, yaw]) + 1e-4 * rng.standard_normal(6)
            goal = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.6 if t >= t0 else 0.0])
            cs = T["blindgrasp_msgs/msg/ControllerState"](
                header=header, controller="proposed", task_frame="fingertips", task_frame_requested="fingertips",
                mode=Mode.TRACK if t >= t0 else Mode.HOLD, cycle=k + 1, posture="", torque_rate_limited=False, event="",
                x=x, attitude_base=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0), x_dot=np.zeros(6),
                x_initial=goal * 0, reference=goal, reference_goal=goal, error=x - goal, error_rate=np.zeros(6),
                manipulation_wrench=np.zeros(6), integrator=np.zeros(6), tolerance=tol,
                in_tolerance=np.abs(x - goal) <= tol, all_in_tolerance=bool(np.all(np.abs(x - goal) <= tol)),
                integrator_frozen=False, dither_active=True, saturated=False, saturated_joints=0,
                internal_force_gain=80.0, loop_period=dt, compute_time=1e-4,
            )  # fmt: skip
            bag.write_message("controller_state", ns, cs)
            quat = [0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)]
            obj = object_state_message(T, header, (0.0, 0.0, 0.1), quat, held=t < t0)
            bag.write_message("object_state", ns, obj)
            tips = [
                T["blindgrasp_msgs/msg/FingertipContact"](
                    finger=f,
                    in_contact=f != "ring",
                    normal_force=0.0 if f == "ring" else 1.5 + 0.1 * np.sin(t),
                    slip_speed=0.001,
                    position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                )
                for f in FINGERS
            ]
            contacts = T["blindgrasp_msgs/msg/ContactState"](header=header, fingertips=tips)
            bag.write_message("contact_state", ns, contacts)
            bag.write_message("/clock", ns, T["rosgraph_msgs/msg/Clock"](clock=stamp))
            if k % int(RATE) == 0:
                status = T["diagnostic_msgs/msg/DiagnosticStatus"](
                    level=0, name="blindgrasp_sim", message="running", hardware_id="pybullet",
                    values=[T["diagnostic_msgs/msg/KeyValue"](key="lockstep_timeouts", value="0")],
                )  # fmt: skip
                diag = T["diagnostic_msgs/msg/DiagnosticArray"](header=header, status=[status])
                bag.write_message("/diagnostics", ns, diag)
    return _bag_bytes(trial_dir / "bag")


def _rss_bytes() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: kB


def measure(trial_dir: Path, traced: bool) -> dict[str, Any]:
    """Run report on trial_dir in this process; peak RSS, or the tracemalloc peak when traced."""
    from blindgrasp_trials.analysis.report import report_dirs  # noqa: PLC0415

    before = _rss_bytes()
    if traced:
        tracemalloc.start()
    started = time.monotonic()
    code = report_dirs([trial_dir])
    seconds = time.monotonic() - started
    result: dict[str, Any] = {"exit_code": code, "seconds": seconds, "rss_after_imports": before}
    if traced:
        result["tracemalloc_peak"] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    else:
        result["peak_rss"] = _rss_bytes()
    return result


def _child(trial_dir: Path, traced: bool) -> dict[str, Any]:
    cmd = [sys.executable, __file__, "--child", str(trial_dir)] + (["--traced"] if traced else [])
    done = subprocess.run(cmd, capture_output=True, text=True, check=True, env=dict(os.environ))
    return json.loads(done.stdout.strip().splitlines()[-1])


def bench(seconds: float = 300.0, keep: Path | None = None) -> dict[str, Any]:
    """Write the bag, measure report in fresh processes, print and return the figures."""
    with tempfile.TemporaryDirectory(prefix="bench-report-") as tmp:
        trial_dir = keep or Path(tmp) / "trial"
        started = time.monotonic()
        size = write_long_bag(trial_dir, seconds)
        written = time.monotonic() - started
        rss = _child(trial_dir, traced=False)
        traced = _child(trial_dir, traced=True)
    mb = 1e6
    figures = {
        "seconds": seconds,
        "bag_bytes": size,
        "peak_rss": rss["peak_rss"],
        "rss_after_imports": rss["rss_after_imports"],
        "tracemalloc_peak": traced["tracemalloc_peak"],
        "report_seconds": rss["seconds"],
        "write_seconds": written,
    }
    print(
        f"bag: {seconds:.0f} s at {RATE:.0f} Hz, {size / mb:.0f} MB (written in {written:.0f} s)\n"
        f"report: peak RSS {rss['peak_rss'] / mb:.0f} MB = {rss['peak_rss'] / size:.2f}x the bag "
        f"({rss['rss_after_imports'] / mb:.0f} MB after the imports), tracemalloc peak "
        f"{traced['tracemalloc_peak'] / mb:.0f} MB = {traced['tracemalloc_peak'] / size:.2f}x; "
        f"{rss['seconds']:.0f} s",
        flush=True,
    )
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=300.0, help="simulated seconds of the synthetic trial")
    parser.add_argument("--keep", type=Path, help="write the trial here (kept) instead of a temporary directory")
    parser.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--traced", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        result = measure(args.child, args.traced)
        print(json.dumps(result))
        return
    bench(args.seconds, args.keep)


if __name__ == "__main__":
    main()
