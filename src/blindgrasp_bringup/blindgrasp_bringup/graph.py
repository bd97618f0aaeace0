"""The stack's node graph as data: node names, executables, parameter files and every launch file.

One table, read by the nodes (their names), the launch files (``launching.py`` turns a
:class:`Launch` into launch actions) and the tests (which start the same nodes as processes with
exactly these parameters). Pure Python: no rclpy, no launch, so it is importable and tested on a
machine without ROS.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class NodeSpec:
    """One node of the stack: where it is installed and the name its parameter file is keyed by."""

    package: str
    executable: str
    name: str
    config: str  # file name in share/<package>/config/; its top-level key is `name`
    lifecycle: bool = False


CONTROLLER = NodeSpec("blindgrasp_controller", "controller", "controller", "controller.yaml")
SIM = NodeSpec("blindgrasp_sim", "sim", "blindgrasp_sim", "sim.yaml")
DRIVER = NodeSpec("allegro_can_driver", "driver", "allegro_can_driver", "driver.yaml", lifecycle=True)
# The hardware rehearsal's hand: the CAN firmware emulator driving the simulator's world.
CAN_HAND = NodeSpec("blindgrasp_sim", "can_hand", "blindgrasp_can_hand", "can_hand.yaml")
NODES: dict[str, NodeSpec] = {spec.name: spec for spec in (CONTROLLER, SIM, DRIVER, CAN_HAND)}


@dataclass(frozen=True)
class Process:
    """A program of a launch file that is no ROS node (the loopback CAN hub): package, executable, arguments."""

    package: str
    executable: str
    arguments: tuple[Any, ...] = ()  # strings or Args


@dataclass(frozen=True)
class Arg:
    """A launch argument; `kind` is the type of the parameter it sets (launch arguments are strings)."""

    name: str
    default: str
    description: str
    kind: type = str

    def value(self, text: str) -> Any:
        """The parameter value a launch argument's text gives (as launch_ros' ParameterValue does)."""
        if self.kind is bool:
            lowered = text.strip().lower()
            if lowered not in ("true", "false", "1", "0"):
                raise ValueError(f"launch argument {self.name} must be true or false, got {text!r}")
            return lowered in ("true", "1")
        return self.kind(text)


@dataclass(frozen=True)
class ShareFile:
    """An installed file, share/<package>/<path>: a viewer gets its path, or its text where ``text``."""

    package: str
    path: str
    text: bool = False


@dataclass(frozen=True)
class Viewer:
    """A node of a package a lab PC has from apt (robot_state_publisher, rviz2): none of our tables.

    Its topics are relative names, so a namespaced hand is shown by viewers in that namespace.
    """

    package: str
    executable: str
    name: str
    parameters: Mapping[str, Any] = field(default_factory=dict)  # values or ShareFiles
    arguments: tuple[Any, ...] = ()  # strings or ShareFiles
    when: tuple[str, bool] | None = None  # started only when this boolean argument has this value


@dataclass(frozen=True)
class LaunchedNode:
    """A node in a launch file: parameter overrides (values or Args) on top of its config file."""

    spec: NodeSpec
    overrides: Mapping[str, Any] = field(default_factory=dict)
    when: tuple[str, bool] | None = None  # started only when this boolean argument has this value
    delay: Any = None  # an Arg (float seconds): started that long after the launch (None: at once)


@dataclass(frozen=True)
class Launch:
    """One launch file: its package, arguments and nodes."""

    package: str
    file: str
    args: tuple[Arg, ...]
    nodes: tuple[LaunchedNode, ...]
    processes: tuple[Process, ...] = ()  # started before the nodes
    viewers: tuple[Viewer, ...] = ()  # started after the nodes

    def arg(self, name: str) -> Arg:
        for arg in self.args:
            if arg.name == name:
                return arg
        raise KeyError(f"{self.file} has no argument {name!r}")


@dataclass(frozen=True)
class ResolvedNode:
    """A node as a launch file starts it for given argument values."""

    spec: NodeSpec
    namespace: str
    parameters: dict[str, Any]  # on top of the node's config file


NAMESPACE = Arg("namespace", "", "namespace of the hand's topics and services (empty: none)")
_USE_SIM = Arg("use_sim", "true", "the simulator (true) or the Allegro V4 over CAN (false)", bool)
_SCENARIO = Arg("scenario", "sphere", "simulator scenario: paper-prism, sphere, cube, cylinder")
_CHANNEL = Arg("channel", "can0", "SocketCAN channel of the hand")
_LAW = Arg("controller", "proposed", "control law: proposed | conventional")
_GAINS = Arg("gain_profile", "paper_hardware", "gain profile of the controller")
_SIM_MODE = Arg("sim_mode", "paced", "simulator clocking: paced (wall time) | lockstep")
_SIM_START = Arg(
    "sim_start",
    "grasp",
    "simulated hand at start: grasp (formed on the object) | open (pre-grasp, object in its fixture)",
)
_MODE = Arg("mode", "lockstep", "simulator clocking: lockstep | paced")
_DITHER = Arg("dither_enabled", "true", "static-friction dither (the paper's hardware runs)", bool)
_USE_SIM_TIME = Arg("use_sim_time", "false", "true with the simulator", bool)
_EMULATE = Arg("emulate", "false", "virtual bus + in-process hand emulator (no hardware)", bool)
_AUTOSTART = Arg("autostart", "false", "configure and activate at start (else: ros2 lifecycle set)", bool)
_HUB = Arg("hub", "/tmp/blindgrasp-can.sock", "socket path of the loopback CAN hub (the bus of hand and driver)")
_CAN_LOG = Arg("can_log", "/tmp/blindgrasp-can.log", "every frame on the bus, candump -L format")
_DRIVER_DELAY = Arg(
    "driver_delay", "20.0", "s before the driver starts (the emulated hand plans its grasp first)", float
)

_RVIZ = Arg("rviz", "false", "robot_state_publisher and RViz showing the hand, frames and forces", bool)

# What RViz shows: the URDF the simulator loads (installed by blindgrasp_sim), the markers of the
# controller and of the simulator (topics in the config, tested against the nodes' own names).
CONTROLLER_MARKERS = "controller_markers"  # visualization_msgs/MarkerArray of the controller node
SIM_MARKERS = "sim_markers"  # visualization_msgs/MarkerArray of the simulator (ground truth)
PALM_FRAME = "palm_link"  # the URDF's base link: the frame of every pose and marker of the stack
HAND_URDF = ShareFile("blindgrasp_sim", "urdf/allegro_hand_right.urdf", text=True)
RVIZ_CONFIG = ShareFile("blindgrasp_bringup", "rviz/blindgrasp.rviz")


def display_viewers(use_sim_time: Any, when: tuple[str, bool] | None = None) -> tuple[Viewer, ...]:
    """robot_state_publisher (TF of the hand from joint_states) and RViz with the stack's config."""
    return (
        Viewer(
            "robot_state_publisher",
            "robot_state_publisher",
            "robot_state_publisher",
            {"robot_description": HAND_URDF, "use_sim_time": use_sim_time},
            when=when,
        ),
        Viewer("rviz2", "rviz2", "rviz2", {"use_sim_time": use_sim_time}, arguments=("-d", RVIZ_CONFIG), when=when),
    )


