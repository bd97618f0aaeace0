"""Quintic reference ramps: boundary conditions, continuity when re-planned, steps."""

from __future__ import annotations

import numpy as np

from blindgrasp_controller.law.reference import QuinticRamp


def test_minimum_jerk_boundary_conditions_and_monotonicity():
    ramp = QuinticRamp(1.0, 2.0, np.zeros(2), np.array([0.02, -0.6]))
    r, v, a = ramp.evaluate(1.0)
    np.testing.assert_allclose(r, 0.0)
    np.testing.assert_allclose(v, 0.0)
    np.testing.assert_allclose(a, 0.0)
    r, v, a = ramp.evaluate(3.0 - 1e-12)
    np.testing.assert_allclose(r, [0.02, -0.6], atol=1e-9)
    np.testing.assert_allclose(v, 0.0, atol=1e-9)
    np.testing.assert_allclose(a, 0.0, atol=1e-6)
    mid, vmid, _ = ramp.evaluate(2.0)
    np.testing.assert_allclose(mid, [0.01, -0.3])
    np.testing.assert_allclose(vmid, 1.875 * np.array([0.02, -0.6]) / 2.0)  # min-jerk peak rate 15/8 h/T
    samples = np.array([ramp.evaluate(t)[0][0] for t in np.linspace(1.0, 3.0, 200)])
    assert np.all(np.diff(samples) >= -1e-15)
    assert not ramp.done(2.9)
    assert ramp.done(3.0)
    np.testing.assert_allclose(ramp.evaluate(10.0)[0], [0.02, -0.6])
    np.testing.assert_allclose(ramp.evaluate(0.0)[0], 0.0)  # before the start it holds the start


def test_velocity_and_acceleration_are_derivatives_of_position():
    ramp = QuinticRamp(0.0, 1.5, np.array([0.1]), np.array([-0.2]), v0=np.array([0.3]), a0=np.array([-1.0]))
    h = 1e-6
    for t in np.linspace(0.05, 1.45, 15):
        r_plus, v_plus, _ = ramp.evaluate(t + h)
        r_minus, v_minus, _ = ramp.evaluate(t - h)
        _, v, a = ramp.evaluate(t)
        np.testing.assert_allclose(v, (r_plus - r_minus) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(a, (v_plus - v_minus) / (2 * h), atol=1e-5)


def test_replanning_mid_ramp_is_continuous():
    first = QuinticRamp(0.0, 2.0, np.zeros(1), np.ones(1))
    state = first.evaluate(0.7)
    second = QuinticRamp(0.7, 1.0, state[0], -np.ones(1), v0=state[1], a0=state[2])
    for before, after in zip(state, second.evaluate(0.7), strict=True):
        np.testing.assert_allclose(after, before, atol=1e-12)
    np.testing.assert_allclose(second.evaluate(1.7)[0], -1.0)


def test_zero_duration_is_a_step():
    ramp = QuinticRamp(0.0, 0.0, np.zeros(3), np.ones(3))
    r, v, _ = ramp.evaluate(0.0)
    np.testing.assert_allclose(r, 1.0)
    np.testing.assert_allclose(v, 0.0)
    assert ramp.done(0.0)
