"""``./blindgrasp bench controller``: compute time of one control step for both laws.

Each law runs in TRACK with every term on (hand gravity, object-weight feed-forward, dither, a
reference ramp in progress) on joint states jittered around the example grasp. Printed: p50, p99
and max in µs and as a percentage of the 3 ms period, for the bare library step and for the
node's per-cycle work without the middleware (JointState parsing, the step, building the
effort command and the ControllerState message). Wall time includes preemption by other
processes on a shared machine; thread CPU time does not.
"""

from __future__ import annotations

import argparse
import gc
import os
import time
from collections.abc import Callable

import numpy as np
from sensor_msgs.msg import JointState

from allegro_description.joints import JOINT_NAMES
from allegro_description.timing import CONTROL_PERIOD
from blindgrasp_controller.grasps import SPHERE_GRASP
from blindgrasp_controller.law import Frame, Mode, make_controller
from blindgrasp_controller.node import joint_state_arrays, state_message
from blindgrasp_controller.params import config_from, defaults

PERIOD_US = 3000.0


def _samples(cycles: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = SPHERE_GRASP + rng.normal(scale=0.01, size=(cycles, 16))
    qdot = rng.normal(scale=0.1, size=(cycles, 16))
    return q, qdot


def _measure(run: Callable[[int], object], cycles: int, warmup: int) -> tuple[np.ndarray, np.ndarray]:
    """Wall and thread-CPU time per call [µs]: CPU time excludes the time this process was preempted."""
    for k in range(warmup):
        run(k)
    gc.collect()
    gc.freeze()
    wall, cpu = np.empty(cycles), np.empty(cycles)
    for k in range(cycles):
        c0, w0 = time.thread_time_ns(), time.perf_counter_ns()
        run(warmup + k)
        w1, c1 = time.perf_counter_ns(), time.thread_time_ns()
        wall[k], cpu[k] = (w1 - w0) * 1e-3, (c1 - c0) * 1e-3
    gc.unfreeze()
    return wall, cpu


def _row(label: str, times: tuple[np.ndarray, np.ndarray]) -> str:
    wall, cpu = times
    w50, w99 = np.percentile(wall, [50, 99])
    c50, c99 = np.percentile(cpu, [50, 99])
    return (
        f"{label:<34} wall p50 {w50:7.1f} us ({100 * w50 / PERIOD_US:5.2f} %)  p99 {w99:8.1f} us "
        f"({100 * w99 / PERIOD_US:6.2f} %)  max {wall.max():8.1f} us | cpu p50 {c50:7.1f} us "
        f"({100 * c50 / PERIOD_US:5.2f} %)  p99 {c99:7.1f} us ({100 * c99 / PERIOD_US:5.2f} %)"
    )


def bench_law(kind: str, cycles: int, warmup: int, with_messages: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per-step wall time [µs] of one law (optionally with the node's message work)."""
    values = defaults()
    values["dither_enabled"] = True
    values["check_reach"] = False  # the synthetic grasp sits near a joint limit; the step is what is timed
    controller = make_controller(kind, config_from(values))
    q, qdot = _samples(cycles + warmup)
    controller.step(0.0, q[0], qdot[0])
    controller.set_mode(Mode.TRACK)
    # A long ramp, so that the measured steps evaluate it.
    result = controller.set_reference(Frame.INITIAL, [0.0, -0.005, 0.005], [0.0, 0.0, 0.2], duration=60.0)
    if not result.accepted:
        raise RuntimeError(result.message)
    if not with_messages:
        return _measure(lambda k: controller.step(CONTROL_PERIOD * (k + 1), q[k], qdot[k]), cycles, warmup)

    inputs = []
    for k in range(cycles + warmup):
        msg = JointState(name=list(JOINT_NAMES), position=q[k].tolist(), velocity=qdot[k].tolist())
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(3_000_000 * (k + 1), 1_000_000_000)
        inputs.append(msg)

    def cycle(k: int) -> None:
        msg = inputs[k]
        qk, qdk = joint_state_arrays(msg)
        tau, info = controller.step(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, qk, qdk)
        command = JointState()
        command.header.stamp = msg.header.stamp
        command.name = list(JOINT_NAMES)
        command.effort = tau.tolist()
        state_message(controller, k, msg, info, period=CONTROL_PERIOD, compute=1e-4)

    return _measure(cycle, cycles, warmup)


def main(argv: list[str] | None = None) -> None:
    """Print the step compute time of both laws."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=5000, help="measured steps per case")
    parser.add_argument("--warmup", type=int, default=200, help="unmeasured steps first")
    parser.add_argument("--no-messages", action="store_true", help="skip the node-work case")
    args = parser.parse_args(argv)
    load = os.getloadavg()
    print(
        f"controller step compute time, {args.cycles} steps each, period 3 ms (333 Hz); "
        f"{os.cpu_count()} CPUs, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}"
    )
    for kind in ("proposed", "conventional"):
        print(_row(f"{kind}: library step", bench_law(kind, args.cycles, args.warmup, False)))
        if not args.no_messages:
            print(_row(f"{kind}: step + message work", bench_law(kind, args.cycles, args.warmup, True)))


if __name__ == "__main__":
    main()
