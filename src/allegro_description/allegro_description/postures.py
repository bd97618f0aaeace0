"""Joint postures the controller and the simulator must agree on [rad, joints 0..3 of a finger]."""

from __future__ import annotations

# The unused finger (the ring) parked flexed toward the palm, clear of a three-finger grasp: the
# simulator forms every grasp with the ring here and the controller holds an unused finger here by
# default, so nothing moves when the controller takes over.
PARKED_FINGER: tuple[float, float, float, float] = (0.0, 1.2, 1.2, 1.0)
