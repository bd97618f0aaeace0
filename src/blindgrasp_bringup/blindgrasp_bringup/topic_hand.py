"""The hand as the stack's topics present it: a ``Hand`` over ``joint_states`` and ``effort_commands``.

Whatever publishes ``joint_states`` and obeys ``effort_commands`` (the simulator node, the CAN
driver on a real hand, the emulated CAN hand's driver) becomes a :class:`allegro_description.hand.Hand`,
so a law written in Python closes the loop through ROS with ``close_loop`` as it does through the
in-process World or a CAN HandSession, without a node of its own::

    rclpy.init()
    hand = TopicHand("my_law")
    close_loop(hand, my_policy, cycles=333 * 10, timeout=1.0)
    hand.close()

A command is stamped with the stamp of the reading it answers (what the simulator's lockstep waits
for, as the controller node does) and named in driver order.
"""

from __future__ import annotations

import math
import time

import numpy as np
from builtin_interfaces.msg import Time
from numpy.typing import ArrayLike, NDArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from allegro_description.geometry import TORQUE_LIMIT
from allegro_description.hand import JointReading
from allegro_description.joints import JOINT_NAMES, NUM_JOINTS, NamedValuesError, in_driver_order
from blindgrasp_bringup.qos import CONTROL_QOS, STATE_QOS


class TopicHand:
    """A Hand on a node of its own: read() spins it until the next valid joint state, write() publishes torques."""

    def __init__(
        self,
        node_name: str = "topic_hand",
        *,
        context: Context | None = None,
        namespace: str = "",
        torque_limit: float = TORQUE_LIMIT,
    ) -> None:
        if not (math.isfinite(torque_limit) and torque_limit > 0.0):
            raise ValueError(f"torque_limit must be a finite number > 0, got {torque_limit}")
        self.torque_limit = torque_limit
        self.rejected = 0  # joint states that broke the topic contract (names, lengths, NaN)
        self.last_error = ""
        self._latest: tuple[JointReading, Time] | None = None
        self._answered: Time | None = None  # the header stamp of the last reading read
        self.node = Node(node_name, namespace=namespace, context=context)
        self._executor = SingleThreadedExecutor(context=self.node.context)
        self._executor.add_node(self.node)
        self._publisher = self.node.create_publisher(JointState, "effort_commands", STATE_QOS)
        self.node.create_subscription(JointState, "joint_states", self._on_state, CONTROL_QOS)

    def _on_state(self, msg: JointState) -> None:
        try:
            position = in_driver_order(msg.name, msg.position, "position")
            velocity = in_driver_order(msg.name, msg.velocity, "velocity")
            effort = in_driver_order(msg.name, msg.effort, "effort") if len(msg.effort) else np.zeros(NUM_JOINTS)
        except NamedValuesError as exc:
            self.rejected += 1
            self.last_error = f"joint state: {exc}"
            return
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        self._latest = JointReading(stamp, position, velocity, effort), msg.header.stamp

    def read(self, timeout: float = 0.0) -> JointReading | None:
        """Hand.read: the newest joint state not yet read, spinning the node up to `timeout` s for one."""
        deadline = time.monotonic() + max(0.0, timeout)
        while True:
            latest = self._latest
            if latest is not None:
                self._latest = None
                reading, self._answered = latest
                return reading
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return None
            self._executor.spin_once(timeout_sec=min(remaining, 0.05))

    def write(self, effort: ArrayLike) -> NDArray[np.float64]:
        """Hand.write: publish 16 torques [N·m] (driver order), clipped to torque_limit, stamped as the last reading.

        ValueError (nothing published) for a wrong shape, a non-finite value, or before any reading.
        """
        values = np.asarray(effort, dtype=np.float64)
        if values.shape != (NUM_JOINTS,) or not np.all(np.isfinite(values)):
            raise ValueError(f"effort must be {NUM_JOINTS} finite values")
        if self._answered is None:
            raise ValueError("no joint state read yet: a command answers a reading")
        applied = np.clip(values, -self.torque_limit, self.torque_limit)
        msg = JointState(name=list(JOINT_NAMES), effort=applied.tolist())
        msg.header.stamp = self._answered  # exactly the reading's stamp: what lockstep waits for
        self._publisher.publish(msg)
        return applied

    def close(self) -> None:
        """Destroy the hand's node (nothing is commanded any more: the hand's own command timeout takes over)."""
        self._executor.remove_node(self.node)
        self._executor.shutdown()
        self.node.destroy_node()
