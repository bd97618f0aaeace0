"""The simulator node: the physics world on the driver's topics (see README.md and docs/architecture.md).

Owns no physics itself: it converts between messages and the arrays of :mod:`blindgrasp_sim.physics`,
runs the lockstep or paced loop, and serves reset / wrench / pause / step.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Collection, Mapping
from typing import Any

import numpy as np
import rclpy
from blindgrasp_bringup.graph import SIM_MARKERS
from blindgrasp_bringup.qos import CONTROL_QOS, STATE_QOS
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import MarkerArray

from allegro_description.geometry import MAX_MOTOR_TORQUE
from allegro_description.joints import JOINT_NAMES
from blindgrasp_msgs.msg import (
    ContactState,
    ControllerState,
    FingertipContact,
    ObjectState,
    TactileContact,
    TactileContacts,
)
from blindgrasp_msgs.srv import ApplyWrench, ResetScenario, StepSimulation
from blindgrasp_sim.commands import CommandHold
from blindgrasp_sim.entry import run_node
from blindgrasp_sim.markers import sim_markers
from blindgrasp_sim.parameters import (
    NODE_NAME,
    PARAMS,
    SCENARIO_PARAMETERS,
    WORLD_PARAMETERS,
    non_negative_or_none,
    physics_settings,
    positive_or_none,
    shape_overrides,
    start_arguments,
    start_scenario,
)
from blindgrasp_sim.physics import CONTROL_PERIOD_NS, SCENARIOS, World, get_scenario
from blindgrasp_sim.physics.pregrasp import GraspWatch
from blindgrasp_sim.physics.sensors import SENSOR_PARAMETERS, sensor_models
from blindgrasp_sim.physics.world import STARTS

MODES = ("lockstep", "paced")
# ControllerState.MODE_* by value, for the log.
_MODE_NAMES = {
    int(getattr(ControllerState, name)): name.removeprefix("MODE_")
    for name in dir(ControllerState)
    if name.startswith("MODE_") and name.isupper()
}
SERVE_SLICE = 0.02  # s: while waiting for a command, services are served at least this often
SERVE_EVERY = 5  # ticks between two non-blocking passes over services and timers
FIRST_ANSWER_WAIT = 0.2  # s a lockstep tick waits for an answer while no command has answered a state yet
TICK = CONTROL_PERIOD_NS * 1e-9
# Set at start-up only: they define the world.
STARTUP_ONLY = tuple(name for name, param in PARAMS.items() if not param.runtime)


def to_time(ns: int) -> Time:
    """Nanoseconds -> builtin_interfaces/Time (exact)."""
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def from_time(stamp: Time) -> int:
    """builtin_interfaces/Time -> nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def declare_parameters(node: Node, skip: Collection[str] = ()) -> None:
    """Declare the simulator's parameters on a node (all but `skip`); ValueError naming every bad value."""
    names = [name for name in PARAMS if name not in skip]
    for name in names:
        node.declare_parameter(name, PARAMS[name].default, ParameterDescriptor(description=PARAMS[name].description))
    problems = [check_parameter(name, node.get_parameter(name).value) for name in names]
    problems = [text for text in problems if text]
    if not problems:
        try:  # the sensor parameters together (dropout and its bursts)
            sensor_models({name: node.get_parameter(name).value for name in SENSOR_PARAMETERS if name not in skip})
        except ValueError as exc:
            problems.append(str(exc))
    if problems:
        raise ValueError("; ".join(problems))


