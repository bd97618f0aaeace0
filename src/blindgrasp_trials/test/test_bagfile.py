from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader

from blindgrasp_trials.analysis.metrics import compute_metrics
from blindgrasp_trials.bags.bagfile import read_metadata, read_trial

DT = 0.003


def assert_groups(data, *groups: str) -> None:
    """Each named group of the trial (data.<group>) was read from the bag."""
    missing = [group for group in groups if getattr(data, group) is None]
    assert not missing, f"not read from the bag: {missing}"


def test_bag_is_mcap_version_9_with_custom_data(tmp_path: Path, synthetic_bag) -> None:
    bag = tmp_path / "bag"
    synthetic_bag(bag, ticks=50)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9
    assert meta["storage_identifier"] == "mcap"
    assert meta["custom_data"]["blindgrasp.scenario"] == '"sphere"'
    assert list(bag.glob("*.mcap"))
    assert read_metadata(bag) == {"scenario": "sphere", "controller": "proposed", "mass": 0.2, "reference_time": 0.3}
    topics = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert topics == {"/joint_states": 50, "/effort_commands": 50, "/controller_state": 50, "/object_state": 50,
                      "/contact_state": 50, "/clock": 50, "/diagnostics": 1}  # fmt: skip


def test_any_reader_rebuilds_the_custom_types_from_the_bag(tmp_path: Path, synthetic_bag) -> None:
    bag = tmp_path / "bag"
    synthetic_bag(bag, ticks=20)
    # A plain AnyReader with no typestore of ours: the definitions come from the bag itself.
    with AnyReader([bag]) as reader:
        conn = next(c for c in reader.connections if c.topic == "/controller_state")
        msgs = [reader.deserialize(raw, conn.msgtype) for _, _, raw in reader.messages(connections=[conn])]
    assert len(msgs) == 20
    assert msgs[5].controller == "proposed"
    assert msgs[5].cycle == 5
    assert msgs[5].internal_force_gain == 80.0


def test_round_trip_to_arrays_and_metrics(tmp_path: Path, synthetic_bag) -> None:
    bag = tmp_path / "bag"
    synthetic_bag(bag, reverse_names=True)
    data = read_trial(bag)
    assert_groups(data, "controller", "joints", "commands", "object", "contacts", "clock")
    assert data.controller.t.size == 400
    np.testing.assert_allclose(data.controller.t[:3], [0.0, DT, 2 * DT], atol=1e-9)
    # Joint states were published in reversed name order: read back in driver order.
    np.testing.assert_allclose(data.joints.position[10], 0.1 + np.arange(16))
    np.testing.assert_allclose(data.commands.effort[10], 0.1 * (0.1 + np.arange(16)))
    assert np.all(data.contacts.in_contact[:, [0, 1, 3]])
    assert not np.any(data.contacts.in_contact[:, 2])
    assert data.metadata["reference_time"] == 0.3
    m = compute_metrics(data)
    assert m["reference_time"] == 0.3
    assert m["virtual_frame"]["axes"]["yaw"]["first_in_tolerance"] == pytest.approx(0.2 * np.log(10), abs=DT)
    # The object turns exactly like the frame here, so both judgements agree.
    assert m["object"]["settling_time"] == pytest.approx(m["virtual_frame"]["settling_time"], abs=DT)
    assert m["min_contacts"] == 3
    assert m["dropped"] is False
    assert data.diagnostics["blindgrasp_sim"]["lockstep_timeouts"] == "0"


def test_hardware_style_bag_without_ground_truth(tmp_path: Path, synthetic_bag) -> None:
    bag = tmp_path / "bag"
    synthetic_bag(bag, with_truth=False)
    data = read_trial(bag)
    assert data.object is None
    assert data.contacts is None
    m = compute_metrics(data)
    assert m["object"] is None
    assert m["dropped"] is None
    assert m["torque"]["source"] == "joint_states.effort"
    assert m["virtual_frame"]["settling_time"] is not None


def test_not_a_bag_is_a_clear_error(tmp_path: Path, synthetic_bag) -> None:
    with pytest.raises(FileNotFoundError, match=r"metadata\.yaml"):
        read_trial(tmp_path)


