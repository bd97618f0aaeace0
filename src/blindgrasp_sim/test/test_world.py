"""The physics world per scenario: grasp formation, a 2 s hold under a joint PD, drop on opening."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from allegro_description.joints import FINGER_JOINTS, FINGERS, NUM_JOINTS
from allegro_description.postures import PARKED_FINGER
from blindgrasp_sim.physics import SCENARIOS, PhysicsSettings, World, get_scenario
from blindgrasp_sim.physics.grasp import GRASP_FINGERS, grasp_frame
from blindgrasp_sim.physics.kinematics import fingertip_positions, solve_fingertip_ik
from blindgrasp_sim.physics.objects import signed_distance

KP, KD = 2.0, 0.002  # N·m/rad, N·m·s/rad: stable at 3 ms with these link inertias


def pd(world, target):
    reading = world.read()
    q, qd = reading.position, reading.velocity
    return KP * (target - q) - KD * qd + world.gravity_torques(q)


def open_posture(plan):
    """Each grasp finger's tip moved 3 cm away from the object along its contact normal."""
    q_open = plan.q_contact.copy()
    tips = fingertip_positions(plan.q_contact)
    for i, finger in enumerate(GRASP_FINGERS):
        idx = list(FINGER_JOINTS[finger])
        target = tips[FINGERS.index(finger)] + 0.03 * plan.contact_normals[i]
        q_open[idx], _ = solve_fingertip_ik(finger, target, plan.q_contact[idx])
    return q_open


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_grasp_is_formed_from_object_and_hand(world, name):
    scenario = get_scenario(name)
    plan = world.reset(scenario)
    obj = scenario.object
    tips = fingertip_positions(plan.q_contact)[[FINGERS.index(f) for f in GRASP_FINGERS]]
    local = (tips - plan.object_position) @ plan.object_rotation
    # Tip-sphere centres one tip radius off the surface: the tips touch the object.
    np.testing.assert_allclose(signed_distance(obj, local), world.settings.tip_radius, atol=5e-4)
    # Thumb opposes the finger pair along the grasp axis u.
    u = grasp_frame(plan.tilt)[:, 0]
    assert (tips[2] - tips[:2].mean(axis=0)) @ u > 0
    assert world.link_clearance() >= world.settings.link_clearance
    assert abs(world.virtual_frame_beta()) < 1.2  # away from the XYZ Euler singularity at ±π/2
    # The unused ring where the controller parks it: nothing moves when the controller takes over.
    ring = list(FINGER_JOINTS["ring"])
    np.testing.assert_array_equal(plan.q_contact[ring], PARKED_FINGER)
    np.testing.assert_array_equal(plan.q_squeeze[ring], PARKED_FINGER)
    state = world.object_state()
    assert state.held
    assert not state.dropped


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_grasp_holds_2s_under_joint_pd_then_drops_when_fingers_open(world, name):
    scenario = get_scenario(name)
    plan = world.reset(scenario)
    # The hold lets go at the first tick whose simulated time reaches hold_time, not a tick sooner.
    release_ticks = math.ceil(scenario.hold_time / 0.003 - 1e-9)
    for _ in range(release_ticks - 1):
        world.write(pd(world, plan.q_squeeze))
    assert world.object_state().held, f"released before {scenario.hold_time} s (t = {world.time:.3f} s)"
    world.write(pd(world, plan.q_squeeze))
    assert not world.object_state().held, f"still held at t = {world.time:.3f} s"
    start = world.object_state().position
    min_contacts = 3
    for _ in range(round(2.0 / 0.003)):
        world.write(pd(world, plan.q_squeeze))
        min_contacts = min(min_contacts, world.object_state().contacts)
    state = world.object_state()
    assert not state.held
    assert not state.dropped, f"dropped at {state.drop_time:.3f} s"
    assert min_contacts >= 2
    assert state.contacts == 3
    assert np.linalg.norm(state.position - start) < 0.015
    assert all(c.normal_force > 0 for c in world.contacts() if c.finger != "ring")

    q_open = open_posture(plan)
    t_open = world.time
    for _ in range(round(1.0 / 0.003)):
        world.write(pd(world, q_open))
        if world.object_state().dropped:
            break
    state = world.object_state()
    assert state.dropped
    assert t_open <= state.drop_time < t_open + 1.0


def test_object_falls_without_the_hold_and_without_effort(world):
    scenario = get_scenario("cube").with_overrides(hold_time=0.0)
    world.reset(scenario)
    assert not world.object_state().held
    for _ in range(200):
        world.write(np.zeros(NUM_JOINTS))
    assert world.object_state().dropped


