"""crossing_reset: the integral wound up through static friction is dropped where the error first crosses zero."""

from __future__ import annotations

import numpy as np
import pytest

from blindgrasp_controller.grasps import SPHERE_GRASP
from blindgrasp_controller.law import (
    ControllerConfig,
    ConventionalController,
    Frame,
    Mode,
    PidGains,
    ProposedController,
)

DT = 0.003
BARE = {"internal_force_gain": 0.0, "hand_gravity_compensation": False, "park_kp": 0.0, "park_kd": 0.0}
TURN = 0.2  # commanded yaw [rad]


class FrameProbe:
    """x of joint angles as the test's controllers see it: γ_a from the grasp's frame (attitude_frame grasp)."""

    def __init__(self) -> None:
        self.law = ProposedController(ControllerConfig(attitude_frame="grasp"))
        self.t = 0.0
        self.x(SPHERE_GRASP)  # R_0 is the frame at the grasp: x(SPHERE_GRASP) has γ_a = 0

    def x(self, q: np.ndarray) -> np.ndarray:
        self.t += DT
        return self.law.step(self.t, q, np.zeros(16))[1].x


def frame_moved(delta: np.ndarray) -> np.ndarray:
    """Joint angles whose virtual frame is x(SPHERE_GRASP) + delta (Newton steps on the frame's Jacobian)."""
    probe = FrameProbe()
    goal = probe.x(SPHERE_GRASP) + delta
    q = SPHERE_GRASP.copy()
    for _ in range(8):
        x = probe.x(q)
        jac = np.empty((6, 16))
        for j in range(16):
            dq = np.zeros(16)
            dq[j] = 1e-6
            jac[:, j] = (probe.x(q + dq) - x) / 1e-6
        q = q + np.linalg.lstsq(jac, goal - x, rcond=None)[0]
    np.testing.assert_allclose(probe.x(q), goal, atol=1e-9)
    return q


def controller(reset: float, tolerance: float = 0.02) -> ProposedController:
    """Only the integral acts (K_i 1 on every axis), no torque limit, a band on every axis."""
    gains = PidGains(np.zeros(6), np.ones(6), np.zeros(6))
    config = ControllerConfig(
        **BARE,  # type: ignore[arg-type]
        torque_limit=np.full(16, 1e6),
        gains=gains,
        integral_limit=np.full(6, 1e6),
        tolerance=np.full(6, tolerance),
        tolerance_gating=False,
        attitude_frame="grasp",
        crossing_reset=np.array([0.0, 0.0, 0.0, 0.0, 0.0, reset]),
    )
    law = ProposedController(config)
    law.step(0.0, SPHERE_GRASP, np.zeros(16))
    ok, message = law.set_mode(Mode.TRACK)
    assert ok, message
    law.set_reference(Frame.INITIAL, [0.0, 0.0, 0.0], [0.0, 0.0, TURN], duration=0.001)
    return law


def run(law: ProposedController, q: np.ndarray, start: int, ticks: int) -> list[np.ndarray]:
    return [law.step((start + k) * DT, q, np.zeros(16))[1].integrator.copy() for k in range(ticks)]


BEYOND = frame_moved(np.array([0.0, 0.0, 0.0, 0.0, 0.0, TURN + 0.05]))  # 0.05 rad past the goal
SHORT = frame_moved(np.array([0.0, 0.0, 0.0, 0.0, 0.0, TURN - 0.05]))  # 0.05 rad short of it


