"""The one hand interface: read the joints, write the torques (no rclpy).

Whatever stands for the Allegro Hand in a loop with a control law is a :class:`Hand`: the
simulator's physics ``World`` (a write holds the torques for one control period and advances
simulated time; a read is immediate), the CAN driver's ``HandSession`` (a read waits for the next
complete position set; a write is sent from the next cycle). :func:`close_loop` is the loop, written
once for both. Arrays are in driver order (``joints.JOINT_NAMES``), SI units.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from allegro_description.timing import CONTROL_PERIOD


@dataclass(frozen=True)
class JointReading:
    """One reading of the 16 joints."""

    stamp: float  # s: simulated time (World) or the receive time of the set's last frame (CAN)
    position: NDArray[np.float64]  # rad
    velocity: NDArray[np.float64]  # rad/s
    effort: NDArray[np.float64]  # N·m the hand applies now (the last write after its clamps)


class Hand(Protocol):
    """A hand a law can close the loop through."""

    def read(self, timeout: float = 0.0) -> JointReading | None:
        """The next joint reading, waiting up to `timeout` s for it; None when none came."""

    def write(self, effort: ArrayLike) -> NDArray[np.float64]:
        """Command 16 joint torques [N·m] for the next period; returns what is applied (after clamps).

        ValueError for a wrong shape or a non-finite value (nothing changes then).
        """


Policy = Callable[[JointReading], ArrayLike]  # a reading -> the 16 torques to write


def close_loop(
    hand: Hand,
    policy: Policy,
    cycles: int,
    *,
    timeout: float = 10 * CONTROL_PERIOD,
    after: Callable[[JointReading, NDArray[np.float64]], None] | None = None,
) -> int:
    """Read, answer with `policy`, write: for `cycles` readings, or until a read times out.

    Returns the readings answered (fewer than `cycles` when the hand stopped answering within
    `timeout` s). ``after(reading, applied)`` runs after each write (recording, ground truth).
    """
    for answered in range(cycles):
        reading = hand.read(timeout)
        if reading is None:
            return answered
        applied = hand.write(policy(reading))
        if after is not None:
            after(reading, applied)
    return cycles
