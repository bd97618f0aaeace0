import numpy as np
import pytest

from allegro_can_driver.velocity import VelocityEstimator


def _run(estimator, rate, stamps):
    v = None
    for t in stamps:
        v = estimator.update(np.full(2, rate * t), t)
    return v


def test_constant_velocity_is_recovered_without_lag_once_settled():
    est = VelocityEstimator(2, period=0.003, cutoff_hz=60.0)
    v = _run(est, 1.5, 0.003 * np.arange(200))
    np.testing.assert_allclose(v, 1.5, rtol=1e-6)


def test_host_receive_jitter_does_not_enter_the_derivative():
    rng = np.random.default_rng(1)
    true_t = 0.003 * np.arange(300)
    est = VelocityEstimator(2, period=0.003, cutoff_hz=0.0)
    v = None
    for t in true_t:
        # positions follow the hand's clock; the host sees them ±0.8 ms late
        v = est.update(np.full(2, 2.0 * t), t + rng.uniform(0.0, 0.0008))
    np.testing.assert_allclose(v, 2.0, rtol=1e-9)


def test_a_lost_set_counts_as_two_periods():
    est = VelocityEstimator(1, period=0.003, cutoff_hz=0.0)
    est.update(np.array([0.0]), 0.0)
    v = est.update(np.array([0.006]), 0.006)
    assert v[0] == pytest.approx(1.0)


def test_a_long_gap_restarts_from_zero():
    est = VelocityEstimator(1, period=0.003, cutoff_hz=0.0, max_gap=0.1)
    est.update(np.array([0.0]), 0.0)
    est.update(np.array([0.003]), 0.003)
    assert est.update(np.array([5.0]), 1.0)[0] == 0.0


def test_filter_attenuates_quantisation_noise():
    rng = np.random.default_rng(2)
    raw = VelocityEstimator(1, cutoff_hz=0.0)
    filt = VelocityEstimator(1, cutoff_hz=30.0)
    vr, vf = [], []
    for k in range(600):
        q = np.array([8.9e-5 * rng.integers(-1, 2)])
        vr.append(raw.update(q, 0.003 * k)[0])
        vf.append(filt.update(q, 0.003 * k)[0])
    assert np.std(vf[50:]) < 0.5 * np.std(vr[50:])


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="period"):
        VelocityEstimator(1, period=0.0)
    with pytest.raises(ValueError, match="cutoff"):
        VelocityEstimator(1, cutoff_hz=-1.0)