def test_hold_keeps_the_object_fixed_until_hold_time(world):
    scenario = get_scenario("sphere").with_overrides(hold_time=0.3)
    plan = world.reset(scenario)
    for _ in range(60):  # 0.18 s: before the hand-over ramp (the last 0.1 s of the hold)
        world.write(np.zeros(NUM_JOINTS))
    state = world.object_state()
    assert state.held
    np.testing.assert_allclose(state.position, plan.object_position, atol=1e-4)
    for _ in range(39):
        world.write(np.zeros(NUM_JOINTS))
    assert world.object_state().held  # 0.297 s
    world.write(np.zeros(NUM_JOINTS))
    assert not world.object_state().held  # released at 0.300 s


def test_external_wrench_pushes_the_object_for_its_duration(world):
    scenario = get_scenario("sphere").with_overrides(hold_time=0.0)
    world.reset(scenario)
    with pytest.raises(ValueError, match="finite"):
        world.apply_wrench(np.array([np.nan, 0, 0]), np.zeros(3), 0.1)
    with pytest.raises(ValueError, match="duration"):
        world.apply_wrench(np.zeros(3), np.zeros(3), 0.0)
    moved = []
    for force in (0.0, 5.0):
        plan = world.reset(scenario)
        start = world.object_state().position
        if force:
            world.apply_wrench(np.array([0.0, force, 0.0]), np.zeros(3), 0.03)
        for _ in range(20):
            world.write(pd(world, plan.q_squeeze))
        moved.append(world.object_state().position[1] - start[1])
    assert moved[1] - moved[0] > 2e-3


def test_torque_limit_and_bad_effort(world):
    world.reset(get_scenario("sphere"))
    effort = np.zeros(NUM_JOINTS)
    effort[1] = 3.0
    effort[2] = -3.0
    returned = world.write(effort)
    reading = world.read()
    np.testing.assert_array_equal(returned, reading.effort)  # write returns what read reports applied
    assert reading.stamp == pytest.approx(world.time)
    assert world.tick == 1
    assert reading.effort[1] == pytest.approx(0.65)
    assert reading.effort[2] == pytest.approx(-0.65)
    before = world.tick
    for bad in (np.full(NUM_JOINTS, np.nan), np.zeros(15)):
        with pytest.raises(ValueError, match="effort must be 16 finite values"):
            world.write(bad)
    assert world.tick == before
    np.testing.assert_array_equal(world.read().effort, reading.effort)  # a refused write changes nothing


def test_coulomb_friction_sticks_small_torques():
    with World(PhysicsSettings(gravity=(0.0, 0.0, 0.0), coulomb_friction=0.02)) as w:
        w.reset(get_scenario("sphere").with_overrides(hold_time=10.0))
        q0 = w.read().position
        small = np.zeros(NUM_JOINTS)
        small[9] = 0.01  # ring proximal: free of the object; below the 0.02 N·m friction
        for _ in range(30):
            w.write(small)
        assert abs(w.read().position[9] - q0[9]) < 1e-3
        large = np.zeros(NUM_JOINTS)
        large[9] = 0.1
        for _ in range(30):
            w.write(large)
        assert w.read().position[9] - q0[9] > 1e-2


def test_joint_armature_slows_the_joints_and_keeps_the_weight():
    # The same torque step on the free ring finger's distal joint: with the armature the joint
    # accelerates I_link / (I_link + I_a) times as fast; the gravity torques stay the same.
    moved = []
    for armature in (0.0, 1e-3):
        with World(PhysicsSettings(gravity=(0.0, 0.0, 0.0), joint_armature=(armature,))) as w:
            w.reset(get_scenario("sphere").with_overrides(hold_time=10.0))
            q0 = w.read().position
            tau = np.zeros(NUM_JOINTS)
            tau[11] = 0.005
            for _ in range(3):
                w.write(tau)
            moved.append(w.read().position[11] - q0[11])
    assert moved[0] > 0
    assert moved[1] > 0
    assert moved[0] / moved[1] > 20  # 1.4e-5 kg·m² of link against 1e-3 of armature
    with World(PhysicsSettings()) as bare, World(PhysicsSettings(joint_armature=(2e-3,))) as heavy:
        q = np.full(NUM_JOINTS, 0.3)
        assert np.allclose(bare.gravity_torques(q), heavy.gravity_torques(q), atol=1e-9)


def test_gravity_is_configurable():
    with World(PhysicsSettings(gravity=(0.0, 0.0, 0.0))) as w:
        w.reset(get_scenario("cube").with_overrides(hold_time=0.0))
        start = w.object_state().position
        for _ in range(100):
            w.write(np.zeros(NUM_JOINTS))
        assert not w.object_state().dropped
        assert np.linalg.norm(w.object_state().position - start) < 0.01