# The paper-demos settings, the best-known configuration: defined here only (this module stays
# light), imported by blindgrasp_trials.campaigns.suites (the demos, `trial` and `sweep` defaults), so the
# bring-up a person types service calls into runs what the recorded demos run.
DEMO_SIM: dict[str, Any] = {"friction": 2.0, "coulomb_friction": 0.02, "joint_armature": [0.01]}
DEMO_CONTROLLER: dict[str, Any] = {
    "dither_enabled": True,
    "null_space_stiffness": 0.05,
    "null_space_damping": 0.002,
    "nominal_object_mass": 0.1,
    "attitude_frame": "grasp",
}
# Ours, on top of the demos' settings for every other entry point (trial, sweep, the bring-ups; the
# paper-demos suite keeps the paper's hardware gains): the rotational K_p doubled and K_i halved.
# With the paper's gains the joints' static friction holds the frame while the ramp runs, the
# integral winds up, and the frame breaks away past the band and sticks there (sphere and cube turns
# 0.09-0.12 rad beyond a 0.3 rad goal); measured in process over 8 commands on the sphere and the
# cube: 7 of 16 in tolerance at 6 s with the paper's gains, 16 of 16 with these. And the gate closes
# at 0.7 of the band: with the paper's 1.0 the integrator stops as the error crosses the band's edge
# and the frame rests there (a grasp taken on the cube: pitch -0.05999 of 0.06), in and out of it.
# The rotational integral wound up through that friction is dropped where the error first crosses
# zero (crossing_reset): without it the sphere's yaw +0.3 overshot to +0.07 and the wound-up
# integral held it there for 10 s (15 s trial: 0.060 at the end, out of a 0.06 band; with it
# -0.011, in from 5.6 s); the 16 commands above end nearer the goal (yaw +0.3: 0.048 -> -0.004).
# The squeeze grows where a tip's commanded force would leave a friction cone of mu 1 about the
# squeeze direction (squeeze_friction): with the paper's fixed k_f the paper's prism (grasped 5 cm
# off its centre of mass) slid out of the index finger during the default 0.6 rad turn at 0.1 kg
# and under every turn or lift at 0.3 kg (4 of 4 dropped); with it none of 8 dropped. The price:
# roll and pitch turns settle later (rolling resistance grows with the normal force), in 6-10 s.
BEST_KNOWN_ADDITIONS: dict[str, Any] = {
    "kp_scale": [1.0, 1.0, 1.0, 2.0, 2.0, 2.0],
    "ki_scale": [1.0, 1.0, 1.0, 0.5, 0.5, 0.5],
    "gating_fraction": 0.7,
    "crossing_reset": [0.0, 0.0, 0.0, 1.0, 1.0, 1.0],
    "squeeze_friction": 1.0,
}
BEST_KNOWN_CONTROLLER: dict[str, Any] = {**DEMO_CONTROLLER, **BEST_KNOWN_ADDITIONS}

