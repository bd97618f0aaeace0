import math

import numpy as np
import pytest

from allegro_can_driver.protocol.conversions import (
    PWM_CLAMPS,
    RAD_PER_COUNT,
    clamp_pwm,
    counts_to_rad,
    nm_to_pwm,
    pwm_to_nm,
    rad_to_counts,
)


def test_encoder_scale_is_the_v4_formula():
    # q = raw * (333.3 / 65536) * pi / 180 ≈ 8.8766e-5 rad/count, no offset, no sign flip.
    assert pytest.approx(8.8766e-5, rel=1e-4) == RAD_PER_COUNT
    np.testing.assert_allclose(counts_to_rad([0, 1000, -1000, 32767]), [0.0, 0.088766, -0.088766, 2.9086], rtol=1e-4)


def test_counts_radians_round_trip_within_half_a_count():
    angles = np.linspace(-2.5, 2.5, 101)
    back = counts_to_rad(rad_to_counts(angles))
    assert np.max(np.abs(back - angles)) <= RAD_PER_COUNT / 2 + 1e-12


def test_rad_to_counts_saturates_at_int16():
    assert rad_to_counts([100.0, -100.0]).tolist() == [32767, -32768]


def test_pwm_clamps_are_the_per_joint_table():
    assert PWM_CLAMPS.tolist() == [375, 675, 450, 285] * 3 + [525, 405, 270, 270]
    with pytest.raises(ValueError, match="read-only"):
        PWM_CLAMPS[0] = 1000


@pytest.mark.parametrize("scale", [1200.0, 1e6])
def test_clamps_hold_whatever_the_torque_and_scale(scale):
    pwm = nm_to_pwm(np.full(16, 1e9), pwm_per_nm=scale, max_torque_nm=1e9)
    assert pwm.tolist() == PWM_CLAMPS.tolist()
    assert nm_to_pwm(np.full(16, -1e9), pwm_per_nm=scale, max_torque_nm=1e9).tolist() == (-PWM_CLAMPS).tolist()


def test_newton_metre_limit_then_scale_then_round():
    tau = np.zeros(16)
    tau[1] = 0.2  # 240 PWM, under the 675 clamp
    tau[5] = 2.0  # limited to 0.3 N·m first: 360 PWM
    tau[12] = -0.10004  # rounds to -120
    pwm = nm_to_pwm(tau, pwm_per_nm=1200.0, max_torque_nm=0.3)
    assert pwm[1] == 240
    assert pwm[5] == 360
    assert pwm[12] == -120
    assert pwm_to_nm(pwm, 1200.0)[5] == pytest.approx(0.3)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_torques_are_refused(bad):
    tau = np.zeros(16)
    tau[3] = bad
    with pytest.raises(ValueError, match="finite"):
        nm_to_pwm(tau)


def test_wrong_shapes_and_scales_are_refused():
    with pytest.raises(ValueError, match="16"):
        nm_to_pwm(np.zeros(15))
    with pytest.raises(ValueError, match="scale"):
        nm_to_pwm(np.zeros(16), pwm_per_nm=0.0)
    with pytest.raises(ValueError, match="limit"):
        nm_to_pwm(np.zeros(16), max_torque_nm=-1.0)
    with pytest.raises(ValueError, match="16"):
        clamp_pwm([0] * 4)


def test_clamp_pwm():
    assert clamp_pwm([10_000] * 16).tolist() == PWM_CLAMPS.tolist()
