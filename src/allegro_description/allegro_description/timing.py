"""The V4's control period: the firmware's periodic position read every 3 ms (333 Hz), one control tick.

One definition for every package: the driver's set accounting, the simulator's tick, the
controller's nominal period, the trials' metrics and tools.
"""

from __future__ import annotations

CONTROL_PERIOD_NS = 3_000_000
CONTROL_PERIOD = CONTROL_PERIOD_NS * 1e-9  # s
CONTROL_RATE = 1.0 / CONTROL_PERIOD  # Hz
