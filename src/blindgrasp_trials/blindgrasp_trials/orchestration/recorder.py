"""An rclpy node that records the trial topics into a rosbag2 bag as raw CDR bytes.

Raw subscriptions (``raw=True``) hand over the serialized message, which is written unchanged:
no deserialisation in the hot path except /clock and object_state, whose few fields the runner
needs (simulated time for the progress bar, the start-up hold flag). Subscriptions are RELIABLE
with a deep queue so that a briefly busy recorder does not lose samples; the bag's receive
timestamps are wall time, as ``ros2 bag record`` writes them.
"""

from __future__ import annotations

import struct
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from blindgrasp_msgs.msg import ContactState, ControllerState, ObjectState, TactileContacts
from blindgrasp_trials.bags.bagfile import TOPICS, TrialBagWriter

MSG_CLASSES = {
    "sensor_msgs/msg/JointState": JointState,
    "blindgrasp_msgs/msg/ControllerState": ControllerState,
    "blindgrasp_msgs/msg/ObjectState": ObjectState,
    "blindgrasp_msgs/msg/ContactState": ContactState,
    "rosgraph_msgs/msg/Clock": Clock,
    "diagnostic_msgs/msg/DiagnosticArray": DiagnosticArray,
    "geometry_msgs/msg/PoseStamped": PoseStamped,
    "blindgrasp_msgs/msg/TactileContacts": TactileContacts,
}
RECORD_QOS = QoSProfile(depth=2000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)


def header_stamp(data: bytes) -> float:
    """header.stamp [s] of a serialized message that starts with a std_msgs/Header, without deserialising.

    CDR: 4 bytes of encapsulation (byte 1: 0 big-, 1 little-endian), then int32 sec, uint32 nanosec.
    """
    order = "<" if data[1] & 1 else ">"
    sec, nanosec = struct.unpack_from(order + "iI", data, 4)
    return sec + 1e-9 * nanosec


class BagRecorder(Node):
    """Subscribes to every topic of TOPICS and appends each message to the bag.

    With ``writer`` None the node only joins the graph (the runner checks the domain with it first);
    ``record_into`` then subscribes.
    """

    def __init__(self, writer: TrialBagWriter | None, **kwargs: object) -> None:
        super().__init__("blindgrasp_trial_recorder", **kwargs)  # type: ignore[arg-type]
        self.writer: TrialBagWriter | None = None
        self.sim_time: float | None = None
        self._object_raw: bytes | None = None
        self._object_read: tuple[bytes | None, bool | None, bool] = (None, None, False)
        self.object_stamp = -1.0  # header stamp of the newest object_state [s]
        self.controller_stamp = -1.0  # header stamp of the newest controller_state [s]
        self.last_controller_stamp: float | None = None
        # With watch_controller set, each controller_state is also read for its mode and event (the
        # take-grasp sequence waits for HOLD); off by default, the hot path stays raw.
        self.watch_controller = False
        self.controller_mode = -1
        self.controller_event = ""  # the latest non-empty ControllerState.event
        self._subs: list[object] = []
        if writer is not None:
            self.record_into(writer)

    def _object(self) -> tuple[bool | None, bool]:
        """(held, dropped) of the newest object_state: (None, False) before the first."""
        raw, held, dropped = self._object_read
        if raw is not self._object_raw and self._object_raw is not None:
            msg = deserialize_message(self._object_raw, ObjectState)
            self._object_read = (self._object_raw, bool(msg.held), bool(msg.dropped))
            _, held, dropped = self._object_read
        return held, dropped

    @property
    def object_held(self) -> bool | None:
        """Whether the newest object_state says the object is held (None before the first)."""
        return self._object()[0]

    @property
    def object_dropped(self) -> bool:
        """Whether the newest object_state says the object dropped."""
        return self._object()[1]

    def record_into(self, writer: TrialBagWriter) -> None:
        """Subscribe to the trial topics, appending every message to writer."""
        if self.writer is not None:
            raise RuntimeError("the recorder already records")
        self.writer = writer
        for topic, msgtype in TOPICS.items():
            self._subs.append(
                self.create_subscription(MSG_CLASSES[msgtype], topic, self._callback(topic), RECORD_QOS, raw=True)
            )

    def _callback(self, topic: str):  # noqa: ANN202 - a closure per topic
        assert self.writer is not None
        write = self.writer.write
        if topic == "/clock":

            def on_clock(data: bytes) -> None:
                write(topic, time.time_ns(), data)
                self.sim_time = header_stamp(data)  # a Clock's CDR starts with its Time, as a Header does

            return on_clock
        if topic == "object_state":

            def on_object(data: bytes) -> None:
                write(topic, time.time_ns(), data)
                self.object_stamp = header_stamp(data)
                self._object_raw = data  # read when asked (a few times a second), not on each tick

            return on_object

        if topic == "controller_state":

            def on_controller(data: bytes) -> None:
                write(topic, time.time_ns(), data)
                self.controller_stamp = header_stamp(data)
                if self.watch_controller:
                    msg = deserialize_message(data, ControllerState)
                    self.controller_mode = int(msg.mode)
                    if msg.event:
                        self.controller_event = str(msg.event)

            return on_controller

        def on_message(data: bytes) -> None:
            write(topic, time.time_ns(), data)

        return on_message

    def caught_up(self, sim_time: float) -> bool:
        """Whether /clock and object_state of the tick at sim_time [s] have arrived."""
        return self.sim_time is not None and self.sim_time >= sim_time - 1e-9 and self.object_stamp >= sim_time - 1e-9
