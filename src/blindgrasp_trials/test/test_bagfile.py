from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader

from allegro_description import JOINT_NAMES
from blindgrasp_trials.bagfile import TOPICS, TrialBagWriter, make_typestore, read_metadata, read_trial
from blindgrasp_trials.metrics import compute_metrics

DT = 0.003


def _stamp(types: dict, t: float):
    sec = int(np.floor(t))
    return types["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((t - sec) * 1e9))


def _header(types: dict, t: float):
    return types["std_msgs/msg/Header"](stamp=_stamp(types, t), frame_id="palm")


def _write_synthetic_bag(path: Path, ticks: int = 400, *, with_truth: bool = True, reverse_names: bool = False) -> None:
    store = make_typestore()
    T = store.types
    meta = {"scenario": "sphere", "controller": "proposed", "mass": 0.2, "reference_time": 0.3}
    topics = TOPICS if with_truth else {k: v for k, v in TOPICS.items() if k in ("joint_states", "controller_state")}
    with TrialBagWriter(path, meta, topics=topics, typestore=store) as bag:
        names = list(JOINT_NAMES)[::-1] if reverse_names else list(JOINT_NAMES)
        for k in range(ticks):
            t = k * DT
            ns = int(1e9 * (1000.0 + t))
            q = 0.01 * k + np.arange(16, dtype=float)
            order = [JOINT_NAMES.index(n) for n in names]
            js = T["sensor_msgs/msg/JointState"](
                header=_header(T, t), name=names, position=q[order], velocity=np.zeros(16), effort=0.1 * q[order]
            )
            bag.write_message("joint_states", ns, js)
            yaw = 0.0 if t < 0.3 else 0.6 * (1 - np.exp(-(t - 0.3) / 0.2))
            goal = [0.0, 0.0, 0.1, 0.0, 0.0, 0.6 if t >= 0.3 else 0.0]
            cs = T["blindgrasp_msgs/msg/ControllerState"](
                header=_header(T, t),
                controller="proposed",
                mode=2 if t >= 0.3 else 1,
                cycle=k,
                x=np.array([0.0, 0.0, 0.1, 0.0, 0.0, yaw]),
                x_dot=np.zeros(6),
                x_initial=np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0]),
                reference=np.array(goal),
                reference_goal=np.array(goal),
                error=np.zeros(6),
                error_rate=np.zeros(6),
                manipulation_wrench=np.zeros(6),
                integrator=np.zeros(6),
                tolerance=np.array([0.008] * 3 + [0.06] * 3),
                in_tolerance=np.zeros(6, dtype=bool),
                all_in_tolerance=False,
                integrator_frozen=False,
                dither_active=True,
                saturated=False,
                saturated_joints=0,
                internal_force_gain=80.0,
                loop_period=DT,
                compute_time=1e-4,
            )
            bag.write_message("controller_state", ns, cs)
            if not with_truth:
                continue
            cmd = T["sensor_msgs/msg/JointState"](
                header=_header(T, t), name=list(JOINT_NAMES), position=np.zeros(0), velocity=np.zeros(0), effort=0.1 * q
            )
            bag.write_message("effort_commands", ns, cmd)
            quat = [0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)]
            obj = T["blindgrasp_msgs/msg/ObjectState"](
                header=_header(T, t),
                pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.1),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=quat[0], y=quat[1], z=quat[2], w=quat[3]),
                ),
                twist=T["geometry_msgs/msg/Twist"](
                    linear=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                    angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                ),
                held=t < 0.1,
                dropped=False,
                drop_time=-1.0,
                contacts=3,
            )
            bag.write_message("object_state", ns, obj)
            tips = [
                T["blindgrasp_msgs/msg/FingertipContact"](
                    finger=f,
                    in_contact=f != "ring",
                    normal_force=0.0 if f == "ring" else 1.5,
                    slip_speed=0.001,
                    position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                )
                for f in ("index", "middle", "ring", "thumb")
            ]
            bag.write_message(
                "contact_state", ns, T["blindgrasp_msgs/msg/ContactState"](header=_header(T, t), fingertips=tips)
            )
            sec = int(np.floor(t))
            clock = T["rosgraph_msgs/msg/Clock"](clock=_stamp(T, t))
            assert sec >= 0
            bag.write_message("/clock", ns, clock)


def test_bag_is_mcap_version_9_with_custom_data(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    _write_synthetic_bag(bag, ticks=50)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9
    assert meta["storage_identifier"] == "mcap"
    assert meta["custom_data"]["blindgrasp.scenario"] == '"sphere"'
    assert list(bag.glob("*.mcap"))
    assert read_metadata(bag) == {"scenario": "sphere", "controller": "proposed", "mass": 0.2, "reference_time": 0.3}
    topics = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert topics == {"/joint_states": 50, "/effort_commands": 50, "/controller_state": 50, "/object_state": 50,
                      "/contact_state": 50, "/clock": 50}  # fmt: skip


def test_any_reader_rebuilds_the_custom_types_from_the_bag(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    _write_synthetic_bag(bag, ticks=20)
    # A plain AnyReader with no typestore of ours: the definitions come from the bag itself.
    with AnyReader([bag]) as reader:
        conn = next(c for c in reader.connections if c.topic == "/controller_state")
        msgs = [reader.deserialize(raw, conn.msgtype) for _, _, raw in reader.messages(connections=[conn])]
    assert len(msgs) == 20
    assert msgs[5].controller == "proposed"
    assert msgs[5].cycle == 5
    assert msgs[5].internal_force_gain == 80.0


def test_round_trip_to_arrays_and_metrics(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    _write_synthetic_bag(bag, reverse_names=True)
    data = read_trial(bag)
    assert data.controller is not None
    assert data.joints is not None
    assert data.commands is not None
    assert data.object is not None
    assert data.contacts is not None
    assert data.clock is not None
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


def test_hardware_style_bag_without_ground_truth(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    _write_synthetic_bag(bag, with_truth=False)
    data = read_trial(bag)
    assert data.object is None
    assert data.contacts is None
    m = compute_metrics(data)
    assert m["object"] is None
    assert m["dropped"] is None
    assert m["torque"]["source"] == "joint_states.effort"
    assert m["virtual_frame"]["settling_time"] is not None


def test_not_a_bag_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"metadata\.yaml"):
        read_trial(tmp_path)
