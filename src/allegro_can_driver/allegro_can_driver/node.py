"""Lifecycle driver node: the hand session on ROS topics (``ros2 run allegro_can_driver driver``).

configure: open the bus, check for another sender, read information and serial (servo off).
activate: periodic read + servo on; a session thread publishes one ``joint_states`` per complete
position set (the hand is the clock) and sends the newest ``effort_commands`` each cycle.
deactivate / shutdown / error: zero torque, servo off, streaming off. Commands are ignored unless
active. ``/diagnostics`` about once a second in every state.
"""

from __future__ import annotations

import gc
import math
import signal
import sys
import threading
import time
from typing import Any

import rclpy
from blindgrasp_bringup.graph import DRIVER
from blindgrasp_bringup.parameters import Param
from blindgrasp_bringup.qos import CONTROL_QOS, STATE_QOS
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from lifecycle_msgs.srv import ChangeState
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.lifecycle import Node, State, TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from allegro_can_driver.bus import FORBIDDEN_INTERFACES, open_bus
from allegro_can_driver.emulator import EmulatedHand, JointModel
from allegro_can_driver.protocol.bus_errors import BusState
from allegro_can_driver.session import (
    SESSION_BOUNDS,
    Bound,
    HandSession,
    JointSample,
    SecondSenderError,
    SessionConfig,
    SessionState,
)
from allegro_description import JOINT_NAMES, NamedValuesError, in_driver_order

# Types follow the defaults. runtime: applied to a running session at once (its SessionConfig field,
# SESSION_FIELDS); every other parameter takes effect at the next configure.
PARAMETERS: dict[str, Param] = {
    "interface": Param(
        "socketcan",
        "python-can interface: socketcan on a lab PC, virtual for the emulator (never a network-multicast one)",
        runtime=False,
    ),
    "channel": Param("can0", "CAN channel (can0, vcan0, or any name for the virtual bus)", runtime=False),
    "bitrate": Param(
        1_000_000, "bit/s; SocketCAN takes it from `ip link`, adapters opened by python-can get it here", runtime=False
    ),
    "device_id": Param(0, "hand device id 0..3 (low two bits of every CAN id)", runtime=False),
    "torque_scale": Param(1200.0, "PWM counts per N·m (uncalibrated; vendor code: 1.0 torque unit = 1200 PWM)"),
    "max_torque": Param(0.65, "N·m limit per joint applied before the scale; the per-joint PWM clamps always hold too"),
    "command_timeout": Param(0.05, "s a command is held; older commands give zero torque"),
    "position_timeout": Param(0.1, "s without a complete position set before the session reconnects", runtime=False),
    "reconnect_period": Param(0.5, "s between re-runs of the start-up sequence while reconnecting", runtime=False),
    "startup_timeout": Param(0.5, "s to wait for the information and serial answers on configure", runtime=False),
    "second_sender_listen": Param(
        0.05, "s to listen for another sender's torque frames before taking the bus", runtime=False
    ),
    "position_period_ms": Param(3, "position streaming period requested from the hand [ms]", runtime=False),
    "temperature_period_ms": Param(1000, "temperature streaming period [ms], 0 = off", runtime=False),
    "status_period_ms": Param(0, "status streaming period [ms], 0 = off; needs periodic_read_length 8", runtime=False),
    "periodic_read_length": Param(
        6, "bytes of the set-periodic-read frame: 6 (vendor drivers) or 8 (manual)", runtime=False
    ),
    "info_period": Param(1.0, "s between information requests (status bits, palm temperature), 0 = off", runtime=False),
    "velocity_cutoff_hz": Param(
        60.0, "low-pass cutoff of the velocity estimate [Hz], 0 = raw differences", runtime=False
    ),
    "diagnostics_period": Param(1.0, "s between /diagnostics messages", runtime=False),
    "emulate_hand": Param(
        False, "run the CAN-level hand emulator in this process (interface must be virtual)", runtime=False
    ),
    "autostart": Param(
        False, "configure and activate at start-up (otherwise use the lifecycle services)", runtime=False
    ),
}
# Parameter name: its SessionConfig field, for the parameters bounded there (SESSION_BOUNDS).
SESSION_FIELDS = {
    "torque_scale": "pwm_per_nm",
    "max_torque": "max_torque_nm",
    "command_timeout": "command_timeout",
    "position_timeout": "position_timeout",
    "reconnect_period": "reconnect_period",
    "startup_timeout": "startup_timeout",
    "second_sender_listen": "second_sender_listen",
}
# The bounds of the parameters, by parameter name (refusals name the parameter the user set).
PARAMETER_BOUNDS: dict[str, Bound] = {name: SESSION_BOUNDS[field] for name, field in SESSION_FIELDS.items()}
LIVE_PARAMETERS = tuple(name for name, param in PARAMETERS.items() if param.runtime)
RCLError: type[Exception] = rclpy_implementation.RCLError


