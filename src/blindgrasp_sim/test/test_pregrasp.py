"""The open start: the pre-grasp posture from the planned grasp, the fixture that lets go on a trigger."""

from __future__ import annotations

import numpy as np
import pytest

from allegro_description.joints import FINGER_JOINTS, NUM_JOINTS
from blindgrasp_sim.physics import get_scenario
from blindgrasp_sim.physics.kinematics import LIMITS, fingertip_positions
from blindgrasp_sim.physics.pregrasp import (
    MAX_RESIDUAL,
    GraspWatch,
    closing_centre,
    object_clearance,
    pregrasp,
)

USED = [0, 1, 3]  # index, middle, thumb rows of fingertip_positions


@pytest.mark.parametrize("name", ["sphere", "cube"])
def test_the_pregrasp_backs_the_tips_off_on_their_closing_lines_inside_the_limits(world, name):
    scenario = get_scenario(name)
    plan = world.plan_grasp(scenario)
    pre = pregrasp(plan, 0.03)
    # Inside the joint limits, the ring finger where the grasp parks it.
    assert np.all(pre.q >= LIMITS[:, 0])
    assert np.all(pre.q <= LIMITS[:, 1])
    ring = list(FINGER_JOINTS["ring"])
    np.testing.assert_array_equal(pre.q[ring], plan.q_contact[ring])
    tips = fingertip_positions(pre.q)[USED]
    contact = fingertip_positions(plan.q_contact)[USED]
    np.testing.assert_allclose(tips, pre.tips, atol=1e-9)
    # Backed off: index and middle by centimetres, the thumb (at its reach in a pinch) by millimetres.
    backoff = np.linalg.norm(tips - contact, axis=1)
    assert np.all(backoff[:2] >= 0.015), backoff
    assert backoff[2] >= 0.003, backoff
    assert np.all(backoff <= 0.03 + MAX_RESIDUAL)
    assert pre.residual <= MAX_RESIDUAL
    # GRASP closes each tip toward the centroid of the tips it started from: the planned tip lies
    # on that line (within the IK residual), between the start and the centroid.
    np.testing.assert_allclose(pre.centroid, tips.mean(axis=0), atol=1e-3)
    for start, planned in zip(tips, contact, strict=True):
        way = pre.centroid - start
        along = (planned - start) @ way / (way @ way)
        miss = np.linalg.norm(start + along * way - planned)
        assert 0.0 < along < 1.0
        assert miss < 1e-3, f"the closing line passes {1e3 * miss:.2f} mm from the planned tip"
    # Open: no link box or tip touches the object where the plan put it.
    assert object_clearance(plan, scenario.object, pre.q, world.settings.tip_radius) > 0.0


def test_closing_centre_is_the_centroid_of_the_backed_off_tips():
    contact = np.array([[0.0, 0.02, 0.0], [0.0, -0.02, 0.0], [0.06, 0.0, 0.0]])
    backoff = np.array([0.03, 0.03, 0.005])
    centre = closing_centre(contact, backoff)
    radial = contact - centre
    out = contact + backoff[:, None] * radial / np.linalg.norm(radial, axis=1, keepdims=True)
    np.testing.assert_allclose(out.mean(axis=0), centre, atol=1e-9)
    # Equal back-offs of a symmetric triangle keep the centroid of the contacts... unequal ones move it.
    assert centre[0] < contact[:, 0].mean()


def test_a_bad_distance_is_refused(world):
    plan = world.plan_grasp(get_scenario("sphere"))
    for bad in (0.0, -0.01, float("nan")):
        with pytest.raises(ValueError, match="distance"):
            pregrasp(plan, bad)
    with pytest.raises(ValueError, match="start"):
        world.reset(get_scenario("sphere"), start="closed")


def test_the_open_start_puts_the_hand_at_the_pregrasp_and_the_object_where_the_plan_has_it(world):
    """The closing itself is the controller's GRASP: blindgrasp_trials' test_inprocess closes from here."""
    plan = world.reset(get_scenario("sphere"), start="open")
    np.testing.assert_allclose(world.read().position, world.pregrasp.q, atol=1e-9)
    np.testing.assert_allclose(world.object_pose()[0], plan.object_position, atol=1e-9)
    assert not any(c.in_contact for c in world.contacts()), "open: no tip touches the object"
    assert world.link_clearance() > 0.0


def test_the_fixture_holds_until_released_then_lets_go_after_the_delay(world):
    scenario = get_scenario("cube").with_overrides(hold_time=0.3)
    plan = world.reset(scenario, start="open")
    assert world.start == "open"
    assert world.held
    assert world.release_time is None
    for _ in range(round(1.0 / 0.003)):  # a second with zero effort: well past hold_time, still held
        world.write(np.zeros(NUM_JOINTS))
    state = world.object_state()
    assert state.held
    assert not state.dropped
    np.testing.assert_allclose(world.object_pose()[0], plan.object_position, atol=1e-4)
    t_ask = world.time
    ends = world.release()  # the scenario's hold_time from now
    assert ends == pytest.approx(t_ask + 0.3)
    assert world.release(5.0) == pytest.approx(t_ask + 0.3), "an earlier release already asked for stands"
    while world.time < ends - 0.003 - 1e-9:
        world.write(np.zeros(NUM_JOINTS))
        assert world.held, f"let go at {world.time:.3f} s, before {ends:.3f} s"
    world.write(np.zeros(NUM_JOINTS))
    assert not world.held
    assert world.release() is None  # nothing to let go any more
    for _ in range(200):
        world.write(np.zeros(NUM_JOINTS))
    assert world.object_state().dropped  # open fingers hold nothing
    # A new reset starts open again, held until asked; release(0) lets go at once.
    world.reset(scenario, start="open")
    assert world.held
    world.release(0.0)
    assert not world.held


def test_the_formed_grasp_start_is_unchanged(world):
    scenario = get_scenario("sphere").with_overrides(hold_time=0.3)
    plan = world.reset(scenario)
    assert world.start == "grasp"
    assert world.pregrasp is None
    assert world.release_time == pytest.approx(0.3)
    np.testing.assert_allclose(world.read().position, plan.q_contact, atol=1e-12)


def test_the_grasp_is_reported_by_hold_after_grasp_or_by_the_event():
    watch = GraspWatch()
    assert not watch.update(0)
    assert not watch.update(3)
    assert not watch.update(1), "HOLD from POSTURE is no grasp taken"
    assert not watch.update(5)
    assert not watch.update(5)
    assert watch.update(1)
    assert not watch.update(1)
    assert watch.update(5, "GRASP: contact after 1.00 s, squeeze 3, 3, 5 N, tip spread 40 mm: HOLD")
    assert not watch.update(3, "GRASP: no contact within 5.0 s: opening (POSTURE 'open')")
    watch.update(5)
    watch.clear()
    assert not watch.update(2)
