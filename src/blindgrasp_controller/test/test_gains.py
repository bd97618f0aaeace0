"""The ε gain rule and the paper's gain profiles."""

from __future__ import annotations

import numpy as np
import pytest

from blindgrasp_controller.law.gains import PAPER_HARDWARE, PAPER_SIMULATION, PROFILES, PidGains, epsilon_rule


def test_epsilon_rule_gives_the_papers_simulation_gains():
    gains = epsilon_rule(np.array([1, 1, 1, 0.01, 0.01, 0.01]), np.ones(6), np.full(6, 2.5), 0.008)
    np.testing.assert_allclose(gains.kp, [313.5] * 3 + [3.135] * 3)
    np.testing.assert_allclose(gains.ki, [125.0] * 3 + [1.25] * 3)
    np.testing.assert_allclose(gains.kd, [127.5] * 3 + [1.275] * 3)
    np.testing.assert_allclose(PAPER_SIMULATION.kp, gains.kp)


def test_epsilon_rule_closed_loop_poles():
    # With exact M̄ the per-axis loop s³ M̄ + K_d s² + K_p s + K_i = M̄ (s + 1/ε)(s² + k2 s + k1).
    gains = epsilon_rule(np.ones(6), np.ones(6), np.full(6, 2.5), 0.008)
    poles = np.sort(np.roots([1.0, gains.kd[0], gains.kp[0], gains.ki[0]]).real)
    np.testing.assert_allclose(poles, [-125.0, -2.0, -0.5], rtol=1e-9)


def test_hardware_profile_is_the_papers_table():
    np.testing.assert_allclose(PAPER_HARDWARE.kp, [500, 500, 500, 0.28, 0.28, 0.28])
    np.testing.assert_allclose(PAPER_HARDWARE.ki, [50, 50, 50, 0.6, 0.6, 0.6])
    np.testing.assert_allclose(PAPER_HARDWARE.kd, [0.008, 0.008, 0.008, 0.16, 0.16, 0.16])
    assert set(PROFILES) == {"paper_hardware", "paper_simulation"}


def test_per_axis_scaling():
    scaled = PAPER_SIMULATION.scaled(kd=[0.1] * 6)
    np.testing.assert_allclose(scaled.kd, PAPER_SIMULATION.kd * 0.1)
    np.testing.assert_allclose(scaled.kp, PAPER_SIMULATION.kp)


def test_bad_gains_are_refused():
    with pytest.raises(ValueError, match="kp"):
        PidGains(np.full(6, np.nan), np.ones(6), np.ones(6))
    with pytest.raises(ValueError, match="kd"):
        PidGains(np.ones(6), np.ones(6), -np.ones(6))
    with pytest.raises(ValueError, match="ki"):
        PidGains(np.ones(6), np.ones(5), np.ones(6))
    with pytest.raises(ValueError, match="epsilon"):
        epsilon_rule(np.ones(6), np.ones(6), np.ones(6), 0.0)
    with pytest.raises(ValueError, match="positive"):
        epsilon_rule(np.zeros(6), np.ones(6), np.ones(6), 0.01)