def test_settings_are_validated():
    for bad, message in (
        ({"physics_step": 0.002, "substeps": 1}, r"physics_step must be in \(0, 0.001\] s"),
        ({"physics_step": 0.001, "substeps": 2}, "must equal the 3 ms control tick"),
        ({"gravity": (0.0, float("nan"), -9.81)}, "physics settings must be finite"),
        ({"torque_limit": 0.0}, "torque_limit > 0"),
        ({"coulomb_friction": -0.1}, "friction must be >= 0"),
        ({"joint_armature": (0.001, 0.002)}, "joint_armature needs 1 or 16 finite values"),
        ({"joint_armature": (-0.001,)}, "joint_armature needs 1 or 16 finite values >= 0"),
        ({"joint_armature": (float("inf"),)}, "joint_armature needs 1 or 16 finite values"),
    ):
        with pytest.raises(ValueError, match=message):
            PhysicsSettings(**bad)


def test_scenario_overrides_are_validated():
    sphere = get_scenario("sphere")
    assert sphere.with_overrides(mass=0.09).object.mass == 0.09
    with pytest.raises(ValueError, match="unknown scenario"):
        get_scenario("teapot")
    with pytest.raises(ValueError, match="hold_time"):
        sphere.with_overrides(hold_time=float("nan"))
    with pytest.raises(ValueError, match="positive"):
        sphere.with_overrides(mass=-1.0)


def test_a_grasp_that_cannot_be_formed_leaves_the_world_unchanged(world):
    plan = world.reset(get_scenario("sphere"))
    for _ in range(5):
        world.write(pd(world, plan.q_squeeze))
    before = (world.tick, world.object_state().position.copy(), world.read().position.copy())
    huge = get_scenario("sphere").with_overrides(size=(0.5,))  # far beyond the hand's reach
    huge = dataclasses.replace(huge, grasp=dataclasses.replace(huge.grasp, tilts=(-0.7,)))  # one try: fast
    with pytest.raises(RuntimeError, match="no grasp found"):
        world.reset(huge)
    assert world.tick == before[0]
    np.testing.assert_array_equal(world.object_state().position, before[1])
    np.testing.assert_array_equal(world.read().position, before[2])
    assert world.scenario.object.size == (0.0375,)


def test_motion_margin_follows_the_rigid_frame_motion_and_flags_what_is_out_of_reach():
    from allegro_description.frame import virtual_frame_pose
    from blindgrasp_sim.physics.grasp import REACH_HEADROOM, motion_margin, solve_grasp
    from blindgrasp_sim.physics.kinematics import finger_limits

    scenario = get_scenario("sphere")
    # The grasp where the rest postures reach (the scenario's own is placed, see below).
    reached = dataclasses.replace(scenario.grasp, placement=None)
    plan = solve_grasp(scenario.object, reached, -0.6, PhysicsSettings().tip_radius)
    q = plan.q_contact
    assert motion_margin(q, ()) == np.inf  # nothing asked: only the posture's own margin counts
    turn = (0.0, 0.0, 0.0, 0.0, 0.0, 0.6)
    margin = motion_margin(q, (turn,))
    assert 0.0 < margin < 0.5
    # Check it independently: the tip triangle turned by headroom·0.6 rad about its own ρz.
    tips = fingertip_positions(q)[[FINGERS.index(f) for f in GRASP_FINGERS]]
    centre, R = virtual_frame_pose(tips)
    rz = R[:, 2]
    angle = REACH_HEADROOM * 0.6
    K = np.array([[0, -rz[2], rz[1]], [rz[2], 0, -rz[0]], [-rz[1], rz[0], 0]])
    turn_matrix = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
    for i, finger in enumerate(GRASP_FINGERS):
        target = centre + turn_matrix @ (tips[i] - centre)
        q_end, miss = solve_fingertip_ik(finger, target, q[list(FINGER_JOINTS[finger])])
        assert miss < 1e-3
        limits = finger_limits(finger)
        assert np.all(q_end >= limits[:, 0] - 1e-9)
        assert np.all(q_end <= limits[:, 1] + 1e-9)
    # The 0.04 m lift is within the joints' reach, but carried along, the sphere meets the index's
    # middle link a third of the way up (what the lift demo shows): with the object it is blocked.
    lift = (0.0, 0.0, 0.04, 0.0, 0.0, 0.0)
    assert motion_margin(q, (lift,)) > 0.1
    carried = (scenario.object, plan.object_position, plan.object_rotation)
    assert motion_margin(q, (lift,), obj=carried, tip_radius=PhysicsSettings().tip_radius) < 0.0
    assert motion_margin(q, (turn,), obj=carried, tip_radius=PhysicsSettings().tip_radius) == pytest.approx(margin)
    # 10 cm up is beyond the fingers: a negative score, less negative the farther the tips got.
    far = motion_margin(q, ((0.0, 0.0, 0.10, 0.0, 0.0, 0.0),))
    farther = motion_margin(q, ((0.0, 0.0, 0.30, 0.0, 0.0, 0.0),))
    assert -1.0 <= farther < far < 0.0


