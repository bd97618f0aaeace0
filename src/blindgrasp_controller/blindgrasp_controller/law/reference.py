"""Smooth reference ramps: a quintic from the current reference state to a goal at rest.

The ramp starts from the reference's current position, velocity and acceleration, so starting a
new ramp mid-way keeps r, ṙ and r̈ continuous (no derivative kick), and ends at the goal with zero
velocity and acceleration; with zero initial rates it is the minimum-jerk profile.
"""

from __future__ import annotations

import numpy as np


class QuinticRamp:
    """r(t) for t >= start: quintic over `duration` [s], then constant at the goal."""

    def __init__(
        self,
        start: float,
        duration: float,
        p0: np.ndarray,
        goal: np.ndarray,
        *,
        v0: np.ndarray | None = None,
        a0: np.ndarray | None = None,
    ) -> None:
        self.start = float(start)
        self.duration = max(float(duration), 0.0)
        self.p0 = np.array(p0, dtype=float)
        self.goal = np.array(goal, dtype=float)
        v0 = np.zeros_like(self.p0) if v0 is None else np.asarray(v0, dtype=float)
        a0 = np.zeros_like(self.p0) if a0 is None else np.asarray(a0, dtype=float)
        T = self.duration
        if T > 0.0:
            h = self.goal - self.p0
            c3 = (20.0 * h - 12.0 * v0 * T - 3.0 * a0 * T**2) / (2.0 * T**3)
            c4 = (-30.0 * h + 16.0 * v0 * T + 3.0 * a0 * T**2) / (2.0 * T**4)
            c5 = (12.0 * h - 6.0 * v0 * T - a0 * T**2) / (2.0 * T**5)
            self._coeffs = np.stack([self.p0, v0, 0.5 * a0, c3, c4, c5])
        else:
            self._coeffs = np.stack([self.goal] + [np.zeros_like(self.p0)] * 5)

    def shifted(self, delta: np.ndarray) -> QuinticRamp:
        """The same ramp moved by delta (start, goal, every sample): re-anchoring keeps e = x - r continuous."""
        out = QuinticRamp.__new__(QuinticRamp)
        out.start, out.duration = self.start, self.duration
        out.p0, out.goal = self.p0 + delta, self.goal + delta
        out._coeffs = self._coeffs.copy()
        out._coeffs[0] = out._coeffs[0] + delta
        return out

    def done(self, t: float) -> bool:
        """Whether the ramp has reached its goal at time t."""
        return t - self.start >= self.duration

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(r, ṙ, r̈) at time t; before `start` it holds the start state, after the end the goal."""
        if self.duration <= 0.0 or t - self.start >= self.duration:
            zero = np.zeros_like(self.goal)
            return self.goal.copy(), zero, zero.copy()
        s = max(t - self.start, 0.0)
        s2 = s * s
        s3 = s2 * s
        # Rows: the powers of s for r, ṙ and r̈; one product with the coefficients gives all three.
        basis = np.array(
            [
                [1.0, s, s2, s3, s2 * s2, s3 * s2],
                [0.0, 1.0, 2.0 * s, 3.0 * s2, 4.0 * s3, 5.0 * s2 * s2],
                [0.0, 0.0, 2.0, 6.0 * s, 12.0 * s2, 20.0 * s3],
            ]
        )
        pos, vel, acc = basis @ self._coeffs
        return pos, vel, acc
