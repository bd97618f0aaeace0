from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader

from blindgrasp_trials.bagfile import read_metadata, read_trial
from blindgrasp_trials.metrics import compute_metrics

DT = 0.003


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