def check_parameter(name: str, value: Any) -> str:
    """What is wrong with one parameter value of the simulator ('' if nothing)."""
    if name == "mode" and value not in MODES:
        return f"mode must be one of {MODES}, got {value!r}"
    if name == "scenario" and value not in SCENARIOS:
        return f"unknown scenario {value!r}; known: {', '.join(SCENARIOS)}"
    if name == "start" and value not in STARTS:
        return f"start must be one of {STARTS}, got {value!r}"
    if name == "pregrasp_distance" and not (isinstance(value, float) and math.isfinite(value) and value > 0.0):
        return f"pregrasp_distance must be a finite number > 0 [m], got {value!r}"
    if name == "marker_period" and not (isinstance(value, float) and math.isfinite(value) and value >= 0.0):
        return f"marker_period must be a finite number >= 0 (0: no markers), got {value!r}"
    if name == "paced_answer_window" and not (isinstance(value, float) and math.isfinite(value) and value >= 0.0):
        return f"paced_answer_window must be a finite number >= 0, got {value!r}"
    if name in ("lockstep_timeout", "command_timeout", "diagnostics_period") and not (
        isinstance(value, float) and math.isfinite(value) and value > 0.0
    ):
        return f"{name} must be a finite number > 0, got {value!r}"
    if name == "physics_step" and not (0.0 < value <= 0.001 and abs(TICK / value - round(TICK / value)) < 1e-6):
        return f"physics_step must be <= 0.001 s and divide the 3 ms tick, got {value}"
    if name == "gravity" and (len(value) != 3 or not all(math.isfinite(v) for v in value)):
        return "gravity needs 3 finite values"
    if name in ("viscous_friction", "coulomb_friction", "tip_rolling_friction", "tip_spinning_friction") and not (
        math.isfinite(value) and value >= 0.0
    ):
        return f"{name} must be finite and >= 0"
    if name == "joint_armature" and (
        len(value) not in (1, 16) or not all(math.isfinite(v) and v >= 0.0 for v in value)
    ):
        return f"joint_armature needs 1 or 16 finite values >= 0 [kg·m²], got {list(value)}"
    if name == "torque_limit" and not (math.isfinite(value) and 0.0 < value <= MAX_MOTOR_TORQUE):
        return f"torque_limit must be in (0, {MAX_MOTOR_TORQUE}] N·m (the V4's maximum motor torque), got {value}"
    if name == "tip_friction" and not (math.isfinite(value) and value > 0.0):
        return f"{name} must be finite and > 0"
    if name in ("object_size", "com_offset") and not all(math.isfinite(v) for v in value):
        return f"{name} must be finite"
    if name == "com_offset" and len(value) != 3:
        return "com_offset needs 3 values"
    if name in ("mass", "friction", "hold_time") and not math.isfinite(value):
        return f"{name} must be finite"
    if name in SENSOR_PARAMETERS:
        try:
            sensor_models({name: value})
        except ValueError as exc:
            return str(exc)
    return ""