def session_config(values: dict[str, Any]) -> SessionConfig:
    """SessionConfig from parameter values (ValueError when invalid)."""
    return SessionConfig(
        device_id=int(values["device_id"]),
        pwm_per_nm=float(values["torque_scale"]),
        max_torque_nm=float(values["max_torque"]),
        command_timeout=float(values["command_timeout"]),
        position_timeout=float(values["position_timeout"]),
        reconnect_period=float(values["reconnect_period"]),
        startup_timeout=float(values["startup_timeout"]),
        second_sender_listen=float(values["second_sender_listen"]),
        position_period_ms=int(values["position_period_ms"]),
        temperature_period_ms=int(values["temperature_period_ms"]),
        status_period_ms=int(values["status_period_ms"]),
        periodic_read_length=int(values["periodic_read_length"]),
        info_period=float(values["info_period"]),
        velocity_cutoff_hz=float(values["velocity_cutoff_hz"]),
    ).validate()


def validate_parameters(values: dict[str, Any]) -> None:
    """ValueError naming the problem, for a parameter set the driver must not run with."""
    for name, bound in PARAMETER_BOUNDS.items():
        bound.check(name, values[name])
    session_config(values)
    if values["interface"] in FORBIDDEN_INTERFACES:
        raise ValueError(f"interface {values['interface']!r} is not allowed")
    if not values["channel"]:
        raise ValueError("channel must not be empty")
    if values["emulate_hand"] and values["interface"] != "virtual":
        raise ValueError("emulate_hand needs interface 'virtual' (the emulator is in-process)")
    if int(values["bitrate"]) <= 0:
        raise ValueError("bitrate must be positive")
    period = float(values["diagnostics_period"])
    if not math.isfinite(period) or period <= 0.0:
        raise ValueError("diagnostics_period must be > 0 s")


