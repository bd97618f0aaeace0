"""Joint velocity from encoder positions: differences over the hand's own period, low-pass filtered.

The hand is the clock: the step between two complete position sets is a whole number of nominal
periods (3 ms), so dt is the nominal period times the number of periods the host clock saw pass
(rounded, at least 1). This keeps host receive jitter out of the derivative while still handling
lost sets. The raw difference is smoothed by a first-order low-pass at ``cutoff_hz`` (0 = none).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from allegro_description.timing import CONTROL_PERIOD


class VelocityEstimator:
    """Filtered finite differences of joint positions [rad] → velocities [rad/s]."""

    def __init__(
        self, num_joints: int, period: float = CONTROL_PERIOD, cutoff_hz: float = 60.0, max_gap: float = 0.1
    ) -> None:
        if not math.isfinite(period) or period <= 0.0:
            raise ValueError(f"period must be > 0 s, got {period}")
        if not math.isfinite(cutoff_hz) or cutoff_hz < 0.0:
            raise ValueError(f"cutoff must be >= 0 Hz, got {cutoff_hz}")
        self.period = period
        self.cutoff_hz = cutoff_hz
        self.max_gap = max_gap
        self._q: NDArray[np.float64] | None = None
        self._t = 0.0
        self._v = np.zeros(num_joints)

    def reset(self) -> None:
        """Forget the history (after a reconnect the first velocity is zero again)."""
        self._q = None
        self._v[:] = 0.0

    def update(self, q: NDArray[np.float64], t: float) -> NDArray[np.float64]:
        """Velocity estimate after the position set q received at host time t [s]."""
        if self._q is None or t - self._t > self.max_gap:
            # No usable previous set (start or a long gap): a difference would be meaningless.
            self._q = q.copy()
            self._t = t
            self._v[:] = 0.0
            return self._v.copy()
        steps = max(1, round((t - self._t) / self.period))
        dt = steps * self.period
        raw = (q - self._q) / dt
        if self.cutoff_hz > 0.0:
            alpha = dt / (dt + 1.0 / (2.0 * math.pi * self.cutoff_hz))
            self._v += alpha * (raw - self._v)
            # The decaying filter state would otherwise run into denormals (slow, and noise on the topic).
            self._v[np.abs(self._v) < 1e-12] = 0.0
        else:
            self._v[:] = raw
        self._q = q.copy()
        self._t = t
        return self._v.copy()
