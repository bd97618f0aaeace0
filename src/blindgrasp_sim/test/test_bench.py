"""bench sim: the physics-only figure replays the law's efforts of the in-process figure."""

from __future__ import annotations

import numpy as np

from blindgrasp_sim.bench import TICK, bench_physics, bench_world


def test_physics_only_replays_the_controlled_grasp() -> None:
    duration = 0.3
    rtf, note, efforts = bench_world(duration, "paper-prism", hold_time=duration + 1.0)
    assert len(efforts) == round(duration / TICK)
    assert all(e.shape == (16,) and np.all(np.isfinite(e)) for e in efforts)
    assert "3 fingertips on it" in note, note  # the replay steps a live three-contact grasp
    assert rtf > 0.0
    assert bench_physics("paper-prism", duration + 1.0, efforts) > 0.0
