"""joint_states → effort_commands latency through the controller node, beside a bare rclpy echo.

Part of ``./blindgrasp bench controller``. This process publishes 16-joint joint states at 333 Hz
(jittered around the example grasp, stamped k × 3 ms) and times each effort command that carries
a state's stamp back. Two answerers, each in a process of its own and measured one after the
other: a bare echo (this module's ``main``: the controller's QoS and executor, no law, a zero
command stamped like the state) and the controller node in HOLD (the whole law on every state).
The node's own cost is the difference; the issue's target is p99 ≤ 1.5 × the echo's.
"""

from __future__ import annotations

import os
import random
import subprocess
import sys
import time
from collections.abc import Sequence

import numpy as np
from blindgrasp_bringup.processes import interrupt

from allegro_description.joints import JOINT_NAMES, NUM_JOINTS
from allegro_description.timing import CONTROL_PERIOD
from blindgrasp_controller.grasps import SPHERE_GRASP

ECHO_NODE = "blindgrasp_bench_echo"


def main(args: list[str] | None = None) -> None:
    """The bare echo: every joint state answered at once by a zero effort command with its stamp."""
    import rclpy  # noqa: PLC0415 - a process of its own
    from blindgrasp_bringup.qos import CONTROL_QOS, STATE_QOS  # noqa: PLC0415
    from rclpy.experimental import EventsExecutor  # noqa: PLC0415
    from sensor_msgs.msg import JointState  # noqa: PLC0415

    rclpy.init(args=args)
    node = rclpy.create_node(ECHO_NODE)
    publisher = node.create_publisher(JointState, "effort_commands", STATE_QOS)
    names, zeros = list(JOINT_NAMES), [0.0] * NUM_JOINTS

    def answer(msg: JointState) -> None:
        command = JointState()
        command.header.stamp = msg.header.stamp
        command.header.frame_id = msg.header.frame_id
        command.name = names
        command.effort = zeros
        publisher.publish(command)

    node.create_subscription(JointState, "joint_states", answer, CONTROL_QOS)
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)  # EventsExecutor needs a timeout (it hangs without)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def measure(command: Sequence[str], cycles: int, warmup: int, env: dict[str, str], domain: int) -> np.ndarray:
    """Latencies [µs] of `cycles` answered joint states from the answerer that `command` starts."""
    import rclpy  # noqa: PLC0415
    from blindgrasp_bringup.qos import STATE_QOS  # noqa: PLC0415
    from rclpy.context import Context  # noqa: PLC0415
    from rclpy.executors import SingleThreadedExecutor  # noqa: PLC0415
    from sensor_msgs.msg import JointState  # noqa: PLC0415

    answerer = subprocess.Popen(list(command), env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("blindgrasp_bench_latency", context=context)
    sent: dict[int, float] = {}
    latencies: list[float] = []

    def on_command(msg: JointState) -> None:
        received = time.perf_counter()
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        start = sent.pop(stamp, None)
        if start is not None:  # not a watchdog's zero command (stamped with the node's clock)
            latencies.append(received - start)

    publisher = node.create_publisher(JointState, "joint_states", STATE_QOS)
    node.create_subscription(JointState, "effort_commands", on_command, STATE_QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    rng = np.random.default_rng(0)
    try:
        deadline = time.monotonic() + 60.0
        while publisher.get_subscription_count() == 0 or node.count_publishers("effort_commands") == 0:
            if time.monotonic() > deadline or answerer.poll() is not None:
                raise RuntimeError(f"the answerer {command[-1]} did not come up")
            executor.spin_once(timeout_sec=0.1)
        period_ns = round(CONTROL_PERIOD * 1e9)
        next_send = time.perf_counter()
        k, measured_from = 0, None  # counting starts `warmup` states after the first answer (start-up work)
        while measured_from is None or k < measured_from + cycles - 1:  # states measured_from .. +cycles-1
            k += 1
            if measured_from is None and latencies:
                measured_from = k + warmup
            if k == measured_from:
                latencies.clear()
                sent.clear()
            if measured_from is None and time.monotonic() > deadline:
                raise RuntimeError(f"the answerer {command[-1]} never answered a joint state")
            stamp = k * period_ns
            msg = JointState()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            msg.header.frame_id = "palm_link"
            msg.name = list(JOINT_NAMES)
            msg.position = (SPHERE_GRASP + rng.normal(scale=0.005, size=NUM_JOINTS)).tolist()
            msg.velocity = rng.normal(scale=0.05, size=NUM_JOINTS).tolist()
            sent[stamp] = time.perf_counter()
            publisher.publish(msg)
            next_send += CONTROL_PERIOD
            while (left := next_send - time.perf_counter()) > 0.0:  # the answer, until the next state is due
                executor.spin_once(timeout_sec=left)
        end = time.monotonic() + 0.5
        while time.monotonic() < end:  # the last answers
            executor.spin_once(timeout_sec=0.05)
        return np.array(latencies) * 1e6
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        interrupt(answerer)


def run(cycles: int, warmup: int) -> list[str]:
    """The latency rows of ``bench controller``: the echo, the node, their ratio."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = env["ROS_AUTOMATIC_DISCOVERY_RANGE"]
    domain = int(env.get("ROS_DOMAIN_ID", "0")) or random.randint(101, 200)
    env["ROS_DOMAIN_ID"] = str(domain)
    echo = [sys.executable, "-m", "blindgrasp_controller.bench_latency"]
    controller = [
        sys.executable, "-m", "blindgrasp_controller.node", "--ros-args",
        "-p", "startup_mode:=HOLD", "-p", "check_reach:=false", "-p", "marker_period:=0.0",
    ]  # fmt: skip
    rows, figures = [], {}
    for label, command in (("bare rclpy echo (same QoS and executor)", echo), ("controller node, HOLD", controller)):
        values = measure(command, cycles, warmup, env, domain)
        if values.size == 0:
            raise RuntimeError(f"{label}: no answered joint state")
        p50, p99 = np.percentile(values, [50, 99])
        figures[label] = p99
        lost = cycles - values.size
        rows.append(
            f"joint_states -> effort_commands, {label:<40} p50 {p50:7.1f} us  p99 {p99:8.1f} us  "
            f"max {values.max():8.1f} us  ({values.size} answered, {lost} not)"
        )
    echo_p99, node_p99 = figures.values()
    rows.append(f"  node p99 / echo p99 = {node_p99 / echo_p99:.2f} (target <= 1.5); domain {domain}")
    return rows


if __name__ == "__main__":
    main()
