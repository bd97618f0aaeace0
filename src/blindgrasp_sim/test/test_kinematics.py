"""Joint order and signs: pybullet's tip positions equal the controller's model; torques move joints."""

from __future__ import annotations

import numpy as np
import pytest

from allegro_description.joints import FINGER_JOINTS, NUM_JOINTS
from blindgrasp_sim.physics.kinematics import (
    LIMITS,
    finger_jacobian,
    fingertip_position,
    fingertip_positions,
    solve_fingertip_ik,
)
from blindgrasp_sim.physics.world import PhysicsSettings, World


def test_pybullet_tips_match_the_controllers_hand_model(world):
    from blindgrasp_controller.hand_model import HandModel

    model = HandModel()
    rng = np.random.default_rng(4)
    worst = 0.0
    for _ in range(200):
        q = rng.uniform(LIMITS[:, 0], LIMITS[:, 1])
        world.set_joint_positions(q)
        sim = world.fingertip_positions()
        worst = max(worst, float(np.max(np.linalg.norm(sim - model.fingertip_positions(q), axis=1))))
        np.testing.assert_allclose(sim, fingertip_positions(q), atol=1e-6)
    assert worst < 1e-3, f"largest tip difference {worst * 1e3:.3f} mm"


def test_gravity_torques_match_the_controllers_model(world):
    from blindgrasp_controller.hand_model import HandModel

    model = HandModel()
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.uniform(LIMITS[:, 0], LIMITS[:, 1])
        # Both give the torque that holds the hand still against gravity -z (palm frame). They
        # differ by up to ~2 mN·m: the sim's distal box stops a tip radius short, which moves
        # its centre of mass 6 mm (the controller's model is meant to be approximate).
        np.testing.assert_allclose(world.gravity_torques(q), model.gravity_torques(q), atol=4e-3)


def test_analytic_jacobian_matches_finite_differences():
    rng = np.random.default_rng(1)
    for finger in ("index", "thumb"):
        q = rng.uniform(LIMITS[list(FINGER_JOINTS[finger]), 0], LIMITS[list(FINGER_JOINTS[finger]), 1])
        J = finger_jacobian(finger, q)
        for j in range(4):
            dq = np.zeros(4)
            dq[j] = 1e-6
            fd = (fingertip_position(finger, q + dq) - fingertip_position(finger, q - dq)) / 2e-6
            np.testing.assert_allclose(J[:, j], fd, atol=1e-8)


def test_ik_reaches_a_reachable_point_inside_limits():
    q_goal = np.array([0.1, 0.6, 0.7, 0.4])
    target = fingertip_position("middle", q_goal)
    q, residual = solve_fingertip_ik("middle", target, np.array([0.0, 0.3, 0.3, 0.3]))
    assert residual < 1e-5
    limits = LIMITS[list(FINGER_JOINTS["middle"])]
    assert np.all(q >= limits[:, 0])
    assert np.all(q <= limits[:, 1])


@pytest.mark.parametrize("joint", range(NUM_JOINTS))
def test_positive_torque_moves_the_joint_positively(joint):
    with World(PhysicsSettings(gravity=(0.0, 0.0, 0.0))) as w:
        q0 = LIMITS.mean(axis=1)
        moves = []
        for sign in (1.0, -1.0):
            w.set_joint_positions(q0)
            effort = np.zeros(NUM_JOINTS)
            effort[joint] = sign * 0.05
            for _ in range(10):
                w.write(effort)
            reading = w.read()
            q, applied = reading.position, reading.effort
            assert applied[joint] == sign * 0.05
            moves.append(q - q0)
        assert moves[0][joint] > 1e-3
        assert moves[1][joint] < -1e-3


def test_link_sample_jacobians_match_finite_differences():
    from blindgrasp_sim.physics.kinematics import link_sample_points

    q = np.array([1.0, 0.3, 0.7, 0.5])
    points, J = link_sample_points("thumb", q, 3, 0.012)
    assert points.shape == (12, 3)
    for j in range(4):
        dq = np.zeros(4)
        dq[j] = 1e-6
        fd = (
            link_sample_points("thumb", q + dq, 3, 0.012)[0] - link_sample_points("thumb", q - dq, 3, 0.012)[0]
        ) / 2e-6
        np.testing.assert_allclose(J[:, :, j], fd, atol=1e-8)