def test_metadata_names_jazzy_as_the_ros_distro(tmp_path: Path, synthetic_bag) -> None:
    from rosbags.rosbag2 import Reader

    bag = tmp_path / "bag"
    synthetic_bag(bag, ticks=5)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["ros_distro"] == "jazzy"
    assert meta["version"] == 9
    assert meta["custom_data"]["blindgrasp.mass"] == "0.2"
    with Reader(bag) as reader:
        assert reader.ros_distro == "jazzy"
        assert reader.message_count == 5 * 6 + 1
    # The copy of the metadata inside the MCAP file says the same.
    mcap = next(bag.glob("*.mcap")).read_bytes()
    assert b"ros_distro: jazzy" in mcap
    assert b"ros_distro: rosbags" not in mcap


def _read_trial_in_memory(path: Path) -> dict[str, Any]:
    """The reader before streaming (every message deserialized first), as a reference for the arrays."""
    from rosbags.typesys import Stores, get_typestore

    from allegro_description import JOINT_NAMES

    def stamp(m: Any) -> float:
        return float(m.header.stamp.sec) + 1e-9 * float(m.header.stamp.nanosec)

    raw: dict[str, list[Any]] = {}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, _t, data in reader.messages(connections=reader.connections):
            key = "clock" if conn.topic == "/clock" else conn.topic.rsplit("/", 1)[-1]
            raw.setdefault(key, []).append(reader.deserialize(data, conn.msgtype))
    out: dict[str, Any] = {}
    for topic in ("joint_states", "effort_commands"):
        rows: dict[str, list[Any]] = {"t": [], "position": [], "velocity": [], "effort": []}
        rejected = 0
        for m in sorted(raw.get(topic, []), key=stamp):
            if sorted(m.name) != sorted(JOINT_NAMES):
                rejected += 1
                continue
            order = [JOINT_NAMES.index(n) for n in m.name]
            rows["t"].append(stamp(m))
            for field in ("position", "velocity", "effort"):
                values, row = np.asarray(getattr(m, field), dtype=float), np.full(16, np.nan)
                if values.size == 16:
                    row[order] = values
                rows[field].append(row)
        out[topic] = {k: np.asarray(v) for k, v in rows.items()}
        out[f"rejected_{topic}"] = rejected
    ctrl = sorted(raw["controller_state"], key=stamp)
    out["controller_state"] = {
        "t": np.asarray([stamp(m) for m in ctrl]),
        **{f: np.asarray([np.asarray(getattr(m, f), dtype=float) for m in ctrl]) for f in
           ("x", "reference", "reference_goal", "tolerance", "x_initial")},
        "saturated": np.asarray([bool(m.saturated) for m in ctrl]),
        "mode": np.asarray([int(m.mode) for m in ctrl], dtype=np.uint8),
    }  # fmt: skip
    obj = sorted(raw["object_state"], key=stamp)
    out["object_state"] = {
        "t": np.asarray([stamp(m) for m in obj]),
        "position": np.asarray([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for m in obj]),
        "quaternion": np.asarray([[m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
                                   m.pose.orientation.w] for m in obj]),
        "held": np.asarray([bool(m.held) for m in obj]),
        "contacts": np.asarray([int(m.contacts) for m in obj], dtype=np.int64),
    }  # fmt: skip
    contact = sorted(raw["contact_state"], key=stamp)
    force = np.zeros((len(contact), 4))
    for row, m in enumerate(contact):
        for tip in m.fingertips:
            force[row, ("index", "middle", "ring", "thumb").index(tip.finger)] = tip.normal_force
    out["contact_state"] = {"t": np.asarray([stamp(m) for m in contact]), "normal_force": force}
    out["clock"] = np.sort([float(m.clock.sec) + 1e-9 * float(m.clock.nanosec) for m in raw["clock"]])
    return out


