"""Bags `report` did not write itself: one cut off by a crash mid-write, one from another MCAP writer.

`ros2 bag record` writes with rosbag2's C++ MCAP plugin; here the `mcap` and `mcap-ros2-support`
packages (the Foxglove writer and CDR encoder, not the rosbags writer the project's
TrialBagWriter uses) write a hardware-style recording in the rosbag2 layout, with a metadata.yaml
as Jazzy's recorder writes it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.writer import Writer as McapWriter
from mcap_ros2._dynamic import serialize_dynamic

from allegro_description import JOINT_NAMES
from blindgrasp_trials.cli import report_main

Q_GRASP = np.array([0.1, 0.8, 0.6, 0.5, 0.0, 0.8, 0.6, 0.5, 0.0, 1.2, 1.2, 1.0, 1.2, 0.4, 0.5, 0.6])
SEPARATOR = "=" * 80
JOINT_STATE_DEF = f"""std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
{SEPARATOR}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
{SEPARATOR}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""
# Jazzy's sensor_msgs/msg/JointState type hash, as `ros2 bag record` stores it (rosbags checks it).
JOINT_STATE_HASH = "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
TICKS = 300
START_NS = 1_700_000_000_000_000_000
QOS = {
    "history": "unknown",
    "depth": 0,
    "reliability": "reliable",
    "durability": "volatile",
    "deadline": {"sec": 9223372036, "nsec": 854775807},
    "lifespan": {"sec": 9223372036, "nsec": 854775807},
    "liveliness": "automatic",
    "liveliness_lease_duration": {"sec": 9223372036, "nsec": 854775807},
    "avoid_ros_namespace_conventions": False,
}


def _record_like_ros2_bag(bag: Path) -> None:
    """`ros2 bag record /joint_states` on the lab PC: 300 joint states, no controller_state, no truth."""
    bag.mkdir(parents=True)
    name = "rosbag2_2025_01_01-12_00_00_0.mcap"
    encode = serialize_dynamic("sensor_msgs/msg/JointState", JOINT_STATE_DEF)["sensor_msgs/msg/JointState"]
    with open(bag / name, "wb") as stream:
        writer = McapWriter(stream)  # zstd chunks, message indexes, summary: the writer's defaults
        writer.start(profile="ros2", library="mcap-ros2-support (test)")
        schema = writer.register_schema("sensor_msgs/msg/JointState", "ros2msg", JOINT_STATE_DEF.encode())
        # As rosbag2's MCAP plugin does: the publisher's QoS, as YAML, in the channel's metadata
        # (without it the reader matches no channel to the metadata.yaml topic and reads nothing).
        qos = {"offered_qos_profiles": yaml.safe_dump([QOS], sort_keys=False)}
        channel = writer.register_channel("/joint_states", "cdr", schema, metadata=qos)
        for k in range(TICKS):
            ns = START_NS + k * 3_000_000
            q = Q_GRASP.copy()
            q[0] += 0.1 * min(1.0, k / 100)  # the index abduction moves, then stops
            msg = {
                "header": {"stamp": {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}, "frame_id": ""},
                "name": list(JOINT_NAMES),
                "position": q.tolist(),
                "velocity": [0.0] * 16,
                "effort": [0.1] * 16,
            }
            writer.add_message(channel, log_time=ns, data=encode(msg), publish_time=ns, sequence=k)
        writer.finish()
    duration = (TICKS - 1) * 3_000_000
    info = {
        "version": 9,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": START_NS},
        "message_count": TICKS,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": "/joint_states",
                    "type": "sensor_msgs/msg/JointState",
                    "serialization_format": "cdr",
                    "offered_qos_profiles": [QOS],
                    "type_description_hash": JOINT_STATE_HASH,
                },
                "message_count": TICKS,
            }
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [name],
        "files": [
            {
                "path": name,
                "starting_time": {"nanoseconds_since_epoch": START_NS},
                "duration": {"nanoseconds": duration},
                "message_count": TICKS,
            }
        ],
        "custom_data": None,
        "ros_distro": "jazzy",
    }
    (bag / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False))


def test_a_bag_from_another_mcap_writer_is_reported(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from blindgrasp_controller.hand_model import HandModel
    from blindgrasp_controller.law import virtual_frame

    bag = tmp_path / "rosbag2_2025_01_01-12_00_00"
    _record_like_ros2_bag(bag)
    tolerance = ["0.008"] * 3 + ["0.06"] * 3
    code = report_main([str(bag), "--reference", *["0"] * 6, "--tolerance", *tolerance, "--out", str(tmp_path / "r")])
    out, err = capsys.readouterr()
    assert code == 0, out + err
    assert "Traceback" not in err
    metrics = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert metrics["virtual_frame_source"] == "joint_states (recomputed)"
    assert metrics["virtual_frame"]["samples"] == TICKS
    # The frame moved by the index abduction, as the controller's own model computes it.
    q_end = Q_GRASP.copy()
    q_end[0] += 0.1
    model = HandModel()
    x_end = virtual_frame(model.fingertip_positions(q_end)[[0, 1, 3]])
    x_start = virtual_frame(model.fingertip_positions(Q_GRASP)[[0, 1, 3]])
    np.testing.assert_allclose(metrics["virtual_frame"]["final_error"], x_end - x_start, atol=1e-9)
    assert metrics["object"] is None
    assert metrics["torque"]["source"] == "joint_states.effort"
    assert metrics["torque"]["peak"] == pytest.approx(0.1)
    assert (tmp_path / "r" / "errors.png").stat().st_size > 10_000


@pytest.mark.parametrize("keep", [0.5, 0.05])
def test_a_bag_cut_off_mid_write_gives_a_clear_error_or_a_partial_report(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], keep: float
) -> None:
    """A crash mid-write leaves an .mcap without its summary and footer, and a shorter last chunk."""
    bag = tmp_path / "rosbag2_2025_01_01-12_00_00"
    _record_like_ros2_bag(bag)
    (mcap,) = bag.glob("*.mcap")
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(len(data) * keep)])
    out_dir = tmp_path / "r"
    code = report_main([str(bag), "--reference", *["0"] * 6, "--out", str(out_dir)])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    if code == 0:  # a partial read: judged on what was recorded
        metrics = json.loads((out_dir / "metrics.json").read_text())
        assert 0 < metrics["virtual_frame"]["samples"] < TICKS
    else:  # a clear error naming the bag
        assert code == 1, out + err
        assert f"{bag}: " in err
        assert not (out_dir / "metrics.json").exists()
