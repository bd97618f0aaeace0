"""Both laws on a simple simulated plant: a hand holding a sphere under gravity, with model error.

The plant: the hand's joints (inertia 3e-4 kg m², viscous friction 0.01 N m s/rad) with the tip
points tied by stiff spring-dampers to fixed points of a rigid 0.1 kg sphere (a no-slip grasp, as
in the paper's simulation, without rolling). The plant's fingertips are 2 mm longer than the
controller's model. The controller runs at 333 Hz with zero-order hold over 8 plant steps.
Expected (the paper's simulation result): the proposed law drives e to zero, the baseline keeps
an offset of m g / K_p along gravity; with m̂_o = m the integrator settles near zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from blindgrasp_controller.grasps import SPHERE_CENTRE, SPHERE_GRASP, SPHERE_RADIUS
from blindgrasp_controller.hand_model import HandModel, cross
from blindgrasp_controller.law import ControllerConfig, Frame, Mode, PidGains, make_controller

USED = [0, 1, 3]
MASS = 0.1
G = 9.81
PERIOD = 0.003
SUBSTEPS = 8
# The paper's hardware K_p; K_i raised so the integral converges within the test; the rotational
# K_d lowered 10x (0.16 destabilises this plant's light fingertips when sampled at 3 ms).
GAINS = PidGains(
    kp=np.array([500.0, 500.0, 500.0, 0.28, 0.28, 0.28]),
    ki=np.array([500.0, 500.0, 500.0, 6.0, 6.0, 6.0]),
    kd=np.array([0.008, 0.008, 0.008, 0.016, 0.016, 0.016]),
)
DELTA_R = np.array([0.0, -0.005, -0.005, 0.0, 0.0, 0.0])  # like the paper's (0, -.01, -.02, 0, 0, 0), smaller


class GraspPlant:
    """Hand joints plus a rigid sphere held at fixed points by spring-dampers (semi-implicit Euler)."""

    def __init__(self, model: HandModel, dt: float = PERIOD / SUBSTEPS) -> None:
        self.model = model
        self.q, self.qd = SPHERE_GRASP.copy(), np.zeros(16)
        self.p, self.v = SPHERE_CENTRE.copy(), np.zeros(3)
        self.R, self.w = np.eye(3), np.zeros(3)
        self.inertia = 2.0 / 3.0 * MASS * SPHERE_RADIUS**2
        self.anchors = model.fingertip_positions(self.q)[USED] - self.p  # object frame (R = I now)
        self.joint_inertia, self.friction, self.k, self.c, self.dt = 3e-4, 0.01, 2000.0, 2.0, dt

    def step(self, tau: np.ndarray) -> None:
        kin = self.model.forward(self.q)
        jac = kin.tip_jacobians()
        tips = kin.tip_points[USED]
        tip_vel = np.array([jac[f] @ self.qd[4 * f : 4 * f + 4] for f in USED])
        arms = self.anchors @ self.R.T
        f_tip = self.k * (self.p + arms - tips) + self.c * (self.v + cross(self.w, arms) - tip_vel)
        torque = tau - self.friction * self.qd
        for i, f in enumerate(USED):
            torque[4 * f : 4 * f + 4] += jac[f].T @ f_tip[i]
        self.qd = self.qd + self.dt * torque / self.joint_inertia
        self.q = self.q + self.dt * self.qd
        self.v = self.v + self.dt * (MASS * np.array([0.0, 0.0, -G]) - f_tip.sum(axis=0)) / MASS
        self.p = self.p + self.dt * self.v
        self.w = self.w + self.dt * cross(arms, -f_tip).sum(axis=0) / self.inertia
        angle = float(np.linalg.norm(self.w)) * self.dt
        if angle > 0.0:
            K = np.array([[0.0, -self.w[2], self.w[1]], [self.w[2], 0.0, -self.w[0]], [-self.w[1], self.w[0], 0.0]])
            K /= np.linalg.norm(self.w)
            self.R = (np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K) @ self.R


@dataclass
class Run:
    error: np.ndarray  # (ticks, 6)
    integral_term: np.ndarray  # K_i ∫e at the end (6,)
    peak_torque: float
    object_drop: float  # how far the sphere centre moved down [m]


def simulate(kind: str, nominal_mass: float, seconds: float) -> Run:
    true_hand = HandModel(tip_offsets=HandModel().tip_offsets + np.array([0.0, 0.0, 0.002]))
    plant = GraspPlant(true_hand)
    config = ControllerConfig(gains=GAINS, hand_gravity_compensation=False, nominal_object_mass=nominal_mass)
    controller = make_controller(kind, config)  # default (vendor) model: 2 mm off the plant's
    controller.step(0.0, plant.q, plant.qd)
    assert controller.set_mode(Mode.TRACK)[0]
    assert controller.set_reference(Frame.INITIAL, DELTA_R[:3], DELTA_R[3:], duration=0.5).accepted
    errors, peak = [], 0.0
    for tick in range(1, round(seconds / PERIOD) + 1):
        tau, info = controller.step(tick * PERIOD, plant.q, plant.qd)
        peak = max(peak, float(np.abs(tau).max()))
        for _ in range(SUBSTEPS):
            plant.step(tau)
        errors.append(info.error)
    return Run(np.array(errors), GAINS.ki * info.integrator, peak, SPHERE_CENTRE[2] - plant.p[2])


@pytest.fixture(scope="module")
def runs() -> dict[str, Run]:
    return {
        "proposed": simulate("proposed", 0.0, 3.0),
        "conventional": simulate("conventional", 0.0, 2.0),
        "proposed_ff": simulate("proposed", MASS, 3.0),
    }


def test_proposed_law_drives_the_error_to_zero(runs):
    run = runs["proposed"]
    final = run.error[-1]
    assert abs(final[2]) < 0.1 * MASS * G / GAINS.kp[2]  # < 0.2 mm, against the baseline's 2 mm
    assert np.all(np.abs(final[:3]) < 2e-4)
    assert np.all(np.abs(final[3:]) < 2e-3)
    assert np.abs(run.error[-100:, 2]).max() < np.abs(run.error[-400:-300, 2]).max()  # still converging
    # Without a feed-forward the integral carries the object's weight: -K_i ∫e_z ≈ +m g (push up).
    assert -run.integral_term[2] == pytest.approx(MASS * G, rel=0.15)
    assert run.peak_torque < 0.65


def test_conventional_law_keeps_an_offset_of_mg_over_kp(runs):
    run = runs["conventional"]
    final = run.error[-1]
    assert final[2] == pytest.approx(-MASS * G / GAINS.kp[2], rel=0.1)  # sags along gravity by m g / K_p
    assert np.abs(run.error[-50:, 2] - final[2]).max() < 2e-5  # a steady offset, not a transient
    assert run.peak_torque < 0.65
    # The true object sags with the virtual frame: it ends ~m g / K_p lower than under the proposed law.
    sag = run.object_drop - runs["proposed"].object_drop
    assert sag == pytest.approx(MASS * G / GAINS.kp[2], rel=0.3)


def test_weight_feed_forward_opposes_gravity_so_the_integrator_settles_near_zero(runs):
    with_ff, without = runs["proposed_ff"], runs["proposed"]
    assert abs(with_ff.integral_term[2]) < 0.1 * abs(without.integral_term[2])
    assert abs(with_ff.error[-1][2]) < 2e-4
    # The transient sag after release is smaller with the (correctly signed) feed-forward.
    assert np.abs(with_ff.error[:200, 2]).max() < np.abs(without.error[:200, 2]).max()