def _shuffled_bag(path: Path, synthetic_bag) -> None:
    """A synthetic trial received partly out of stamp order, with two malformed joint states."""
    from blindgrasp_trials.bags.bagfile import TOPICS, TrialBagWriter, make_typestore

    source = path.parent / "source"
    synthetic_bag(source, ticks=120, reverse_names=True)
    store = make_typestore()
    rng = np.random.default_rng(3)
    with AnyReader([source]) as reader:
        rows = [(c.topic if c.topic in TOPICS else c.topic.lstrip("/"), t, bytes(d))
                for c, t, d in reader.messages(connections=reader.connections)]  # fmt: skip
    blobs: dict[str, list[bytes]] = {}
    for topic, _, data in rows:
        blobs.setdefault(topic, []).append(data)
    for seq in blobs.values():  # neighbours swapped: received one sample late
        for k in range(0, len(seq) - 1, 2):
            if rng.random() < 0.4:
                seq[k], seq[k + 1] = seq[k + 1], seq[k]
    with TrialBagWriter(path, {"reference_time": 0.3}, typestore=store) as bag:
        for topic, t, _ in rows:
            bag.write(topic, t, blobs[topic].pop(0))
        T = store.types
        header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=5), frame_id="")
        for names in (["joint_0.0"] * 16, ["nope"]):
            msg = T["sensor_msgs/msg/JointState"](header=header, name=names, position=np.zeros(len(names)),
                                                  velocity=np.zeros(0), effort=np.zeros(0))  # fmt: skip
            bag.write_message("joint_states", rows[-1][1] + 1, msg)


def test_streamed_arrays_equal_the_in_memory_reading(tmp_path: Path, synthetic_bag) -> None:
    bag = tmp_path / "bag"
    _shuffled_bag(bag, synthetic_bag)
    data = read_trial(bag)
    ref = _read_trial_in_memory(bag)
    assert_groups(data, "joints", "commands", "controller", "object", "contacts")
    assert data.joints.t.size == 120
    assert data.message_counts["rejected_joint_states"] == ref["rejected_joint_states"] == 2
    for series, name in ((data.joints, "joint_states"), (data.commands, "effort_commands")):
        for field in ("t", "position", "velocity", "effort"):
            np.testing.assert_array_equal(getattr(series, field), ref[name][field])
    for field, value in ref["controller_state"].items():
        np.testing.assert_array_equal(getattr(data.controller, field), value)
        assert getattr(data.controller, field).dtype == value.dtype
    np.testing.assert_array_equal(data.controller.cycle, np.arange(120))
    for field, value in ref["object_state"].items():
        np.testing.assert_array_equal(getattr(data.object, field), value)
    np.testing.assert_array_equal(data.contacts.t, ref["contact_state"]["t"])
    np.testing.assert_array_equal(data.contacts.normal_force, ref["contact_state"]["normal_force"])
    np.testing.assert_array_equal(data.clock, ref["clock"])
    assert np.all(np.diff(data.controller.t) > 0)
    with AnyReader([bag]) as reader:  # the bag really was received out of stamp order
        conn = next(c for c in reader.connections if c.topic == "/controller_state")
        stamps = [reader.deserialize(d, conn.msgtype).header.stamp.nanosec for _, _, d in reader.messages([conn])]
    assert np.any(np.diff(stamps) < 0)
    assert data.diagnostics["blindgrasp_sim"]["lockstep_timeouts"] == "0"


def test_reading_holds_one_deserialized_message_at_a_time(tmp_path: Path, synthetic_bag, monkeypatch) -> None:
    import weakref

    bag = tmp_path / "bag"
    synthetic_bag(bag, ticks=60)
    alive = [0]
    most = [0]
    original = AnyReader.deserialize

    def counting(self: AnyReader, rawdata: bytes, typename: str) -> object:
        msg = original(self, rawdata, typename)
        alive[0] += 1
        most[0] = max(most[0], alive[0])
        weakref.finalize(msg, lambda: alive.__setitem__(0, alive[0] - 1))
        return msg

    monkeypatch.setattr(AnyReader, "deserialize", counting)
    data = read_trial(bag)
    assert data.controller is not None
    assert data.controller.t.size == 60
    assert most[0] <= 2  # the message being copied (and at most the previous one, not yet collected)


