"""``./blindgrasp bench controller``: compute time of one control step for both laws.

Each law runs in TRACK with every term on (hand gravity, object-weight feed-forward, dither, a
reference ramp in progress) on joint states jittered around the example grasp. Printed: p50, p99
and max in µs and as a percentage of the 3 ms period, for the bare library step and for the
node's per-cycle work without the middleware (JointState parsing, the step, building the
effort command and the ControllerState message). Wall time includes preemption by other
processes on a shared machine; thread CPU time does not. ``--task-frames`` adds the same rows for
the contacts and object_pose task frames (synthetic tactile readings at 111 Hz and object poses at
67 Hz, 9 ms late, offered between the timed steps); the conventional law has no object_pose.
Then (bench_latency.py) the joint_states -> effort_commands latency through the controller node
and through a bare rclpy echo, each in a process of its own, and their ratio.
"""

from __future__ import annotations

import argparse
import gc
import os
import time
from collections.abc import Callable

import numpy as np
from sensor_msgs.msg import JointState

from allegro_description.frame import virtual_frame_pose
from allegro_description.joints import FINGERS, JOINT_NAMES
from allegro_description.timing import CONTROL_PERIOD
from allegro_description.transforms import euler_xyz_matrix
from blindgrasp_controller.grasps import SPHERE_GRASP
from blindgrasp_controller.law import Frame, Mode, VirtualFrameController, make_controller
from blindgrasp_controller.law.task_frame import TaskFrameSource
from blindgrasp_controller.node import joint_state_arrays, state_message
from blindgrasp_controller.params import config_from, defaults

PERIOD_US = 3000.0


