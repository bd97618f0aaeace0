"""rosbag2 bags of trials without rosbag2: write MCAP (metadata.yaml version 9), read back to arrays.

Uses the rosbags library (toolchain.md). The writer takes serialized CDR bytes, as an rclpy
subscription with ``raw=True`` delivers them, so recording costs no deserialisation. Custom
blindgrasp_msgs types are registered from their installed ``.msg`` text, so the bag carries their
definitions and ``AnyReader`` can rebuild them anywhere. Trial metadata goes into custom_data, one
JSON-encoded value per key.

Reading matches topics by their last name component, so a namespaced bag or one from
``ros2 bag record`` (absolute topic names) reads the same way. It streams: one message is
deserialized at a time and its needed fields are copied into NumPy arrays sized from the bag's
message counts.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from io import StringIO
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import yaml
from numpy.typing import DTypeLike, NDArray
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore
from ruamel.yaml import YAML

from blindgrasp_trials.bags.trialdata import (
    FINGER_ORDER,
    ContactSeries,
    ControllerSeries,
    JointSeries,
    MeasuredPoseSeries,
    ObjectSeries,
    TactileSeries,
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
    # The sensing inputs of the task frame (docs/architecture.md): a camera/mocap pose, tactile contacts.
    "object_pose": "geometry_msgs/msg/PoseStamped",
    "tactile_contacts": "blindgrasp_msgs/msg/TactileContacts",
}
CUSTOM_MESSAGES = ("FingertipContact", "ObjectState", "ContactState", "ControllerState", "TactileContact",
                   "TactileContacts")  # fmt: skip
METADATA_PREFIX = "blindgrasp."
ROS_DISTRO = "jazzy"  # what Jazzy's recorder writes as ros_distro (rosbags writes "rosbags")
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


def _with_distro(text: str, nested: bool) -> str:
    """The metadata YAML of rosbags' Writer with ros_distro set to ROS_DISTRO, dumped as rosbags dumps it."""
    dumper = YAML(typ="safe")
    dumper.default_flow_style = False
    data = dumper.load(text)
    (data["rosbag2_bagfile_information"] if nested else data)["ros_distro"] = ROS_DISTRO
    out = StringIO()
    dumper.dump(data, out)
    return out.getvalue()


class _JazzyMcapWriter(McapWriter):
    """MCAP storage whose embedded rosbag2 metadata names ROS_DISTRO."""

    def close(self, version: int, metadata: str) -> None:
        super().close(version, _with_distro(metadata, nested=False).strip())