LAUNCHES: dict[str, Launch] = {
    launch.file: launch
    for launch in (
        Launch(
            "blindgrasp_bringup",
            "bringup_launch.py",
            (_USE_SIM, _SCENARIO, _SIM_MODE, _SIM_START, _CHANNEL, _LAW, _GAINS, _RVIZ, NAMESPACE),
            (
                LaunchedNode(
                    SIM, {"scenario": _SCENARIO, "mode": _SIM_MODE, "start": _SIM_START, **DEMO_SIM}, ("use_sim", True)
                ),
                LaunchedNode(DRIVER, {"channel": _CHANNEL, "autostart": True}, ("use_sim", False)),
                LaunchedNode(
                    CONTROLLER,
                    {"controller": _LAW, "gain_profile": _GAINS, "use_sim_time": _USE_SIM, **BEST_KNOWN_CONTROLLER},
                ),
            ),
            viewers=display_viewers(_USE_SIM, ("rviz", True)),
        ),
        Launch(
            "blindgrasp_bringup",
            "display_launch.py",
            (_USE_SIM_TIME, NAMESPACE),
            (),
            viewers=display_viewers(_USE_SIM_TIME),
        ),
        Launch(
            "blindgrasp_bringup",
            "can_rehearsal_launch.py",
            (_SCENARIO, _LAW, _GAINS, _HUB, _CAN_LOG, _AUTOSTART, _DRIVER_DELAY, NAMESPACE),
            (
                LaunchedNode(CAN_HAND, {"scenario": _SCENARIO, "channel": _HUB, **DEMO_SIM}),
                LaunchedNode(
                    DRIVER,
                    {"interface": "blindgrasp_loopback", "channel": _HUB, "autostart": _AUTOSTART},
                    delay=_DRIVER_DELAY,
                ),
                LaunchedNode(
                    CONTROLLER,
                    {"controller": _LAW, "gain_profile": _GAINS, "use_sim_time": False, **BEST_KNOWN_CONTROLLER},
                ),
            ),
            (Process("allegro_can_driver", "loopback_hub", ("--hub", _HUB, "--log", _CAN_LOG)),),
        ),
        Launch(
            "blindgrasp_sim",
            "sim_launch.py",
            (_MODE, _SCENARIO, NAMESPACE),
            (LaunchedNode(SIM, {"mode": _MODE, "scenario": _SCENARIO}),),
        ),
        Launch(
            "blindgrasp_controller",
            "controller_launch.py",
            (_LAW, _GAINS, _DITHER, _USE_SIM_TIME, NAMESPACE),
            (
                LaunchedNode(
                    CONTROLLER,
                    {
                        "controller": _LAW,
                        "gain_profile": _GAINS,
                        "dither_enabled": _DITHER,
                        "use_sim_time": _USE_SIM_TIME,
                    },
                ),
            ),
        ),
        Launch(
            "allegro_can_driver",
            "driver_launch.py",
            (_EMULATE, _CHANNEL, _AUTOSTART, NAMESPACE),
            (
                LaunchedNode(DRIVER, {"channel": _CHANNEL, "autostart": _AUTOSTART}, ("emulate", False)),
                LaunchedNode(
                    DRIVER, {"interface": "virtual", "emulate_hand": True, "autostart": _AUTOSTART}, ("emulate", True)
                ),
            ),
        ),
    )
}