class WorldTopics:
    """The world's topics besides joint_states and /clock, on a node: ground truth and sensor models.

    object_state and contact_state (the ground truth a trial is judged by), object_pose (a camera or
    mocap pipeline's model) and tactile_contacts (tactile fingertips). The simulator node and the
    emulated CAN hand (can_hand.py) publish the same world through this one class.
    """

    def __init__(self, node: Node, sensor_values: Mapping[str, Any], marker_period: float = 0.0) -> None:
        self._node = node
        self.object_pub = node.create_publisher(ObjectState, "object_state", STATE_QOS)
        self.contact_pub = node.create_publisher(ContactState, "contact_state", STATE_QOS)
        self.pose_pub = node.create_publisher(PoseStamped, "object_pose", STATE_QOS)
        self.tactile_pub = node.create_publisher(TactileContacts, "tactile_contacts", STATE_QOS)
        self.pose_sensor, self.tactile_sensor = sensor_models(sensor_values)
        self.marker_pub: Any = None
        self._marker_period_ns = 0
        self._last_marker_ns: int | None = None
        self.set_marker_period(marker_period)

    def set_marker_period(self, period: float) -> None:
        """sim_markers every `period` seconds of the world's stamps; 0: none (the topic is created on first use)."""
        if not (math.isfinite(period) and period >= 0.0):
            raise ValueError(f"marker_period must be >= 0 s (0: no markers), got {period}")
        if period > 0.0 and self.marker_pub is None:
            self.marker_pub = self._node.create_publisher(MarkerArray, SIM_MARKERS, STATE_QOS)
        self._marker_period_ns = round(period * 1e9)

    def publish_sensors(self, world: World, stamp_ns: int) -> None:
        """object_pose (when a sample is due) and tactile_contacts of the world as it is at stamp_ns."""
        if self.pose_sensor.enabled:
            position, quaternion = world.object_pose()
            for sample in self.pose_sensor.update(stamp_ns, position, quaternion):
                pose = PoseStamped()
                pose.header.stamp = to_time(sample.stamp_ns)  # the measurement time, older than the tick
                pose.header.frame_id = "palm_link"
                pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = map(float, sample.position)
                q = pose.pose.orientation
                q.x, q.y, q.z, q.w = map(float, sample.quaternion)
                self.pose_pub.publish(pose)
        if self.tactile_sensor is not None:
            readings = self.tactile_sensor.measure(world.contacts(), *world.fingertip_frames())
            tactile = TactileContacts()
            tactile.header.stamp = to_time(stamp_ns)
            for r in readings:
                contact = TactileContact(finger=r.finger, valid=r.valid, normal_force=float(r.normal_force))
                contact.point.x, contact.point.y, contact.point.z = map(float, r.point)
                tactile.contacts.append(contact)
            self.tactile_pub.publish(tactile)

    def publish_truth(self, world: World, stamp_ns: int, *, waiting: bool, time_offset_ns: int) -> None:
        """object_state and contact_state at stamp_ns; waiting: the grasp is held still (the object counts as held).

        time_offset_ns: the stack's time at the world's time zero (the world's drop time is on its own clock).
        """
        stamp = to_time(stamp_ns)
        o = world.object_state()
        obj = ObjectState()
        obj.header.stamp = stamp
        obj.header.frame_id = "palm_link"
        obj.pose.position.x, obj.pose.position.y, obj.pose.position.z = map(float, o.position)
        (
            obj.pose.orientation.x,
            obj.pose.orientation.y,
            obj.pose.orientation.z,
            obj.pose.orientation.w,
        ) = map(float, o.orientation)
        obj.twist.linear.x, obj.twist.linear.y, obj.twist.linear.z = map(float, o.linear_velocity)
        obj.twist.angular.x, obj.twist.angular.y, obj.twist.angular.z = map(float, o.angular_velocity)
        obj.held = o.held or waiting
        obj.dropped = o.dropped
        obj.drop_time = o.drop_time + time_offset_ns * 1e-9 if o.dropped else -1.0
        obj.contacts = o.contacts
        self.object_pub.publish(obj)

        contacts = ContactState()
        contacts.header.stamp = stamp
        contacts.header.frame_id = "palm_link"
        for c in world.contacts():
            tip = FingertipContact(finger=c.finger, in_contact=c.in_contact)
            tip.normal_force = c.normal_force
            tip.slip_speed = c.slip_speed
            tip.position.x, tip.position.y, tip.position.z = map(float, c.position)
            contacts.fingertips.append(tip)
        self.contact_pub.publish(contacts)
        self._publish_markers(world, stamp_ns)

    def _publish_markers(self, world: World, stamp_ns: int) -> None:
        """sim_markers every marker_period of the world's stamps (from the thread that steps the world)."""
        if self.marker_pub is None or self._marker_period_ns == 0 or self.marker_pub.get_subscription_count() == 0:
            return  # built for a viewer only
        last = self._last_marker_ns
        if last is not None and 0 <= stamp_ns - last < self._marker_period_ns:
            return
        self._last_marker_ns = stamp_ns
        centre, quaternion = world.object_pose()
        self.marker_pub.publish(sim_markers(world.object_spec, centre, quaternion, world.contacts(), to_time(stamp_ns)))


