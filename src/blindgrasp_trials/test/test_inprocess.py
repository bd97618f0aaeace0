"""In-process trials: the simulator's sensor models feed the law's task frame as over ROS."""

from __future__ import annotations

import numpy as np
import pytest

from blindgrasp_trials.inprocess import run_inprocess
from blindgrasp_trials.suites import TrialSpec, configured

# A short 0.3 rad sphere turn: the tips roll, so the object turns ~1.4 x as far as the fingertip frame.
TURN = (0.0, 0.0, 0.0, 0.0, 0.0, 0.3)


def short_turn(task_frame: str) -> TrialSpec:
    return configured(
        TrialSpec(
            f"turn-{task_frame}",
            "sphere",
            mass=0.2,
            reference=TURN,
            duration=1.5,
            ramp_time=0.5,
            controller_params={"task_frame": task_frame},
        )
    )


@pytest.mark.slow
def test_an_object_pose_trial_closes_its_loop_on_the_simulated_camera():
    """The law's x is the camera's object (within the camera's noise), not the rolling fingertips."""
    metrics = run_inprocess(short_turn("object_pose"))
    sensing = metrics["sensing"]
    assert metrics["judged"] == "object"
    # 30 Hz from the first tick on, all taken; the law used them from the first one on (30 ms late).
    assert sensing["object_pose_accepted"] == sensing["object_pose_delivered"] > 30
    assert sensing["object_pose_refused"] == 0
    ticks = sensing["task_frame_ticks"]
    assert set(ticks) == {"fingertips", "object_pose"}
    assert ticks["fingertips"] <= round(0.03 / 0.003) + 1
    assert sensing["object_rolling"] > 0.05  # the sphere rolls between the tips: learned from the samples
    # What the law saw (its x against the goal) is the object's judged error: the gap is the
    # camera's noise after blending, far below the rolling the fingertip frame misses (~0.1 rad).
    gap = np.asarray(metrics["virtual_frame_object_gap_final"])
    assert np.all(gap[:3] < 0.003)
    assert np.all(gap[3:] < 0.03)


@pytest.mark.slow
def test_a_contacts_trial_uses_the_simulated_tactile_points():
    metrics = run_inprocess(short_turn("contacts"))
    ticks = metrics["sensing"]["task_frame_ticks"]
    assert metrics["judged"] == "virtual_frame"
    assert metrics["sensing"]["contacts_refused"] == 0
    assert ticks.get("contacts", 0) > 0.95 * sum(ticks.values())  # tips only before the first reading
    assert metrics["sensing"]["object_pose_accepted"] == 0  # the pose stream is not this frame's source
