"""TopicHand: a Python policy closes the loop with the simulator node in its own process, over real topics."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from allegro_description.hand import JointReading, close_loop
from allegro_description.joints import NUM_JOINTS
from allegro_description.timing import CONTROL_PERIOD

pytestmark = pytest.mark.integration
CYCLES = 600


@pytest.fixture
def hand(ros_domain: int) -> Iterator[Any]:
    import rclpy
    from blindgrasp_bringup.topic_hand import TopicHand
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    topic_hand = TopicHand("test_policy", context=context)
    try:
        yield topic_hand
    finally:
        topic_hand.close()
        rclpy.try_shutdown(context=context)


def test_a_policy_steps_the_lockstep_simulator_one_tick_per_answer(ros_process, hand):
    from diagnostic_msgs.msg import DiagnosticArray

    # No controller: this test's policy answers every joint state. A tick whose answer the simulator
    # did not take (a wrong stamp, a lost message) goes on after lockstep_timeout, counted in its
    # diagnostics: read on the hand's own node, spun by its reads.
    sim = ros_process(
        "blindgrasp_sim",
        "sim",
        params={"scenario": "sphere", "wait_for_grasp": False, "lockstep_timeout": 0.5, "diagnostics_period": 0.05},
    )
    timeouts: list[int] = []

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if "lockstep_timeouts" in values:
                timeouts.append(int(values["lockstep_timeouts"]))

    hand.node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 50)
    with pytest.raises(ValueError, match="no joint state read yet"):
        hand.write(np.zeros(NUM_JOINTS))
    goal: list[np.ndarray] = []  # the first state's joint angles
    seen_before: list[int] = []  # diagnostics received before the first answer
    readings: list[JointReading] = []
    applied: list[np.ndarray] = []

    def hold(reading: JointReading) -> np.ndarray:
        if not goal:
            goal.append(reading.position.copy())
            seen_before.append(len(timeouts))
        # A joint PD about the first state, far above the torque limit on one joint to see the clip.
        command = 2.0 * (goal[0] - reading.position) - 0.02 * reading.velocity
        command[5] = 5.0
        return command

    def record(reading: JointReading, sent: np.ndarray) -> None:
        readings.append(reading)
        applied.append(sent)

    # The first read waits for the simulator's start-up (it plans its grasp before the first state).
    answered = close_loop(hand, hold, CYCLES, timeout=90.0, after=record)
    assert answered == CYCLES, sim.output()
    during = timeouts[seen_before[0] :]
    assert len(during) >= 2, f"{len(during)} diagnostics while the loop ran"
    assert during[-1] == during[0], f"lockstep timed out {during[-1] - during[0]} times waiting for the answers"
    stamps = np.array([r.stamp for r in readings])
    # One tick per answer: the stamps advance by one period each.
    np.testing.assert_allclose(np.diff(stamps), CONTROL_PERIOD, atol=1e-9)
    assert all(a[5] == hand.torque_limit for a in applied)
    # The simulator reports the torque it applied: each reading carries the previous answer.
    for reading, sent in zip(readings[1:], applied[:-1], strict=True):
        np.testing.assert_allclose(reading.effort, sent, atol=1e-12)
    assert np.max(np.abs(readings[-1].position - goal[0])[:4]) < 0.1  # the PD held the index finger
    with pytest.raises(ValueError, match="16 finite values"):
        hand.write(np.full(NUM_JOINTS, np.nan))
    assert hand.rejected == 0