# What the planner finds for the paper's motions (sim README, "Grasp formation"): the prism's
# Δr keeps the joints 0.1 rad inside their limits and the links off the object. The placed sphere
# and cube make their motions with less room (0.04-0.05 rad) but without a link meeting them.
REACHABLE = {"paper-prism": (True,), "sphere": (False, False), "cube": (False,)}
COMPLETED = {"paper-prism": (True,), "sphere": (True, True), "cube": (True,)}


@pytest.mark.parametrize("name", list(REACHABLE))
def test_the_chosen_grasp_is_the_one_that_keeps_the_scenarios_motions(world, name):
    from blindgrasp_sim.physics.grasp import motion_margin, solve_grasp
    from blindgrasp_sim.physics.world import MAX_IK_RESIDUAL, MIN_MOTION_MARGIN

    scenario = get_scenario(name)
    plan = world.plan_grasp(scenario)
    assert tuple(m >= MIN_MOTION_MARGIN for m in plan.motion_margins) == REACHABLE[name]
    assert tuple(m > 0.0 for m in plan.motion_margins) == COMPLETED[name]
    carried = (scenario.object, plan.object_position, plan.object_rotation)
    for delta, margin in zip(scenario.grasp.reach, plan.motion_margins, strict=True):
        alone = motion_margin(plan.q_contact, (delta,), obj=carried, tip_radius=world.settings.tip_radius)
        assert margin == pytest.approx(min(plan.limit_margin, alone), abs=1e-12)
    # No reachable candidate with a larger tilt (farther from the Euler singularity) does more.
    for tilt in (t for t in scenario.grasp.tilts if abs(t) > abs(plan.tilt) + 1e-9):
        other = solve_grasp(scenario.object, scenario.grasp, tilt, world.settings.tip_radius)
        if other.residual <= MAX_IK_RESIDUAL and other.reachable(MIN_MOTION_MARGIN) >= plan.reachable(
            MIN_MOTION_MARGIN
        ):
            world._planner._place(scenario, other)
            assert world._planner.link_clearance() < world.settings.link_clearance


def test_a_placed_object_stays_put_and_each_finger_takes_its_roomiest_posture():
    from blindgrasp_sim.physics.grasp import PLACED_RESTS, solve_grasp
    from blindgrasp_sim.physics.kinematics import finger_limits, link_sample_points
    from blindgrasp_sim.physics.world import MAX_IK_RESIDUAL

    scenario = get_scenario("sphere")
    tip_radius = PhysicsSettings().tip_radius
    spec = scenario.grasp
    assert spec.placement is not None
    plan = solve_grasp(scenario.object, spec, spec.tilts[0], tip_radius)
    np.testing.assert_array_equal(plan.object_position, spec.placement)
    assert plan.residual < 2e-4
    tips = fingertip_positions(plan.q_contact)[[FINGERS.index(f) for f in GRASP_FINGERS]]
    local = (tips - plan.object_position) @ plan.object_rotation
    np.testing.assert_allclose(signed_distance(scenario.object, local), tip_radius, atol=3e-4)
    for i, finger in enumerate(GRASP_FINGERS):
        idx = list(FINGER_JOINTS[finger])
        chosen = plan.q_contact[idx]
        points, _ = link_sample_points(finger, chosen, 3, tip_radius)
        assert np.min(signed_distance(scenario.object, (points - plan.object_position) @ plan.object_rotation)) > 0.013
        limits = finger_limits(finger)

        def room(q, limits=limits):
            return float(np.min(np.minimum(q - limits[:, 0], limits[:, 1] - q)))

        # No other start reaches the contact with more room to the limits and its links clear.
        for rest in PLACED_RESTS:
            other, miss = solve_fingertip_ik(finger, tips[i], rest[4 * i : 4 * i + 4], rest[4 * i : 4 * i + 4])
            other_points, _ = link_sample_points(finger, other, 3, tip_radius)
            clear = np.min(
                signed_distance(scenario.object, (other_points - plan.object_position) @ plan.object_rotation)
            )
            if miss < 2e-4 and clear > 0.0154:
                assert room(other) <= room(chosen) + 1e-3  # the same posture, reached from another start
    # Where the rest postures put the sphere (placement None), the lift is blocked; placed, it is not.
    reached = solve_grasp(scenario.object, dataclasses.replace(spec, placement=None), -0.6, tip_radius)
    assert reached.motion_margins[1] < 0.0 < plan.motion_margins[1]
    assert reached.residual < MAX_IK_RESIDUAL
    # A placement out of the fingers' reach is reported by the residual, not hidden.
    far = solve_grasp(scenario.object, dataclasses.replace(spec, placement=(0.25, 0.0, 0.0)), 0.4, tip_radius)
    assert far.residual > MAX_IK_RESIDUAL
