"""The emulated Allegro V4 on a CAN bus whose joints are the simulator's world: ``ros2 run blindgrasp_sim can_hand``.

The hardware rehearsal's stand-in for the real hand. A
:class:`~allegro_can_driver.physics_hand.PhysicsHand` on a CAN bus (by default the loopback hub of
``allegro_can_driver.loopback``) answers the driver as the V4's firmware does (servo on/off, 333 Hz
position streaming, PWM → joint torque through the torque scale, temperatures, information) and
steps the same pybullet World the simulator node steps, with the simulator's parameters (names,
defaults, checks: ``node.declare_parameters``). It lives here, next to the simulator, because it is
the physics stand-in: the driver and the controller are the real ones.

This node publishes what the simulator node publishes besides joint_states and /clock
(``node.WorldTopics``: object_state, contact_state, object_pose, tactile_contacts) once per
position period, stamped with wall time (the bus's clock, as the driver stamps joint_states from
the frames). No joint_states: the driver publishes those from the CAN frames. No /clock: the CAN
path runs in wall time, the hand streams at 333 Hz whoever listens. Until the controller reports
HOLD or TRACK on controller_state (or the ``start`` service is called) the world stands still at
the formed grasp; ``apply_wrench`` pushes the object as in the simulator. There is no reset: a new
grasp is a new process.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from blindgrasp_bringup.graph import CAN_HAND
from blindgrasp_bringup.parameters import Param
from blindgrasp_bringup.qos import STATE_QOS
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from std_srvs.srv import Trigger

from allegro_can_driver.bus import open_bus
from allegro_can_driver.emulator import JointModel
from allegro_can_driver.physics_hand import PhysicsHand
from allegro_can_driver.protocol import codec
from blindgrasp_msgs.msg import ControllerState
from blindgrasp_msgs.srv import ApplyWrench
from blindgrasp_sim.entry import run_node
from blindgrasp_sim.node import WorldTopics, declare_parameters
from blindgrasp_sim.parameters import SCENARIO_PARAMETERS, WORLD_PARAMETERS, physics_settings, start_scenario
from blindgrasp_sim.physics import World
from blindgrasp_sim.physics.sensors import SENSOR_PARAMETERS

# The simulator's clocking parameters (the emulated hand is clocked by its own 333 Hz stream) and its
# open start (the emulated hand always starts with the grasp formed).
SIM_ONLY = (
    "mode", "lockstep_timeout", "paced_answer_window", "command_timeout", "start_paused", "start", "pregrasp_distance",
)  # fmt: skip
CAN_PARAMETERS: dict[str, Param] = {
    "interface": Param("blindgrasp_loopback", "python-can interface of the hand's bus (never a network-multicast one)"),
    "channel": Param("/tmp/blindgrasp-can.sock", "CAN channel: the loopback hub's socket path, or vcan0"),
    "device_id": Param(0, "the hand's device id 0..3"),
    "torque_scale": Param(1200.0, "PWM counts per N·m the firmware applies (the driver's torque_scale)"),
    "serial": Param("EMU00001", "serial number the hand reports"),
    "truth_every": Param(1, "publish the world's topics every this many position periods (1: at 333 Hz)"),
}


class CanHandNode(Node):
    """A PhysicsHand on the bus; the world's ground truth on ROS."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(CAN_HAND.name, **kwargs)
        declare_parameters(self, skip=SIM_ONLY)
        for name, param in CAN_PARAMETERS.items():
            self.declare_parameter(name, param.default, ParameterDescriptor(description=param.description))
        value = self.get_parameter
        scale = float(value("torque_scale").value)
        if not (math.isfinite(scale) and scale > 0.0):
            raise ValueError(f"torque_scale must be a finite number > 0, got {scale}")
        self.truth_every = int(value("truth_every").value)
        if self.truth_every < 1:
            raise ValueError(f"truth_every must be >= 1, got {self.truth_every}")
        self.world = World(physics_settings({name: value(name).value for name in WORLD_PARAMETERS}))
        scenario = start_scenario({name: value(name).value for name in SCENARIO_PARAMETERS})
        plan = self.world.reset(scenario)  # formed before the hand answers on the bus
        self.bus = open_bus(value("interface").value, value("channel").value)
        self.hand = PhysicsHand(
            self.bus,
            self.world,
            int(value("device_id").value),
            model=JointModel(pwm_per_nm=scale),
            serial=value("serial").value,
        )
        self.waits_for_grasp = bool(value("wait_for_grasp").value)
        if not self.waits_for_grasp:
            self.hand.begin()
        self.hand.start()
        # The topics appear once the hand answers on the bus: a driver started after them finds it.
        self.topics = WorldTopics(
            self, {name: value(name).value for name in SENSOR_PARAMETERS}, float(value("marker_period").value)
        )
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", STATE_QOS)
        self.hand.on_period = self._publish  # (called only once the driver has asked for streaming)
        self.create_subscription(ControllerState, "controller_state", self._on_controller_state, STATE_QOS)
        self.create_service(Trigger, "start", self._on_start)
        self.create_service(ApplyWrench, "apply_wrench", self._on_wrench)
        self.create_timer(float(value("diagnostics_period").value), self._publish_diagnostics)
        self.get_logger().info(
            f"emulated V4 on {value('interface').value}:{value('channel').value}: scenario {scenario.name}, "
            f"{scenario.object.shape} {scenario.object.mass:.3f} kg, pinch tilt {plan.tilt:+.2f} rad"
            + (
                "; the world stands still until the controller takes the grasp (HOLD) or `start`"
                if self.waits_for_grasp
                else ""
            )
        )

    def _publish(self) -> None:
        """One position period done (the hand's thread, its lock held): the world's topics, wall-stamped."""
        if self.hand.periods % self.truth_every:
            return
        stamp_ns = time.time_ns()
        offset = stamp_ns - self.world.time_ns
        self.topics.publish_sensors(self.world, stamp_ns)
        self.topics.publish_truth(self.world, stamp_ns, waiting=self.hand.frozen, time_offset_ns=offset)

    def _on_controller_state(self, msg: ControllerState) -> None:
        if self.hand.frozen and msg.mode in (ControllerState.MODE_HOLD, ControllerState.MODE_TRACK):
            self._begin("the controller took the grasp")

    def _begin(self, why: str) -> None:
        self.hand.begin()
        hold = self.world.scenario.hold_time if self.world.scenario else 0.0
        self.get_logger().info(f"{why}: the physics runs, the object is let go in {hold:.2f} s")

    def _on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if not self.hand.frozen:
            response.success, response.message = False, "not waiting: the physics has been running"
            return response
        self._begin("start service")
        response.success, response.message = True, "physics running"
        return response

    def _on_wrench(self, request: ApplyWrench.Request, response: ApplyWrench.Response) -> ApplyWrench.Response:
        f, t = request.wrench.force, request.wrench.torque
        try:
            with self.hand.locked():
                self.world.apply_wrench(np.array([f.x, f.y, f.z]), np.array([t.x, t.y, t.z]), request.duration)
        except (ValueError, RuntimeError) as exc:
            response.success, response.message = False, str(exc)
            return response
        response.success, response.message = True, f"wrench applied for {request.duration:.3f} s"
        return response

    def _publish_diagnostics(self) -> None:
        hand, stats = self.hand, self.hand.stats
        with hand.locked():
            o = self.world.object_state()
            values = {
                "servo_on": str(hand.servo_on),
                "waiting_for_grasp": str(hand.frozen),
                "position_sets_sent": str(stats.position_sets_sent),
                "torque_frames_received": str(stats.received[codec.SetTorque]),
                "world_ticks": str(hand.ticks),
                "world_time": f"{self.world.time:.3f}",
                "object_dropped": str(o.dropped),
                "contacts": str(o.contacts),
            }
        status = DiagnosticStatus(name="blindgrasp_can_hand", hardware_id="emulated V4 + pybullet")
        status.level = DiagnosticStatus.WARN if o.dropped else DiagnosticStatus.OK
        status.message = "object dropped" if o.dropped else ("waiting for the grasp" if hand.frozen else "running")
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)

    def destroy_node(self) -> None:
        """Stop the hand, close the bus and the physics with the node."""
        self.hand.stop()
        self.bus.shutdown()
        self.world.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """``ros2 run blindgrasp_sim can_hand``."""
    run_node(CanHandNode, lambda _node, executor: executor.spin(), args)


if __name__ == "__main__":
    main()