class _JazzyWriter(Writer):
    """The Writer of rosbags, but ros_distro is ROS_DISTRO in metadata.yaml and in the MCAP file."""

    STORAGE_PLUGINS: ClassVar[Mapping[StoragePlugin, type[Any]]] = {
        **Writer.STORAGE_PLUGINS,
        StoragePlugin.MCAP: _JazzyMcapWriter,
    }

    def close(self) -> None:
        super().close()
        tmp = self.metapath.with_suffix(".yaml.tmp")
        tmp.write_text(_with_distro(self.metapath.read_text("utf8"), nested=True), "utf8")
        tmp.replace(self.metapath)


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
        self._writer = _JazzyWriter(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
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


def object_state_message(
    types: Mapping[str, Any],
    header: Any,
    position: Iterable[float],
    quaternion: Iterable[float],
    *,
    held: bool,
    dropped: bool = False,
    drop_time: float = -1.0,
    contacts: int = 3,
) -> Any:
    """A blindgrasp_msgs/ObjectState of the typestore's types (the twist zero): for bags written without ROS."""
    (x, y, z), (qx, qy, qz, qw) = (float(v) for v in position), (float(v) for v in quaternion)
    vector = types["geometry_msgs/msg/Vector3"]
    return types["blindgrasp_msgs/msg/ObjectState"](
        header=header,
        pose=types["geometry_msgs/msg/Pose"](
            position=types["geometry_msgs/msg/Point"](x=x, y=y, z=z),
            orientation=types["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
        ),
        twist=types["geometry_msgs/msg/Twist"](linear=vector(x=0.0, y=0.0, z=0.0), angular=vector(x=0.0, y=0.0, z=0.0)),
        held=held,
        dropped=dropped,
        drop_time=drop_time,
        contacts=contacts,
    )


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


class _Columns:
    """NumPy columns filled one row per message; sized from the bag's count, grown if it was low.

    Every table has the time column t [s] first (sorted on in arrays()); the others are given.
    """

    def __init__(self, capacity: int, **columns: tuple[tuple[int, ...], DTypeLike, Any]) -> None:
        columns = {"t": ((), np.float64, 0.0), **columns}
        self.n = 0
        self._spec = columns  # name: (row shape, dtype, fill value)
        self.data: dict[str, NDArray[Any]] = {
            name: np.full((max(capacity, 1), *shape), fill, dtype=dtype)
            for name, (shape, dtype, fill) in columns.items()
        }

    def row(self) -> int:
        """Index of a new row (its columns hold the fill values)."""
        capacity = len(self.data["t"])
        if self.n == capacity:
            for name, (shape, dtype, fill) in self._spec.items():
                grown = np.full((2 * capacity, *shape), fill, dtype=dtype)
                grown[:capacity] = self.data[name]
                self.data[name] = grown
        self.n += 1
        return self.n - 1

    def stamped_row(self, header: Any) -> tuple[int, dict[str, NDArray[Any]]]:
        """A new row with t set from a std_msgs/Header stamp: (its index, the columns)."""
        i = self.row()
        self.data["t"][i] = _stamp(header)
        return i, self.data

    def arrays(self) -> dict[str, NDArray[Any]]:
        """The filled rows in time order (stable: equal stamps keep their receive order)."""
        out = {name: col[: self.n] if len(col) == self.n else col[: self.n].copy() for name, col in self.data.items()}
        self.data = {}
        t = out["t"]
        if t.size > 1 and not np.all(t[1:] >= t[:-1]):
            order = np.argsort(t, kind="stable")
            for name in out:
                out[name] = out[name][order]
        return out


def _pose_into(cols: dict[str, NDArray[Any]], i: int, pose: Any) -> None:
    """A geometry_msgs/Pose into row i of the position and quaternion (x, y, z, w) columns."""
    p, q = pose.position, pose.orientation
    cols["position"][i] = (p.x, p.y, p.z)
    cols["quaternion"][i] = (q.x, q.y, q.z, q.w)


class _JointCollector:
    """Reorders JointState messages into driver order by name; drops malformed ones (counted)."""

    def __init__(self, names: tuple[str, ...], capacity: int) -> None:
        self.index = {name: i for i, name in enumerate(names)}
        self.n = len(names)
        row = ((self.n,), np.float64, np.nan)
        self.columns = _Columns(capacity, position=row, velocity=row, effort=row)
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
        i, cols = self.columns.stamped_row(msg.header)
        for field in ("position", "velocity", "effort"):
            values = np.asarray(getattr(msg, field), dtype=float)
            if values.size == self.n:
                cols[field][i, order] = values

    def series(self) -> JointSeries | None:
        if self.columns.n == 0:
            return None
        return JointSeries(**self.columns.arrays())


class _ControllerCollector:
    """ControllerState fields the metrics and plots use."""

    def __init__(self, capacity: int) -> None:
        six = ((6,), np.float64, np.nan)
        self.columns = _Columns(
            capacity,
            x=six,
            reference=six,
            reference_goal=six,
            tolerance=six,
            saturated=((), np.bool_, False),
            mode=((), np.uint8, 0),
            x_initial=six,
            cycle=((), np.int64, 0),
            attitude_base=((4,), np.float64, np.nan),
        )

    def add(self, msg: Any) -> None:
        i, cols = self.columns.stamped_row(msg.header)
        for field in ("x", "reference", "reference_goal", "tolerance", "x_initial"):
            cols[field][i] = np.asarray(getattr(msg, field), dtype=float)
        cols["saturated"][i] = bool(msg.saturated)
        cols["mode"][i] = int(msg.mode)
        cols["cycle"][i] = int(msg.cycle)
        base = getattr(msg, "attitude_base", None)  # bags of before the field: γ_a in the palm frame
        cols["attitude_base"][i] = (0.0, 0.0, 0.0, 1.0) if base is None else (base.x, base.y, base.z, base.w)

    def series(self) -> ControllerSeries | None:
        return ControllerSeries(**self.columns.arrays()) if self.columns.n else None


class _ObjectCollector:
    def __init__(self, capacity: int) -> None:
        self.columns = _Columns(
            capacity,
            position=((3,), np.float64, np.nan),
            quaternion=((4,), np.float64, np.nan),
            held=((), np.bool_, False),
            dropped=((), np.bool_, False),
            drop_time=((), np.float64, np.nan),
            contacts=((), np.int64, 0),
        )

    def add(self, msg: Any) -> None:
        i, cols = self.columns.stamped_row(msg.header)
        _pose_into(cols, i, msg.pose)
        cols["held"][i] = bool(msg.held)
        cols["dropped"][i] = bool(msg.dropped)
        cols["drop_time"][i] = float(msg.drop_time)
        cols["contacts"][i] = int(msg.contacts)

    def series(self) -> ObjectSeries | None:
        return ObjectSeries(**self.columns.arrays()) if self.columns.n else None


class _ContactCollector:
    def __init__(self, capacity: int) -> None:
        four = (len(FINGER_ORDER),)
        self.columns = _Columns(
            capacity,
            in_contact=(four, np.bool_, False),
            normal_force=(four, np.float64, 0.0),
            slip_speed=(four, np.float64, 0.0),
        )

    def add(self, msg: Any) -> None:
        i, cols = self.columns.stamped_row(msg.header)
        for tip in msg.fingertips:
            if tip.finger in FINGER_ORDER:
                k = FINGER_ORDER.index(tip.finger)
                cols["in_contact"][i, k] = bool(tip.in_contact)
                cols["normal_force"][i, k] = float(tip.normal_force)
                cols["slip_speed"][i, k] = float(tip.slip_speed)

    def series(self) -> ContactSeries | None:
        return ContactSeries(**self.columns.arrays()) if self.columns.n else None


class _PoseCollector:
    """object_pose (geometry_msgs/PoseStamped)."""

    def __init__(self, capacity: int) -> None:
        self.columns = _Columns(
            capacity,
            position=((3,), np.float64, np.nan),
            quaternion=((4,), np.float64, np.nan),
        )
        self.frames: dict[str, None] = {}

    def add(self, msg: Any) -> None:
        i, cols = self.columns.stamped_row(msg.header)
        _pose_into(cols, i, msg.pose)
        self.frames.setdefault(str(msg.header.frame_id))

    def series(self) -> MeasuredPoseSeries | None:
        return MeasuredPoseSeries(**self.columns.arrays(), frame_id=tuple(self.frames)) if self.columns.n else None


class _TactileCollector:
    """tactile_contacts (blindgrasp_msgs/TactileContacts): fingers in FINGER_ORDER, unknown names ignored."""

    def __init__(self, capacity: int) -> None:
        four = (len(FINGER_ORDER),)
        self.columns = _Columns(
            capacity,
            valid=(four, np.bool_, False),
            point=((*four, 3), np.float64, np.nan),
            normal_force=(four, np.float64, np.nan),
        )

    def add(self, msg: Any) -> None:
        i, cols = self.columns.stamped_row(msg.header)
        for contact in msg.contacts:
            if contact.finger in FINGER_ORDER:
                k = FINGER_ORDER.index(contact.finger)
                cols["valid"][i, k] = bool(contact.valid)
                cols["normal_force"][i, k] = float(contact.normal_force)
                if contact.valid:
                    cols["point"][i, k] = (contact.point.x, contact.point.y, contact.point.z)

    def series(self) -> TactileSeries | None:
        return TactileSeries(**self.columns.arrays()) if self.columns.n else None


class _ClockCollector:
    def __init__(self, capacity: int) -> None:
        self.columns = _Columns(capacity)

    def add(self, msg: Any) -> None:
        self.columns.data["t"][self.columns.row()] = float(msg.clock.sec) + 1e-9 * float(msg.clock.nanosec)

    def series(self) -> NDArray[np.float64] | None:
        return self.columns.arrays()["t"] if self.columns.n else None


class _DiagnosticsCollector:
    """The last status of each name, in receive order."""

    def __init__(self, capacity: int) -> None:
        self.last: dict[str, dict[str, str]] = {}

    def add(self, msg: Any) -> None:
        for status in msg.status:
            self.last[status.name] = {"message": status.message, **{kv.key: kv.value for kv in status.values}}


def _topic_key(topic: str) -> str:
    return "clock" if topic == "/clock" else topic.rsplit("/", 1)[-1]


def read_trial(path: Path | str, topics: Iterable[str] | None = None) -> TrialData:
    """Read a trial bag (ours or one from ``ros2 bag record``) into arrays, one message at a time."""
    from allegro_description import JOINT_NAMES  # noqa: PLC0415 - the one joint table

    path = Path(path)
    wanted = {t.lstrip("/") for t in (topics or TOPICS)}
    metadata = read_metadata(path)
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic.rsplit("/", 1)[-1] in wanted or c.topic == "/clock"]
        counts = {c.topic: c.msgcount for c in reader.connections}
        sizes: dict[str, int] = {}
        for c in conns:
            sizes[_topic_key(c.topic)] = sizes.get(_topic_key(c.topic), 0) + int(c.msgcount)
        joints = _JointCollector(JOINT_NAMES, sizes.get("joint_states", 0))
        commands = _JointCollector(JOINT_NAMES, sizes.get("effort_commands", 0))
        ctrl = _ControllerCollector(sizes.get("controller_state", 0))
        obj = _ObjectCollector(sizes.get("object_state", 0))
        contact = _ContactCollector(sizes.get("contact_state", 0))
        clock = _ClockCollector(sizes.get("clock", 0))
        pose = _PoseCollector(sizes.get("object_pose", 0))
        tactile = _TactileCollector(sizes.get("tactile_contacts", 0))
        diagnostics = _DiagnosticsCollector(0)
        collectors: dict[str, Any] = {
            "joint_states": joints,
            "effort_commands": commands,
            "controller_state": ctrl,
            "object_state": obj,
            "contact_state": contact,
            "clock": clock,
            "diagnostics": diagnostics,
            "object_pose": pose,
            "tactile_contacts": tactile,
        }
        for conn, _t, data in reader.messages(connections=conns):
            collector = collectors.get(_topic_key(conn.topic))
            if collector is not None:
                collector.add(reader.deserialize(data, conn.msgtype))
    counts["rejected_joint_states"] = joints.rejected
    counts["rejected_effort_commands"] = commands.rejected
    return TrialData(
        controller=ctrl.series(),
        joints=joints.series(),
        commands=commands.series(),
        object=obj.series(),
        contacts=contact.series(),
        clock=clock.series(),
        measured_pose=pose.series(),
        tactile=tactile.series(),
        metadata=metadata,
        message_counts=counts,
        diagnostics=diagnostics.last,
    )
