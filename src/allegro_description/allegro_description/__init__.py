"""The right Allegro Hand V4 as data, shared by the controller, the simulator and the driver."""

from allegro_description.joints import (
    FINGER_JOINTS,
    FINGERS,
    JOINT_NAMES,
    NUM_JOINTS,
    NamedValuesError,
    driver_order,
    finger_of_joint,
    in_driver_order,
    joint_index,
)

__all__ = [
    "FINGERS",
    "FINGER_JOINTS",
    "JOINT_NAMES",
    "NUM_JOINTS",
    "NamedValuesError",
    "driver_order",
    "finger_of_joint",
    "in_driver_order",
    "joint_index",
]
