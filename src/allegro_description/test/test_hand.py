"""The hand interface's loop on a small plant: 16 unit inertias, one control period a write."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import ArrayLike, NDArray

from allegro_description.hand import Hand, JointReading, close_loop
from allegro_description.joints import NUM_JOINTS
from allegro_description.timing import CONTROL_PERIOD


class UnitInertias:
    """q̈ = τ per joint, integrated over one period per write (semi-implicit Euler); silent after `answers` reads."""

    def __init__(self, answers: int = 10**9, limit: float = 50.0) -> None:
        self.t, self.q, self.qd = 0.0, np.zeros(NUM_JOINTS), np.zeros(NUM_JOINTS)
        self.applied = np.zeros(NUM_JOINTS)
        self.answers, self.limit = answers, limit
        self.timeouts: list[float] = []

    def read(self, timeout: float = 0.0) -> JointReading | None:
        self.timeouts.append(timeout)
        if self.answers == 0:
            return None
        self.answers -= 1
        return JointReading(self.t, self.q.copy(), self.qd.copy(), self.applied.copy())

    def write(self, effort: ArrayLike) -> NDArray[np.float64]:
        effort = np.asarray(effort, dtype=float)
        if effort.shape != (NUM_JOINTS,) or not np.all(np.isfinite(effort)):
            raise ValueError("effort must be 16 finite values")
        self.applied = np.clip(effort, -self.limit, self.limit)
        self.qd = self.qd + self.applied * CONTROL_PERIOD
        self.q = self.q + self.qd * CONTROL_PERIOD
        self.t += CONTROL_PERIOD
        return self.applied.copy()


def test_a_pd_policy_closes_the_loop_and_after_sees_each_reading_with_what_was_applied():
    plant: Hand = UnitInertias()
    goal = np.linspace(-0.2, 0.2, NUM_JOINTS)
    seen: list[tuple[float, float]] = []

    def pd(reading: JointReading) -> np.ndarray:
        return 400.0 * (goal - reading.position) - 40.0 * reading.velocity

    answered = close_loop(plant, pd, 1000, after=lambda r, applied: seen.append((r.stamp, float(applied[0]))))
    assert answered == 1000
    assert [t for t, _ in seen] == pytest.approx([k * CONTROL_PERIOD for k in range(1000)])
    assert seen[0][1] == pytest.approx(-50.0)  # 400 * -0.2 = -80 N·m asked: the plant clamps it
    np.testing.assert_allclose(plant.read().position, goal, atol=1e-3)


def test_the_loop_ends_at_the_first_read_that_times_out_and_passes_its_timeout():
    plant = UnitInertias(answers=7)
    assert close_loop(plant, lambda r: np.zeros(NUM_JOINTS), 100, timeout=0.25) == 7
    assert plant.timeouts == [0.25] * 8  # seven answered, the eighth timed out: no ninth read


def test_a_refused_command_stops_the_loop_and_moves_nothing():
    plant = UnitInertias()
    with pytest.raises(ValueError, match="16 finite values"):
        close_loop(plant, lambda r: np.full(NUM_JOINTS, np.nan), 5)
    assert plant.t == 0.0
