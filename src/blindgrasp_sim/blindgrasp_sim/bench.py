"""``./blindgrasp bench sim``: lockstep real-time factor with the hand and the paper's prism.

Figures, each with its share of the physics-only rate:
0. physics: the same world stepped with the efforts the controller commanded in figure 1,
   replayed: what the physics alone costs with the controlled grasp's contacts.
1. world: the physics world stepped as the lockstep node steps it (3 x 1 ms physics steps per tick,
   contact and drop evaluation every tick) with a controller computation per tick in the same
   process: the stack's proposed law (blindgrasp_controller) when it is installed, else a joint
   PD with gravity compensation. No ROS.
2. nodes: the simulator node in its own process, lockstep, and an answering node here that
   computes the same per-tick command from each joint state and publishes it with the state's
   stamp: the real two-process loop over DDS (localhost discovery).
"""

from __future__ import annotations

import argparse
import os
import random
import subprocess
import sys
import time
from collections.abc import Callable

import numpy as np
from blindgrasp_bringup.processes import interrupt

from allegro_description.hand import JointReading, close_loop
from allegro_description.timing import CONTROL_PERIOD
from blindgrasp_sim.physics import World, get_scenario

TICK = CONTROL_PERIOD


def controller_factory() -> tuple[str, Callable[[], Callable[[float, np.ndarray, np.ndarray], np.ndarray]]]:
    """(description, make) where make() returns a per-tick command function (t, q, q̇) -> effort."""
    try:
        from blindgrasp_controller.law import (  # noqa: PLC0415 - optional package
            PAPER_HARDWARE,
            ControllerConfig,
            Mode,
            make_controller,
        )
    except ImportError:
        make_controller = None
    if make_controller is not None:
        from blindgrasp_controller import compiled  # noqa: PLC0415 - with the law

        def make_law() -> Callable[[float, np.ndarray, np.ndarray], np.ndarray]:
            compiled.warm()  # its compiled kernels loaded (a third of a second, once) before anything is timed
            # The controller README's pybullet setting: rotational K_d x 0.1 (stable at 333 Hz).
            config = ControllerConfig(gains=PAPER_HARDWARE.scaled(kd=np.array([1.0, 1.0, 1.0, 0.1, 0.1, 0.1])))
            law = make_controller("proposed", config)
            started = [False]

            def command(t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
                effort, _ = law.step(t, q, qd)
                if not started[0]:
                    started[0] = law.set_mode(int(Mode.HOLD))[0]
                return effort

            return command

        return "the proposed law of blindgrasp_controller, HOLD, paper_hardware gains, rotational K_d x 0.1", make_law

    def make_pd() -> Callable[[float, np.ndarray, np.ndarray], np.ndarray]:
        from blindgrasp_sim.physics.kinematics import fingertip_positions  # noqa: PLC0415

        target: list[np.ndarray] = []

        def command(t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
            del t
            if not target:
                target.append(q.copy())
            fingertip_positions(q)  # the controller's kinematics, as the real law would
            return 2.0 * (target[0] - q) - 0.002 * qd

        return command

    return "a joint PD (blindgrasp_controller not installed)", make_pd


def node_reads(world: World) -> Callable[[JointReading, np.ndarray], None]:
    """What the simulator node reads off the world every tick besides the joints: its object state."""

    def read_object(_reading: JointReading, _applied: np.ndarray) -> None:
        world.object_state()

    return read_object


def bench_physics(scenario_name: str, hold_time: float, efforts: list[np.ndarray]) -> float:
    """Real-time factor of the physics alone: the world stepped as the node steps it, replaying efforts.

    The efforts are the controller's of bench_world, so the contacts (what a physics step costs) are
    those of the controlled grasp, with no controller computed.
    """
    with World() as world:
        world.reset(get_scenario(scenario_name).with_overrides(hold_time=hold_time))
        replay = iter(efforts)
        start = time.perf_counter()
        close_loop(world, lambda _reading: next(replay), len(efforts), after=node_reads(world))
        elapsed = time.perf_counter() - start
    return len(efforts) * TICK / elapsed


def bench_world(duration: float, scenario_name: str, hold_time: float) -> tuple[float, str, list[np.ndarray]]:
    """Real-time factor of the in-process lockstep loop, a short outcome and the efforts commanded."""
    description, make = controller_factory()
    command = make()
    with World() as world:
        world.reset(get_scenario(scenario_name).with_overrides(hold_time=hold_time))
        efforts: list[np.ndarray] = []

        def answer(reading: JointReading) -> np.ndarray:
            efforts.append(command(reading.stamp, reading.position, reading.velocity))
            return efforts[-1]

        start = time.perf_counter()
        close_loop(world, answer, round(duration / TICK), after=node_reads(world))
        elapsed = time.perf_counter() - start
        state = world.object_state()
    held = "held by the start-up hold" if state.held else "released"
    outcome = (
        f"dropped at {state.drop_time:.3f} s"
        if state.dropped
        else f"{held}, {state.contacts} fingertips on it at the end"
    )
    return duration / elapsed, f"{description}; object {outcome}", efforts


def bench_nodes(
    duration: float, scenario_name: str, hold_time: float, mode: str = "lockstep"
) -> tuple[float, np.ndarray, str]:
    """Sim node (separate process) answered by a node here: real-time factor, wall periods [s], note."""
    import rclpy  # noqa: PLC0415 - only this figure needs ROS
    from rclpy.context import Context  # noqa: PLC0415
    from rclpy.executors import SingleThreadedExecutor  # noqa: PLC0415
    from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: PLC0415
    from sensor_msgs.msg import JointState  # noqa: PLC0415

    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    domain = int(env.get("ROS_DOMAIN_ID", "0")) or random.randint(1, 100)
    env["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = env["ROS_AUTOMATIC_DISCOVERY_RANGE"]
    description, make = controller_factory()
    command = make()
    sim = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "blindgrasp_sim.node",
            "--ros-args",
            "-p",
            f"scenario:={scenario_name}",
            "-p",
            f"hold_time:={hold_time}",
            "-p",
            f"mode:={mode}",
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.STDOUT,
    )
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("blindgrasp_sim_bench", context=context)
    stamps: list[tuple[float, float]] = []  # (wall, sim)
    pub = node.create_publisher(JointState, "effort_commands", 10)

    def on_state(msg: JointState) -> None:
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        stamps.append((time.perf_counter(), t))
        out = JointState()
        out.header.stamp = msg.header.stamp
        out.name = list(msg.name)
        out.effort = command(t, np.asarray(msg.position), np.asarray(msg.velocity)).tolist()
        pub.publish(out)

    node.create_subscription(
        JointState, "joint_states", on_state, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    )
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        deadline = time.monotonic() + 120.0
        while len(stamps) < 50 and time.monotonic() < deadline and sim.poll() is None:
            executor.spin_once(timeout_sec=0.1)
        if len(stamps) < 50:
            raise RuntimeError("the simulator node did not start streaming")
        first = len(stamps)
        while stamps[-1][1] - stamps[first - 1][1] < duration and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        (w0, s0), (w1, s1) = stamps[first - 1], stamps[-1]
        periods = np.diff([w for w, _ in stamps[first - 1 :]])
        return (s1 - s0) / (w1 - w0), periods, f"{description}; {len(stamps) - first} ticks, domain {domain}"
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        interrupt(sim)


def main(argv: list[str] | None = None) -> int:
    """Print the lockstep real-time factors."""
    parser = argparse.ArgumentParser(
        prog="bench", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--duration", type=float, default=5.0, help="simulated seconds per figure")
    parser.add_argument("--scenario", default="paper-prism")
    parser.add_argument("--only", choices=("physics", "world", "nodes", "paced"), help="print one figure only")
    parser.add_argument(
        "--hold-time",
        type=float,
        help="start-up hold [s]; default: the whole run, so every tick has the three live contacts of a "
        "held grasp (a dropped object makes ticks cheaper and the figure flattering)",
    )
    args = parser.parse_args(argv)
    hold = args.duration + 1.0 if args.hold_time is None else args.hold_time
    print(f"object held by the start-up hold for {hold:.1f} s of the {args.duration:.1f} s run")
    physics = world = None
    if args.only in (None, "physics", "world"):
        world, note, efforts = bench_world(args.duration, args.scenario, hold)
        physics = bench_physics(args.scenario, hold, efforts)
        print(
            f"physics only (replaying the efforts below, no controller), {args.scenario}: "
            f"real-time factor {physics:.2f}"
        )

    def ratio(rtf: float) -> str:
        return "" if physics is None else f" ({100 * rtf / physics:.0f} % of physics only)"

    if world is not None and args.only != "physics":
        print(
            f"lockstep, world + controller in one process, {args.scenario}: real-time factor {world:.2f}{ratio(world)}"
        )
        print(f"  ({note})")
    if args.only in (None, "nodes"):
        rtf, _, note = bench_nodes(args.duration, args.scenario, hold)
        print(
            f"lockstep, sim node + answering node (two processes), {args.scenario}: real-time factor "
            f"{rtf:.2f}{ratio(rtf)}"
        )
        print(f"  ({note})")
    if args.only in (None, "paced"):
        rtf, periods, note = bench_nodes(args.duration, args.scenario, hold, mode="paced")
        p50, p99 = np.percentile(periods, [50, 99]) * 1e3
        late = int(np.count_nonzero(periods > 0.0045))
        print(
            f"paced, sim node + answering node, {args.scenario}: joint_states period p50 {p50:.2f} ms, "
            f"p99 {p99:.2f} ms, {late} of {len(periods)} periods > 4.5 ms, real-time factor {rtf:.2f}"
        )
        print(f"  ({note})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
