"""rosbag2 bags of trials without rosbag2: write MCAP (metadata.yaml version 9), read back to arrays.

Uses the rosbags library (toolchain.md). The writer takes serialized CDR bytes, as an rclpy
subscription with ``raw=True`` delivers them, so recording costs no deserialisation. Custom
blindgrasp_msgs types are registered from their installed ``.msg`` text, so the bag carries their
definitions and ``AnyReader`` can rebuild them anywhere. Trial metadata goes into custom_data, one
JSON-encoded value per key.

Reading matches topics by their last name component, so a namespaced bag or one from
``ros2 bag record`` (absolute topic names) reads the same way.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from blindgrasp_trials.trialdata import (
    FINGER_ORDER,
    ContactSeries,
    ControllerSeries,
    JointSeries,
    ObjectSeries,
    TrialData,
)

# The recorded topics (relative names as in docs/architecture.md) and their types.
TOPICS: dict[str, str] = {
    "joint_states": "sensor_msgs/msg/JointState",
    "effort_commands": "sensor_msgs/msg/JointState",
    "controller_state": "blindgrasp_msgs/msg/ControllerState",
    "object_state": "blindgrasp_msgs/msg/ObjectState",
    "contact_state": "blindgrasp_msgs/msg/ContactState",
    "/clock": "rosgraph_msgs/msg/Clock",
    # Not in the list, but cheap (1 Hz) and it carries the simulator's lockstep timeouts and
    # the controller's loop statistics: the evidence that a run was deterministic.
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}
CUSTOM_MESSAGES = ("FingertipContact", "ObjectState", "ContactState", "ControllerState")
METADATA_PREFIX = "blindgrasp."
_FOREVER = QosTime(sec=0, nsec=0)


def _bag_name(topic: str) -> str:
    return topic if topic.startswith("/") else "/" + topic


def msg_dir() -> Path:
    """Installed ``share/blindgrasp_msgs/msg`` (the .msg text is what rosbags registers)."""
    from ament_index_python.packages import (  # noqa: PLC0415 - ROS lookup only here
        PackageNotFoundError,
        get_package_share_directory,
    )

    try:
        return Path(get_package_share_directory("blindgrasp_msgs")) / "msg"
    except PackageNotFoundError:
        # The package's Python module is importable although its prefix is not on AMENT_PREFIX_PATH
        # (an ament_cmake package whose environment hooks were not applied): find share/ from it.
        import blindgrasp_msgs  # noqa: PLC0415

        for parent in Path(blindgrasp_msgs.__file__).absolute().parents:
            candidate = parent / "share" / "blindgrasp_msgs" / "msg"
            if candidate.is_dir():
                return candidate
        raise


def make_typestore(msgs: Path | None = None) -> Typestore:
    """Jazzy's standard types plus blindgrasp_msgs from their .msg files."""
    store = get_typestore(Stores.ROS2_JAZZY)
    directory = msgs or msg_dir()
    types: dict[str, Any] = {}
    for name in CUSTOM_MESSAGES:
        path = directory / f"{name}.msg"
        if not path.is_file():
            raise FileNotFoundError(f"{path} is missing: build blindgrasp_msgs first")
        types.update(get_types_from_msg(path.read_text(), f"blindgrasp_msgs/msg/{name}"))
    store.register(types)
    return store


def reliable_qos(depth: int = 10) -> Qos:
    """The offered QoS of the stack's publishers (RELIABLE, KEEP_LAST, volatile)."""
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=depth,
        reliability=QosReliability.RELIABLE,
        durability=QosDurability.VOLATILE,
        deadline=_FOREVER,
        lifespan=_FOREVER,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=_FOREVER,
        avoid_ros_namespace_conventions=False,
    )


