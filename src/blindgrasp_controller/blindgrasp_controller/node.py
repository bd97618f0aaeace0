"""The 333 Hz controller node: joint states in, named effort commands and controller state out.

Clocked by the incoming joint states (the hand or the simulator is the clock): one command per
valid ``joint_states`` message, stamped with that message's stamp; the stamps are the controller's
time base. A watchdog timer publishes zero effort when no valid joint state arrived for
``joint_state_timeout``. The law itself lives in :mod:`blindgrasp_controller.law` (no rclpy).
"""

from __future__ import annotations

import contextlib
import gc
import signal
import time
from collections import deque
from typing import Any

import numpy as np
import rclpy
from blindgrasp_bringup.graph import CONTROLLER_MARKERS
from blindgrasp_bringup.qos import CONTROL_QOS, SENSOR_QOS, STATE_QOS
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.time import Time
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from allegro_description.joints import JOINT_NAMES, NUM_JOINTS, NamedValuesError, in_driver_order
from allegro_description.timing import CONTROL_PERIOD
from blindgrasp_controller import compiled
from blindgrasp_controller.law.controller import Mode, StepInfo, VirtualFrameController, make_controller
from blindgrasp_controller.law.task_frame import contact_arrays
from blindgrasp_controller.markers import controller_markers
from blindgrasp_controller.params import (
    MODEL_PARAMS,
    NODE_NAME,
    PARAMS,
    STARTUP_MODES,
    config_from,
    model_from,
    normalized_startup_mode,
)
from blindgrasp_msgs.msg import ControllerState, TactileContacts
from blindgrasp_msgs.srv import SetControllerMode, SetReference

# Every sample counts for the pose estimate (they arrive late and out of step with the joint states).
_ZERO_EFFORT = [0.0] * NUM_JOINTS


class InputError(ValueError):
    """A joint state that cannot be used."""


def joint_state_arrays(msg: JointState) -> tuple[np.ndarray, np.ndarray]:
    """(q, qdot) in driver order from a JointState; InputError on any defect."""
    try:
        return in_driver_order(msg.name, msg.position, "position"), in_driver_order(msg.name, msg.velocity, "velocity")
    except NamedValuesError as exc:
        raise InputError(f"joint state: {exc}") from None


def state_message(
    controller: VirtualFrameController, cycle: int, msg: JointState, info: StepInfo, *, period: float, compute: float
) -> ControllerState:
    """The ControllerState of one step: what the law reported for the joint state `msg`."""
    state = ControllerState()
    state.header.stamp = msg.header.stamp
    state.header.frame_id = msg.header.frame_id
    state.controller = controller.name
    state.task_frame = info.task_frame
    state.task_frame_requested = controller.config.task_frame
    state.mode = int(info.mode)
    state.cycle = cycle
    state.posture = info.posture
    state.torque_rate_limited = info.rate_limited
    state.event = info.event
    state.x = info.x
    if controller.config.attitude_frame != "palm":  # the message's default quaternion is the identity
        base = state.attitude_base
        base.x, base.y, base.z, base.w = controller.attitude_quaternion.tolist()
    state.x_dot = info.x_dot
    state.x_initial = info.x_initial
    state.reference = info.reference
    state.reference_goal = info.reference_goal
    state.error = info.error
    state.error_rate = info.error_rate
    state.manipulation_wrench = info.manipulation_wrench
    state.integrator = info.integrator
    state.tolerance = info.tolerance
    state.in_tolerance = [bool(v) for v in info.in_tolerance]
    state.all_in_tolerance = info.all_in_tolerance
    state.integrator_frozen = info.integrator_frozen
    state.dither_active = info.dither_active
    state.saturated = info.saturated
    state.saturated_joints = info.saturated_joints
    state.internal_force_gain = float(controller.config.internal_force_gain)
    state.loop_period = period
    state.compute_time = compute
    return state


class _Stats:
    """Recent loop periods and compute times (wall clock) for /diagnostics."""

    def __init__(self, size: int = 2000) -> None:
        self.periods: deque[float] = deque(maxlen=size)
        self.compute: deque[float] = deque(maxlen=size)
        self.saturated: deque[bool] = deque(maxlen=size)

    @staticmethod
    def percentiles(values: deque[float]) -> tuple[float, float, float]:
        if not values:
            return (float("nan"),) * 3
        arr = np.fromiter(values, dtype=float)
        p50, p99 = np.percentile(arr, [50, 99])
        return float(p50), float(p99), float(arr.max())


