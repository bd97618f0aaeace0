"""The one table from driver index to joint name, used on every topic of the stack.

Driver order (the hand's CAN order): joint = 4 * finger + j, finger 0 index, 1 middle, 2 ring,
3 thumb; j = 0 abduction (thumb: roll), 1 proximal, 2 middle, 3 distal. Names are the vendor's
ROS 1 names (``joint_0.0`` ... ``joint_15.0``), so the vendor URDF and tools keyed to it work.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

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


class NamedValuesError(ValueError):
    """Per-joint values that break the contract of every topic (16 names, each once, all known; finite values)."""


def driver_order(names: Sequence[str]) -> NDArray[np.intp] | None:
    """The driver index of each name, or None when the names are already in driver order.

    NamedValuesError unless the names are the 16 joint names, each once, in any order.
    """
    if len(names) != NUM_JOINTS:
        raise NamedValuesError(f"got {len(names)} names, expected {NUM_JOINTS} joint names")
    if tuple(names) == JOINT_NAMES:
        return None
    order = np.empty(NUM_JOINTS, dtype=np.intp)
    seen: set[int] = set()
    for k, name in enumerate(names):
        index = _INDEX_OF_NAME.get(name)
        if index is None:
            raise NamedValuesError(f"unknown joint name {name!r}")
        if index in seen:
            raise NamedValuesError(f"joint name {name!r} repeated (named twice)")
        seen.add(index)
        order[k] = index
    return order


def in_driver_order(names: Sequence[str], values: Sequence[float], what: str = "value") -> NDArray[np.float64]:
    """Named values -> a (16,) float array in driver order; NamedValuesError on any contract violation."""
    order = driver_order(names)
    if len(values) != len(names):
        raise NamedValuesError(f"{len(names)} names but {len(values)} {what}s")
    given = np.asarray(values, dtype=np.float64)
    out = given.copy() if order is None else np.empty(NUM_JOINTS, dtype=np.float64)
    if order is not None:
        out[order] = given
    bad = np.flatnonzero(~np.isfinite(out))
    if bad.size:
        raise NamedValuesError(f"non-finite {what} {out[bad[0]]} for {JOINT_NAMES[bad[0]]} (NaN or inf)")
    return out
