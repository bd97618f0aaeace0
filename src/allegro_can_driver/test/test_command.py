import math

import numpy as np
import pytest

from allegro_can_driver.command import CommandError, efforts_in_driver_order
from allegro_description import JOINT_NAMES


def test_names_in_any_order_are_put_in_driver_order():
    order = list(reversed(range(16)))
    names = [JOINT_NAMES[i] for i in order]
    efforts = [float(i) / 10 for i in order]
    np.testing.assert_allclose(efforts_in_driver_order(names, efforts), np.arange(16) / 10)


@pytest.mark.parametrize(
    ("names", "efforts", "match"),
    [
        (list(JOINT_NAMES[:15]), [0.0] * 15, "expected 16"),
        (list(JOINT_NAMES), [0.0] * 15, "16 names but 15"),
        (list(JOINT_NAMES), [], "16 names but 0"),
        ([*JOINT_NAMES[:15], "ah_joint00"], [0.0] * 16, "unknown"),
        ([*JOINT_NAMES[:15], "joint_0.0"], [0.0] * 16, "repeated"),
        (list(JOINT_NAMES), [0.0] * 15 + [math.nan], "non-finite"),
        (list(JOINT_NAMES), [math.inf] + [0.0] * 15, "non-finite"),
    ],
)
def test_bad_commands_are_rejected_with_a_reason(names, efforts, match):
    with pytest.raises(CommandError, match=match):
        efforts_in_driver_order(names, efforts)
