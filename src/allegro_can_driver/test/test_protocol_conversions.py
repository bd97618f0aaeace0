import math

import numpy as np
import pytest

from allegro_can_driver.protocol import conversions


def test_encoder_scale_is_the_v4_formula():
    # q = raw * (333.3 / 65536) * pi / 180 ≈ 8.8766e-5 rad/count, no offset, no sign flip.
    assert pytest.approx(8.8766e-5, rel=1e-4) == conversions.RAD_PER_COUNT
    np.testing.assert_allclose(
        conversions.counts_to_rad([0, 1000, -1000, 32767]), [0.0, 0.088766, -0.088766, 2.9086], rtol=1e-4
    )


def test_counts_radians_round_trip_within_half_a_count():
    angles = np.linspace(-2.5, 2.5, 101)
    back = conversions.counts_to_rad(conversions.rad_to_counts(angles))
    assert np.max(np.abs(back - angles)) <= conversions.RAD_PER_COUNT / 2 + 1e-12


def test_rad_to_counts_saturates_at_int16():
    assert conversions.rad_to_counts([100.0, -100.0]).tolist() == [32767, -32768]


def test_pwm_clamps_are_the_per_joint_table():
    assert conversions.PWM_CLAMPS.tolist() == [375, 675, 450, 285] * 3 + [525, 405, 270, 270]
    with pytest.raises(ValueError, match="read-only"):
        conversions.PWM_CLAMPS[0] = 1000


@pytest.mark.parametrize("scale", [1200.0, 1e6])
def test_clamps_hold_whatever_the_torque_and_scale(scale):
    pwm = conversions.nm_to_pwm(np.full(16, 1e9), pwm_per_nm=scale, max_torque_nm=1e9)
    assert pwm.tolist() == conversions.PWM_CLAMPS.tolist()
    assert (
        conversions.nm_to_pwm(np.full(16, -1e9), pwm_per_nm=scale, max_torque_nm=1e9).tolist()
        == (-conversions.PWM_CLAMPS).tolist()
    )


def test_newton_metre_limit_then_scale_then_round():
    tau = np.zeros(16)
    tau[1] = 0.2  # 240 PWM, under the 675 clamp
    tau[5] = 2.0  # limited to 0.3 N·m first: 360 PWM
    tau[12] = -0.10004  # rounds to -120
    pwm = conversions.nm_to_pwm(tau, pwm_per_nm=1200.0, max_torque_nm=0.3)
    assert pwm[1] == 240
    assert pwm[5] == 360
    assert pwm[12] == -120
    assert conversions.pwm_to_nm(pwm, 1200.0)[5] == pytest.approx(0.3)


# Scale and N·m limit pairs whose product overflows int64 (or float64, to inf) before the clamps.
HUGE = [
    (1e300, conversions.DEFAULT_MAX_TORQUE_NM),
    (conversions.DEFAULT_PWM_PER_NM, 1e300),
    (1e300, 1e300),
    (1e19, 1.0),
    (1e300, math.inf),
]


@pytest.mark.parametrize(("scale", "limit"), HUGE)
def test_huge_scales_and_limits_give_the_clamp_with_the_commanded_sign(scale, limit):
    # Was: rint(...).astype(int64) wrapped to INT64_MIN, which the clamp turned into full negative PWM.
    tau = np.array([1.0, -1.0, 20.0, -20.0] * 4)
    tau[8:] *= 1e300  # huge torques too
    pwm = conversions.nm_to_pwm(tau, pwm_per_nm=scale, max_torque_nm=limit)
    np.testing.assert_array_equal(np.sign(pwm), np.sign(tau))
    np.testing.assert_array_equal(np.abs(pwm), conversions.PWM_CLAMPS)


def test_a_huge_scale_saturates_even_tiny_torques_with_their_sign():
    tau = np.array([1e-6, -1e-6, 1e-200, -1e-200] * 4)
    pwm = conversions.nm_to_pwm(tau, pwm_per_nm=1e300)
    np.testing.assert_array_equal(np.sign(pwm), np.sign(tau))
    np.testing.assert_array_equal(np.abs(pwm), conversions.PWM_CLAMPS)


@pytest.mark.parametrize(
    ("scale", "limit"), [(conversions.DEFAULT_PWM_PER_NM, conversions.DEFAULT_MAX_TORQUE_NM), *HUGE]
)
def test_infinite_torques_give_the_clamp_with_their_sign(scale, limit):
    tau = np.array([math.inf, -math.inf] * 8)
    pwm = conversions.nm_to_pwm(tau, pwm_per_nm=scale, max_torque_nm=limit)
    np.testing.assert_array_equal(np.sign(pwm), np.sign(tau))
    np.testing.assert_array_equal(np.abs(pwm), conversions.PWM_CLAMPS)  # every limit·scale here is past every clamp


def test_zero_torque_is_zero_pwm_at_any_scale_and_limit():
    tau = np.array([0.0, -0.0] * 8)
    for scale, limit in HUGE:
        assert not conversions.nm_to_pwm(tau, pwm_per_nm=scale, max_torque_nm=limit).any()


def test_nan_torques_are_refused():
    tau = np.zeros(16)
    tau[3] = math.nan
    with pytest.raises(ValueError, match="NaN"):
        conversions.nm_to_pwm(tau)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 0.0, -1.0])
def test_scales_that_are_not_finite_and_positive_are_refused(bad):
    # An infinite scale would make 0 N·m times inf = NaN: refused rather than guessed.
    with pytest.raises(ValueError, match="scale"):
        conversions.nm_to_pwm(np.zeros(16), pwm_per_nm=bad)


def test_wrong_shapes_and_scales_are_refused():
    with pytest.raises(ValueError, match="16"):
        conversions.nm_to_pwm(np.zeros(15))
    with pytest.raises(ValueError, match="scale"):
        conversions.nm_to_pwm(np.zeros(16), pwm_per_nm=0.0)
    with pytest.raises(ValueError, match="limit"):
        conversions.nm_to_pwm(np.zeros(16), max_torque_nm=-1.0)
    with pytest.raises(ValueError, match="limit"):
        conversions.nm_to_pwm(np.zeros(16), max_torque_nm=math.nan)
    with pytest.raises(ValueError, match="16"):
        conversions.clamp_pwm([0] * 4)


def test_clamp_pwm():
    assert conversions.clamp_pwm([10_000] * 16).tolist() == conversions.PWM_CLAMPS.tolist()


def test_clamp_pwm_keeps_the_sign_of_huge_and_infinite_values():
    values = np.array([1e300, -1e300, math.inf, -math.inf] * 4)
    pwm = conversions.clamp_pwm(values)
    np.testing.assert_array_equal(np.sign(pwm), np.sign(values))
    np.testing.assert_array_equal(np.abs(pwm), conversions.PWM_CLAMPS)
    with pytest.raises(ValueError, match="NaN"):
        conversions.clamp_pwm([math.nan] * 16)