def test_sensing_inputs_are_recorded_and_read_back(tmp_path: Path, synthetic_bag) -> None:
    from blindgrasp_trials.bags.bagfile import TOPICS

    assert TOPICS["object_pose"] == "geometry_msgs/msg/PoseStamped"
    assert TOPICS["tactile_contacts"] == "blindgrasp_msgs/msg/TactileContacts"
    bag = tmp_path / "bag"
    synthetic_bag(bag, ticks=200, with_sensors=True)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    topics = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert topics["/object_pose"] == 18  # every 11th tick from tick 10
    assert topics["/tactile_contacts"] == 200
    with AnyReader([bag]) as reader:  # the custom type's definition travels in the bag
        conn = next(c for c in reader.connections if c.topic == "/tactile_contacts")
        first = reader.deserialize(next(reader.messages(connections=[conn]))[2], conn.msgtype)
    assert [c.finger for c in first.contacts] == ["thumb", "ring", "index", "middle"]

    data = read_trial(bag)
    pose = data.measured_pose
    assert pose is not None
    assert pose.t.size == 18
    # Stamped with the measurement time (10 ticks before publication), not the arrival.
    np.testing.assert_allclose(pose.t, (np.arange(18) * 11) * DT, atol=1e-9)
    np.testing.assert_allclose(pose.position[:, 0], -0.001)
    assert pose.frame_id == ("palm_link",)
    yaw = 2 * np.arctan2(pose.quaternion[:, 2], pose.quaternion[:, 3])
    assert data.object is not None
    truth = 2 * np.arctan2(data.object.quaternion[:, 2], data.object.quaternion[:, 3])
    np.testing.assert_allclose(yaw, np.interp(pose.t, data.object.t, truth), atol=1e-9)

    tactile = data.tactile
    assert tactile is not None
    assert tactile.t.size == 200
    np.testing.assert_allclose(np.diff(tactile.t), DT, atol=1e-9)
    # Columns in FINGER_ORDER (index, middle, ring, thumb) whatever the message's order.
    assert tactile.valid.all(axis=0).tolist() == [True, True, False, True]
    assert not tactile.valid[:, 2].any()
    np.testing.assert_array_equal(tactile.point[:, [0, 1, 3], 2], 0.012)
    assert np.isnan(tactile.point[:, 2]).all()  # not valid: no point
    np.testing.assert_array_equal(tactile.normal_force[:, [0, 1, 3]], 1.5)


def test_bags_without_the_sensing_inputs_read_as_before(tmp_path: Path, synthetic_bag) -> None:
    bag = tmp_path / "bag"
    synthetic_bag(bag, ticks=50)  # written without object_pose and tactile_contacts, as older bags are
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    names = {t["topic_metadata"]["name"] for t in meta["topics_with_message_count"]}
    assert "/object_pose" not in names
    assert "/tactile_contacts" not in names
    data = read_trial(bag)
    assert data.measured_pose is None
    assert data.tactile is None
    assert data.controller is not None
    assert data.controller.t.size == 50
    # A hardware-style bag (joint states and controller state only).
    hw = tmp_path / "hw"
    synthetic_bag(hw, ticks=50, with_truth=False)
    assert read_trial(hw).measured_pose is None


def test_an_object_state_message_reads_back_as_written(tmp_path: Path) -> None:
    from blindgrasp_trials.bags.bagfile import TrialBagWriter, make_typestore, object_state_message

    store = make_typestore()
    T = store.types
    header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=2, nanosec=500_000_000), frame_id="")
    quat = (0.0, 0.0, np.sin(0.1), np.cos(0.1))
    msg = object_state_message(T, header, (0.01, -0.02, 0.1), quat, held=True, dropped=True, drop_time=2.4, contacts=2)
    assert (msg.twist.linear.x, msg.twist.angular.z) == (0.0, 0.0)
    bag = tmp_path / "bag"
    with TrialBagWriter(bag, {}, typestore=store) as writer:
        writer.write_message("object_state", 2_500_000_000, msg)
    obj = read_trial(bag).object
    assert obj is not None
    np.testing.assert_array_equal(obj.t, [2.5])
    np.testing.assert_array_equal(obj.position, [[0.01, -0.02, 0.1]])
    np.testing.assert_array_equal(obj.quaternion, [quat])
    assert (bool(obj.held[0]), bool(obj.dropped[0]), float(obj.drop_time[0]), int(obj.contacts[0])) == (
        True,
        True,
        2.4,
        2,
    )
