"""The physics-backed emulated hand: PWM → joint torque → the simulator's world, one step per tick."""

from __future__ import annotations

import numpy as np
import pytest

from allegro_can_driver.physics_hand import PhysicsHand
from allegro_can_driver.protocol.conversions import PWM_CLAMPS, RAD_PER_COUNT
from allegro_can_driver.testing import ManualClock, ScriptedBus
from blindgrasp_sim.physics import World


@pytest.fixture
def world():
    w = World()
    yield w
    w.close()


def test_the_received_pwm_is_the_worlds_joint_torque_after_the_clamps_and_scale(world):
    hand = PhysicsHand(ScriptedBus(ManualClock()), world)
    hand.servo_on = True
    hand.pwm[:] = [100, -200, 5000, -5000] * 4  # 5000 is past every clamp
    hand.begin()
    hand.step(0.003)
    expected = np.clip(hand.pwm, -PWM_CLAMPS, PWM_CLAMPS) / 1200.0
    np.testing.assert_allclose(
        world.applied_effort, np.clip(expected, -world.settings.torque_limit, world.settings.torque_limit)
    )
    assert world.tick == 1
    assert hand.ticks == 1


def test_frozen_until_begin_then_one_world_step_per_3_ms(world):
    hand = PhysicsHand(ScriptedBus(ManualClock()), world)
    q0 = world.read().position
    hand.servo_on = True
    hand.pwm[:] = 50
    hand.step(0.003)
    assert world.tick == 0  # the grasp stands still until the controller takes it
    np.testing.assert_array_equal(hand.q, q0)
    hand.begin()
    hand.step(0.003)
    hand.step(0.006)  # a 6 ms period: two ticks
    assert world.tick == 3
    np.testing.assert_allclose(hand.q, world.read().position)
    assert np.abs(hand.q - q0).max() > RAD_PER_COUNT  # the torques moved the joints


def test_servo_off_means_no_torque_in_the_world(world):
    hand = PhysicsHand(ScriptedBus(ManualClock()), world)
    hand.pwm[:] = 300
    hand.servo_on = False
    hand.begin()
    hand.step(0.003)
    assert not world.applied_effort.any()