class TrialBagWriter:
    """A rosbag2 directory being written: MCAP storage, metadata version 9, trial custom_data."""

    def __init__(
        self,
        path: Path | str,
        metadata: Mapping[str, Any] | None = None,
        topics: Mapping[str, str] | None = None,
        typestore: Typestore | None = None,
    ) -> None:
        self.path = Path(path)
        self.typestore = typestore or make_typestore()
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections = {}
        self.counts: dict[str, int] = {}
        for topic, msgtype in (topics or TOPICS).items():
            self._connections[topic] = self._writer.add_connection(
                _bag_name(topic), msgtype, typestore=self.typestore, offered_qos_profiles=[reliable_qos()]
            )
            self.counts[topic] = 0
        self.set_metadata(metadata or {})

    def set_metadata(self, metadata: Mapping[str, Any]) -> None:
        """Add or replace custom_data entries (JSON-encoded values); written at close()."""
        for key, value in metadata.items():
            self._writer.set_custom_data(METADATA_PREFIX + key, json.dumps(value))

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Append one serialized (CDR) message; ``timestamp_ns`` is the receive time."""
        self._writer.write(self._connections[topic], int(timestamp_ns), data)
        self.counts[topic] += 1

    def write_message(self, topic: str, timestamp_ns: int, message: object) -> None:
        """Serialize a rosbags message object and append it (for tests and offline conversion)."""
        self.write(topic, timestamp_ns, self.typestore.serialize_cdr(message, self._connections[topic].msgtype))

    def close(self) -> None:
        self._writer.close()

    def __enter__(self) -> TrialBagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_metadata(path: Path | str) -> dict[str, Any]:
    """The trial metadata (custom_data of metadata.yaml); keys not written by us stay plain strings."""
    meta_path = Path(path) / "metadata.yaml"
    if not meta_path.is_file():
        raise FileNotFoundError(f"{path} is not a rosbag2 directory (no metadata.yaml)")
    info = yaml.safe_load(meta_path.read_text()) or {}
    raw = (info.get("rosbag2_bagfile_information") or {}).get("custom_data") or {}
    custom: dict[str, Any] = {}
    for key, value in raw.items():
        if key.startswith(METADATA_PREFIX):
            try:
                custom[key[len(METADATA_PREFIX) :]] = json.loads(value)
            except (TypeError, ValueError):
                custom[key[len(METADATA_PREFIX) :]] = value
        else:
            custom[key] = value
    return custom


def _stamp(header: Any) -> float:
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


class _JointCollector:
    """Reorders JointState messages into driver order by name; drops malformed ones (counted)."""

    def __init__(self, names: tuple[str, ...]) -> None:
        self.index = {name: i for i, name in enumerate(names)}
        self.n = len(names)
        self.t: list[float] = []
        self.position: list[np.ndarray] = []
        self.velocity: list[np.ndarray] = []
        self.effort: list[np.ndarray] = []
        self.rejected = 0

    def add(self, msg: Any) -> None:
        names = list(msg.name)
        try:
            order = [self.index[name] for name in names]
        except KeyError:
            self.rejected += 1
            return
        if len(set(order)) != len(order) or len(order) != self.n:
            self.rejected += 1
            return
        self.t.append(_stamp(msg.header))
        for field, out in (("position", self.position), ("velocity", self.velocity), ("effort", self.effort)):
            values = np.asarray(getattr(msg, field), dtype=float)
            row = np.full(self.n, np.nan)
            if values.size == self.n:
                row[order] = values
            out.append(row)

    def series(self) -> JointSeries | None:
        if not self.t:
            return None
        return JointSeries(
            t=np.asarray(self.t),
            position=np.asarray(self.position),
            velocity=np.asarray(self.velocity),
            effort=np.asarray(self.effort),
        )


def _controller_series(msgs: list[Any]) -> ControllerSeries:
    def arr(field: str) -> np.ndarray:
        return np.asarray([np.asarray(getattr(m, field), dtype=float) for m in msgs], dtype=float)

    return ControllerSeries(
        t=np.asarray([_stamp(m.header) for m in msgs]),
        x=arr("x"),
        reference=arr("reference"),
        reference_goal=arr("reference_goal"),
        tolerance=arr("tolerance"),
        saturated=np.asarray([bool(m.saturated) for m in msgs]),
        mode=np.asarray([int(m.mode) for m in msgs], dtype=np.uint8),
        x_initial=arr("x_initial"),
    )


def _object_series(msgs: list[Any]) -> ObjectSeries:
    return ObjectSeries(
        t=np.asarray([_stamp(m.header) for m in msgs]),
        position=np.asarray([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for m in msgs]),
        quaternion=np.asarray(
            [[m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w] for m in msgs]
        ),
        held=np.asarray([bool(m.held) for m in msgs]),
        dropped=np.asarray([bool(m.dropped) for m in msgs]),
        drop_time=np.asarray([float(m.drop_time) for m in msgs]),
        contacts=np.asarray([int(m.contacts) for m in msgs], dtype=np.int64),
    )


def _contact_series(msgs: list[Any]) -> ContactSeries:
    n = len(msgs)
    in_contact = np.zeros((n, len(FINGER_ORDER)), dtype=bool)
    force = np.zeros((n, len(FINGER_ORDER)))
    slip = np.zeros((n, len(FINGER_ORDER)))
    for row, m in enumerate(msgs):
        for tip in m.fingertips:
            if tip.finger in FINGER_ORDER:
                k = FINGER_ORDER.index(tip.finger)
                in_contact[row, k] = bool(tip.in_contact)
                force[row, k] = float(tip.normal_force)
                slip[row, k] = float(tip.slip_speed)
    return ContactSeries(
        t=np.asarray([_stamp(m.header) for m in msgs]),
        in_contact=in_contact,
        normal_force=force,
        slip_speed=slip,
    )


def _sorted(msgs: list[Any], key: Any) -> list[Any]:
    # Receive order can differ from stamp order by a sample; the metrics want time order.
    return sorted(msgs, key=key)


def read_trial(path: Path | str, topics: Iterable[str] | None = None) -> TrialData:
    """Read a trial bag (ours or one from ``ros2 bag record``) into arrays."""
    from allegro_description import JOINT_NAMES  # noqa: PLC0415 - the one joint table

    path = Path(path)
    wanted = {t.lstrip("/") for t in (topics or TOPICS)}
    raw: dict[str, list[Any]] = {name: [] for name in wanted}
    metadata = read_metadata(path)
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic.rsplit("/", 1)[-1] in wanted or c.topic == "/clock"]
        counts = {c.topic: c.msgcount for c in reader.connections}
        for conn, _t, data in reader.messages(connections=conns):
            key = "clock" if conn.topic == "/clock" else conn.topic.rsplit("/", 1)[-1]
            raw.setdefault(key, []).append(reader.deserialize(data, conn.msgtype))

    joints = _JointCollector(JOINT_NAMES)
    for m in _sorted(raw.get("joint_states", []), lambda m: _stamp(m.header)):
        joints.add(m)
    commands = _JointCollector(JOINT_NAMES)
    for m in _sorted(raw.get("effort_commands", []), lambda m: _stamp(m.header)):
        commands.add(m)
    ctrl = _sorted(raw.get("controller_state", []), lambda m: _stamp(m.header))
    obj = _sorted(raw.get("object_state", []), lambda m: _stamp(m.header))
    contact = _sorted(raw.get("contact_state", []), lambda m: _stamp(m.header))
    clock = [float(m.clock.sec) + 1e-9 * float(m.clock.nanosec) for m in raw.get("clock", [])]
    diagnostics: dict[str, dict[str, str]] = {}
    for m in raw.get("diagnostics", []):  # receive order: the last status of each name wins
        for status in m.status:
            diagnostics[status.name] = {"message": status.message, **{kv.key: kv.value for kv in status.values}}
    counts["rejected_joint_states"] = joints.rejected
    counts["rejected_effort_commands"] = commands.rejected
    return TrialData(
        controller=_controller_series(ctrl) if ctrl else None,
        joints=joints.series(),
        commands=commands.series(),
        object=_object_series(obj) if obj else None,
        contacts=_contact_series(contact) if contact else None,
        clock=np.sort(np.asarray(clock)) if clock else None,
        metadata=metadata,
        message_counts=counts,
        diagnostics=diagnostics,
    )
