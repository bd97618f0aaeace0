"""Example grasp poses of the controller's model (for tests, the benchmark and first trials).

Found by inverse kinematics on the default :class:`HandModel`: the index, middle and thumb sphere
centres lie 0.0495 m (object 0.0375 m + tip 0.012 m) from the centre of a sphere, the ring finger
is parked; the virtual frame is well conditioned (cond S(γ) ≈ 1.4, β ≈ -0.34 rad).
"""

from __future__ import annotations

import numpy as np

SPHERE_CENTRE = np.array([0.08, 0.03, -0.04])  # palm frame [m]
SPHERE_RADIUS = 0.0375  # [m]
SPHERE_GRASP = np.array(
    [0.288, 1.281, 1.607, 1.142, 0.176, 1.341, 1.59, 1.117, 0.0, 1.2, 1.2, 1.0, 1.265, 0.988, 0.142, 0.518]
)  # joint angles [rad], driver order