@pytest.mark.parametrize("fraction", [1.0, 0.5])
def test_the_first_crossing_drops_the_fraction_of_the_wound_up_integral(fraction):
    law = controller(fraction)
    wound = run(law, SPHERE_GRASP, 1, 200)[-1]  # stuck at the start: e = -0.2, ∫e winds down
    assert wound[5] == pytest.approx(-TURN * 200 * DT, rel=0.02)
    after = run(law, BEYOND, 201, 1)[0]  # the frame is past the goal: e = +0.05 while -K_i ∫e still pushes on
    assert after[5] == pytest.approx((1.0 - fraction) * wound[5] + 0.05 * DT, abs=1e-9)  # then this tick's e dt
    np.testing.assert_allclose(after[:5], wound[:5], atol=0.05 * DT)  # the other axes are not touched
    # Once per reference: the next crossings integrate as the paper's law does.
    again = run(law, SHORT, 202, 1)[0]
    assert again[5] == pytest.approx(after[5] - 0.05 * DT, abs=1e-9)
    back = run(law, BEYOND, 203, 1)[0]
    assert back[5] == pytest.approx(again[5] + 0.05 * DT, abs=1e-9)


def test_off_by_default_and_the_paper_keeps_the_wound_up_integral():
    law = controller(0.0)
    wound = run(law, SPHERE_GRASP, 1, 200)[-1]
    after = run(law, BEYOND, 201, 1)[0]
    assert after[5] == pytest.approx(wound[5] + 0.05 * DT, abs=1e-9)


def test_an_error_that_never_left_its_band_keeps_its_integral():
    law = controller(1.0, tolerance=0.5)  # the 0.2 rad turn is inside a 0.5 rad band
    wound = run(law, SPHERE_GRASP, 1, 200)[-1]
    after = run(law, BEYOND, 201, 1)[0]
    assert after[5] == pytest.approx(wound[5] + 0.05 * DT, abs=1e-9)


def test_a_crossing_the_integral_does_not_push_through_keeps_it():
    """Crossing the goal with -K_i ∫e pulling back toward it (e.g. a disturbance pushed the frame over)."""
    law = controller(1.0)
    run(law, SPHERE_GRASP, 1, 200)
    law._integral[5] = 0.3  # the integral on the far side of zero: it pulls the frame back
    integral = run(law, BEYOND, 201, 1)[0]  # e goes -0.2 -> +0.05
    assert integral[5] == pytest.approx(0.3 + 0.05 * DT, abs=1e-9)


def test_a_new_reference_arms_the_reset_again():
    law = controller(1.0)
    run(law, SPHERE_GRASP, 1, 200)
    assert run(law, BEYOND, 201, 1)[0][5] == pytest.approx(0.05 * DT, abs=1e-9)  # reset, then this tick's e dt
    law.set_reference(Frame.INITIAL, [0.0, 0.0, 0.0], [0.0, 0.0, 2 * TURN + 0.1], duration=0.001)
    wound = run(law, BEYOND, 202, 100)[-1]  # 0.25 rad short of the new goal
    assert wound[5] < -0.04
    past = frame_moved(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 2 * TURN + 0.15]))
    assert run(law, past, 302, 1)[0][5] == pytest.approx(0.05 * DT, abs=1e-6)


@pytest.mark.parametrize("bad", [[0.0] * 5, [0, 0, 0, 0, 0, 1.5], [0, 0, 0, 0, 0, -0.1]])
def test_crossing_reset_must_be_six_fractions(bad):
    with pytest.raises(ValueError, match="crossing_reset"):
        ControllerConfig(crossing_reset=np.array(bad, dtype=float))


def test_the_baseline_takes_the_same_configuration_and_has_no_integral_to_reset():
    """The best-known configuration sets crossing_reset for both laws (the sweep runs it on the baseline)."""
    config = ControllerConfig(crossing_reset=np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0]), tolerance=np.full(6, 0.02))
    law = ConventionalController(config)
    law.step(0.0, SPHERE_GRASP, np.zeros(16))
    assert law.set_mode(Mode.TRACK)[0]
    law.set_reference(Frame.INITIAL, [0.0, 0.0, 0.0], [0.0, 0.0, TURN], duration=0.001)
    for k, q in enumerate([SPHERE_GRASP] * 5 + [BEYOND] * 5, start=1):
        tau, info = law.step(k * DT, q, np.zeros(16))
        assert np.all(np.isfinite(tau))
    assert info.error[5] == pytest.approx(0.05, abs=1e-9)
    np.testing.assert_array_equal(info.integrator, np.zeros(6))
