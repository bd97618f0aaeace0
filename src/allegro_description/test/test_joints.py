import math

import numpy as np
import pytest

from allegro_description import joints
from allegro_description.geometry import RIGHT_HAND, joint_limits


def test_table_matches_the_vendor_driver_order() -> None:
    assert joints.NUM_JOINTS == 16
    assert joints.JOINT_NAMES[0] == "joint_0.0"
    assert joints.JOINT_NAMES[15] == "joint_15.0"
    assert joints.FINGER_JOINTS == {
        "index": (0, 1, 2, 3),
        "middle": (4, 5, 6, 7),
        "ring": (8, 9, 10, 11),
        "thumb": (12, 13, 14, 15),
    }
    assert joints.FINGERTIP_LINKS["thumb"] == "link_15.0_tip"
    assert [joints.finger_of_joint(i) for i in (0, 4, 8, 12, 15)] == ["index", "middle", "ring", "thumb", "thumb"]


def test_name_index_round_trip() -> None:
    for i, name in enumerate(joints.JOINT_NAMES):
        assert joints.joint_index(name) == i


def test_unknown_names_and_indices_are_refused() -> None:
    with pytest.raises(KeyError, match="unknown joint name"):
        joints.joint_index("ah_joint00")
    with pytest.raises(IndexError, match=r"joint index 16 outside 0\.\.15"):
        joints.finger_of_joint(16)


def test_geometry_limits_are_ordered_and_complete() -> None:
    limits = joint_limits()
    assert len(limits) == 16
    assert all(lo < hi for lo, hi in limits)
    assert limits[12] == (0.263, 1.396)
    assert tuple(RIGHT_HAND) == joints.FINGERS
    assert RIGHT_HAND["thumb"].joints[0].axis == (-1.0, 0.0, 0.0)


def test_named_values_in_any_order_are_put_in_driver_order():
    order = list(reversed(range(16)))
    names = [joints.JOINT_NAMES[i] for i in order]
    values = [float(i) / 10 for i in order]
    np.testing.assert_allclose(joints.in_driver_order(names, values), np.arange(16) / 10)
    assert joints.driver_order(list(joints.JOINT_NAMES)) is None  # already in driver order: nothing to reorder
    np.testing.assert_array_equal(joints.driver_order(names), order)


@pytest.mark.parametrize(
    ("names", "values", "match"),
    [
        (list(joints.JOINT_NAMES[:15]), [0.0] * 15, "got 15 names, expected 16 joint names"),
        (list(joints.JOINT_NAMES), [0.0] * 15, "16 names but 15 efforts"),
        (list(joints.JOINT_NAMES), [], "16 names but 0 efforts"),
        ([*joints.JOINT_NAMES[:15], "ah_joint00"], [0.0] * 16, "unknown joint name 'ah_joint00'"),
        ([*joints.JOINT_NAMES[:15], "joint_0.0"], [0.0] * 16, r"joint name 'joint_0.0' repeated \(named twice\)"),
        (list(joints.JOINT_NAMES), [0.0] * 15 + [math.nan], "non-finite effort nan for joint_15.0"),
        (list(joints.JOINT_NAMES), [math.inf] + [0.0] * 15, "non-finite effort inf for joint_0.0"),
        (list(reversed(joints.JOINT_NAMES)), [math.nan] + [0.0] * 15, "non-finite effort nan for joint_15.0"),
    ],
)
def test_values_that_break_the_contract_are_refused_with_the_reason(names, values, match):
    with pytest.raises(joints.NamedValuesError, match=match):
        joints.in_driver_order(names, values, "effort")