class AllegroDriver(Node):
    """Lifecycle node around :class:`HandSession`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(DRIVER.name, **kwargs)
        for name, param in PARAMETERS.items():
            bound = PARAMETER_BOUNDS.get(name)
            description = param.description if bound is None else f"{param.description}; in {bound}"
            self.declare_parameter(name, param.default, ParameterDescriptor(description=description))
        validate_parameters(self._values())  # bad start-up parameters: fail loudly at construction
        self._guard_change_state()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.session: HandSession | None = None
        self.emulator: EmulatedHand | None = None
        self._emulator_bus: Any = None
        self._active = False
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.commands_accepted = 0
        self.commands_rejected = 0
        self.last_reject = ""
        self._last_reject_log = -math.inf
        self._names = list(JOINT_NAMES)
        self._state_pub = self.create_publisher(JointState, "joint_states", STATE_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", STATE_QOS)
        self.create_subscription(JointState, "effort_commands", self._on_command, CONTROL_QOS)
        self._diag_prev: tuple[float, int, int, int] | None = None
        self._diag_timer = self.create_timer(float(self._values()["diagnostics_period"]), self._publish_diagnostics)
        self._reported_state: SessionState | None = None
        # Set by the session thread when it dies; the executor's watch timer then leaves active.
        self.session_failure = ""
        self.session_failures = 0
        self._failure_pending = False
        self.create_timer(0.05, self._watch_session_thread)

    # ---- parameters ------------------------------------------------------------------------------
    def _values(self, overrides: list[Parameter] | None = None) -> dict[str, Any]:
        values = {name: self.get_parameter(name).value for name in PARAMETERS}
        for param in overrides or []:
            values[param.name] = param.value
        return values

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            if param.name in PARAMETERS and type(param.value) is not type(PARAMETERS[param.name].default):
                return SetParametersResult(
                    successful=False, reason=f"{param.name} must be {type(PARAMETERS[param.name].default).__name__}"
                )
        values = self._values(params)
        try:
            validate_parameters(values)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        session = self.session
        if session is not None:
            for name in LIVE_PARAMETERS:
                setattr(session.config, SESSION_FIELDS[name], float(values[name]))
        return SetParametersResult(successful=True)

    # ---- lifecycle ----------------------------------------------------------------------------------
    def _guard_change_state(self) -> None:
        """Answer an invalid ``~/change_state`` request with success=false instead of dying.

        rclpy's service callback looks a transition requested by id up with no check, so an id that is
        not valid in the current state (``configure`` while active, 5 while active, 99) raises
        RCLError out of the executor and the process exits (rclpy 7.1). rclpy keeps the callback on
        its Service object; it is wrapped here, so a valid request still goes through rclpy alone.
        """
        service = getattr(self, "_service_change_state", None)  # None: no lifecycle services
        if service is None:
            return
        rclpy_callback = service.callback

        def change_state(request: ChangeState.Request, response: ChangeState.Response) -> ChangeState.Response:
            try:
                return rclpy_callback(request, response)
            except RCLError as exc:
                transition = request.transition
                self.get_logger().warning(
                    f"change_state refused: transition id {transition.id} label {transition.label!r} is not "
                    f"valid from state {self._state_machine.current_state[1]!r} ({str(exc).strip()})"
                )
                response.success = False
                return response

        service.callback = change_state

    def on_configure(self, state: State) -> TransitionCallbackReturn:
        """Open the bus (and the in-process emulator), check for another sender, read info and serial."""
        values = self._values()
        try:
            config = session_config(values)
            if values["emulate_hand"]:
                self._emulator_bus = open_bus("virtual", values["channel"])
                self.emulator = EmulatedHand(
                    self._emulator_bus, config.device_id, model=JointModel(pwm_per_nm=config.pwm_per_nm)
                )
                self.emulator.start()
            interface, channel, bitrate = values["interface"], values["channel"], int(values["bitrate"])
            device = config.device_id
            self.session = HandSession(lambda: open_bus(interface, channel, bitrate, device), config)
            self.session.open()
        except Exception as exc:  # any failure to open the hardware is a failed transition
            # rclpy would swallow an exception from a transition callback silently: log it.
            self.get_logger().error(f"configure failed: {type(exc).__name__}: {exc}")
            self._release()
            return TransitionCallbackReturn.FAILURE
        hand = self.session.hand
        self._diag_prev = (time.monotonic(), 0, 0, 0)  # a new session's counters start at zero
        self.get_logger().info(
            f"hand on {values['interface']}:{values['channel']} device {config.device_id}: serial {hand.serial}, "
            f"hw 0x{hand.hardware_version or 0:04X}, fw 0x{hand.firmware_version or 0:04X}, "
            f"{'right' if hand.right_hand else 'left'} hand"
        )
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: State) -> TransitionCallbackReturn:
        """Streaming and servo on; the session thread starts."""
        assert self.session is not None
        try:
            if self.session.state is SessionState.FAULT:
                self.session.reset_fault()
                self.session.open()  # listens again for the other sender
            self.session.start_streaming()
        except (SecondSenderError, RuntimeError, OSError) as exc:
            self.get_logger().error(f"activate failed: {exc}")
            return TransitionCallbackReturn.FAILURE
        self._stop.clear()
        self.session_failure = ""
        self._thread = threading.Thread(target=self._session_loop, name="allegro-session", daemon=True)
        self._active = True
        self._thread.start()
        gc.freeze()  # start-up garbage stays out of the 333 Hz loop's collections
        return super().on_activate(state)

    def on_deactivate(self, state: State) -> TransitionCallbackReturn:
        """Zero torque, servo off, streaming off."""
        self._halt()
        return super().on_deactivate(state)

    def on_cleanup(self, state: State) -> TransitionCallbackReturn:
        """Close the bus (and the emulator)."""
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: State) -> TransitionCallbackReturn:
        """Zero torque and close, from any state."""
        self.shutdown_hardware()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: State) -> TransitionCallbackReturn:
        """Zero torque and close; the node goes back to unconfigured."""
        self.shutdown_hardware()
        return TransitionCallbackReturn.SUCCESS

    def autostart(self) -> bool:
        """Configure then activate; False (logged) when either transition fails."""
        if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            self.get_logger().error("autostart: configure failed; the node stays unconfigured")
            return False
        if self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
            self.get_logger().error("autostart: activate failed; the node stays inactive")
            return False
        return True

    def shutdown_hardware(self) -> None:
        """Zero torque, servo off, streaming off, bus closed (safe to call in any state, repeatedly)."""
        self._halt()
        self._release()

    def _halt(self) -> None:
        self._active = False
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self.session is not None and self.session.bus is not None:
            self.session.stop()

    def _release(self) -> None:
        if self.session is not None:
            try:
                self.session.close()
            except (RuntimeError, OSError) as exc:
                self.get_logger().warning(f"closing the bus: {exc}")
            self.session = None
        if self.emulator is not None:
            self.emulator.stop()
            self.emulator = None
        if self._emulator_bus is not None:
            self._emulator_bus.shutdown()
            self._emulator_bus = None

    # ---- the 333 Hz path --------------------------------------------------------------------------
    def _session_loop(self) -> None:
        session = self.session
        assert session is not None
        try:
            self._session_cycles(session)
        except BaseException as exc:
            self._session_died(session, exc)

    def _session_died(self, session: HandSession, exc: BaseException) -> None:
        """The session thread is dying: zero torque, servo off, streaming off at once, then leave active.

        Runs in the dying thread (the sends are serialised with any other by the session's lock); the
        lifecycle transition is the executor's (:meth:`_watch_session_thread`), and /diagnostics says
        ERROR with the reason until the node is activated again.
        """
        self._active = False  # commands are ignored from now on
        self.session_failures += 1
        self.session_failure = f"session thread died: {type(exc).__name__}: {exc}"
        try:
            session.stop()
        except Exception as stop_exc:
            self.session_failure += f"; zero torque failed too: {stop_exc}"
        self._failure_pending = True
        if self.context.ok():
            self.get_logger().error(f"{self.session_failure}: zero torque, servo off and streaming off sent")

    def _watch_session_thread(self) -> None:
        if not self._failure_pending:
            return
        self._failure_pending = False
        if self._state_machine.current_state[1] == "active":
            # From the executor thread: deactivate (the session has already been stopped).
            self.trigger_deactivate()
        self._publish_diagnostics()

    def _session_cycles(self, session: HandSession) -> None:
        while not self._stop.is_set():
            sample = session.read(0.02)
            if sample is not None:
                try:
                    self._publish_state(sample)
                except Exception:
                    if not self.context.ok():
                        return  # Ctrl-C shut the context down; main() zeroes the torque next
                    raise
            if session.state is not self._reported_state:
                self._report_state(session)

    def _publish_state(self, sample: JointSample) -> None:
        msg = JointState()
        sec = math.floor(sample.stamp)
        msg.header.stamp.sec = sec
        msg.header.stamp.nanosec = min(int((sample.stamp - sec) * 1e9), 999_999_999)
        msg.name = self._names
        msg.position = sample.position.tolist()
        msg.velocity = sample.velocity.tolist()
        msg.effort = sample.effort.tolist()
        self._state_pub.publish(msg)

    def _report_state(self, session: HandSession) -> None:
        state = session.state
        if state is SessionState.FAULT:
            self.get_logger().error(session.fault)
        elif state is SessionState.RECONNECTING:
            self.get_logger().warning(f"position frames stopped ({session.stats.last_error}); reconnecting")
        elif state is SessionState.STREAMING and self._reported_state is SessionState.RECONNECTING:
            self.get_logger().info("position frames are back: streaming")
        self._reported_state = state

    def _on_command(self, msg: JointState) -> None:
        session = self.session
        if not self._active or session is None:
            return  # rclpy has no lifecycle subscriptions: the gate is here
        try:
            effort = in_driver_order(msg.name, msg.effort, "effort")
            session.write(effort)
        except (NamedValuesError, ValueError) as exc:
            self.commands_rejected += 1
            self.last_reject = str(exc)
            now = time.monotonic()
            if now - self._last_reject_log >= 1.0:
                self._last_reject_log = now
                self.get_logger().warning(f"effort command rejected ({self.commands_rejected} so far): {exc}")
            return
        self.commands_accepted += 1

    # ---- diagnostics -------------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        if not self.context.ok():
            return  # shutting down (Ctrl-C): publishing would raise RCLError out of the executor
        values = self._values()
        status = DiagnosticStatus(
            name="allegro_can_driver: hand", hardware_id=f"{values['interface']}:{values['channel']}"
        )
        session = self.session
        kv: dict[str, str] = {"lifecycle_active": str(self._active), "commands_accepted": str(self.commands_accepted)}
        kv["commands_rejected"] = str(self.commands_rejected)
        if self.last_reject:
            kv["last_command_reject"] = self.last_reject
        if self.session_failure:
            kv["session_failure"] = self.session_failure
        if session is None:
            status.level, status.message = DiagnosticStatus.WARN, "not configured"
        else:
            stats, hand = session.stats, session.hand
            now = time.monotonic()
            counts = (now, stats.position_sets, stats.torque_frames_sent, stats.frames_received)
            if self._diag_prev is not None and now > self._diag_prev[0]:
                dt = now - self._diag_prev[0]
                kv["position_set_rate_hz"] = f"{(counts[1] - self._diag_prev[1]) / dt:.1f}"
                kv["torque_frame_rate_hz"] = f"{(counts[2] - self._diag_prev[2]) / dt:.1f}"
                kv["frame_rate_hz"] = f"{(counts[3] - self._diag_prev[3]) / dt:.1f}"
            self._diag_prev = counts
            p50, p99 = session.processing_percentiles()
            kv.update(
                {
                    "session_state": session.state.value,
                    "bus_state": stats.bus_state.value,
                    "error_classes": ",".join(f"{k}={v}" for k, v in sorted(stats.error_classes.items())) or "0",
                    "serial": str(hand.serial),
                    "firmware_version": f"0x{hand.firmware_version or 0:04X}",
                    "command_age_s": f"{session.command_age(now):.4f}",
                    "cycle_processing_p50_ms": f"{p50 * 1e3:.3f}",
                    "cycle_processing_p99_ms": f"{p99 * 1e3:.3f}",
                    "palm_temperature_c": str(hand.palm_temperature),
                    "joint_temperatures_c": ",".join(str(t) for t in hand.joint_temperatures),
                    "status_faults": ",".join(hand.status.faults) if hand.status else "unknown",
                    "decode_rejects": ",".join(f"{k}={v}" for k, v in sorted(stats.rejected.items())) or "0",
                }
            )
            for name in (
                "position_sets",
                "incomplete_sets",
                "torque_frames_sent",
                "zero_torque_cycles",
                "skipped_torque_sets",
                "enobufs",
                "send_errors",
                "receive_errors",
                "error_frames",
                "second_sender_frames",
                "foreign_host_frames",
                "own_echo_frames",
                "bus_offs",
                "position_losses",
                "reconnect_attempts",
                "reconnects",
            ):
                kv[name] = str(getattr(stats, name))
            if stats.last_error:
                kv["last_error"] = stats.last_error
            status.level, status.message = self._level(session)
        status.values = [KeyValue(key=k, value=v) for k, v in kv.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(array)

    def _level(self, session: HandSession) -> tuple[bytes, str]:
        if self.session_failure:
            return DiagnosticStatus.ERROR, self.session_failure
        state = session.state
        if state is SessionState.FAULT:
            return DiagnosticStatus.ERROR, session.fault
        if state is SessionState.RECONNECTING:
            return DiagnosticStatus.ERROR, "no position frames: reconnecting"
        if session.stats.bus_state is BusState.BUS_OFF:
            return DiagnosticStatus.ERROR, "CAN controller is bus-off (check wiring, termination, bitrate)"
        if session.stats.bus_state is BusState.PASSIVE:
            return DiagnosticStatus.WARN, "CAN controller is error-passive"
        if session.stats.enobufs:
            return DiagnosticStatus.WARN, f"{session.stats.enobufs} ENOBUFS: raise txqueuelen to 1000"
        if session.hand.status is not None and session.hand.status.faults:
            return DiagnosticStatus.WARN, "hand reports " + ", ".join(session.hand.status.faults)
        if state is SessionState.STREAMING:
            if session.command_age() > session.config.command_timeout:
                return DiagnosticStatus.WARN, "streaming, no fresh effort command (zero torque)"
            return DiagnosticStatus.OK, "streaming"
        return DiagnosticStatus.OK, f"{state.value} (not active)"


def main(args: list[str] | None = None) -> None:
    """Console script ``driver``."""
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = AllegroDriver()
        except ValueError as exc:
            # Invalid start-up parameters: say which and why, exit non-zero, no traceback.
            print(f"allegro_can_driver: invalid parameters: {exc}", file=sys.stderr)
            raise SystemExit(2) from None
        if node.get_parameter("autostart").value:
            node.autostart()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # Ctrl-C: rclpy's handler shuts the context down from another thread, so a callback the
        # executor had already picked (a diagnostics timer) can fail to publish (RCLError, "context
        # is invalid"). That is the shutdown, not a failure: exit 0 after the zero torque below.
        if rclpy.ok():
            raise
    finally:
        finish(node)


def finish(node: AllegroDriver | None) -> None:
    """The way out: zero torque, servo off, streaming off, node destroyed, context shut down.

    A second Ctrl-C (or the first one's KeyboardInterrupt, delivered late) must not cut this short:
    SIGINT and SIGTERM are ignored from here on.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        if node is not None:
            node.shutdown_hardware()  # zero torque and servo off whatever state we were in
            node.destroy_node()
    finally:
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
