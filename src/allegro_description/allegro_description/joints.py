"""The one table from driver index to joint name, used on every topic of the stack.

Driver order (the hand's CAN order): joint = 4 * finger + j, finger 0 index, 1 middle, 2 ring,
3 thumb; j = 0 abduction (thumb: roll), 1 proximal, 2 middle, 3 distal. Names are the vendor's
ROS 1 names (``joint_0.0`` ... ``joint_15.0``), so the vendor URDF and tools keyed to it work.
"""

from __future__ import annotations

FINGERS: tuple[str, ...] = ("index", "middle", "ring", "thumb")
JOINTS_PER_FINGER = 4
NUM_JOINTS = len(FINGERS) * JOINTS_PER_FINGER
JOINT_NAMES: tuple[str, ...] = tuple(f"joint_{i}.0" for i in range(NUM_JOINTS))
FINGER_JOINTS: dict[str, tuple[int, ...]] = {
    finger: tuple(range(JOINTS_PER_FINGER * f, JOINTS_PER_FINGER * (f + 1))) for f, finger in enumerate(FINGERS)
}
FINGERTIP_LINKS: dict[str, str] = {finger: f"link_{4 * f + 3}.0_tip" for f, finger in enumerate(FINGERS)}

_INDEX_OF_NAME = {name: i for i, name in enumerate(JOINT_NAMES)}


def joint_index(name: str) -> int:
    """Driver index of a joint name; KeyError with the known names for an unknown one."""
    try:
        return _INDEX_OF_NAME[name]
    except KeyError:
        raise KeyError(f"unknown joint name {name!r}; expected one of joint_0.0 ... joint_15.0") from None


def finger_of_joint(index: int) -> str:
    """Finger that owns the joint with this driver index."""
    if not 0 <= index < NUM_JOINTS:
        raise IndexError(f"joint index {index} outside 0..{NUM_JOINTS - 1}")
    return FINGERS[index // JOINTS_PER_FINGER]