def _argument_text(launch: Launch, given: Mapping[str, str] | None) -> dict[str, str]:
    """Every argument's text: the given one, else its default; KeyError for an argument the file has not."""
    given = dict(given or {})
    unknown = set(given) - {arg.name for arg in launch.args}
    if unknown:
        raise KeyError(f"{launch.file} has no argument(s) {sorted(unknown)}")
    return {arg.name: given.get(arg.name, arg.default) for arg in launch.args}


def _started(launch: Launch, when: tuple[str, bool] | None, text: Mapping[str, str]) -> bool:
    return when is None or launch.arg(when[0]).value(text[when[0]]) == when[1]


def _values(launch: Launch, parameters: Mapping[str, Any], text: Mapping[str, str]) -> dict[str, Any]:
    """Parameters with each Arg replaced by the value its argument's text gives."""
    return {
        key: launch.arg(value.name).value(text[value.name]) if isinstance(value, Arg) else value
        for key, value in parameters.items()
    }


def resolve(launch: Launch, given: Mapping[str, str] | None = None) -> list[ResolvedNode]:
    """The nodes a launch file starts for these argument values (defaults for the rest)."""
    text = _argument_text(launch, given)
    namespace = text.get(NAMESPACE.name, "")
    return [
        ResolvedNode(item.spec, namespace, _values(launch, item.overrides, text))
        for item in launch.nodes
        if _started(launch, item.when, text)
    ]


def resolve_viewers(launch: Launch, given: Mapping[str, str] | None = None) -> list[Viewer]:
    """The viewers a launch file starts for these argument values, their Arg parameters resolved."""
    text = _argument_text(launch, given)
    return [
        dataclasses.replace(viewer, parameters=_values(launch, viewer.parameters, text))
        for viewer in launch.viewers
        if _started(launch, viewer.when, text)
    ]


def process_arguments(launch: Launch, process: Process, given: Mapping[str, str] | None = None) -> list[str]:
    """The command-line arguments a launch file gives one of its processes for these argument values."""
    text = {arg.name: (given or {}).get(arg.name, arg.default) for arg in launch.args}
    return [text[a.name] if isinstance(a, Arg) else str(a) for a in process.arguments]


def condition_cases(launch: Launch) -> list[dict[str, str]]:
    """Every combination of the boolean arguments the launch file's conditions read."""
    names = sorted({item.when[0] for item in (*launch.nodes, *launch.viewers) if item.when is not None})
    return [dict(zip(names, values, strict=True)) for values in itertools.product(("true", "false"), repeat=len(names))]


def ros_arguments(node: ResolvedNode, config_path: str, overrides_path: str) -> list[str]:
    """The ``--ros-args`` a launch file's Node action gives this node (its parameters in overrides_path)."""
    args = ["--ros-args", "-r", f"__node:={node.spec.name}"]
    if node.namespace:
        args += ["-r", f"__ns:=/{node.namespace.strip('/')}"]
    return [*args, "--params-file", config_path, "--params-file", overrides_path]


def overrides_file(node: ResolvedNode) -> dict[str, Any]:
    """The content of the parameter file launch_ros writes for a Node's dict parameters."""
    return {"/**": {"ros__parameters": dict(node.parameters)}}