class ControllerNode(Node):
    """Thin ROS wrapper around a :class:`VirtualFrameController`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        for name, param in PARAMS.items():
            # startup_mode takes YAML's bool reading of a bare OFF as well as the string.
            descriptor = ParameterDescriptor(
                description=param.description, read_only=False, dynamic_typing=name == "startup_mode"
            )
            self.declare_parameter(name, param.default, descriptor)
        self._values = {name: self.get_parameter(name).value for name in PARAMS}
        config = config_from(self._values)  # invalid start-up parameters end the node with the reason
        self._controller: VirtualFrameController = make_controller(
            self._values["controller"], config, model_from(self._values)
        )
        started = time.perf_counter()
        if compiled.warm() and time.perf_counter() - started > 1.0:  # loaded now, not in the first cycle
            self.get_logger().info(
                f"compiled the kinematics in {time.perf_counter() - started:.1f} s (numba; cached for the next start)"
            )
        self._startup_mode = STARTUP_MODES[normalized_startup_mode(self._values["startup_mode"])]
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._effort_pub = self.create_publisher(JointState, "effort_commands", STATE_QOS)
        self._state_pub = self.create_publisher(ControllerState, "controller_state", STATE_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", STATE_QOS)
        self.create_subscription(JointState, "joint_states", self._on_joint_state, CONTROL_QOS)
        # Sensing inputs of the task frame (task_frame parameter): a camera/mocap pose, tactile contacts.
        self.create_subscription(PoseStamped, "object_pose", self._on_object_pose, SENSOR_QOS)
        self.create_subscription(TactileContacts, "tactile_contacts", self._on_contacts, SENSOR_QOS)
        self.create_service(SetControllerMode, "set_mode", self._on_set_mode)
        self.create_service(SetReference, "set_reference", self._on_set_reference)
        # Both on the steady clock: a node clock on simulated time stops with the simulator, and so
        # would the guard that must notice it.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._watchdog = self.create_timer(self._values["watchdog_period"], self._on_watchdog, clock=steady)
        self._diag_timer = self.create_timer(self._values["diagnostics_period"], self._on_diagnostics, clock=steady)
        if self._values["marker_period"] > 0.0:
            self._marker_pub = self.create_publisher(MarkerArray, CONTROLLER_MARKERS, STATE_QOS)
            self.create_timer(self._values["marker_period"], self._on_markers, clock=steady)
        self._last_stamp: Any = None  # stamp of the last step's joint state
        self._object_pose: tuple[np.ndarray, np.ndarray] | None = None  # last accepted object_pose sample

        self._cycle = 0
        self._rejected = 0
        self._stale_zero_commands = 0
        self._last_rx: Time | None = None  # node-clock receive time of the last valid joint state
        self._last_rx_wall: float | None = None
        self._stale = True
        self._clock_stopped = False  # use_sim_time and no joint state for clock_wall_timeout wall seconds
        self._stats = _Stats()
        self._last_info: StepInfo | None = None
        self._active_source = self._controller.config.task_frame
        self.get_logger().info(
            f"controller={self._controller.name} gain_profile={self._values['gain_profile']} "
            f"fingers={list(config.fingers)} kp={config.gains.kp.tolist()} ki={config.gains.ki.tolist()} "
            f"kd={config.gains.kd.tolist()} startup_mode={self._values['startup_mode']}"
        )

    # ----------------------------------------------------------------------------- control loop
    def _on_joint_state(self, msg: JointState) -> None:
        start = time.perf_counter()
        try:
            q, qdot = joint_state_arrays(msg)
        except InputError as exc:
            self._reject(str(exc))
            return
        stamp = msg.header.stamp
        t = stamp.sec + 1e-9 * stamp.nanosec
        try:
            tau, info = self._controller.step(t, q, qdot)
        except ValueError as exc:  # e.g. degenerate fingertip geometry
            self._reject(f"controller refused the joint state: {exc}")
            return
        if self._cycle == 0 and self._startup_mode != Mode.OFF:
            ok, message = self._controller.set_mode(self._startup_mode)
            self.get_logger().info(f"startup mode: {message}")
            if not ok:
                self.get_logger().error(f"startup mode refused: {message}")
        if info.fault:
            self.get_logger().error(info.fault, throttle_duration_sec=1.0)
        if info.event:  # GRASP's outcome: HOLD on contact, or opening again
            self._log_result(info.mode == Mode.GRASP and self._controller.mode == Mode.HOLD, info.event)
        if info.ill_conditioned:
            self.get_logger().error(
                "grasp map ill-conditioned (tips nearly collinear): manipulation off", throttle_duration_sec=1.0
            )
        if info.task_frame != self._active_source:
            self._log_source_change(info.task_frame)
        command = JointState()
        command.header.stamp = stamp
        command.header.frame_id = msg.header.frame_id
        command.name = list(JOINT_NAMES)
        command.effort = tau.tolist()
        compute = time.perf_counter() - start
        self._effort_pub.publish(command)

        now_wall = time.perf_counter()
        period = 0.0 if self._last_rx_wall is None else now_wall - self._last_rx_wall
        self._last_rx_wall = now_wall
        self._last_rx = self.get_clock().now()
        if self._stale and self._cycle > 0:
            self.get_logger().info("joint states resumed")
        self._stale = False
        self._clock_stopped = False
        self._cycle += 1
        if period > 0.0:
            self._stats.periods.append(period)
        self._stats.compute.append(compute)
        self._stats.saturated.append(info.saturated)
        self._last_info = info
        self._last_stamp = stamp
        self._state_pub.publish(state_message(self._controller, self._cycle, msg, info, period=period, compute=compute))

    def _on_object_pose(self, msg: PoseStamped) -> None:
        if self._controller.config.task_frame != "object_pose":
            return  # not the task frame's source: no work at the pose rate
        if msg.header.frame_id != self._values["palm_frame"]:
            reason = self._controller.pose_estimator.refuse(
                f"frame_id {msg.header.frame_id!r} is not the palm frame {self._values['palm_frame']!r}"
            )
        else:
            p, o = msg.pose.position, msg.pose.orientation
            position, quaternion = np.array([p.x, p.y, p.z]), np.array([o.x, o.y, o.z, o.w])
            reason = self._controller.offer_object_pose(
                msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, position, quaternion
            )
            if not reason:
                self._object_pose = (position, quaternion / np.linalg.norm(quaternion))
        if reason:
            self.get_logger().warning(f"object_pose refused: {reason}", throttle_duration_sec=1.0)

    def _on_contacts(self, msg: TactileContacts) -> None:
        if self._controller.config.task_frame != "contacts":
            return  # not the task frame's source: no work at 333 Hz
        points, valid, reason = contact_arrays(
            (c.finger, c.valid, (c.point.x, c.point.y, c.point.z)) for c in msg.contacts
        )
        if reason:
            self._controller.refuse_contacts(reason)
        else:
            reason = self._controller.offer_contacts(
                msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, points, valid
            )
        if reason:
            self.get_logger().warning(f"tactile_contacts refused: {reason}", throttle_duration_sec=1.0)

    def _on_markers(self) -> None:
        info = self._last_info
        if info is None or self._marker_pub.get_subscription_count() == 0:
            return  # markers are built for a viewer only: nobody looks, nothing is built
        # The measured object pose only while it is the frame's fresh source.
        pose = self._object_pose if info.task_frame == "object_pose" else None
        self._marker_pub.publish(
            controller_markers(info, self._last_stamp, controller=self._controller.name, object_pose=pose)
        )

    def _reject(self, reason: str) -> None:
        self._rejected += 1
        self.get_logger().warning(
            f"rejected joint state ({self._rejected} so far): {reason}", throttle_duration_sec=1.0
        )

    def _log_source_change(self, source: str) -> None:
        requested = self._controller.config.task_frame
        if source == requested:
            self.get_logger().info(f"task frame: {source} (fresh data)")
        else:
            self.get_logger().warning(f"task frame: {requested} unavailable (stale or lost input), following {source}")
        self._active_source = source

    def _on_watchdog(self) -> None:
        timeout = self._values["joint_state_timeout"]
        now = self.get_clock().now()
        stale = self._last_rx is None or (now - self._last_rx).nanoseconds * 1e-9 > timeout
        # On simulated time a stalled or killed simulator also stops the clock: a wall-clock guard.
        clock_stopped = (
            self._sim_time
            and self._last_rx_wall is not None
            and time.perf_counter() - self._last_rx_wall > self._values["clock_wall_timeout"]
        )
        if not (stale or clock_stopped):
            return
        if clock_stopped and not self._clock_stopped:
            self.get_logger().warning(
                f"no joint state for {self._values['clock_wall_timeout']} wall s and the simulated clock stands "
                f"still at {now.nanoseconds * 1e-9:.3f} s (simulator stalled, paused or gone): publishing zero effort"
            )
        elif not self._stale and self._last_rx is not None and not clock_stopped:
            self.get_logger().warning(f"no valid joint state for {timeout} s: publishing zero effort")
        self._clock_stopped = bool(clock_stopped)
        self._stale = True
        command = JointState()
        command.header.stamp = now.to_msg()
        command.name = list(JOINT_NAMES)
        command.effort = list(_ZERO_EFFORT)
        self._stale_zero_commands += 1
        self._effort_pub.publish(command)

    # ----------------------------------------------------------------------------- services
    def _on_set_mode(
        self, request: SetControllerMode.Request, response: SetControllerMode.Response
    ) -> SetControllerMode.Response:
        ok, message = self._controller.set_mode(
            request.mode, reset_integrator=request.reset_integrator, posture=request.posture
        )
        response.success = ok
        response.message = message
        response.mode = int(self._controller.mode)
        self._log_result(ok, f"set_mode: {message}")
        return response

    def _on_set_reference(
        self, request: SetReference.Request, response: SetReference.Response
    ) -> SetReference.Response:
        result = self._controller.set_reference(
            request.frame,
            np.asarray(request.translation, dtype=float),
            np.asarray(request.rotation, dtype=float),
            tolerance=np.asarray(request.tolerance, dtype=float),
            duration=float(request.duration),
        )
        response.accepted = result.accepted
        response.message = result.message
        response.reference_goal = result.reference_goal
        response.tolerance = result.tolerance
        self._log_result(
            result.accepted, f"set_reference: {result.message} goal={np.round(result.reference_goal, 4).tolist()}"
        )
        return response

    def _log_result(self, ok: bool, message: str) -> None:
        # rclpy forbids one call site logging at two severities: two call sites.
        if ok:
            self.get_logger().info(message)
        else:
            self.get_logger().warning(message)

    # ----------------------------------------------------------------------------- parameters
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        values = dict(self._values)
        for param in params:
            if param.name in PARAMS:
                values[param.name] = param.value
            elif param.name == "use_sim_time":
                self._sim_time = bool(param.value)
        changed = {p.name for p in params if p.name in PARAMS}
        not_runtime = {name for name in changed if not PARAMS[name].runtime}
        if not_runtime:
            return SetParametersResult(successful=False, reason=f"{sorted(not_runtime)} can only be set at start-up")
        try:
            config = config_from(values)
            model = model_from(values) if changed & set(MODEL_PARAMS) else None
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        moved = "task_frame" in changed and values["task_frame"] != self._values["task_frame"]
        if moved and not self._controller.task_frame_change_allowed():
            return SetParametersResult(successful=False, reason="task_frame changes in OFF or HOLD, not in TRACK")
        if model is not None and self._controller.mode != Mode.OFF:
            return SetParametersResult(successful=False, reason="switch the controller OFF before changing its model")
        if model is not None:
            self._controller = make_controller(values["controller"], config, model)
        else:
            self._controller.config = config
            if "tolerance" in changed:
                self._controller.tolerance = config.tolerance.copy()
        self._values = values
        return SetParametersResult(successful=True)

    # ----------------------------------------------------------------------------- diagnostics
    def _on_diagnostics(self) -> None:
        p50, p99, pmax = _Stats.percentiles(self._stats.periods)
        c50, c99, cmax = _Stats.percentiles(self._stats.compute)
        missed = sum(1 for p in self._stats.periods if p > 1.5 * CONTROL_PERIOD)
        saturated = float(np.mean(self._stats.saturated)) if self._stats.saturated else 0.0
        status = DiagnosticStatus(name=f"{self.get_name()}: control loop", hardware_id="allegro_hand_v4")
        if self._clock_stopped:
            status.level, status.message = (
                DiagnosticStatus.WARN,
                "simulated clock stands still, no joint states: commanding zero effort",
            )
        elif self._stale:
            status.level, status.message = DiagnosticStatus.WARN, "no valid joint states: commanding zero effort"
        elif self._active_source != self._controller.config.task_frame:
            status.level, status.message = (
                DiagnosticStatus.WARN,
                f"task frame {self._controller.config.task_frame} unavailable: following {self._active_source}",
            )
        elif self._last_info is not None and self._last_info.ill_conditioned:
            status.level, status.message = (
                DiagnosticStatus.ERROR,
                "grasp map ill-conditioned (tips nearly collinear): manipulation off, squeeze only",
            )
        elif self._last_info is not None and self._last_info.singular:
            status.level, status.message = DiagnosticStatus.ERROR, "virtual frame singular: manipulation off"
        else:
            status.level, status.message = DiagnosticStatus.OK, f"running, mode {self._controller.mode.name}"
        values = {
            "controller": self._controller.name,
            "mode": self._controller.mode.name,
            "cycles": str(self._cycle),
            "rejected_joint_states": str(self._rejected),
            "stale_zero_commands": str(self._stale_zero_commands),
            "period_p50_ms": f"{1e3 * p50:.3f}",
            "period_p99_ms": f"{1e3 * p99:.3f}",
            "period_max_ms": f"{1e3 * pmax:.3f}",
            "periods_over_4.5ms": str(missed),
            "compute_p50_us": f"{1e6 * c50:.1f}",
            "compute_p99_us": f"{1e6 * c99:.1f}",
            "compute_max_us": f"{1e6 * cmax:.1f}",
            "saturated_fraction": f"{saturated:.4f}",
            "task_frame": self._active_source,
            "task_frame_requested": self._controller.config.task_frame,
            "object_pose_accepted": str(self._controller.pose_estimator.accepted),
            "object_pose_refused": str(self._controller.pose_estimator.refused),
            "object_pose_last_refusal": self._controller.pose_estimator.last_refusal,
            "contacts_refused": str(self._controller.contacts_refused),
            "contacts_last_refusal": self._controller.last_contact_refusal,
            "reference_reanchored": str(self._controller.reanchored),
            "window_cycles": str(len(self._stats.compute)),
        }
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(array)
        self._stats = _Stats()

    def publish_zero(self, wait: float = 0.0) -> None:
        """Command zero effort once; on shutdown wait up to `wait` [s] until reliable readers have it."""
        command = JointState()
        command.header.stamp = self.get_clock().now().to_msg()
        command.name = list(JOINT_NAMES)
        command.effort = list(_ZERO_EFFORT)
        self._effort_pub.publish(command)
        if wait > 0.0:
            self._effort_pub.wait_for_all_acked(Duration(seconds=wait))


def _make_executor(kind: str) -> Any:
    if kind == "events":
        return EventsExecutor()
    return SingleThreadedExecutor()


class _StopFlag:
    """Set by SIGINT/SIGTERM; the spin loop checks it, so no callback is ever interrupted mid-way."""

    stop = False

    @classmethod
    def handler(cls, signum: int, frame: object) -> None:
        cls.stop = True


def main(args: list[str] | None = None) -> None:
    """``ros2 run blindgrasp_controller controller``."""
    # Own SIGINT/SIGTERM handling, so that a final zero command goes out before the context shuts down.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, _StopFlag.handler)
    signal.signal(signal.SIGTERM, _StopFlag.handler)
    node: ControllerNode | None = None
    try:
        node = ControllerNode()
        executor = _make_executor(node.get_parameter("executor").value)
        executor.add_node(node)
        gc.collect()
        gc.freeze()  # start-up objects out of the collector's way: fewer pauses at 333 Hz
        while rclpy.ok() and not _StopFlag.stop:
            executor.spin_once(timeout_sec=0.1)  # EventsExecutor needs a timeout (it hangs without)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            with contextlib.suppress(Exception):  # best effort on the way out
                node.publish_zero(wait=0.5)
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