def _samples(cycles: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = SPHERE_GRASP + rng.normal(scale=0.01, size=(cycles, 16))
    qdot = rng.normal(scale=0.1, size=(cycles, 16))
    return q, qdot


def _measure(
    run: Callable[[int], object], cycles: int, warmup: int, prepare: Callable[[int], object] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Wall and thread-CPU time per call [µs]: CPU time excludes the time this process was preempted.

    prepare(k), untimed, runs before run(k) (the sensor inputs that arrive between joint states).
    """
    for k in range(warmup):
        if prepare is not None:
            prepare(k)
        run(k)
    gc.collect()
    gc.freeze()
    wall, cpu = np.empty(cycles), np.empty(cycles)
    for k in range(cycles):
        if prepare is not None:
            prepare(warmup + k)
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
        f"{label:<45} wall p50 {w50:7.1f} us ({100 * w50 / PERIOD_US:5.2f} %)  p99 {w99:8.1f} us "
        f"({100 * w99 / PERIOD_US:6.2f} %)  max {wall.max():8.1f} us | cpu p50 {c50:7.1f} us "
        f"({100 * c50 / PERIOD_US:5.2f} %)  p99 {c99:7.1f} us ({100 * c99 / PERIOD_US:5.2f} %)"
    )


def _sensor_inputs(controller: VirtualFrameController, task_frame: str, q: np.ndarray) -> Callable[[int], object]:
    """What arrives between joint states k-1 and k under task_frame: tactile contacts or an object pose."""
    rng = np.random.default_rng(1)
    points = rng.normal(scale=0.003, size=(len(q), 4, 3)) + np.array([0.0, 0.0, 0.006])
    valid = np.ones(4, dtype=bool)
    fingers = [FINGERS.index(f) for f in controller.config.fingers]

    def prepare(k: int) -> None:
        t = CONTROL_PERIOD * (k + 1)
        if task_frame == TaskFrameSource.CONTACTS.value and k % 3 == 0:
            controller.offer_contacts(t - 0.002, points[k], valid)
        elif task_frame == TaskFrameSource.OBJECT_POSE.value and k % 5 == 0 and k >= 3:
            # The fingertip frame of three cycles ago, a few mm off and turned: a late, offset pose sample.
            p_a, r_a = virtual_frame_pose(controller.model.fingertip_positions(q[k - 3])[fingers])
            offset = euler_xyz_matrix(np.array([0.0, 0.0, 0.05]))
            controller.offer_object_pose(t - 0.009, p_a + np.array([0.003, 0.0, 0.001]), _quaternion(r_a @ offset))

    return prepare


def _quaternion(r: np.ndarray) -> np.ndarray:
    """(x, y, z, w) of a rotation matrix not far from the identity (w > 0)."""
    w = 0.5 * np.sqrt(1.0 + np.trace(r))
    return np.array([(r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w), w])


def bench_law(
    kind: str, cycles: int, warmup: int, with_messages: bool, task_frame: str = TaskFrameSource.FINGERTIPS.value
) -> tuple[np.ndarray, np.ndarray]:
    """Per-step wall time [µs] of one law (optionally with the node's message work) under a task frame."""
    values = defaults()
    values["dither_enabled"] = True
    values["check_reach"] = False  # the synthetic grasp sits near a joint limit; the step is what is timed
    values["task_frame"] = task_frame
    if task_frame == TaskFrameSource.OBJECT_POSE.value:
        values["pose_dither"] = True  # every term on
    controller = make_controller(kind, config_from(values))
    q, qdot = _samples(cycles + warmup)
    prepare = _sensor_inputs(controller, task_frame, q)
    for k in range(3):  # the task frame's inputs before the grasp is taken
        prepare(k)
    controller.step(0.0, q[0], qdot[0])
    controller.set_mode(Mode.TRACK)
    # A long ramp, so that the measured steps evaluate it.
    result = controller.set_reference(Frame.INITIAL, [0.0, -0.005, 0.005], [0.0, 0.0, 0.2], duration=60.0)
    if not result.accepted:
        raise RuntimeError(result.message)
    if not with_messages:
        return _measure(lambda k: controller.step(CONTROL_PERIOD * (k + 1), q[k], qdot[k]), cycles, warmup, prepare)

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

    return _measure(cycle, cycles, warmup, prepare)


def main(argv: list[str] | None = None) -> None:
    """Print the step compute time of both laws."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=5000, help="measured steps per case")
    parser.add_argument("--warmup", type=int, default=200, help="unmeasured steps first")
    parser.add_argument("--no-messages", action="store_true", help="skip the node-work case")
    parser.add_argument(
        "--no-latency", action="store_true", help="skip the latency through the node and a bare echo (processes)"
    )
    parser.add_argument("--latency-cycles", type=int, default=2000, help="joint states per latency figure")
    parser.add_argument(
        "--task-frames", action="store_true", help="also the contacts and object_pose task frames (rows law/frame)"
    )
    args = parser.parse_args(argv)
    load = os.getloadavg()
    print(
        f"controller step compute time, {args.cycles} steps each, period 3 ms (333 Hz); "
        f"{os.cpu_count()} CPUs, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}"
    )
    frames = [TaskFrameSource.FINGERTIPS.value]
    if args.task_frames:
        frames += [TaskFrameSource.CONTACTS.value, TaskFrameSource.OBJECT_POSE.value]
    for kind in ("proposed", "conventional"):
        for frame in frames:
            if kind == "conventional" and frame == TaskFrameSource.OBJECT_POSE.value:
                continue  # the attitude spring acts on the tip points: no object_pose (ConventionalController)
            label = kind if frame == TaskFrameSource.FINGERTIPS.value else f"{kind}/{frame}"
            print(_row(f"{label}: library step", bench_law(kind, args.cycles, args.warmup, False, frame)))
            if not args.no_messages:
                print(_row(f"{label}: step + message work", bench_law(kind, args.cycles, args.warmup, True, frame)))
    if not args.no_latency:
        from blindgrasp_controller.bench_latency import run  # noqa: PLC0415 - starts ROS processes

        for row in run(args.latency_cycles, args.warmup):
            print(row, flush=True)


if __name__ == "__main__":
    main()