class SimNode(Node):
    """pybullet Allegro hand + object; publishes at every control tick, takes effort commands."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._declare_parameters()
        self.mode: str = self.get_parameter("mode").value
        settings = physics_settings({name: self.get_parameter(name).value for name in WORLD_PARAMETERS})
        self.world = World(settings)
        # The start-up grasp is formed (seconds) before any topic or service is offered: a client
        # that sees the services can be served at once.
        scenario = start_scenario({name: self.get_parameter(name).value for name in SCENARIO_PARAMETERS})
        plan = self.world.reset(scenario, **self._start())
        for motion in self.world.unreachable_motions(plan):  # said at once, not found out in a trial
            self.get_logger().warning(f"the planned grasp cannot make every motion asked for: {motion}")
        self.commands = CommandHold(self.get_parameter("command_timeout").value)
        self.lockstep_timeout: float = self.get_parameter("lockstep_timeout").value
        self.paced_answer_window: float = self.get_parameter("paced_answer_window").value
        self.paused: bool = self.get_parameter("start_paused").value
        self._time_offset_ns = 0  # simulated time never jumps back: resets continue the clock
        self._reset_ns = 0  # commands stamped before the last reset are stale
        self._answered = False
        # Until the controller takes the grasp (HOLD or TRACK on controller_state) the world stands
        # still at the formed grasp while time runs on: a person may take seconds to type set_mode.
        self.wait_for_grasp: bool = self.get_parameter("wait_for_grasp").value
        self.waiting = self.wait_for_grasp
        self._grasp_armed = True  # a controller seen in HOLD/TRACK must pass through OFF first (after a reset)
        self._controller_mode: int | None = None
        self._grasp_watch = GraspWatch()  # the open start lets go when the controller reports its grasp
        self._state_stamp_ns = -1  # stamp of the newest controller_state
        self.lockstep_timeouts = 0
        self._next_wall = time.monotonic()
        self._diag_ticks = 0
        self._diag_wall = time.monotonic()
        self._rtf = 0.0

        self.joint_pub = self.create_publisher(JointState, "joint_states", STATE_QOS)
        self.clock_pub = self.create_publisher(Clock, "/clock", STATE_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", STATE_QOS)
        self.topics = WorldTopics(
            self,
            {name: self.get_parameter(name).value for name in SENSOR_PARAMETERS},
            float(self.get_parameter("marker_period").value),
        )
        # The effort subscription lives on a node of its own with its own executor, so the loop can
        # wait for the tick's command anywhere, also inside the step service's callback. It ignores
        # the process's arguments (a launch file's name:= would rename it too: two nodes, one name)
        # and subscribes to the names as this node resolves them (remaps and namespace included).
        self._cmd_node = Node(
            f"{self.get_name()}_commands",
            context=self.context,
            use_global_arguments=False,
            start_parameter_services=False,
        )
        self._effort_topic = self.resolve_topic_name("effort_commands")
        self._cmd_node.create_subscription(JointState, self._effort_topic, self._on_command, CONTROL_QOS)
        self._state_topic = self.resolve_topic_name("controller_state")
        self._cmd_node.create_subscription(ControllerState, self._state_topic, self._on_controller_state, STATE_QOS)
        self._cmd_executor = EventsExecutor(context=self.context)
        self._cmd_executor.add_node(self._cmd_node)
        self._executor: SingleThreadedExecutor | None = None
        self._last_serve = time.monotonic()
        self._ever_answered = False  # a command has answered one of our states (a controller is in the loop)
        self.create_service(ResetScenario, "reset_scenario", self._on_reset)
        self.create_service(ApplyWrench, "apply_wrench", self._on_wrench)
        self.create_service(SetBool, "pause", self._on_pause)
        self.create_service(StepSimulation, "step", self._on_step)
        self.create_service(Trigger, "start", self._on_start)
        self.create_service(Trigger, "release_object", self._on_release)
        self.create_timer(self.get_parameter("diagnostics_period").value, self._publish_diagnostics)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.get_logger().info(
            f"scenario {scenario.name}: {scenario.object.shape} {scenario.object.mass:.3f} kg, pinch tilt "
            f"{plan.tilt:+.2f} rad, {self._hold_text()}; mode {self.mode}"
            + (", paused" if self.paused else "")
            + (
                (
                    "; the world stands still until the controller leaves OFF (set_mode POSTURE) or `start`"
                    if self.world.start == "open"
                    else "; the world stands still at the grasp until the controller takes it (set_mode HOLD) or start"
                )
                if self.waiting
                else ""
            )
        )
        self.publish_state()

    # -- parameters ----------------------------------------------------------------------------

    def _shape_overrides(self) -> dict[str, Any]:
        """object_size (unless it is [<= 0]), com_offset, object_shape, object_mesh, reach for the next reset."""
        names = ("object_size", "com_offset", "object_shape", "object_mesh", "reach")
        return shape_overrides({name: self.get_parameter(name).value for name in names})

    def _declare_parameters(self) -> None:
        declare_parameters(self)

    def _start(self) -> dict[str, Any]:
        """World.reset's start arguments from the parameters (start, pregrasp_distance)."""
        return start_arguments({name: self.get_parameter(name).value for name in ("start", "pregrasp_distance")})

    def _hold_text(self) -> str:
        hold = self.world.scenario.hold_time if self.world.scenario else 0.0
        pre = self.world.pregrasp
        if pre is None:
            return f"held {hold:.2f} s"
        backoff = ", ".join(f"{1e3 * b:.0f}" for b in pre.backoff)
        return (
            f"the hand open at the pre-grasp posture (tips {backoff} mm off their contacts; "
            f"{[round(float(v), 4) for v in pre.q]}), the object in its fixture until a grasp is reported "
            f"(HOLD after GRASP) or release_object, then held {hold:.2f} s more"
        )

    def _check(self, param: Parameter) -> str:
        return check_parameter(param.name, param.value)

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            if param.name in STARTUP_ONLY:
                return SetParametersResult(successful=False, reason=f"{param.name} is set at start-up only")
            problem = self._check(param)
            if problem:
                return SetParametersResult(successful=False, reason=problem)
        if any(param.name in SENSOR_PARAMETERS for param in params):
            # New sensor models (their schedules and noise streams restart): refused as a whole if invalid.
            values = {name: self.get_parameter(name).value for name in SENSOR_PARAMETERS}
            values.update({param.name: param.value for param in params if param.name in SENSOR_PARAMETERS})
            try:
                self.topics.pose_sensor, self.topics.tactile_sensor = sensor_models(values)
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        for param in params:
            if param.name == "mode":
                self.mode = param.value
            elif param.name == "lockstep_timeout":
                self.lockstep_timeout = param.value
            elif param.name == "paced_answer_window":
                self.paced_answer_window = param.value
            elif param.name == "command_timeout":
                self.commands.timeout = param.value
            elif param.name == "wait_for_grasp":
                self.wait_for_grasp = param.value
            elif param.name == "marker_period":
                self.topics.set_marker_period(param.value)
                if not param.value:
                    self.waiting = False
        return SetParametersResult(successful=True)

    # -- time and publishing ---------------------------------------------------------------------

    @property
    def stamp_ns(self) -> int:
        """Simulated time of the current tick [ns] (continues across resets)."""
        return self._time_offset_ns + self.world.time_ns

    @property
    def sim_time(self) -> float:
        """Simulated time of the current tick [s]."""
        return self.stamp_ns * 1e-9

    def publish_state(self) -> None:
        """object_pose (when due) and tactile_contacts, then joint_states, /clock, object_state, contact_state."""
        stamp = to_time(self.stamp_ns)
        self.publish_sensors()
        reading = self.world.read()
        q, qd, effort = reading.position, reading.velocity, reading.effort
        js = JointState()
        js.header.stamp = stamp
        js.name = list(JOINT_NAMES)
        js.position = q.tolist()
        js.velocity = qd.tolist()
        js.effort = effort.tolist()
        self._answered = False
        self.joint_pub.publish(js)
        self.clock_pub.publish(Clock(clock=stamp))

        self.topics.publish_truth(self.world, self.stamp_ns, waiting=self.waiting, time_offset_ns=self._time_offset_ns)

    def publish_sensors(self) -> None:
        """The sensor models on the world as it is (frozen while waiting for the grasp).

        Published before the tick's joint_states, so a controller has them when it computes the tick.
        """
        self.topics.publish_sensors(self.world, self.stamp_ns)

    def advance(self) -> None:
        """Apply the command in force for one tick (or, waiting for the grasp, only let time pass), then publish."""
        if self.waiting:
            self._time_offset_ns += CONTROL_PERIOD_NS
            self._diag_ticks += 1
            self.publish_state()
            return
        effort = self.commands.effort(self.sim_time)
        self.world.write(effort)
        self._diag_ticks += 1
        self.publish_state()

    # -- callbacks -------------------------------------------------------------------------------

    def _on_command(self, msg: JointState) -> None:
        stamp = from_time(msg.header.stamp)
        if not self.commands.offer(msg.name, msg.effort, self.sim_time, stamp, self._reset_ns):
            self.get_logger().warn(f"effort command rejected: {self.commands.last_error}", throttle_duration_sec=1.0)
            return
        if stamp == self.stamp_ns:
            self._answered = True

    def _on_controller_state(self, msg: ControllerState) -> None:
        self._state_stamp_ns = from_time(msg.header.stamp)
        self._controller_mode = int(msg.mode)
        if msg.mode == ControllerState.MODE_OFF:
            self._grasp_armed = True
        elif self.waiting and self._grasp_armed:
            self._begin(f"the controller left OFF ({_MODE_NAMES.get(int(msg.mode), f'mode {msg.mode}')})")
        if self._grasp_watch.update(int(msg.mode), msg.event):
            self._let_go(f"the controller reported a grasp ({msg.event or 'HOLD after GRASP'})")

    def _let_go(self, why: str) -> bool:
        """The open start: the fixture lets go hold_time from now (soft ramp); False if not held or already asked."""
        if self.world.start != "open" or not self.world.held or self.world.release_time is not None:
            return False
        at = self.world.release(None)
        if at is None:
            return False
        ends = self.sim_time + at - self.world.time
        self.get_logger().info(f"{why} at t = {self.sim_time:.3f} s: the fixture lets go at t = {ends:.3f} s")
        return True

    def _on_release(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self.world.start != "open":
            response.success = False
            response.message = "release_object is for the open start (start: open); this one lets go by itself"
        elif not self.world.held:
            response.success = False
            response.message = f"the object is not in its fixture (t = {self.sim_time:.3f} s)"
        elif self.world.release_time is not None:
            response.success = False
            ends = self.sim_time + self.world.release_time - self.world.time
            response.message = f"the fixture is letting go already (free at t = {ends:.3f} s)"
        else:
            self._let_go("release_object")
            ends = self.sim_time + (self.world.release_time or self.world.time) - self.world.time
            response.success = True
            response.message = f"the fixture lets go at t = {ends:.3f} s" + (
                " (the physics starts when the controller leaves OFF, or with `start`)" if self.waiting else ""
            )
        return response

    def _begin(self, why: str) -> None:
        """End the wait: the physics runs from this tick on, the start-up hold lasts hold_time (or until a grasp)."""
        self.waiting = False
        if self.world.release_time is None:
            self.get_logger().info(
                f"{why} at t = {self.sim_time:.3f} s: the object stays in its fixture until a grasp is reported"
            )
            return
        remaining = max(0.0, self.world.release_time - self.world.time)
        self.get_logger().info(f"{why} at t = {self.sim_time:.3f} s: the object is let go in {remaining:.2f} s")

    def _on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if not self.waiting:
            response.success = False
            response.message = f"not waiting: the physics has been running (t = {self.sim_time:.3f} s)"
            return response
        self._begin("start service")
        response.success = True
        response.message = f"physics running from t = {self.sim_time:.3f} s"
        return response

    def _on_reset(self, request: ResetScenario.Request, response: ResetScenario.Response) -> ResetScenario.Response:
        name = request.scenario or (self.world.scenario.name if self.world.scenario else "sphere")
        try:
            base = get_scenario(name)
            values = (request.mass, request.friction, request.hold_time)
            if not all(math.isfinite(v) for v in values):
                raise ValueError("mass, friction and hold_time must be finite")
            # A request field > 0 wins, else the node parameter (if set), else the scenario's value.
            scenario = base.with_overrides(
                mass=positive_or_none(request.mass) or positive_or_none(self.get_parameter("mass").value),
                friction=positive_or_none(request.friction) or positive_or_none(self.get_parameter("friction").value),
                hold_time=positive_or_none(request.hold_time)
                or non_negative_or_none(self.get_parameter("hold_time").value),
                **self._shape_overrides(),
            )
            next_ns = self.stamp_ns + CONTROL_PERIOD_NS
            plan = self.world.reset(scenario, **self._start())
        except (ValueError, RuntimeError) as exc:
            response.success = False
            response.message = str(exc)
            return response
        self._time_offset_ns = next_ns
        self._reset_ns = next_ns
        self.commands.clear()
        self.topics.pose_sensor.clear()  # samples in flight showed the old object
        self.waiting = self.wait_for_grasp
        # A controller still in HOLD or TRACK holds the old grasp's x(0): it must pass through OFF.
        self._grasp_armed = self._controller_mode in (None, ControllerState.MODE_OFF)
        self._grasp_watch.clear()
        self.publish_state()
        response.success = True
        response.message = (
            f"{scenario.name}: {scenario.object.shape} {list(scenario.object.size)} m, {scenario.object.mass:.3f} kg, "
            f"CoM offset {list(scenario.object.com_offset)} m, friction "
            f"{scenario.object.friction:.2f}, pinch tilt {plan.tilt:+.2f} rad, "
            + (
                self._hold_text()
                if self.world.start == "open"
                else f"the world stands still until the controller takes the grasp "
                f"({'set_mode OFF, then HOLD' if not self._grasp_armed else 'set_mode HOLD'}) or `start`, then the "
                f"object is held {scenario.hold_time:.3f} s more"
                if self.waiting
                else f"held until t = {self.sim_time + scenario.hold_time:.3f} s"
            )
        )
        self.get_logger().info(f"reset: {response.message}")
        return response

    def _on_wrench(self, request: ApplyWrench.Request, response: ApplyWrench.Response) -> ApplyWrench.Response:
        f, t = request.wrench.force, request.wrench.torque
        try:
            self.world.apply_wrench(np.array([f.x, f.y, f.z]), np.array([t.x, t.y, t.z]), request.duration)
        except (ValueError, RuntimeError) as exc:
            response.success = False
            response.message = str(exc)
            return response
        response.success = True
        response.message = f"wrench applied from t = {self.sim_time:.3f} s for {request.duration:.3f} s"
        return response

    def _on_pause(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        self.paused = bool(request.data)
        response.success = True
        response.message = f"{'paused' if self.paused else 'running'} at t = {self.sim_time:.3f} s"
        return response

    def _on_step(self, request: StepSimulation.Request, response: StepSimulation.Response) -> StepSimulation.Response:
        if not self.paused:
            response.success = False
            response.message = "step needs a paused simulator (call pause with data: true first)"
            response.sim_time = self.sim_time
            return response
        for _ in range(request.ticks):
            self.tick(serve=False)
        response.success = True
        response.message = f"stepped {request.ticks} ticks"
        response.sim_time = self.sim_time
        return response

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        elapsed = now - self._diag_wall
        self._rtf = self._diag_ticks * TICK / elapsed if elapsed > 0 else 0.0
        self._diag_ticks, self._diag_wall = 0, now
        o = self.world.object_state()
        status = DiagnosticStatus(name="blindgrasp_sim", hardware_id="pybullet")
        age = self.commands.age(self.sim_time)
        stale = age > self.commands.timeout
        status.level = DiagnosticStatus.WARN if (stale and not self.paused) or o.dropped else DiagnosticStatus.OK
        status.message = "object dropped" if o.dropped else ("no fresh command" if stale else "running")
        values = {
            "mode": self.mode,
            "paused": str(self.paused),
            "scenario": self.world.scenario.name if self.world.scenario else "",
            "sim_time": f"{self.sim_time:.3f}",
            "real_time_factor": f"{self._rtf:.2f}",
            "command_age": f"{age:.4f}",
            "commands_accepted": str(self.commands.accepted),
            "commands_rejected": str(self.commands.rejected),
            "lockstep_timeouts": str(self.lockstep_timeouts),
            "waiting_for_grasp": str(self.waiting),
            "object_held": str(o.held or self.waiting),
            "object_dropped": str(o.dropped),
            "contacts": str(o.contacts),
            "object_pose_published": str(self.topics.pose_sensor.delivered),
            "object_pose_dropped": str(self.topics.pose_sensor.dropped),
        }
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)

    # -- loop ------------------------------------------------------------------------------------

    def _wait(self, deadline: float, for_answer: bool, serve: bool) -> bool:
        """Spin until the tick's command came (for_answer) or the wall deadline; True if answered."""
        started = time.monotonic()
        while rclpy.ok(context=self.context):
            if for_answer and self._answered and self._state_seen():
                self._ever_answered = True  # a controller's answer (a watchdog's zero effort has no controller_state)
                return True
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return False
            # Slices when services must be served too; the command itself wakes the wait at once.
            self._cmd_executor.spin_once(timeout_sec=min(remaining, SERVE_SLICE) if serve else remaining)
            # Only in a long wait (run() serves every few ticks): a pass over the services costs as much as the physics.
            now = time.monotonic()
            if serve and now - started >= SERVE_SLICE and now - self._last_serve >= SERVE_SLICE:
                self.serve()
        return False

    def _state_seen(self) -> bool:
        """Waiting for the grasp in lockstep: this tick's controller_state is in too (if a controller publishes one).

        The tick on which the physics starts then depends on the stamps only, not on the machine load.
        """
        if not self.waiting or self.mode != "lockstep" or self._state_stamp_ns >= self.stamp_ns:
            return True
        return self._cmd_node.count_publishers(self._state_topic) == 0

    def tick(self, serve: bool = True) -> None:
        """Wait as the mode says (lockstep: for the answer; paced: for the wall period), then advance.

        serve: also serve services and timers while waiting (not from inside a service callback).
        """
        if self.mode == "lockstep":
            # Before the first answer no controller is in the loop yet, and the state it would answer may
            # have gone out before it subscribed: while the world stands still at the grasp (nothing moves
            # on a tick), a short wait, not the whole timeout, and not counted as one.
            joined = self._ever_answered or not self.waiting
            wait = self.lockstep_timeout if joined else min(self.lockstep_timeout, FIRST_ANSWER_WAIT)
            if not self._wait(time.monotonic() + wait, True, serve) and joined:
                self.lockstep_timeouts += 1
        else:
            self._next_wall += TICK
            now = time.monotonic()
            if self._next_wall < now - 0.1:
                self._next_wall = now  # far behind (a long stall): do not try to catch up
            if self._next_wall >= now:
                self._wait(self._next_wall, False, serve)
            # Then give the controller up to paced_answer_window past the tick's wall time to
            # answer the last state (step as soon as it has): on a loaded machine the simulator
            # then runs slower than wall time instead of on stale commands, and a burst of
            # catch-up ticks after a stall does not run open loop.
            if not self._answered and self._cmd_node.count_publishers(self._effort_topic) > 0:
                self._wait(max(now, self._next_wall) + self.paced_answer_window, True, serve)
        self.advance()

    def serve(self) -> None:
        """One non-blocking pass over the services and timers."""
        if self._executor is not None:
            self._last_serve = time.monotonic()
            self._executor.spin_once(timeout_sec=0.0)

    def run(self, executor: SingleThreadedExecutor) -> None:
        """The simulation loop: one tick per iteration, services and timers served in between."""
        self._executor = executor
        gc.freeze()  # start-up garbage is never collected again: no GC pauses in the loop
        while rclpy.ok(context=self.context):
            if self.paused:
                self._cmd_executor.spin_once(timeout_sec=0.0)
                executor.spin_once(timeout_sec=0.02)
                self._next_wall = time.monotonic()
                continue
            self.tick()
            if self.world.tick % SERVE_EVERY == 0:
                self.serve()  # services, timers: every few ticks is enough

    def destroy_node(self) -> None:
        """Close the physics client and the command node with the node."""
        self.world.close()
        self._cmd_executor.shutdown()
        self._cmd_node.destroy_node()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """``ros2 run blindgrasp_sim sim``."""
    run_node(SimNode, SimNode.run, args)


if __name__ == "__main__":
    main()
