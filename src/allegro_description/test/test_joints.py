import pytest

from allegro_description import FINGER_JOINTS, FINGERS, JOINT_NAMES, NUM_JOINTS, finger_of_joint, joint_index
from allegro_description.geometry import RIGHT_HAND, joint_limits
from allegro_description.joints import FINGERTIP_LINKS


def test_table_matches_the_vendor_driver_order() -> None:
    assert NUM_JOINTS == 16
    assert JOINT_NAMES[0] == "joint_0.0"
    assert JOINT_NAMES[15] == "joint_15.0"
    assert FINGER_JOINTS == {
        "index": (0, 1, 2, 3),
        "middle": (4, 5, 6, 7),
        "ring": (8, 9, 10, 11),
        "thumb": (12, 13, 14, 15),
    }
    assert FINGERTIP_LINKS["thumb"] == "link_15.0_tip"
    assert [finger_of_joint(i) for i in (0, 4, 8, 12, 15)] == ["index", "middle", "ring", "thumb", "thumb"]


def test_name_index_round_trip() -> None:
    for i, name in enumerate(JOINT_NAMES):
        assert joint_index(name) == i


def test_unknown_names_and_indices_are_refused() -> None:
    with pytest.raises(KeyError, match="unknown joint name"):
        joint_index("ah_joint00")
    with pytest.raises(IndexError, match=r"joint index 16 outside 0\.\.15"):
        finger_of_joint(16)


def test_geometry_limits_are_ordered_and_complete() -> None:
    limits = joint_limits()
    assert len(limits) == 16
    assert all(lo < hi for lo, hi in limits)
    assert limits[12] == (0.263, 1.396)
    assert tuple(RIGHT_HAND) == FINGERS
    assert RIGHT_HAND["thumb"].joints[0].axis == (-1.0, 0.0, 0.0)
