"""In-process trials: the simulator's sensor models feed the law's task frame as over ROS."""

from __future__ import annotations

import numpy as np
import pytest

from blindgrasp_trials.campaigns.suites import TrialSpec, configured
from blindgrasp_trials.orchestration.inprocess import run_inprocess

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


def take_grasp_spec(duration: float = 1.0) -> TrialSpec:
    return configured(TrialSpec("take-grasp", "sphere", reference=TURN, duration=duration, take_grasp=True))


def test_take_grasp_closes_on_the_planned_contacts_and_the_fixture_lets_go_on_hold():
    """The lab sequence in process: POSTURE at the pre-grasp, GRASP, HOLD by itself, the fixture lets go."""
    from blindgrasp_sim.physics.kinematics import fingertip_positions
    from blindgrasp_trials.orchestration.inprocess import InProcessHand
    from blindgrasp_trials.orchestration.protocol import ProtocolState, take_grasp

    hand = InProcessHand(take_grasp_spec())
    try:
        world = hand.world
        assert world.start == "open"
        np.testing.assert_allclose(world.read().position, world.pregrasp.q, atol=1e-9)
        state = ProtocolState()
        take_grasp(hand, state, float(hand.controller_params["grasp_timeout"]))
        assert int(hand.law.mode) == 1  # HOLD, entered by the controller itself
        assert state.grasp_event.endswith("HOLD"), state.grasp_event
        assert 0.3 < state.grasp_hold_time - state.grasp_command_time < 2.0
        # The tips closed onto the planned contacts (the fixture kept the object where the plan put it).
        used = [0, 1, 3]
        landed = fingertip_positions(world.read().position)[used]
        planned = fingertip_positions(hand.plan.q_contact)[used]
        assert np.all(np.linalg.norm(landed - planned, axis=1) < 0.006), np.round(1e3 * (landed - planned), 1)
        assert all(c.in_contact for c in world.contacts() if c.finger != "ring")
        # Not before the grasp was reported: the fixture lets go hold_time (0.5 s) after it.
        assert world.held
        assert world.release_time == pytest.approx(world.time + 0.5, abs=0.007)
        while hand.step():
            pass
        assert world.time == pytest.approx(state.grasp_hold_time + 0.5, abs=0.007)
        for _ in range(round(1.0 / 0.003)):  # a second in HOLD without the fixture
            hand.step()
        assert not world.dropped
        assert world.object_state().contacts == 3
    finally:
        hand.close()


def test_take_grasp_with_no_object_times_out_and_opens():
    """The object gone before GRASP (the fixture let go of it at once): the fingers close on nothing and open."""
    from blindgrasp_trials.orchestration.inprocess import InProcessHand
    from blindgrasp_trials.orchestration.protocol import PREGRASP_POSTURE, ProtocolError, ProtocolState, take_grasp

    hand = InProcessHand(take_grasp_spec())
    try:
        hand.world.release(0.0)
        for _ in range(100):  # 0.3 s: the object falls out of the open hand
            hand.step()
        assert hand.world.dropped
        with pytest.raises(ProtocolError, match="GRASP did not take the object") as failed:
            take_grasp(hand, ProtocolState(), float(hand.controller_params["grasp_timeout"]))
        assert "opening" in str(failed.value)
        assert int(hand.law.mode) == 3  # POSTURE, back to where it started
        assert hand.law.posture == PREGRASP_POSTURE
    finally:
        hand.close()


def test_a_take_grasp_trial_reports_its_grasp_time_and_squeeze():
    metrics = run_inprocess(take_grasp_spec(duration=1.0))
    taken = metrics["grasp_taken"]
    assert 0.3 < taken["grasp_time"] < 2.0
    assert taken["release_after_hold"] == pytest.approx(0.5, abs=0.007)
    for key in ("squeeze_at_hold", "squeeze_at_release"):
        forces = taken[key]
        assert all(forces[f] > 0.5 for f in ("index", "middle", "thumb")), forces
        assert forces["total"] == pytest.approx(forces["index"] + forces["middle"] + forces["thumb"])
    assert taken["event"].endswith("HOLD")
    assert metrics["metadata"]["grasp_event"] == taken["event"]
    assert metrics["dropped"] is False
    assert metrics["reference_time"] == pytest.approx(taken["release_time"], abs=0.004)
